//! `krok evaluate`: every log × strategy × system, in parallel, into the thesis's tables
//! (Markdown, CSV, JSON) and SVG plots.

use crate::logfile::{EngineArgs, load};
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use krok_engine::correct::Strategy;
use krok_engine::evaluation::folds::{self, FoldBy, FoldReport, StepFit};
use krok_engine::evaluation::{self, Run, baseline};
use krok_engine::pipeline::{self, TrackOptions};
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
    /// Leave one group out: track each group (trial, walker, phone, floor, placement, log)
    /// with the step-length model fitted on the other groups' checkpoints, and report per
    /// group, pooled, and the in-sample figure beside it.
    #[arg(long, value_name = "BY")]
    pub folds: Option<FoldBy>,
    /// Compare with an earlier evaluation: its `runs.csv` (or the folder holding it). Each
    /// log × strategy × system is scored before and after; report.md gains the section
    /// "Against the baseline" and report.json its `baseline`.
    #[arg(long, value_name = "RUNS_CSV")]
    pub baseline: Option<PathBuf>,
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
    // Read before the runs: a baseline that cannot be read should not cost an evaluation.
    let baseline = a.baseline.as_deref().map(read_baseline).transpose()?;
    let map = crate::radiomap_cmd::map_of(&a.engine)?;
    let plan = crate::radiomap_cmd::plan_of(&a.engine)?;
    let mut logs = Vec::new();
    for p in &a.paths {
        find_logs(p, &mut logs).with_context(|| p.display().to_string())?;
    }
    if logs.is_empty() {
        bail!("no logs found under the given paths");
    }
    let plans = if a.plans_beside_logs { plans_beside(&logs)? } else { Vec::new() };
    // Each log's plan (beside it, else the one given) places its walk on Earth (declination).
    let plan_of_log = |i: usize| if a.plans_beside_logs { plans.get(i).and_then(Option::as_ref) } else { plan.as_ref() };
    let loo = if a.leave_one_out_maps { leave_one_out_maps(&logs, &a.engine, &plan_of_log) } else { Vec::new() };
    let bar = ProgressBar::new((logs.len() * a.systems.len() * a.strategies.len()) as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} runs {elapsed} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let base = a.engine.track_options()?;
    let aids_of = |i: usize| {
        let map = if a.leave_one_out_maps { loo.get(i).and_then(Option::as_ref) } else { map.as_ref() };
        krok_engine::correct::Aids { radio_map: map, floor_plan: plan_of_log(i) }
    };
    let (runs, failures, fold_md) = match a.folds {
        None => {
            let same = |_: &Path, s: System| TrackOptions { system: s, ..base.clone() };
            let (runs, failures) = run_all(&logs, a, &aids_of, &same, None, &bar);
            (runs, failures, None)
        }
        Some(by) => leave_one_group_out(by, &logs, a, &base, &aids_of, &bar)?,
    };
    bar.finish_and_clear();
    for f in &failures {
        eprintln!("krok: skipped {f}");
    }
    if runs.is_empty() {
        bail!("no log could be evaluated");
    }
    let groups = evaluation::aggregate(&runs);
    let vs_best = evaluation::fused_vs_best(&runs);
    let against = baseline.map(|(label, before)| {
        let now: Vec<baseline::Scored> = runs.iter().filter_map(baseline::Scored::of).collect();
        (label, baseline::compare(&before, &now))
    });
    let md = format!(
        "{}{}",
        fold_md.as_deref().unwrap_or(""),
        evaluation::report_markdown(&groups, &vs_best, against.as_ref().map(|(label, c)| (label.as_str(), c)))
    );
    write_outputs(&a.out, &runs, &groups, &vs_best, against.as_ref().map(|(_, c)| c), &md)?;
    print!("{md}");
    eprintln!("{} runs of {} logs written to {} ({} skipped)", runs.len(), logs.len(), a.out.display(), failures.len());
    Ok(())
}

type Aids<'a> = krok_engine::correct::Aids<'a>;
/// Names a log's held-out group.
type FoldOf<'f> = &'f (dyn Fn(&Path) -> Option<String> + Sync);

