//! `krok evaluate`: every log × strategy × system, in parallel, into the thesis's tables
//! (Markdown, CSV, JSON) and SVG plots.

use crate::logfile::{EngineArgs, load};
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use krok_engine::evaluation::{self, Run};
use krok_engine::pipeline::{self, TrackOptions};
use krok_engine::correct::Strategy;
use krok_engine::{System, eval};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Logs, or folders searched for logs (a folder of native or Sensor Logger files is one log).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Correction strategies, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "pdr")]
    pub strategies: Vec<String>,
    /// Systems, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "a,b")]
    pub systems: Vec<System>,
    /// Where to write report.md, runs.csv, report.json and plots/.
    #[arg(long, default_value = "evaluation")]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// For wifi and fused: give each log a radio map built from the OTHER logs of its site
    /// and floor (their scans placed by their checkpoints), instead of --radio-map.
    #[arg(long, conflicts_with = "radio_map")]
    pub leave_one_out_maps: bool,
    /// For plan and fused: give each log the floor plan beside it (MSFT layout:
    /// `<floor>/geojson_map.json` with `floor_info.json`), instead of --floor-plan.
    #[arg(long, conflicts_with = "floor_plan")]
    pub plans_beside_logs: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
}

pub fn run(a: &EvaluateArgs) -> Result<()> {
    for s in &a.strategies {
        if s.parse::<Strategy>().is_err() {
            let known: Vec<&str> = Strategy::ALL.iter().map(|s| s.name()).collect();
            bail!("unknown strategy `{s}` (known: {})", known.join(", "));
        }
    }
    let map = crate::radiomap_cmd::map_of(&a.engine)?;
    let plan = crate::radiomap_cmd::plan_of(&a.engine)?;
    let mut logs = Vec::new();
    for p in &a.paths {
        find_logs(p, &mut logs).with_context(|| p.display().to_string())?;
    }
    if logs.is_empty() {
        bail!("no logs found under the given paths");
    }
    let loo = if a.leave_one_out_maps { leave_one_out_maps(&logs, &a.engine) } else { Vec::new() };
    let plans = if a.plans_beside_logs { plans_beside(&logs)? } else { Vec::new() };
    let bar = ProgressBar::new((logs.len() * a.systems.len() * a.strategies.len()) as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} runs {elapsed} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let runs = Mutex::new(Vec::new());
    let failures = Mutex::new(Vec::new());
    let base = a.engine.track_options()?;
    crate::parallel::for_each(logs.len(), a.jobs, |i| {
        let log = &logs[i];
        let map = if a.leave_one_out_maps { loo.get(i).and_then(Option::as_ref) } else { map.as_ref() };
        let own_plan = if a.plans_beside_logs { plans.get(i).and_then(Option::as_ref) } else { plan.as_ref() };
        let aids = krok_engine::correct::Aids { radio_map: map, floor_plan: own_plan };
        match runs_of(log, &base, a, aids, &bar) {
            Ok(rs) => runs.lock().unwrap_or_else(|e| e.into_inner()).extend(rs),
            Err(e) => failures.lock().unwrap_or_else(|e| e.into_inner()).push(format!("{}: {e:#}", log.display())),
        }
    });
    bar.finish_and_clear();
    let mut runs = runs.into_inner().unwrap_or_else(|e| e.into_inner());
    // A stable order whatever the threads did: by log, then strategy as given, then system.
    let rank = |r: &Run| a.strategies.iter().position(|s| *s == r.strategy).unwrap_or(usize::MAX);
    runs.sort_by(|x, y| x.log.cmp(&y.log).then(rank(x).cmp(&rank(y))).then(x.system.to_string().cmp(&y.system.to_string())));
    let failures = failures.into_inner().unwrap_or_else(|e| e.into_inner());
    for f in &failures {
        eprintln!("krok: skipped {f}");
    }
    if runs.is_empty() {
        bail!("no log could be evaluated");
    }
    write_outputs(&a.out, &runs)?;
    let groups = evaluation::aggregate(&runs);
    print!("{}", evaluation::markdown(&groups));
    eprintln!("{} runs of {} logs written to {} ({} skipped)", runs.len(), logs.len(), a.out.display(), failures.len());
    Ok(())
}

