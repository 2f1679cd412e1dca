//! MSFT parse throughput: `cargo run --release -p krok-engine --example ingest_bench`.
//!
//! Reads the 27 MSFT path files from the data directory (`KROK_DATA_DIR`), decompressed,
//! then times `ingest` alone over them (best of several rounds, single thread) and prints
//! MB/s of plain text.

use krok_engine::ingest::{IngestOptions, LogInput, ingest};
use std::time::Instant;

fn main() {
    let Some(data) = krok_testdata::require("ingest_bench (the 27 MSFT paths)") else { return };
    let files: Vec<(String, Vec<u8>)> =
        krok_testdata::logs_under(&data, "msft-indoor").into_iter().map(|p| (p.display().to_string(), krok_testdata::read_plain(&p))).collect();
    let bytes: usize = files.iter().map(|(_, d)| d.len()).sum();
    let opts = IngestOptions::default();
    let rounds = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10);
    let mut best = f64::INFINITY;
    let mut records = 0u64;
    for _ in 0..rounds {
        let t0 = Instant::now();
        records = 0;
        for (name, data) in &files {
            let r = ingest(LogInput::single(name.clone(), &data[..]), &opts).expect("parse");
            records += r.report.records;
            std::hint::black_box(&r.session);
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!(
        "MSFT: {} files, {:.1} MB, {} records: best {:.1} ms = {:.0} MB/s",
        files.len(),
        bytes as f64 / 1e6,
        records,
        best * 1e3,
        bytes as f64 / 1e6 / best
    );
}
