//! `krok-fuzz`: the bounded fuzz run (see the crate docs and the README's "Fuzzing").

use clap::Parser;
use krok_fuzz::runner::{self, Config};
use krok_fuzz::seeds::Seeds;
use std::path::PathBuf;

#[derive(Parser)]
#[command(about = "Fuzz Krok's ingest, live batches and push bodies with seeded structure-aware mutations")]
struct Args {
    /// Run for this many seconds (default 60 when --iters is not given).
    #[arg(long, env = "KROK_FUZZ_SECS")]
    secs: Option<f64>,
    /// Run this many iterations.
    #[arg(long, env = "KROK_FUZZ_ITERS")]
    iters: Option<u64>,
    /// The run's seed: iteration i of seed S is the same input on every machine.
    #[arg(long, env = "KROK_FUZZ_SEED", default_value_t = 1)]
    seed: u64,
    /// Replay one iteration of the seed.
    #[arg(long)]
    only: Option<u64>,
    /// An input running longer than this many seconds is a hang.
    #[arg(long, default_value_t = 10.0)]
    hang_secs: f64,
    /// Where failing inputs are saved.
    #[arg(long, env = "KROK_FUZZ_OUT", default_value = "target/krok-fuzz")]
    out: PathBuf,
}

fn main() {
    let a = Args::parse();
    // Real-log seeds when the data directory is there (one line naming KROK_DATA_DIR when
    // not; under CI=true its absence fails).
    let data = krok_testdata::require("krok-fuzz real-log seeds");
    let seeds = Seeds::load(data.as_deref());
    eprintln!(
        "krok-fuzz: seed {}, {} log seeds ({}), {} batch, {} sensorlogger, {} osmand seeds; findings go to {}",
        a.seed,
        seeds.logs.len(),
        if seeds.real { "real logs and simulated" } else { "simulated only" },
        seeds.batches.len(),
        seeds.sensorlogger.len(),
        seeds.osmand.len(),
        a.out.display()
    );
    let secs = a.secs.or(if a.iters.is_none() && a.only.is_none() { Some(60.0) } else { None });
    let cfg = Config { secs, iters: a.iters, seed: a.seed, only: a.only, hang_secs: a.hang_secs, out_dir: a.out, progress: true };
    let s = runner::run(&cfg, &seeds);
    print!("{s}");
    std::process::exit(if s.findings() > 0 { 1 } else { 0 });
}