/// Every strategy × system of one log (parsed once).
fn runs_of(log: &Path, base: &TrackOptions, a: &EvaluateArgs, aids: krok_engine::correct::Aids<'_>, bar: &ProgressBar) -> Result<Vec<Run>> {
    let wifi = a.strategies.iter().any(|s| s.parse::<Strategy>().is_ok_and(Strategy::uses_wifi));
    let ing = if wifi { crate::radiomap_cmd::load_with_radio(log, &a.engine)? } else { load(log, &a.engine)? };
    let name = log.file_name().map_or_else(|| log.display().to_string(), |n| n.to_string_lossy().into_owned());
    let mut rs = Vec::new();
    for &system in &a.systems {
        let out = pipeline::track(&ing.session, &TrackOptions { system, ..base.clone() })?;
        for strategy in &a.strategies {
            let st: Strategy = strategy.parse().map_err(anyhow::Error::msg)?;
            // A strategy short of its aid (no floor plan, no radio map) skips this log only.
            if st.missing_aid(&aids).is_some() {
                bar.inc(1);
                continue;
            }
            let track = crate::radiomap_cmd::correct_with(st, aids, &ing.session, out.track.clone())?;
            let ev = eval::evaluate(&track, &ing.session.checkpoints)?;
            rs.push(Run { log: name.clone(), strategy: strategy.clone(), system, track, checkpoints: ing.session.checkpoints.clone(), eval: ev });
            bar.inc(1);
        }
    }
    Ok(rs)
}

/// For each log, the floor plan beside it (read once per plan file).
fn plans_beside(logs: &[PathBuf]) -> Result<Vec<Option<krok_engine::correct::FloorPlan>>> {
    let mut read: std::collections::HashMap<PathBuf, krok_engine::correct::FloorPlan> = Default::default();
    logs.iter()
        .map(|l| {
            let Some(p) = crate::floor_plan_file::beside(l) else { return Ok(None) };
            if !read.contains_key(&p) {
                read.insert(p.clone(), crate::floor_plan_file::load(&p, None)?);
            }
            Ok(read.get(&p).cloned())
        })
        .collect()
}

/// For each log, a radio map from the other logs with the same site and floor (format,
/// site and floor name from the log's header); `None` where no other log shares them.
fn leave_one_out_maps(logs: &[PathBuf], engine: &EngineArgs) -> Vec<Option<krok_engine::correct::RadioMap>> {
    let opts = TrackOptions::default();
    let prepared: Vec<Option<(String, krok_engine::Session, krok_engine::Track)>> = logs
        .iter()
        .map(|p| {
            let ing = crate::radiomap_cmd::load_with_radio(p, engine).ok()?;
            let s = ing.session;
            let key = format!("{:?}/{:?}/{:?}", s.meta.format, s.meta.site, s.meta.floor_name);
            let t = pipeline::track(&s, &opts).ok()?.track;
            Some((key, s, t))
        })
        .collect();
    (0..logs.len())
        .map(|i| {
            let (key, ..) = prepared[i].as_ref()?;
            let mut m = krok_engine::correct::RadioMap::new(None);
            let mut n = 0;
            for (j, other) in prepared.iter().enumerate() {
                if let Some((_, s, t)) = other.as_ref().filter(|(k, ..)| j != i && k == key) {
                    n += m.add_session(s, t, Some(logs[j].display().to_string())).unwrap_or(0);
                }
            }
            (n > 0).then_some(m)
        })
        .collect()
}

/// A folder is one log when it holds a native or Sensor Logger recording; otherwise it is
/// searched for log files (text, `.gz`, `.zip`) and such folders.
fn find_logs(p: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if !p.is_dir() {
        out.push(p.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(p)?.flatten().map(|e| e.path()).collect();
    entries.sort();
    let is_recording = entries.iter().any(|e| {
        let n = e.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        n.ends_with("-accelerometer.csv") || n == "accelerometer.csv" || n == "totalacceleration.csv"
    });
    if is_recording {
        out.push(p.to_path_buf());
        return Ok(());
    }
    for e in entries {
        let n = e.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        if e.is_dir() {
            find_logs(&e, out)?;
        } else if n.ends_with(".txt") || n.ends_with(".txt.gz") || n.ends_with(".zip") {
            out.push(e);
        }
    }
    Ok(())
}

fn write_outputs(dir: &Path, runs: &[Run]) -> Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let groups = evaluation::aggregate(runs);
    let write = |p: PathBuf, s: String| crate::atomic::write(&p, s);
    write(dir.join("report.md"), evaluation::markdown(&groups))?;
    write(dir.join("runs.csv"), evaluation::runs_csv(runs))?;
    let json = serde_json::json!({ "groups": groups, "runs": runs });
    write(dir.join("report.json"), serde_json::to_string_pretty(&json)?)?;
    write(plots.join("error-vs-distance.svg"), evaluation::error_vs_distance_svg(runs))?;
    write(plots.join("error-cdf.svg"), evaluation::error_cdf_svg(runs))?;
    let mut names: Vec<&str> = runs.iter().map(|r| r.log.as_str()).collect();
    names.dedup();
    for name in names {
        let of_log: Vec<&Run> = runs.iter().filter(|r| r.log == name).collect();
        let stem: String = name.split('.').next().unwrap_or(name).chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
        write(plots.join(format!("track-{stem}.svg")), evaluation::tracks_svg(name, &of_log))?;
    }
    Ok(())
}
