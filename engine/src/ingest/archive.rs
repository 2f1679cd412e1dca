//! Expanding `.gz` files and `.zip` archives (in memory) into plain files.

use super::{IngestError, LogFile};
use std::borrow::Cow;
use std::io::{Cursor, Read};

/// Expanded bytes past this are refused unless the caller sets its own cap
/// ([`super::IngestOptions::max_expanded`]): a log is at most some hundred MB, while a
/// decompression bomb would otherwise take the memory.
pub const MAX_EXPANDED: u64 = 2 << 30;

fn is_gzip(b: &[u8]) -> bool {
    b.starts_with(&[0x1f, 0x8b])
}

fn is_zip(b: &[u8]) -> bool {
    // Local file header, or the end-of-central-directory record of an empty archive.
    b.starts_with(b"PK\x03\x04") || b.starts_with(b"PK\x05\x06")
}

fn archive_err(file: &str, reason: impl Into<String>) -> IngestError {
    IngestError::Archive { file: file.to_string(), reason: reason.into() }
}

/// What is left of the expansion cap, and the cap itself (for the message).
struct Budget {
    left: u64,
    cap: u64,
}

impl Budget {
    fn new(cap: u64) -> Self {
        Budget { left: cap, cap }
    }

    fn exceeded(&self, file: &str) -> IngestError {
        IngestError::TooLarge { file: file.to_string(), cap_mib: self.cap >> 20 }
    }
}

/// Read `r` to the end, refusing more than the budget's bytes.
fn read_capped(mut r: impl Read, budget: &mut Budget, file: &str, what: &str) -> Result<Vec<u8>, IngestError> {
    let mut out = Vec::new();
    let n = r.by_ref().take(budget.left + 1).read_to_end(&mut out).map_err(|e| archive_err(file, format!("corrupt {what}: {e}")))?;
    if n as u64 > budget.left {
        return Err(budget.exceeded(file));
    }
    budget.left -= n as u64;
    Ok(out)
}

/// Like [`read_capped`] but keeping nothing: only the count.
fn count_capped(mut r: impl Read, budget: &mut Budget, file: &str, what: &str) -> Result<u64, IngestError> {
    let n = std::io::copy(&mut r.by_ref().take(budget.left + 1), &mut std::io::sink()).map_err(|e| archive_err(file, format!("corrupt {what}: {e}")))?;
    if n > budget.left {
        return Err(budget.exceeded(file));
    }
    budget.left -= n;
    Ok(n)
}

fn gunzip(data: &[u8], budget: &mut Budget, file: &str) -> Result<Vec<u8>, IngestError> {
    // MultiGzDecoder: `cat a.gz b.gz` is a valid gzip file too.
    read_capped(flate2::read::MultiGzDecoder::new(data), budget, file, "gzip data")
}

fn strip_suffix_ci<'s>(name: &'s str, suffix: &str) -> Option<&'s str> {
    let n = name.len().checked_sub(suffix.len())?;
    (name.is_char_boundary(n) && name[n..].eq_ignore_ascii_case(suffix)).then(|| &name[..n])
}

/// Entries no log is in: folders, macOS resource forks, hidden files.
fn skip_entry(path: &str) -> bool {
    let base = path.rsplit('/').next().unwrap_or(path);
    path.ends_with('/') || path.starts_with("__MACOSX/") || path.contains("/__MACOSX/") || base.starts_with('.') || base.is_empty()
}

/// Call `f` with each file entry of the zip archive `data` (folders and skipped entries left
/// out): its reader, its path in the archive and its name for messages (`name/path`).
fn each_zip_entry(data: &[u8], name: &str, mut f: impl FnMut(&mut dyn Read, String, String) -> Result<(), IngestError>) -> Result<(), IngestError> {
    let mut zip = zip::ZipArchive::new(Cursor::new(data)).map_err(|e| archive_err(name, format!("bad zip archive: {e}")))?;
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| archive_err(name, format!("bad zip entry {i}: {e}")))?;
        let path = entry.name().replace('\\', "/");
        if entry.is_dir() || skip_entry(&path) {
            continue;
        }
        let inner = format!("{name}/{path}");
        f(&mut entry, path, inner)?;
    }
    Ok(())
}

