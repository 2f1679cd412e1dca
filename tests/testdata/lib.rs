//! The real logs Krok is tested on are third-party datasets: the project commits none of
//! them and reads them from a data directory instead.
//!
//! The directory is `KROK_DATA_DIR`, else `../shared/data` beside the workspace when that
//! exists (it does on every developer machine and in CI). A test that needs it calls
//! [`require`] (or the [`data_or_skip!`] macro): with the directory absent it prints one line
//! naming the variable and the test returns early, so a fresh clone still passes; under
//! `CI=true` a missing directory is a failure, so CI can never skip real data silently.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

mod kaggle;
mod scratch;
pub use kaggle::msft_as_kaggle;
pub use scratch::{Scratch, scratch};

/// The environment variable naming the data directory.
pub const VAR: &str = "KROK_DATA_DIR";

/// The workspace root (this crate lives in `tests/testdata`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The data directory, if there is one: `KROK_DATA_DIR` when set (it must exist), else
/// `../shared/data` beside the workspace when that exists.
pub fn dir() -> Option<PathBuf> {
    match std::env::var_os(VAR) {
        Some(v) if !v.is_empty() => {
            let p = PathBuf::from(v);
            p.is_dir().then_some(p)
        }
        _ => {
            let p = workspace_root().join("../shared/data");
            p.is_dir().then(|| p.canonicalize().unwrap_or(p))
        }
    }
}

/// Whether a missing data directory must fail rather than skip (`CI=true`).
fn strict() -> bool {
    std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true") || v == "1")
}

/// The data directory for a test named `what`; `None` after printing the skip line when it
/// is absent. Panics under `CI=true`, where the data is always present.
pub fn require(what: &str) -> Option<PathBuf> {
    if let Some(d) = dir() {
        return Some(d);
    }
    // libtest names a test's thread after the test: a better name than the module.
    let thread = std::thread::current();
    let name = thread.name().filter(|n| *n != "main").unwrap_or(what);
    let msg = format!("{name}: skipped, no real-data directory (set {VAR}, or put the data in ../shared/data beside the workspace)");
    if strict() {
        panic!("{msg}; CI=true requires it");
    }
    // Straight to stderr, not `eprintln!`: the test harness captures the macros' output of
    // passing tests, and the skip must be seen.
    let _ = writeln!(std::io::stderr(), "{msg}");
    None
}

/// `$crate::require` with the calling function's module path as the name; returns from the
/// calling function (a test) when the directory is absent.
#[macro_export]
macro_rules! data_or_skip {
    () => {
        match $crate::require(module_path!()) {
            Some(d) => d,
            None => return,
        }
    };
}

/// Files under `root/sub` (recursively) whose names end with one of `suffixes`, sorted.
pub fn files_under(root: &Path, sub: &str, suffixes: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, suffixes: &[&str], out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, suffixes, out);
            } else {
                let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                if suffixes.iter().any(|s| name.ends_with(s)) {
                    out.push(p);
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(&root.join(sub), suffixes, &mut out);
    out.sort();
    out
}

/// Log files (`.txt` or `.txt.gz`) under `root/sub`, sorted.
pub fn logs_under(root: &Path, sub: &str) -> Vec<PathBuf> {
    files_under(root, sub, &[".txt", ".txt.gz"])
}

/// `rel` under `root` as it is stored there: the name as given, or with `.gz` added or
/// removed (the shared copy keeps some logs compressed and some not). Panics naming the file
/// when neither exists.
pub fn find(root: &Path, rel: &str) -> PathBuf {
    let plain = rel.strip_suffix(".gz").unwrap_or(rel);
    [root.join(rel), root.join(plain), root.join(format!("{plain}.gz"))]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("{rel}: not in {} ({VAR})", root.display()))
}

/// A file's bytes, decompressed when it is gzip.
pub fn read_plain(path: &Path) -> Vec<u8> {
    let raw = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if raw.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(&raw[..]).read_to_end(&mut out).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        out
    } else {
        raw
    }
}

/// A file's bytes gzip-compressed (as they are when already gzip): for uploads that go as
/// `application/gzip`.
pub fn read_gzip(path: &Path) -> Vec<u8> {
    let raw = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if raw.starts_with(&[0x1f, 0x8b]) {
        return raw;
    }
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut enc, &raw).expect("gzip in memory");
    enc.finish().expect("gzip in memory")
}

/// A log's file name without `.gz` and `.txt`.
pub fn stem(path: &Path) -> String {
    let n = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    n.trim_end_matches(".gz").trim_end_matches(".txt").to_string()
}

/// The UTC time (Unix s) of an IPIN GetSensorData log's first checkpoint, computed from the
/// log's own lines: the first `POSI` line's AppTimestamp plus the median of the `GNSS` lines'
/// `UTC − AppTimestamp` (the median: some phones log stale cached fixes). `None` without
/// either kind of line.
pub fn ipin_first_checkpoint_utc(log: &str) -> Option<f64> {
    let field = |l: &str, i: usize| l.split(';').nth(i).and_then(|v| v.trim().parse::<f64>().ok());
    let mut d: Vec<f64> = log.lines().filter(|l| l.starts_with("GNSS;")).filter_map(|l| Some(field(l, 2)? - field(l, 1)?)).collect();
    d.sort_by(f64::total_cmp);
    let posi = log.lines().find(|l| l.starts_with("POSI;")).and_then(|l| field(l, 1))?;
    Some(posi + *d.get(d.len() / 2)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gzip_round_trip_and_stem() {
        let d = scratch("testdata");
        let p = d.join("a.txt");
        std::fs::write(&p, b"hello").unwrap();
        let gz = read_gzip(&p);
        assert_eq!(&gz[..2], &[0x1f, 0x8b]);
        let q = d.join("a.txt.gz");
        std::fs::write(&q, &gz).unwrap();
        assert_eq!(read_plain(&q), b"hello");
        assert_eq!(read_plain(&p), b"hello");
        assert_eq!(stem(&q), "a");
        assert_eq!(logs_under(&d, ""), vec![p.clone(), q.clone()]);
        assert_eq!(find(&d, "a.txt"), p);
        std::fs::remove_file(&p).unwrap();
        assert_eq!(find(&d, "a.txt"), q);
    }
}
