//! Print the parse report of one log: `cargo run -p krok-engine --example ingest_report -- FILE…`
//! (several files = one folder-format log).

use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};

fn main() {
    let files: Vec<LogFile<'static>> = std::env::args().skip(1).map(|p| LogFile { data: std::fs::read(&p).expect("read").into(), name: p }).collect();
    match ingest(LogInput { files }, &IngestOptions::default()) {
        Ok(r) => println!("{}", serde_json::to_string_pretty(&r.report).expect("json")),
        Err(e) => println!("error: {e}"),
    }
}