/// Every log × strategy × system, in parallel; `opts` gives each log's and system's track
/// options, `fold` each log's held-out group. Runs sorted by log, strategy as given, system.
fn run_all<'m>(
    logs: &[PathBuf],
    a: &EvaluateArgs,
    aids_of: &(dyn Fn(usize) -> Aids<'m> + Sync),
    opts: &(dyn Fn(&Path, System) -> TrackOptions + Sync),
    fold: Option<FoldOf<'_>>,
    bar: &ProgressBar,
) -> (Vec<Run>, Vec<String>) {
    let runs = Mutex::new(Vec::new());
    let failures = Mutex::new(Vec::new());
    crate::parallel::for_each(logs.len(), a.jobs, |i| {
        let log = &logs[i];
        match runs_of(log, opts, a, aids_of(i), bar) {
            Ok(mut rs) => {
                let f = fold.and_then(|f| f(log));
                rs.iter_mut().for_each(|r| r.fold.clone_from(&f));
                runs.lock().unwrap_or_else(|e| e.into_inner()).extend(rs)
            }
            Err(e) => failures.lock().unwrap_or_else(|e| e.into_inner()).push(format!("{}: {e:#}", log.display())),
        }
    });
    let mut runs = runs.into_inner().unwrap_or_else(|e| e.into_inner());
    // A stable order whatever the threads did: by log, then strategy as given, then system.
    let rank = |r: &Run| a.strategies.iter().position(|s| *s == r.strategy).unwrap_or(usize::MAX);
    runs.sort_by(|x, y| x.log.cmp(&y.log).then(rank(x).cmp(&rank(y))).then(x.system.to_string().cmp(&y.system.to_string())));
    (runs, failures.into_inner().unwrap_or_else(|e| e.into_inner()))
}

