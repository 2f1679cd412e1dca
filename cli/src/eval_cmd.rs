//! `krok eval`: score logs against their own checkpoints, thesis-style.

use crate::logfile::{EngineArgs, load, make_track};
use anyhow::{Context, Result};
use clap::Args;
use krok_engine::eval::{self, Evaluation, StepCount};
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
    /// How the heading was made (the pipeline's diagnostics: `--attitude auto` says what it
    /// chose); empty for a log scored on its steps alone.
    heading_source: String,
    /// Against the checkpoints; absent for a log without them (step truth only).
    #[serde(flatten)]
    eval: Option<Evaluation>,
    /// Detected vs true steps, where the log has step truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    step_count: Option<StepCount>,
    /// The pipeline's warnings (e.g. motion but no steps).
    warnings: Vec<String>,
    /// Correcting strategies: every fix's verdict and what each aid gave (the API report's
    /// `gnss_fixes`, `wifi_fixes`, `aids`, …).
    #[serde(flatten)]
    fixes: Option<crate::radiomap_cmd::FixReport>,
}

/// Step counts over every log with step truth.
#[derive(Serialize)]
struct StepCountSummary {
    logs: usize,
    detected: usize,
    truth: usize,
    /// Mean and largest |error_pct| over the logs.
    mean_abs_error_pct: f64,
    max_abs_error_pct: f64,
}

#[derive(Serialize)]
struct Report {
    system: String,
    strategy: String,
    logs: Vec<LogResult>,
    /// Over every scored checkpoint of every log.
    all_checkpoints: Option<Summary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    all_steps: Option<StepCountSummary>,
}

