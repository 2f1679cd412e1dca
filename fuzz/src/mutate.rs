//! Structure-aware mutations of text logs (lines, fields, timestamps, record types),
//! byte-level ones, and archive wrapping (gzip, zip, nested, corrupt).

use rand::Rng;
use rand::rngs::StdRng;
use std::io::Write;

/// Largest mutated file kept, bytes: repeated lines must not grow inputs without bound.
pub const MAX_FILE: usize = 4 << 20;

/// What other seeds give a mutation to splice in.
pub struct Pools<'a> {
    pub lines: &'a [Vec<u8>],
    pub tokens: &'a [Vec<u8>],
}

/// Values that break numeric fields: not numbers, out of range, huge timestamps.
pub const NASTY: &[&[u8]] = &[
    b"NaN",
    b"nan",
    b"inf",
    b"-inf",
    b"Infinity",
    b"1e308",
    b"-1e308",
    b"1e999",
    b"-1",
    b"0",
    b"-0",
    b"",
    b" ",
    b"8.99e12",
    b"8990000000000",
    b"8.99e18",
    b"9223372036854775807",
    b"9223372036854775808",
    b"-9223372036854775808",
    b"18446744073709551616",
    b"99999999999999999999999999",
    b"1.7976931348623157e308",
    b"4.9e-324",
    b"0x1f",
    b"1,5",
    b"--1",
    b"+",
    b".",
    b"e5",
    b"1e",
    b"garbage",
    b"\"",
    b"\"\"",
    b"null",
    b"true",
    b"\xff\xfe",
    b"\xc3",
    b"\x00",
    b"1_000",
    b"\xe2\x80\x8b1",
    b"1.0.0",
    b"-1e-400",
    b"90",
    b"-90",
    b"180",
    b"-180",
    b"360",
    b"1e-300",
    b"946684800",
];

/// Control characters and broken UTF-8.
const JUNK: &[&[u8]] = &[b"\x00", b"\r", b"\x1b[0m", b"\x7f", b"\xff", b"\xc3", b"\xef\xbb\xbf", b"\t", b"\x0b", b"\n\n", b"\xed\xa0\x80"];

fn pick<'a, T>(rng: &mut StdRng, v: &'a [T]) -> Option<&'a T> {
    (!v.is_empty()).then(|| &v[rng.random_range(0..v.len())])
}

/// The separator a line's fields most likely use.
fn separator(line: &[u8]) -> Option<u8> {
    [b'\t', b';', b',', b' ', b'&']
        .into_iter()
        .map(|s| (line.iter().filter(|&&c| c == s).count(), s))
        .filter(|(n, _)| *n > 0)
        .max_by_key(|(n, _)| *n)
        .map(|(_, s)| s)
}

fn split_fields(line: &[u8], sep: u8) -> Vec<Vec<u8>> {
    line.split(|&c| c == sep).map(<[u8]>::to_vec).collect()
}

fn join(fields: &[Vec<u8>], sep: u8) -> Vec<u8> {
    fields.join(&sep)
}

fn as_f64(f: &[u8]) -> Option<f64> {
    std::str::from_utf8(f).ok()?.trim().parse().ok()
}

/// A changed number: sign, scale, rounding, precision, or a huge timestamp.
fn perturb(rng: &mut StdRng, f: &[u8]) -> Vec<u8> {
    let Some(v) = as_f64(f) else { return pick(rng, NASTY).map_or_else(Vec::new, |n| n.to_vec()) };
    let w = match rng.random_range(0..9) {
        0 => -v,
        1 => v * 1e6,
        2 => v / 1e6,
        3 => v + 1e-9,
        4 => v.trunc(),
        5 => v * 1000.0,
        6 => v - 1e7,
        7 => v + rng.random_range(-100.0..100.0),
        _ => return format!("{v:.30}").into_bytes(),
    };
    format!("{w}").into_bytes()
}

/// One field-level mutation of a line split at `sep`.
fn mutate_fields(rng: &mut StdRng, line: &[u8], sep: u8, pools: &Pools<'_>, prev_ts: Option<&[u8]>) -> Vec<u8> {
    let mut f = split_fields(line, sep);
    let i = rng.random_range(0..f.len());
    match rng.random_range(0..12) {
        0 | 1 => f[i] = pick(rng, NASTY).map_or_else(Vec::new, |n| n.to_vec()),
        2 => {
            f.remove(i);
        }
        3 => {
            let x = f[i].clone();
            f.insert(i, x);
        }
        4 => {
            let j = rng.random_range(0..f.len());
            f.swap(i, j);
        }
        5 | 6 => f[i] = perturb(rng, &f[i]),
        7 => {
            // The line's timestamp: huge, negative, zero, or the previous line's (reordered).
            let ts = f.iter().position(|x| as_f64(x).is_some()).unwrap_or(0);
            f[ts] = match rng.random_range(0..5) {
                0 => b"8990000000000".to_vec(),
                1 => b"-5".to_vec(),
                2 => b"0".to_vec(),
                3 => prev_ts.map_or_else(|| b"1".to_vec(), <[u8]>::to_vec),
                _ => perturb(rng, &f[ts]),
            };
        }
        8 => {
            // Another record type: a token from any format.
            let t = f.iter().position(|x| x.iter().any(u8::is_ascii_alphabetic)).unwrap_or(i);
            if let Some(tok) = pick(rng, pools.tokens) {
                f[t] = tok.clone();
            }
        }
        9 => f.truncate(i),
        10 => f.extend(std::iter::repeat_n(b"1".to_vec(), rng.random_range(1..60))),
        _ => {
            let other = [b',', b';', b'\t', b' '][rng.random_range(0..4)];
            return join(&f, other);
        }
    }
    join(&f, sep)
}