/// `--folds BY`: group the logs, fit the step-length model of each group on the others'
/// checkpoint stretches (per system: their step detectors differ), run each group with its
/// model, and the in-sample fit on everything for comparison. Returns the held-out runs,
/// failures and the fold tables.
fn leave_one_group_out<'m>(
    by: FoldBy,
    logs: &[PathBuf],
    a: &EvaluateArgs,
    base: &TrackOptions,
    aids_of: &(dyn Fn(usize) -> Aids<'m> + Sync),
    bar: &ProgressBar,
) -> Result<(Vec<Run>, Vec<String>, Option<String>)> {
    use std::collections::{BTreeMap, BTreeSet};
    // Pass 1: each log's group and its stretches of known length under each candidate
    // model (`--step-model auto`: linear and Weinberg, the fold taking the one that explains
    // its training walks best).
    let candidates = a.engine.step_model_candidates()?;
    type Rows = Vec<krok_engine::correct::calibrate::Stretch>;
    /// A log's name and, per system, its step count and stretches of known length.
    type Prepared = Result<(String, Vec<(System, usize, Rows)>)>;
    let prepared: Vec<Prepared> = {
        let out = Mutex::new(vec![]);
        crate::parallel::for_each(logs.len(), a.jobs, |i| {
            let r = (|| {
                let log = &logs[i];
                let ing = load(log, &a.engine)?;
                let key = folds::group_key(by, &log.display().to_string(), &ing.session).with_context(|| format!("the log does not say its {by}"))?;
                let mut rows = Vec::new();
                for &system in &a.systems {
                    for (m, &model) in candidates.iter().enumerate() {
                        // Step truth alone gives no stretch of known length.
                        let r = if step_truth_only(&ing.session) {
                            Vec::new()
                        } else {
                            let t = pipeline::track(&ing.session, &TrackOptions { system, step_length: model, ..base.clone() })?.track;
                            let h = base.walker_height_m.or(ing.session.meta.walker_height_m);
                            folds::stretches(&ing.session, &t, krok_engine::step_length::height_scale(h))
                        };
                        rows.push((system, m, r));
                    }
                }
                Ok((key, rows))
            })();
            out.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
        });
        let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
        v.sort_by_key(|(i, _)| *i);
        v.into_iter().map(|(_, r)| r).collect()
    };
    let mut keys: BTreeMap<PathBuf, String> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut rows_of: Vec<(String, System, usize, Rows)> = Vec::new();
    for (log, p) in logs.iter().zip(prepared) {
        match p {
            Ok((key, rows)) => {
                keys.insert(log.clone(), key.clone());
                rows_of.extend(rows.into_iter().map(|(s, m, r)| (key.clone(), s, m, r)));
            }
            Err(e) => failures.push(format!("{}: {e:#}", log.display())),
        }
    }
    let groups: BTreeSet<String> = keys.values().cloned().collect();
    if groups.len() < 2 {
        let why = failures.first().map(|f| format!("; {f}")).unwrap_or_default();
        bail!("--folds {by} needs logs of at least two {by}s (found {}){why}", groups.len());
    }
    let fit_on = |system: System, keep: &dyn Fn(&str) -> bool| -> StepFit {
        // The training groups' stretches, per candidate model.
        let mut by_group: BTreeMap<&str, Vec<Rows>> = BTreeMap::new();
        for (k, s, m, r) in &rows_of {
            if *s == system && keep(k) {
                let g = by_group.entry(k.as_str()).or_insert_with(|| vec![Vec::new(); candidates.len()]);
                g[*m].extend(r.iter().copied());
            }
        }
        let by_group: Vec<Vec<Rows>> = by_group.into_values().collect();
        folds::select_model(&by_group, &candidates).unwrap_or_else(|| folds::fit_step_model(&[], base.step_length))
    };
    let mut fits: BTreeMap<(String, System), StepFit> = BTreeMap::new();
    let mut reports = Vec::new();
    for g in &groups {
        for &system in &a.systems {
            let fit = fit_on(system, &|k| k != g);
            let logs_in = keys.values().filter(|k| *k == g).count();
            reports.push(FoldReport { group: g.clone(), system, logs: logs_in, training_logs: keys.len() - logs_in, fit });
            fits.insert((g.clone(), system), fit);
        }
    }
    let in_sample_fits: Vec<(System, StepFit)> = a.systems.iter().map(|&s| (s, fit_on(s, &|_| true))).collect();
    // Pass 2: the held-out runs, then the in-sample ones.
    let ok_logs: Vec<PathBuf> = logs.iter().filter(|l| keys.contains_key(*l)).cloned().collect();
    let index: BTreeMap<&PathBuf, usize> = logs.iter().enumerate().map(|(i, l)| (l, i)).collect();
    let aids_ok = |j: usize| aids_of(index[&ok_logs[j]]);
    let held = |log: &Path, system: System| {
        let model = fits.get(&(keys[log].clone(), system)).map_or(base.step_length, |f| f.model);
        TrackOptions { system, step_length: model, ..base.clone() }
    };
    let fold_of = |log: &Path| keys.get(log).cloned();
    bar.set_length(bar.length().unwrap_or(0) * 2);
    let (runs, mut fails) = run_all(&ok_logs, a, &aids_ok, &held, Some(&fold_of), bar);
    let in_sample = |_: &Path, system: System| {
        let model = in_sample_fits.iter().find(|(s, _)| *s == system).map_or(base.step_length, |(_, f)| f.model);
        TrackOptions { system, step_length: model, ..base.clone() }
    };
    let (ins, _) = run_all(&ok_logs, a, &aids_ok, &in_sample, None, bar);
    failures.append(&mut fails);
    let md = folds::markdown(by, &reports, &runs, &ins, &in_sample_fits);
    Ok((runs, failures, Some(md)))
}

/// A log with step truth but fewer than two checkpoints: only its steps can be scored.
fn step_truth_only(s: &krok_engine::Session) -> bool {
    s.checkpoints.len() < 2 && !s.true_steps.is_empty()
}

