//! The short fuzz run inside `cargo test`: a fixed number of iterations (debug build, well
//! under 30 s) must find no panic, hang or unclear rejection. `.ci/run` runs the longer one
//! in release (`cargo run --release -p krok-fuzz -- --secs 60`).

use krok_fuzz::runner::{Config, run};
use krok_fuzz::seeds::Seeds;

#[test]
fn a_short_run_finds_nothing() {
    // Without the data directory the generated seeds still run (one line says so); under
    // CI=true its absence fails.
    let data = krok_testdata::require("krok-fuzz short run");
    let seeds = Seeds::load(data.as_deref());
    let out = krok_testdata::scratch("fuzz-test");
    let cfg = Config { secs: None, iters: Some(ITERS), seed: 0x6b726f6b, only: None, hang_secs: 120.0, out_dir: out.to_path_buf(), progress: false };
    let s = run(&cfg, &seeds);
    println!("{s}");
    assert_eq!(s.findings(), 0, "{s}(inputs saved in {})", out.display());
    assert_eq!(s.iters, ITERS);
}

const ITERS: u64 = 200;