/// Structure-aware mutations of a text file: 1–8 line or field operations.
pub fn text(rng: &mut StdRng, data: &[u8], pools: &Pools<'_>) -> Vec<u8> {
    let mut lines: Vec<Vec<u8>> = data.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
    for _ in 0..rng.random_range(1..9) {
        if lines.is_empty() {
            lines.push(Vec::new());
        }
        let i = rng.random_range(0..lines.len());
        match rng.random_range(0..20) {
            0..=6 => {
                let prev = i.checked_sub(1).and_then(|p| lines.get(p)).and_then(|l| separator(l).map(|s| split_fields(l, s)));
                let prev_ts = prev.as_ref().and_then(|f| f.iter().find(|x| as_f64(x).is_some())).cloned();
                lines[i] = match separator(&lines[i]) {
                    Some(sep) => mutate_fields(rng, &lines[i], sep, pools, prev_ts.as_deref()),
                    None => pick(rng, NASTY).map_or_else(Vec::new, |n| n.to_vec()),
                };
            }
            7 => {
                lines.remove(i);
            }
            8 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            9 => {
                let j = rng.random_range(0..lines.len());
                lines.swap(i, j);
            }
            10 => {
                let j = (i + rng.random_range(1..200)).min(lines.len());
                lines[i..j].reverse();
            }
            11 => {
                if let Some(l) = pick(rng, pools.lines) {
                    lines.insert(i, l.clone());
                }
            }
            12 => {
                // Many copies of one line (a stuck sensor, a huge log).
                let n = rng.random_range(100..5000);
                let l = lines[i].clone();
                lines.splice(i..i, std::iter::repeat_n(l, n));
            }
            13 => {
                let cut = rng.random_range(0..=lines[i].len());
                lines[i].truncate(cut);
            }
            14 => {
                let at = rng.random_range(0..=lines[i].len());
                let j = pick(rng, JUNK).map_or(&b""[..], |v| v);
                lines[i].splice(at..at, j.iter().copied());
            }
            15 => lines.insert(i, [&b""[..], b" ", b",", b";", b"\t", b"#", b"%", b"\r"][rng.random_range(0..8)].to_vec()),
            16 => {
                // Headers gone: the first lines, or every comment line.
                if rng.random_bool(0.5) {
                    lines.drain(..rng.random_range(1..8).min(lines.len()));
                } else {
                    lines.retain(|l| !l.starts_with(b"#") && !l.starts_with(b"%"));
                }
            }
            17 => {
                // Out of order: a window shuffled.
                let j = (i + rng.random_range(2..500)).min(lines.len());
                let w = &mut lines[i..j];
                for k in (1..w.len()).rev() {
                    w.swap(k, rng.random_range(0..=k));
                }
            }
            18 => lines.truncate(i),
            _ => {
                let n = rng.random_range(1000..200_000);
                lines.insert(i, std::iter::repeat_n(b'9', n).collect());
            }
        }
    }
    let eol: &[u8] = if rng.random_bool(0.1) { b"\r\n" } else { b"\n" };
    let mut out = lines.join(eol);
    out.truncate(MAX_FILE);
    out
}

/// Byte-level mutations: flips, random bytes, deletions, duplications.
pub fn bytes(rng: &mut StdRng, data: &[u8]) -> Vec<u8> {
    let mut b = data.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if b.is_empty() {
            b.push(rng.random());
            continue;
        }
        let i = rng.random_range(0..b.len());
        match rng.random_range(0..6) {
            0 => b[i] ^= 1 << rng.random_range(0..8),
            1 => b[i] = rng.random(),
            2 => {
                let j = (i + rng.random_range(1..64)).min(b.len());
                b.drain(i..j);
            }
            3 => {
                let j = (i + rng.random_range(1..256)).min(b.len());
                let chunk = b[i..j].to_vec();
                let k = rng.random_range(0..b.len());
                b.splice(k..k, chunk);
            }
            4 => b.truncate(i),
            _ => {
                let n = NASTY[rng.random_range(0..NASTY.len())];
                b.splice(i..i, n.iter().copied());
            }
        }
    }
    b.truncate(MAX_FILE);
    b
}