fn unzip<'a>(data: &[u8], name: &str, budget: &mut Budget, out: &mut Vec<LogFile<'a>>) -> Result<(), IngestError> {
    each_zip_entry(data, name, |entry, path, inner| {
        let bytes = read_capped(entry, budget, &inner, "zip entry")?;
        if is_gzip(&bytes) {
            let plain = gunzip(&bytes, budget, &inner)?;
            let n = strip_suffix_ci(&path, ".gz").unwrap_or(&path).to_string();
            out.push(LogFile { name: n, data: Cow::Owned(plain) });
        } else if is_zip(&bytes) {
            // A zip inside a zip is not a layout any logger writes; say so rather than recurse.
            return Err(archive_err(&inner, "zip archive inside a zip archive is not supported"));
        } else {
            out.push(LogFile { name: path, data: Cow::Owned(bytes) });
        }
        Ok(())
    })
}

/// Every plain file of the input: `.gz` files decompressed, `.zip` archives expanded (entry
/// names keep their folders; `.gz` entries are decompressed too).
pub(crate) fn expand(files: Vec<LogFile<'_>>, cap: u64) -> Result<Vec<LogFile<'_>>, IngestError> {
    let mut budget = Budget::new(cap);
    let mut out = Vec::with_capacity(files.len());
    for f in files {
        if is_gzip(&f.data) {
            let plain = gunzip(&f.data, &mut budget, &f.name)?;
            let name = strip_suffix_ci(&f.name, ".gz").unwrap_or(&f.name).to_string();
            if is_zip(&plain) {
                unzip(&plain, &name, &mut budget, &mut out)?;
            } else {
                out.push(LogFile { name, data: Cow::Owned(plain) });
            }
        } else if is_zip(&f.data) {
            unzip(&f.data, &f.name, &mut budget, &mut out)?;
        } else {
            out.push(f);
        }
    }
    Ok(out)
}

/// How many bytes [`expand`] would make of `files` (plain files count as they are), found
/// by decompressing into nothing: a caller can refuse or schedule a log by its expanded
/// size before holding any of it. Past `cap` it stops with the same error `expand` gives.
pub fn expanded_size(files: &[LogFile<'_>], cap: u64) -> Result<u64, IngestError> {
    let mut budget = Budget::new(cap);
    let mut total = 0;
    for f in files {
        total += if is_gzip(&f.data) {
            // A gzip of a zip is expanded in two steps by `expand`: the zip is held whole.
            let mut head = [0u8; 4];
            let mut dec = flate2::read::MultiGzDecoder::new(&f.data[..]);
            let got = read_prefix(&mut dec, &mut head).map_err(|e| archive_err(&f.name, format!("corrupt gzip data: {e}")))?;
            if is_zip(&head[..got]) {
                let zip = gunzip(&f.data, &mut budget, &f.name)?;
                zip.len() as u64 + count_zip(&zip, &f.name, &mut budget)?
            } else {
                count_capped(flate2::read::MultiGzDecoder::new(&f.data[..]), &mut budget, &f.name, "gzip data")?
            }
        } else if is_zip(&f.data) {
            count_zip(&f.data, &f.name, &mut budget)?
        } else {
            f.data.len() as u64
        };
    }
    Ok(total)
}

/// Fill `buf` as far as `r` goes.
fn read_prefix(r: &mut (impl Read + ?Sized), buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}

fn count_zip(data: &[u8], name: &str, budget: &mut Budget) -> Result<u64, IngestError> {
    let mut total = 0;
    each_zip_entry(data, name, |entry, _, inner| {
        let mut head = [0u8; 2];
        let got = read_prefix(entry, &mut head).map_err(|e| archive_err(&inner, format!("corrupt zip entry: {e}")))?;
        let whole = head[..got].chain(entry);
        total += if is_gzip(&head[..got]) {
            // `expand` holds the entry and its expansion.
            let bytes = read_capped(whole, budget, &inner, "zip entry")?;
            bytes.len() as u64 + count_capped(flate2::read::MultiGzDecoder::new(&bytes[..]), budget, &inner, "gzip data")?
        } else {
            count_capped(whole, budget, &inner, "zip entry")?
        };
        Ok(())
    })?;
    Ok(total)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::io::Write;

    pub(crate) fn make_zip(entries: &[(&str, &[u8])]) -> Vec<u8> {
        let mut buf = Cursor::new(Vec::new());
        {
            let mut z = zip::ZipWriter::new(&mut buf);
            let opts = zip::write::SimpleFileOptions::default();
            for (name, data) in entries {
                if name.ends_with('/') {
                    z.add_directory(*name, opts).unwrap();
                } else {
                    z.start_file(*name, opts).unwrap();
                    z.write_all(data).unwrap();
                }
            }
            z.finish().unwrap();
        }
        buf.into_inner()
    }

    pub(crate) fn gz(data: &[u8]) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(data).unwrap();
        e.finish().unwrap()
    }

    fn expand_all(files: Vec<LogFile<'static>>) -> Result<Vec<LogFile<'static>>, IngestError> {
        expand(files, MAX_EXPANDED)
    }

    fn one(name: &str, data: Vec<u8>) -> Vec<LogFile<'static>> {
        vec![LogFile { name: name.into(), data: Cow::Owned(data) }]
    }

    #[test]
    fn zip_entries_in_subfolders_and_gz_inside_are_expanded() {
        let z = make_zip(&[("rec/", b""), ("rec/a.txt", b"hello"), ("rec/b.txt.gz", &gz(b"world")), ("__MACOSX/rec/._a.txt", b"junk")]);
        let files = expand_all(one("x.zip", z)).unwrap();
        let got: Vec<_> = files.iter().map(|f| (f.name.as_str(), &f.data[..])).collect();
        assert_eq!(got, vec![("rec/a.txt", &b"hello"[..]), ("rec/b.txt", &b"world"[..])]);
    }

    #[test]
    fn gz_of_zip_and_plain_gz() {
        let z = make_zip(&[("m.txt", b"abc")]);
        let files = expand_all(one("x.zip.gz", gz(&z))).unwrap();
        assert_eq!(files[0].name, "m.txt");
        let files = expand_all(one("log.TXT.GZ", gz(b"abc"))).unwrap();
        assert_eq!((files[0].name.as_str(), &files[0].data[..]), ("log.TXT", &b"abc"[..]));
    }

    #[test]
    fn expanded_size_counts_what_expand_holds_and_stops_at_the_cap() {
        let z = make_zip(&[("rec/", b""), ("rec/a.txt", b"hello"), ("rec/b.txt.gz", &gz(b"world!")), ("__MACOSX/x", b"junk")]);
        let inner_gz = gz(b"world!").len() as u64;
        let files = one("x.zip", z.clone());
        assert_eq!(expanded_size(&files, MAX_EXPANDED).unwrap(), 5 + inner_gz + 6);
        let gzz = gz(&z);
        assert_eq!(expanded_size(&one("x.zip.gz", gzz), MAX_EXPANDED).unwrap(), z.len() as u64 + 5 + inner_gz + 6);
        assert_eq!(expanded_size(&one("p.txt", b"abc".to_vec()), MAX_EXPANDED).unwrap(), 3);
        // A bomb: 64 MiB of zeros stops at a 1 MiB cap, with the cap in the message, and
        // `expand` says the same.
        let bomb = gz(&vec![0u8; 64 << 20]);
        let e = expanded_size(&one("bomb.gz", bomb.clone()), 1 << 20).unwrap_err().to_string();
        assert!(e.contains("bomb.gz") && e.contains("1 MiB"), "{e}");
        let e2 = expand(one("bomb.gz", bomb), 1 << 20).unwrap_err().to_string();
        assert_eq!(e, e2);
    }

    #[test]
    fn broken_archives_are_archive_errors() {
        let mut z = make_zip(&[("a.txt", b"hello hello hello")]);
        z.truncate(20);
        assert!(matches!(expand_all(one("t.zip", z)), Err(IngestError::Archive { .. })));
        let mut g = gz(b"hello hello");
        g.truncate(8);
        let e = expand_all(one("t.gz", g)).unwrap_err();
        assert!(matches!(&e, IngestError::Archive { file, .. } if file == "t.gz"), "{e:?}");
    }
}
