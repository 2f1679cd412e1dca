//! `krok simulate`: write a simulated native-format log and its ground truth into a folder.

use anyhow::{Context, bail};
use clap::Args;
use krok_engine::simulate::{self, GnssOptions, Multipath, SCENARIOS, SimOptions};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scenario name (see --list).
    #[arg(long, required_unless_present = "list")]
    pub scenario: Option<String>,
    /// Folder to write the CSV files into (created if missing).
    #[arg(long, required_unless_present = "list")]
    pub out: Option<PathBuf>,
    /// Random seed; the same seed gives byte-identical files.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Target session length in seconds (stretches or repeats the scenario where that makes
    /// sense).
    #[arg(long)]
    pub duration: Option<f64>,
    /// List the scenarios and exit.
    #[arg(long)]
    pub list: bool,
    /// Add GNSS multipath jumps (outdoor scenarios).
    #[arg(long)]
    pub multipath: bool,
    /// Write no GNSS file.
    #[arg(long, conflicts_with = "multipath")]
    pub no_gnss: bool,
    /// Fraction of sensor rows written out of time order (e.g. 0.001).
    #[arg(long, default_value_t = 0.0)]
    pub out_of_order: f64,
    /// The gyro's constant bias about device Z, °/s (default: the thesis's phone, 0.5).
    #[arg(long)]
    pub gyro_bias_dps: Option<f64>,
    /// The gyro's scale factor on every axis (e.g. 1.01 for a 1 % scale error; default 1).
    #[arg(long)]
    pub gyro_scale: Option<f64>,
    /// Seconds standing still before the first step (default: drawn from 1–5 s).
    #[arg(long)]
    pub still: Option<f64>,
}

pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    if args.list {
        for s in SCENARIOS {
            println!("{:<9} {}\n{:<9} --duration: {}", s.name, s.summary, "", s.duration);
        }
        return Ok(());
    }
    let (Some(name), Some(out)) = (&args.scenario, &args.out) else {
        bail!("--scenario and --out are required (or --list)");
    };
    if !(0.0..=0.5).contains(&args.out_of_order) {
        bail!("--out-of-order must be between 0 and 0.5");
    }
    let mut opts = SimOptions {
        seed: args.seed,
        duration_s: args.duration,
        out_of_order_fraction: args.out_of_order,
        gyro_bias_z_dps: args.gyro_bias_dps,
        gyro_scale: args.gyro_scale,
        still_s: args.still,
        ..Default::default()
    };
    if args.no_gnss {
        opts.gnss = Some(None);
    }
    if args.multipath {
        let sc = simulate::scenario(name, &opts)?;
        let base = sc.gnss.unwrap_or_else(GnssOptions::default);
        opts.gnss = Some(Some(GnssOptions { multipath: Some(Multipath::default()), ..base }));
    }
    let started = Instant::now();
    let sim = simulate::simulate(name, &opts)?;
    let made = started.elapsed();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut bytes = 0usize;
    for (file, text) in &sim.files {
        let path = out.join(file);
        crate::atomic::write(&path, text)?;
        bytes += text.len();
    }
    let t = &sim.truth;
    eprintln!(
        "{}: {} files, {:.1} MB in {} ({:.0} ms to simulate); {:.0} s, {} steps, {:.1} m walked, {} checkpoints",
        t.scenario,
        sim.files.len(),
        bytes as f64 / 1e6,
        out.display(),
        made.as_secs_f64() * 1e3,
        t.duration_s,
        t.steps.len(),
        t.path_length_m,
        t.checkpoints.len()
    );
    Ok(())
}
