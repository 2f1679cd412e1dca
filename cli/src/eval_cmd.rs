//! `krok eval`: score logs against their own checkpoints, thesis-style.

use crate::logfile::{EngineArgs, load};
use anyhow::{Context, Result};
use clap::Args;
use krok_engine::eval::{self, Evaluation};
use krok_engine::pipeline;
use krok_engine::stats::Summary;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Logs (files or folders).
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Print JSON instead of a text table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct LogResult {
    log: String,
    /// How the heading was made (the pipeline's diagnostics: `--attitude auto` says what it chose).
    heading_source: String,
    #[serde(flatten)]
    eval: Evaluation,
}

#[derive(Serialize)]
struct Report {
    system: String,
    strategy: String,
    logs: Vec<LogResult>,
    /// Over every scored checkpoint of every log.
    all_checkpoints: Option<Summary>,
}

pub fn run(a: &EvalArgs) -> Result<()> {
    let opts = a.engine.track_options()?;
    let map = crate::radiomap_cmd::map_of(&a.engine)?;
    let plan = crate::radiomap_cmd::plan_of(&a.engine)?;
    let aids = krok_engine::correct::Aids { radio_map: map.as_ref(), floor_plan: plan.as_ref() };
    let mut logs = Vec::new();
    for path in &a.logs {
        let ing = load(path, &a.engine)?;
        let out = pipeline::track(&ing.session, &opts).with_context(|| path.display().to_string())?;
        let track = crate::radiomap_cmd::apply(&a.engine, aids, &ing.session, out.track).with_context(|| path.display().to_string())?;
        let ev = eval::evaluate(&track, &ing.session.checkpoints).with_context(|| path.display().to_string())?;
        logs.push(LogResult { log: path.display().to_string(), heading_source: out.diagnostics.heading_source.clone(), eval: ev });
    }
    let all: Vec<f64> = logs.iter().flat_map(|l| l.eval.checkpoints.iter().map(|c| c.error_m)).collect();
    let report = Report { system: opts.system.to_string(), strategy: a.engine.strategy.to_string(), all_checkpoints: Summary::of(&all), logs };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn print_text(r: &Report) {
    for l in &r.logs {
        let e = &l.eval;
        println!("{} (system {}, strategy {})", l.log, r.system, r.strategy);
        println!("  heading: {}", l.heading_source);
        println!(
            "  steps {}  walked {:.2} m  (checkpoint path {:.2} m)  end-point error {:.2} m ({:.2} %)",
            e.steps, e.walked_m, e.checkpoint_path_m, e.end_error_m, e.end_error_pct
        );
        println!("  {:>4} {:>10} {:>9} {:>9}", "cp", "t", "error_m", "floor");
        for c in &e.checkpoints {
            let floor = match (c.est_floor, c.truth_floor) {
                (Some(a), Some(b)) => format!("{a}/{b}"),
                _ => "-".into(),
            };
            println!("  {:>4} {:>10.2} {:>9.2} {:>9}", c.index, c.t, c.error_m, floor);
        }
        println!(
            "  {:>7} {:>5} {:>9} {:>9} {:>7} {:>8} {:>8} {:>7} {:>7} {:>9} {:>7} {:>5}",
            "segment", "steps", "dist_m", "truth_m", "dist%", "az_deg", "true_az", "dh_m", "true_dh", "end_err_m", "end%", "floor"
        );
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"));
        for g in &e.segments {
            println!(
                "  {:>7} {:>5} {:>9.2} {:>9.2} {:>7.1} {:>8.1} {:>8.1} {:>7} {:>7} {:>9.2} {:>7.1} {:>5}",
                format!("{}-{}", g.from, g.to),
                g.steps,
                g.measured_m,
                g.truth_m,
                g.distance_error_pct,
                g.measured_azimuth_deg,
                g.truth_azimuth_deg,
                opt(g.measured_height_change_m),
                opt(g.truth_height_change_m),
                g.end_error_m,
                g.end_error_pct,
                g.floor_correct.map_or("-", |ok| if ok { "ok" } else { "wrong" }),
            );
        }
        print_summary("  checkpoints", &e.errors);
        if let Some(s) = e.ipin_score_m {
            println!("  IPIN score (P75 of error + 15 m × floor error): {s:.2} m");
        }
    }
    if r.logs.len() > 1 {
        if let Some(s) = &r.all_checkpoints {
            print_summary(&format!("all {} logs", r.logs.len()), s);
        }
    }
}

fn print_summary(label: &str, s: &Summary) {
    println!(
        "{label}: n {}  mean {:.2} m  median {:.2} m  P75 {:.2} m  P95 {:.2} m  RMSE {:.2} m",
        s.n, s.mean, s.median, s.p75, s.p95, s.rmse
    );
}
