//! Shared helpers of the end-to-end tests: where the real data is (`KROK_DATA_DIR`, see
//! `krok-testdata`), and loading it.

use krok_engine::ingest::{self, IngestOptions, Ingested, LogInput};
use std::path::{Path, PathBuf};

pub use krok_testdata::{data_or_skip, stem};

/// Log files (`.txt`, `.txt.gz`) under `<data>/<sub>`, sorted.
pub fn data_files(data: &Path, sub: &str) -> Vec<PathBuf> {
    krok_testdata::logs_under(data, sub)
}

/// Parse a real log (the engine reads `.gz` itself).
pub fn load(path: &Path) -> Ingested {
    let data = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    ingest::ingest(LogInput::single(name, data), &IngestOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `site1/F1`-style key of an MSFT path file.
pub fn msft_site(path: &Path) -> String {
    let parts: Vec<_> = path.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let i = parts.iter().position(|p| p == "path_data_files").unwrap_or(2);
    format!("{}/{}", parts[i - 2], parts[i - 1])
}
