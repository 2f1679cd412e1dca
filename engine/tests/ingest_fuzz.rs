//! A small fixed-seed fuzz loop: mutated real lines, truncations, random bytes and broken
//! archives must give `Ok` or `Err`, never a panic — in every format, strict or not.

use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::session::Format;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::Path;

/// A real log's text from the data directory (`.txt` or `.txt.gz`), if there is one.
fn real(d: &Path, rel: &str) -> Vec<u8> {
    krok_testdata::read_plain(&krok_testdata::find(d, rel))
}

/// The first `n` lines of a text.
fn head(b: &[u8], n: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for line in b.split_inclusive(|&c| c == b'\n').take(n) {
        out.extend_from_slice(line);
    }
    out
}

fn seeds() -> Vec<Vec<LogFile<'static>>> {
    let one = |name: &str, d: Vec<u8>| vec![LogFile { name: name.into(), data: d.into() }];
    let mut v = Vec::new();
    // Real lines when the data directory is there (always in CI); the generated seeds below
    // run either way.
    if let Some(d) = krok_testdata::require("ingest_fuzz real-log seeds") {
        v.push(one("m.txt", head(&real(&d, "msft-indoor/site1/F1/path_data_files/5dd9e7aac5b77e0006b1732b.txt"), 400)));
        v.push(one("i.txt", head(&real(&d, "ipin2023/logs/IPIN2023_T3_TrainingTrial52_repetition01.txt"), 400)));
        v.push(one("g.txt", head(&real(&d, "gnsslogger/Pixel4_GnssLog.txt"), 120)));
        v.push(one("g6.txt", head(&real(&d, "gnsslogger/pixel6.txt"), 120)));
    }
    for plat in ["android", "ios"] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sensorlogger").join(plat);
        let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path()).collect();
        files.sort();
        v.push(files.iter().map(|p| LogFile { name: p.file_name().unwrap().to_string_lossy().into(), data: std::fs::read(p).unwrap().into() }).collect());
    }
    let native = [
        ("accelerometer", "timestamp_ns,x,y,z\n1493893267000000000,0.03,0.18,9.84\n1493893267010000000,0.02,0.19,9.85\n"),
        ("gyroscope", "timestamp_ns,x,y,z,bias_x,bias_y,bias_z\n1493893267000000000,0.01,0,0,0.001,0,0\n"),
        ("wifi", "timestamp_ns,bssid,rssi_dbm,ssid\n1493893268000000000,aa:bb,-50,\"x,y\"\n"),
        ("checkpoints", "timestamp_ns,latitude,longitude,floor,label\n1493893268000000000,51.5,-0.12,2,a\n"),
    ];
    v.push(native.iter().map(|(s, b)| LogFile { name: format!("2017-05-04--10-21-07-{s}.csv"), data: b.as_bytes().to_vec().into() }).collect());
    v
}

const NASTY: [&[u8]; 12] = [b"NaN", b"inf", b"-", b"", b";", b",", b"\t", b"\"", b"1e999", b"\xff\xfe", b"99999999999999999999", b"-0"];

fn mutate(rng: &mut StdRng, src: &[u8]) -> Vec<u8> {
    let mut b = src.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if b.is_empty() {
            b.extend_from_slice(NASTY[rng.random_range(0..NASTY.len())]);
            continue;
        }
        let i = rng.random_range(0..b.len());
        match rng.random_range(0..7) {
            0 => b[i] = rng.random(),
            1 => b.truncate(i),
            2 => {
                let j = (i + rng.random_range(0..64)).min(b.len());
                b.drain(i..j);
            }
            3 => {
                let n = NASTY[rng.random_range(0..NASTY.len())];
                b.splice(i..i, n.iter().copied());
            }
            4 => {
                // Replace one field: the bytes up to the next separator.
                let j = b[i..].iter().position(|c| b",;\t\n".contains(c)).map_or(b.len(), |k| i + k);
                let n = NASTY[rng.random_range(0..NASTY.len())];
                b.splice(i..j, n.iter().copied());
            }
            5 => {
                // Duplicate a chunk (duplicate and out-of-order lines).
                let j = (i + rng.random_range(0..200)).min(b.len());
                let chunk = b[i..j].to_vec();
                let k = rng.random_range(0..b.len());
                b.splice(k..k, chunk);
            }
            _ => b[i] = b"\n\r,;\t#%"[rng.random_range(0..7)],
        }
    }
    b
}

/// Ok or Err are both fine; a panic fails the test. Returns the malformed count of an Ok.
fn run(files: Vec<LogFile<'_>>, rng: &mut StdRng) -> Option<u64> {
    let format = if rng.random_bool(0.3) { Some(Format::ALL[rng.random_range(0..Format::ALL.len())]) } else { None };
    let opts = IngestOptions { format, strict: rng.random_bool(0.2), ..IngestOptions::default() };
    ingest(LogInput { files }, &opts).ok().map(|r| r.report.malformed)
}

#[test]
fn mutated_real_lines_never_panic() {
    let mut rng = StdRng::seed_from_u64(0x6b726f6b);
    let seeds = seeds();
    let mut reported = 0;
    for _ in 0..1500 {
        let seed = &seeds[rng.random_range(0..seeds.len())];
        let files: Vec<LogFile<'_>> = seed
            .iter()
            .map(|f| if rng.random_bool(0.5) { LogFile { name: f.name.clone(), data: mutate(&mut rng, &f.data).into() } } else { f.clone() })
            .collect();
        if run(files, &mut rng).is_some_and(|m| m > 0) {
            reported += 1;
        }
    }
    // The mutations reach the parsers: many runs parse with malformed lines reported.
    assert!(reported > 200, "{reported}");
}

#[test]
fn random_bytes_and_broken_archives_never_panic() {
    let mut rng = StdRng::seed_from_u64(7);
    let seeds = seeds();
    for round in 0..600 {
        let bytes: Vec<u8> = match round % 4 {
            0 => (0..rng.random_range(0..2048)).map(|_| rng.random()).collect(),
            1 => {
                // A gzip stream of a real head, truncated or corrupted.
                let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
                e.write_all(&seeds[rng.random_range(0..4)][0].data).unwrap();
                let gz = e.finish().unwrap();
                mutate(&mut rng, &gz)
            }
            _ => {
                // A zip of a seed, truncated or with flipped bytes.
                let seed = &seeds[rng.random_range(0..seeds.len())];
                let mut buf = std::io::Cursor::new(Vec::new());
                {
                    let mut z = zip::ZipWriter::new(&mut buf);
                    for f in seed {
                        z.start_file(format!("d/{}", f.name), zip::write::SimpleFileOptions::default()).unwrap();
                        z.write_all(&f.data).unwrap();
                    }
                    z.finish().unwrap();
                }
                let z = buf.into_inner();
                if rng.random_bool(0.2) { z } else { mutate(&mut rng, &z) }
            }
        };
        run(vec![LogFile { name: "upload".into(), data: bytes.into() }], &mut rng);
    }
}