pub fn gzip(data: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let _ = e.write_all(data);
    e.finish().unwrap_or_default()
}

/// A zip of `files` under `dir/`, with an empty directory entry when `dir_entry`.
pub fn zip(files: &[(String, Vec<u8>)], dir: &str, dir_entry: bool) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        let opts = zip::write::SimpleFileOptions::default();
        if dir_entry {
            let _ = z.add_directory(format!("{dir}empty/"), opts);
        }
        for (n, d) in files {
            if z.start_file(format!("{dir}{n}"), opts).is_ok() {
                let _ = z.write_all(d);
            }
        }
        let _ = z.finish();
    }
    buf.into_inner()
}

/// A log's files mutated: some files' text (structure-aware or bytes), files dropped,
/// doubled or renamed, and sometimes the whole wrapped in gzip or zip (possibly corrupt).
pub fn log(rng: &mut StdRng, files: &[(String, Vec<u8>)], pools: &Pools<'_>) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = files.to_vec();
    let n = out.len();
    for (name, d) in out.iter_mut() {
        if n == 1 || rng.random_bool(0.4) {
            *d = if rng.random_bool(0.85) { text(rng, d, pools) } else { bytes(rng, d) };
        }
        if rng.random_bool(0.03) {
            // A name that no longer tells the sensor, or a path with odd parts.
            *name = [String::new(), "x".into(), format!("../{name}"), format!("{name}.csv"), "a/b/c/d/e.txt".into(), "é\u{0}.csv".into()]
                [rng.random_range(0..6)]
            .clone();
        }
    }
    if out.len() > 1 && rng.random_bool(0.1) {
        out.remove(rng.random_range(0..out.len()));
    }
    if rng.random_bool(0.05) {
        let i = rng.random_range(0..out.len());
        let dup = out[i].clone();
        out.push(dup);
    }
    // Archives: one in five inputs.
    match rng.random_range(0..20) {
        0 if out.len() == 1 => {
            let (name, d) = &out[0];
            let gz = gzip(d);
            let gz = if rng.random_bool(0.3) { bytes(rng, &gz) } else { gz };
            vec![(format!("{name}.gz"), gz)]
        }
        1 => {
            // Concatenated gzip members, or gzip of gzip.
            let (name, d) = &out[0];
            let mut gz = gzip(d);
            if rng.random_bool(0.5) {
                gz.extend(gzip(d));
            } else {
                gz = gzip(&gz);
            }
            vec![(format!("{name}.gz"), gz)]
        }
        2 | 3 => {
            let inner: Vec<(String, Vec<u8>)> =
                out.iter().map(|(n, d)| if rng.random_bool(0.2) { (format!("{n}.gz"), gzip(d)) } else { (n.clone(), d.clone()) }).collect();
            let z = zip(&inner, ["", "walk/", "a/b/"][rng.random_range(0..3)], rng.random_bool(0.3));
            let z = if rng.random_bool(0.3) { bytes(rng, &z) } else { z };
            vec![("upload.zip".into(), z)]
        }
        4 => {
            // A zip in a zip, or an empty zip.
            let inner = if rng.random_bool(0.5) { zip(&out, "", false) } else { zip(&[], "", false) };
            vec![("upload.zip".into(), zip(&[("inner.zip".into(), inner)], "", false))]
        }
        _ => out,
    }
}

/// A query string or form body mutated pair by pair: values replaced or perturbed, pairs
/// dropped, doubled or renamed, percent-escapes broken.
pub fn query(rng: &mut StdRng, q: &[u8]) -> Vec<u8> {
    let mut pairs: Vec<Vec<u8>> = q.split(|&c| c == b'&').map(<[u8]>::to_vec).collect();
    for _ in 0..rng.random_range(1..4) {
        let i = rng.random_range(0..pairs.len());
        let (key, value) = match pairs[i].iter().position(|&c| c == b'=') {
            Some(e) => (pairs[i][..e].to_vec(), pairs[i][e + 1..].to_vec()),
            None => (pairs[i].clone(), Vec::new()),
        };
        let kv = |k: &[u8], v: &[u8]| [k, b"=", v].concat();
        match rng.random_range(0..8) {
            0 | 1 => pairs[i] = kv(&key, pick(rng, NASTY).map_or(&b""[..], |v| v)),
            2 => pairs[i] = kv(&key, &perturb(rng, &value)),
            3 => {
                pairs.remove(i);
                if pairs.is_empty() {
                    pairs.push(Vec::new());
                }
            }
            4 => {
                let p = pairs[i].clone();
                pairs.push(p);
            }
            5 => pairs[i] = kv([&b"ID"[..], b"lat", b"lon", b"timestamp", b"speed", b"x", b""][rng.random_range(0..7)], &value),
            6 => pairs[i] = kv(&key, [&b"%zz"[..], b"%ff", b"%", b"+", b"%00", b"=", b"1%2"][rng.random_range(0..7)]),
            _ => pairs[i] = key,
        }
    }
    pairs.join(&b'&')
}