/// Every strategy × system of one log (parsed once).
fn runs_of(log: &Path, opts: &(dyn Fn(&Path, System) -> TrackOptions + Sync), a: &EvaluateArgs, aids: Aids<'_>, bar: &ProgressBar) -> Result<Vec<Run>> {
    let wifi = a.strategies.iter().any(|s| s.parse::<Strategy>().is_ok_and(Strategy::uses_wifi));
    let ing = if wifi { crate::radiomap_cmd::load_with_radio(log, &a.engine)? } else { load(log, &a.engine)? };
    let name = log.file_name().map_or_else(|| log.display().to_string(), |n| n.to_string_lossy().into_owned());
    let ses = &ing.session;
    let mut rs = Vec::new();
    if step_truth_only(ses) {
        // Step truth and no track to score (Oxford): the step count, once per system.
        for &system in &a.systems {
            let st = pipeline::steps(ses, &opts(log, system))?;
            let track = krok_engine::Track::empty(system);
            let step_count = eval::step_count(&st.times, &ses.true_steps);
            rs.push(Run { log: name.clone(), strategy: "pdr".into(), system, track, checkpoints: Vec::new(), eval: None, step_count, fold: None });
            bar.inc(a.strategies.len() as u64);
        }
        return Ok(rs);
    }
    for &system in &a.systems {
        let out = pipeline::track(ses, &opts(log, system).sited_by(aids.floor_plan))?;
        let step_count = eval::step_count(&out.diagnostics.step_times, &ses.true_steps);
        for strategy in &a.strategies {
            let st: Strategy = strategy.parse().map_err(anyhow::Error::msg)?;
            // A strategy short of its aid (no floor plan, no radio map) skips this log only.
            if st.missing_aid(&aids).is_some() {
                bar.inc(1);
                continue;
            }
            let track = crate::radiomap_cmd::correct_with(st, aids, &ing.session, out.track.clone())?;
            let ev = eval::evaluate(&track, &ses.checkpoints)?;
            rs.push(Run {
                log: name.clone(),
                strategy: strategy.clone(),
                system,
                track,
                checkpoints: ses.checkpoints.clone(),
                eval: Some(ev),
                step_count: step_count.clone(),
                fold: None,
            });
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
fn leave_one_out_maps<'p>(
    logs: &[PathBuf],
    engine: &EngineArgs,
    plan_of: &dyn Fn(usize) -> Option<&'p krok_engine::correct::FloorPlan>,
) -> Vec<Option<krok_engine::correct::RadioMap>> {
    let prepared: Vec<Option<(String, krok_engine::Session, krok_engine::Track)>> = logs
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let ing = crate::radiomap_cmd::load_with_radio(p, engine).ok()?;
            let s = ing.session;
            let key = format!("{:?}/{:?}/{:?}", s.meta.format, s.meta.site, s.meta.floor_name);
            let t = pipeline::track(&s, &TrackOptions::default().sited_by(plan_of(i))).ok()?.track;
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

/// A folder is one log when it holds a recording of a folder format; otherwise it is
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
        // Native, Sensor Logger, Oxford step counter, HuMoLiRe (Senslogs) recordings.
        n.ends_with("-accelerometer.csv")
            || ["accelerometer.csv", "accelerometer.csv.gz", "totalacceleration.csv", "accelerometer-calibrated.txt", "accelerometer-calibrated.txt.gz"]
                .contains(&n.as_str())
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

/// The baseline's label (its path) and scored runs: `path` is a runs.csv, or a folder with one.
fn read_baseline(path: &Path) -> Result<(String, baseline::Baseline)> {
    let file = if path.is_dir() { path.join("runs.csv") } else { path.to_path_buf() };
    let text = std::fs::read_to_string(&file).with_context(|| format!("reading the baseline {}", file.display()))?;
    let rows = baseline::read_runs_csv(&text).with_context(|| format!("the baseline {}", file.display()))?;
    Ok((file.display().to_string(), rows))
}

/// report.md (`md`), runs.csv, report.json and the plots.
fn write_outputs(
    dir: &Path,
    runs: &[Run],
    groups: &[evaluation::Group],
    vs_best: &[evaluation::FusedVsBest],
    against: Option<&baseline::Comparison>,
    md: &str,
) -> Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let write = |p: PathBuf, s: String| crate::atomic::write(&p, s);
    write(dir.join("report.md"), md.to_string())?;
    write(dir.join("runs.csv"), evaluation::runs_csv(runs))?;
    let mut json = serde_json::json!({ "groups": groups, "runs": runs, "fused_vs_best": vs_best });
    if let Some(c) = against {
        json["baseline"] = serde_json::to_value(c)?;
    }
    write(dir.join("report.json"), serde_json::to_string_pretty(&json)?)?;
    write(plots.join("error-vs-distance.svg"), evaluation::error_vs_distance_svg(runs))?;
    write(plots.join("error-cdf.svg"), evaluation::error_cdf_svg(runs))?;
    let mut names: Vec<&str> = runs.iter().map(|r| r.log.as_str()).collect();
    names.dedup();
    for name in names {
        let of_log: Vec<&Run> = runs.iter().filter(|r| r.log == name).collect();
        let stem: String =
            name.split('.').next().unwrap_or(name).chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
        write(plots.join(format!("track-{stem}.svg")), evaluation::tracks_svg(name, &of_log))?;
    }
    Ok(())
}