pub fn run(a: &EvalArgs) -> Result<()> {
    let map = crate::radiomap_cmd::map_of(&a.engine)?;
    let plan = crate::radiomap_cmd::plan_of(&a.engine)?;
    let opts = a.engine.track_options()?.sited_by(plan.as_ref());
    let aids = krok_engine::correct::Aids { radio_map: map.as_ref(), floor_plan: plan.as_ref() };
    let mut logs = Vec::new();
    for path in &a.logs {
        let ing = load(path, &a.engine)?;
        let ctx = || path.display().to_string();
        let s = &ing.session;
        // A log with step truth and no checkpoints (Oxford) is scored on its steps alone,
        // from the accelerometer: it needs neither a heading source nor a start.
        let r = if s.checkpoints.is_empty() && !s.true_steps.is_empty() {
            let st = pipeline::steps(s, &opts).with_context(ctx)?;
            for w in &st.warnings {
                tracing::warn!("{}: {w}", path.display());
            }
            LogResult {
                log: ctx(),
                heading_source: String::new(),
                eval: None,
                step_count: eval::step_count(&st.times, &s.true_steps),
                warnings: st.warnings,
                fixes: None,
            }
        } else {
            // make_track shows the track's warnings.
            let out = make_track(s, &opts, path)?;
            let step_count = eval::step_count(&out.diagnostics.step_times, &s.true_steps);
            let (track, fixes) = crate::radiomap_cmd::correct_reported(a.engine.strategy, aids, s, out.track).with_context(ctx)?;
            let ev = eval::evaluate(&track, &s.checkpoints).with_context(ctx)?;
            LogResult { log: ctx(), heading_source: out.diagnostics.heading_source, eval: Some(ev), step_count, warnings: out.diagnostics.warnings, fixes }
        };
        logs.push(r);
    }
    let all: Vec<f64> = logs.iter().flat_map(|l| l.eval.iter().flat_map(|e| e.checkpoints.iter().map(|c| c.error_m))).collect();
    let counts: Vec<&StepCount> = logs.iter().filter_map(|l| l.step_count.as_ref()).collect();
    let all_steps = (!counts.is_empty()).then(|| StepCountSummary {
        logs: counts.len(),
        detected: counts.iter().map(|c| c.detected).sum(),
        truth: counts.iter().map(|c| c.truth).sum(),
        mean_abs_error_pct: counts.iter().map(|c| c.error_pct.abs()).sum::<f64>() / counts.len() as f64,
        max_abs_error_pct: counts.iter().map(|c| c.error_pct.abs()).fold(0.0, f64::max),
    });
    let report = Report { system: opts.system.to_string(), strategy: a.engine.strategy.to_string(), all_checkpoints: Summary::of(&all), all_steps, logs };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn print_text(r: &Report) {
    for l in &r.logs {
        println!("{} (system {}, strategy {})", l.log, r.system, r.strategy);
        if let Some(c) = &l.step_count {
            println!("  steps detected {} of {} true ({:+}, {:+.2} %) over t {:.2}–{:.2}", c.detected, c.truth, c.error, c.error_pct, c.from_t, c.to_t);
        }
        for w in &l.warnings {
            println!("  warning: {w}");
        }
        let Some(e) = &l.eval else { continue };
        println!("  heading: {}", l.heading_source);
        for aid in l.fixes.iter().flat_map(|f| &f.aids) {
            let sd = aid.median_sd_m.map_or(String::new(), |s| format!(", median σ {s:.2} m"));
            println!("  aid {}: {} of {} fixes used{sd}", aid.aid, aid.used, aid.offered);
        }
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
        // The segment columns of the API's report (SegmentReport): a distance error only
        // where the walked length is known or the segment was walked straight.
        println!(
            "  {:>7} {:>5} {:>10} {:>14} {:>10} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>9} {:>7} {:>5}",
            "segment",
            "steps",
            "measured_m",
            "truth_walked_m",
            "straight_m",
            "walk/str",
            "vs",
            "dist_err%",
            "az_deg",
            "true_az",
            "dh_m",
            "true_dh",
            "end_err_m",
            "end%",
            "floor"
        );
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"));
        for g in &e.segments {
            println!(
                "  {:>7} {:>5} {:>10.2} {:>14} {:>10.2} {:>8} {:>8} {:>8} {:>8.1} {:>8.1} {:>7} {:>7} {:>9.2} {:>7.1} {:>5}",
                format!("{}-{}", g.from, g.to),
                g.steps,
                g.measured_m,
                opt(g.truth_walked_m),
                g.straight_m,
                g.walked_straight_ratio.map_or_else(|| "-".to_string(), |r| format!("{r:.2}")),
                basis_name(g.distance_basis),
                g.distance_error_pct.map_or_else(|| "-".to_string(), |p| format!("{p:+.1}")),
                g.measured_azimuth_deg,
                g.truth_azimuth_deg,
                opt(g.measured_height_change_m),
                opt(g.truth_height_change_m),
                g.end_error_m,
                g.end_error_pct,
                g.floor_correct.map_or("-", |ok| if ok { "ok" } else { "wrong" }),
            );
        }
        if let Some(d) = &e.distance {
            println!("  distance over {} segment(s) of known length: measured {:.2} m of {:.2} m ({:+.2} %)", d.segments, d.measured_m, d.truth_m, d.error_pct);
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
        if let Some(s) = &r.all_steps {
            println!(
                "steps over {} logs with step truth: detected {} of {} true; |error| mean {:.2} %, max {:.2} %",
                s.logs, s.detected, s.truth, s.mean_abs_error_pct, s.max_abs_error_pct
            );
        }
    }
}

/// What a segment's distance error is against (`-`: not comparable, no percentage).
fn basis_name(b: Option<eval::DistanceBasis>) -> &'static str {
    match b {
        Some(eval::DistanceBasis::Walked) => "walked",
        Some(eval::DistanceBasis::Straight) => "straight",
        None => "-",
    }
}

fn print_summary(label: &str, s: &Summary) {
    println!("{label}: n {}  mean {:.2} m  median {:.2} m  P75 {:.2} m  P95 {:.2} m  RMSE {:.2} m", s.n, s.mean, s.median, s.p75, s.p95, s.rmse);
}
