//! An evaluation against an earlier one (`krok evaluate --baseline`): the same log, strategy
//! and system scored before and after a change, so a researcher sees what a change did per
//! walk and not only in a mean. The earlier side is read from a `runs.csv` (the one
//! `krok evaluate` writes, or any tool's with the same columns), so a run of the reference
//! or of an older build compares as well as one made a minute ago.

use super::Run;
use crate::stats;
use serde::Serialize;
use std::collections::HashMap;
use std::fmt::Write;

/// A run counts as better or worse when its score moved by more than this share…
pub const TOLERANCE: f64 = 0.05;
/// …and by more than this much (metres, or percentage points for step counts): a score of
/// 0.02 m that became 0.03 m did not get 50 % worse in any way a user cares about.
pub const MIN_CHANGE: f64 = 0.05;
/// Largest changes listed in the Markdown.
const LARGEST: usize = 10;

/// What a run is scored by: the IPIN score where its checkpoints carry floors, else the mean
/// error at the checkpoints, else (a log with step truth only) the step count's error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    IpinScoreM,
    MeanM,
    StepErrorPct,
}

impl Metric {
    /// The `runs.csv` column it is read from.
    pub fn column(self) -> &'static str {
        match self {
            Metric::IpinScoreM => "ipin_score_m",
            Metric::MeanM => "mean_m",
            Metric::StepErrorPct => "step_error_pct",
        }
    }
}

/// One run's headline score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scored {
    pub log: String,
    pub strategy: String,
    pub system: String,
    pub metric: Metric,
    /// Lower is better (a step error is taken as its magnitude).
    pub score: f64,
}

/// The metrics in the order a run is scored by: the first one it has a finite value of.
const ORDER: [Metric; 3] = [Metric::IpinScoreM, Metric::MeanM, Metric::StepErrorPct];

/// A run's headline from its values in [`ORDER`] (a step error taken as its magnitude); the
/// one rule for a run, its JSON and a `runs.csv` row.
fn headline(values: [Option<f64>; 3]) -> Option<(Metric, f64)> {
    ORDER.into_iter().zip(values).find_map(|(m, v)| v.filter(|v| v.is_finite()).map(|v| (m, v.abs())))
}

impl Scored {
    /// The score of an evaluated run; `None` for a run with nothing scored.
    pub fn of(r: &Run) -> Option<Scored> {
        let e = r.eval.as_ref();
        let (metric, score) = headline([e.and_then(|e| e.ipin_score_m), e.map(|e| e.errors.mean), r.step_count.as_ref().map(|c| c.error_pct)])?;
        Some(Scored { log: r.log.clone(), strategy: r.strategy.clone(), system: r.system.to_string(), metric, score })
    }

    /// The score of a run as [`Run`] serializes it (the server's stored evaluations), the same
    /// as [`Scored::of`] on the run itself; `None` for a run with nothing scored.
    pub fn of_json(r: &serde_json::Value) -> Option<Scored> {
        let e = &r["eval"];
        let (metric, score) = headline([e["ipin_score_m"].as_f64(), e["errors"]["mean"].as_f64(), r["step_count"]["error_pct"].as_f64()])?;
        let text = |k: &str| r[k].as_str().map(str::to_string);
        Some(Scored { log: text("log")?, strategy: text("strategy")?, system: text("system")?, metric, score })
    }
}

/// An earlier evaluation's scored runs, and how many of its runs scored nothing (skipped,
/// and said so in the comparison).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Baseline {
    pub runs: Vec<Scored>,
    pub unscored: usize,
}

impl Baseline {
    /// From an evaluation's `runs` as [`Run`] serializes them (the server's stored jobs).
    pub fn from_runs_json(runs: &serde_json::Value) -> Baseline {
        let all = runs.as_array().map_or(&[][..], Vec::as_slice);
        let scored: Vec<Scored> = all.iter().filter_map(Scored::of_json).collect();
        Baseline { unscored: all.len() - scored.len(), runs: scored }
    }
}

/// Why a baseline `runs.csv` could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    #[error("the baseline's header has no `{0}` column")]
    MissingColumn(&'static str),
    #[error("baseline line {line}: {reason}")]
    Line { line: u64, reason: String },
    #[error("the baseline has no scored run (every row lacks ipin_score_m, mean_m and step_error_pct)")]
    Empty,
}

/// The scored rows of a `runs.csv`. Columns are found by name (extra ones are ignored), a row
/// with none of the score columns filled is skipped (a run that scored nothing), and a value
/// that is not a number is an error naming its line and column.
pub fn read_runs_csv(text: &str) -> Result<Baseline, BaselineError> {
    let mut rdr = csv::ReaderBuilder::new().flexible(false).from_reader(text.as_bytes());
    let header = rdr.headers().map_err(|e| BaselineError::Line { line: 1, reason: e.to_string() })?.clone();
    let col = |name: &'static str| header.iter().position(|h| h.trim() == name);
    let need = |name: &'static str| col(name).ok_or(BaselineError::MissingColumn(name));
    let (log, strategy, system) = (need("log")?, need("strategy")?, need("system")?);
    let metrics = ORDER.map(|m| col(m.column()));
    if metrics.iter().all(Option::is_none) {
        return Err(BaselineError::MissingColumn("mean_m"));
    }
    let (mut out, mut unscored) = (Vec::new(), 0);
    for rec in rdr.records() {
        let rec = rec.map_err(|e| BaselineError::Line { line: e.position().map_or(0, |p| p.line()), reason: e.to_string() })?;
        let line = rec.position().map_or(0, |p| p.line());
        let field = |i: usize| rec.get(i).unwrap_or("").trim();
        let mut values = [None; 3];
        for ((m, i), v) in ORDER.into_iter().zip(metrics).zip(&mut values) {
            let text = i.map_or("", field);
            if !text.is_empty() {
                // NaN / inf parse, and `headline` takes them as nothing scored (a track too
                // short to score writes NaN), not as bad input.
                *v = Some(text.parse().map_err(|_| BaselineError::Line { line, reason: format!("{} is {text:?}, not a number", m.column()) })?);
            }
        }
        let Some((metric, score)) = headline(values) else {
            unscored += 1;
            continue;
        };
        out.push(Scored { log: field(log).to_string(), strategy: field(strategy).to_string(), system: field(system).to_string(), metric, score });
    }
    if out.is_empty() {
        return Err(BaselineError::Empty);
    }
    Ok(Baseline { runs: out, unscored })
}

/// One strategy and system (and metric) before and after, over the runs both sides have.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupChange {
    pub strategy: String,
    pub system: String,
    pub metric: Metric,
    /// Runs on both sides.
    pub runs: usize,
    pub mean_before: f64,
    pub mean_after: f64,
    pub median_before: f64,
    pub median_after: f64,
    /// Runs better / worse by more than [`TOLERANCE`] and [`MIN_CHANGE`].
    pub better: usize,
    pub worse: usize,
}

/// One run before and after.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunChange {
    pub log: String,
    pub strategy: String,
    pub system: String,
    pub metric: Metric,
    pub before: f64,
    pub after: f64,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub groups: Vec<GroupChange>,
    /// Every matched run, the largest change (either way) first.
    pub runs: Vec<RunChange>,
    /// Runs of this evaluation the baseline has not (or scored by another metric), and the
    /// baseline's runs this one has not.
    pub only_now: usize,
    pub only_before: usize,
    /// The baseline's runs that scored nothing (not compared).
    pub unscored_before: usize,
}

/// Whether `after` is better (−1), worse (1) or the same (0) as `before`.
fn verdict(before: f64, after: f64) -> i8 {
    let d = after - before;
    if d.abs() <= MIN_CHANGE || d.abs() <= TOLERANCE * before.abs() {
        0
    } else if d < 0.0 {
        -1
    } else {
        1
    }
}

/// Match the runs by (log, strategy, system, metric); groups in the order they first appear
/// in `now`.
pub fn compare(baseline: &Baseline, now: &[Scored]) -> Comparison {
    let before = &baseline.runs;
    let key = |s: &Scored| (s.log.clone(), s.strategy.clone(), s.system.clone(), s.metric);
    let mut earlier: HashMap<_, f64> = HashMap::new();
    for b in before {
        earlier.entry(key(b)).or_insert(b.score);
    }
    let mut runs = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for n in now {
        let k = key(n);
        if let Some(&b) = earlier.get(&k)
            && seen.insert(k)
        {
            runs.push(RunChange { log: n.log.clone(), strategy: n.strategy.clone(), system: n.system.clone(), metric: n.metric, before: b, after: n.score });
        }
    }
    let only_now = now.len() - runs.len();
    let only_before = earlier.len() - runs.len();
    let mut order: Vec<(String, String, Metric)> = Vec::new();
    for r in &runs {
        let g = (r.strategy.clone(), r.system.clone(), r.metric);
        if !order.contains(&g) {
            order.push(g);
        }
    }
    let groups = order
        .into_iter()
        .map(|(strategy, system, metric)| {
            let of: Vec<&RunChange> = runs.iter().filter(|r| r.strategy == strategy && r.system == system && r.metric == metric).collect();
            // A group has at least one run, so neither is ever NaN.
            let b: Vec<f64> = of.iter().map(|r| r.before).collect();
            let a: Vec<f64> = of.iter().map(|r| r.after).collect();
            GroupChange {
                runs: of.len(),
                mean_before: stats::mean(&b).unwrap_or(f64::NAN),
                mean_after: stats::mean(&a).unwrap_or(f64::NAN),
                median_before: stats::percentile(&b, 50.0).unwrap_or(f64::NAN),
                median_after: stats::percentile(&a, 50.0).unwrap_or(f64::NAN),
                better: of.iter().filter(|r| verdict(r.before, r.after) < 0).count(),
                worse: of.iter().filter(|r| verdict(r.before, r.after) > 0).count(),
                strategy,
                system,
                metric,
            }
        })
        .collect();
    runs.sort_by(|x, y| (y.after - y.before).abs().total_cmp(&(x.after - x.before).abs()));
    Comparison { groups, runs, only_now, only_before, unscored_before: baseline.unscored }
}

/// The comparison as a Markdown section; `label` names the baseline.
pub fn markdown(c: &Comparison, label: &str) -> String {
    let mut out = format!(
        "\n## Against the baseline ({label})\n\nBetter / worse: the score moved by more than {:.0} % and {MIN_CHANGE} (m, or points for step errors).\n\n",
        TOLERANCE * 100.0
    );
    out.push_str("| strategy | system | score | runs | mean before → after | median before → after | better | worse |\n|---|---|---|---|---|---|---|---|\n");
    for g in &c.groups {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.2} → {:.2} ({:+.2}) | {:.2} → {:.2} ({:+.2}) | {} | {} |",
            g.strategy,
            g.system,
            g.metric.column(),
            g.runs,
            g.mean_before,
            g.mean_after,
            g.mean_after - g.mean_before,
            g.median_before,
            g.median_after,
            g.median_after - g.median_before,
            g.better,
            g.worse
        );
    }
    let moved: Vec<&RunChange> = c.runs.iter().filter(|r| verdict(r.before, r.after) != 0).take(LARGEST).collect();
    if !moved.is_empty() {
        out.push_str("\nLargest changes:\n\n| log | strategy | system | before | after |\n|---|---|---|---|---|\n");
        for r in moved {
            let _ = writeln!(out, "| {} | {} | {} | {:.2} | {:.2} |", r.log, r.strategy, r.system, r.before, r.after);
        }
    }
    if c.only_now + c.only_before > 0 {
        let _ = writeln!(out, "\nUnmatched: {} runs here are not in the baseline, {} of the baseline's are not here.", c.only_now, c.only_before);
    }
    if c.unscored_before > 0 {
        let _ = writeln!(out, "\n{} of the baseline's runs scored nothing and were not compared.", c.unscored_before);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(log: &str, strategy: &str, score: f64) -> Scored {
        Scored { log: log.into(), strategy: strategy.into(), system: "b".into(), metric: Metric::MeanM, score }
    }

    #[test]
    fn runs_are_matched_by_log_strategy_and_system_and_counted_better_or_worse() {
        let before = [s("w1", "pdr", 4.0), s("w2", "pdr", 2.0), s("w3", "pdr", 1.0), s("w1", "fused", 3.0), s("gone", "pdr", 9.0)];
        // w1 4 → 3 better; w2 2 → 2.2 worse (10 % and 0.2); w3 1 → 1.04 the same (4 %,
        // 0.04); fused w1 3 → 3.5 worse; "gone" and "new" are unmatched.
        let now = [s("w1", "pdr", 3.0), s("w2", "pdr", 2.2), s("w3", "pdr", 1.04), s("w1", "fused", 3.5), s("new", "pdr", 1.0)];
        let c = compare(&Baseline { runs: before.to_vec(), unscored: 2 }, &now);
        assert_eq!((c.only_now, c.only_before), (1, 1));
        let pdr = &c.groups[0];
        assert_eq!((pdr.strategy.as_str(), pdr.runs, pdr.better, pdr.worse), ("pdr", 3, 1, 1));
        assert!((pdr.mean_before - 7.0 / 3.0).abs() < 1e-12 && (pdr.mean_after - 6.24 / 3.0).abs() < 1e-12, "{pdr:?}");
        assert_eq!((pdr.median_before, pdr.median_after), (2.0, 2.2));
        let fused = &c.groups[1];
        assert_eq!((fused.strategy.as_str(), fused.runs, fused.better, fused.worse), ("fused", 1, 0, 1));
        // Largest change first: w1 pdr (−1.0), then fused (+0.5).
        assert_eq!((c.runs[0].log.as_str(), c.runs[0].strategy.as_str()), ("w1", "pdr"));
        assert_eq!(c.runs[1].strategy, "fused");
        let md = markdown(&c, "old");
        assert!(md.contains("| pdr | b | mean_m | 3 | 2.33 → 2.08 (-0.25) | 2.00 → 2.20 (+0.20) | 1 | 1 |"), "{md}");
        assert!(!md.contains("| w3 |"), "an unchanged run is not listed: {md}");
        assert!(md.contains("1 runs here are not in the baseline, 1 of the baseline's"), "{md}");
        assert!(md.contains("2 of the baseline's runs scored nothing"), "{md}");
    }

    #[test]
    fn a_stored_run_scores_as_the_run_itself() {
        use crate::eval::Evaluation;
        use crate::stats::Summary;
        use crate::track::{System, Track};
        let run = |ipin: Option<f64>| Run {
            log: "w.txt".into(),
            strategy: "fused".into(),
            system: System::A,
            track: Track::empty(System::A),
            checkpoints: vec![],
            eval: Some(Evaluation {
                steps: 10,
                walked_m: 10.0,
                checkpoint_path_m: 10.0,
                end_error_m: 1.0,
                end_error_pct: 10.0,
                errors: Summary::of(&[1.25, 2.0]).expect("two errors"),
                ipin_score_m: ipin,
                checkpoints: vec![],
                segments: vec![],
                distance: None,
            }),
            step_count: None,
            fold: None,
        };
        for (r, metric) in [(run(Some(3.5)), Metric::IpinScoreM), (run(None), Metric::MeanM)] {
            let of = Scored::of(&r).expect("scored");
            assert_eq!(of.metric, metric);
            let json = serde_json::to_value(std::slice::from_ref(&r)).expect("serializes");
            assert_eq!(Baseline::from_runs_json(&json), Baseline { runs: vec![of.clone()], unscored: 0 });
            // And as the CSV krok writes gives it.
            assert_eq!(read_runs_csv(&super::super::runs_csv(std::slice::from_ref(&r))).expect("reads").runs, vec![of]);
        }
    }

    #[test]
    fn a_small_change_on_a_small_score_is_no_change() {
        assert_eq!(verdict(0.02, 0.03), 0);
        assert_eq!(verdict(10.0, 10.4), 0);
        assert_eq!(verdict(10.0, 10.6), 1);
        assert_eq!(verdict(10.0, 9.4), -1);
    }

    #[test]
    fn the_csv_krok_writes_is_read_back_with_its_scores() {
        let text = "log,strategy,system,steps,mean_m,ipin_score_m,step_error_pct,extra\n\
                    a.txt,pdr,b,10,2.5,3.1,,x\n\
                    b.txt,pdr,b,10,2.0,,,x\n\
                    \"c,d.csv\",pdr,a,10,,,-2.5,x\n\
                    e.txt,pdr,b,10,,,,x\n";
        let Baseline { runs: rows, unscored } = read_runs_csv(text).expect("reads");
        assert_eq!((rows.len(), unscored), (3, 1), "the row that scored nothing is skipped and counted: {rows:?}");
        assert_eq!((rows[0].metric, rows[0].score), (Metric::IpinScoreM, 3.1));
        assert_eq!((rows[1].metric, rows[1].score), (Metric::MeanM, 2.0));
        assert_eq!((rows[2].log.as_str(), rows[2].system.as_str(), rows[2].metric, rows[2].score), ("c,d.csv", "a", Metric::StepErrorPct, 2.5));
    }

    #[test]
    fn a_bad_baseline_names_its_line_and_column() {
        let e = read_runs_csv("log,strategy,system,mean_m\na,pdr,b,1.0\nb,pdr,b,abc\n").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("mean_m") && e.contains("\"abc\""), "{e}");
        let e = read_runs_csv("log,system,mean_m\na,b,1.0\n").unwrap_err().to_string();
        assert!(e.contains("`strategy`"), "{e}");
        let e = read_runs_csv("log,strategy,system,mean_m\na,pdr,b\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "a short row is an error, not a shifted column: {e}");
        assert!(matches!(read_runs_csv("log,strategy,system,mean_m\n"), Err(BaselineError::Empty)));
        // Not finite: scored by the next column that is, else nothing.
        let b = read_runs_csv("log,strategy,system,ipin_score_m,mean_m\na,pdr,b,NaN,1.5\nb,pdr,b,inf,\n").expect("reads");
        assert_eq!(b.runs, vec![Scored { log: "a".into(), strategy: "pdr".into(), system: "b".into(), metric: Metric::MeanM, score: 1.5 }]);
        assert_eq!(b.unscored, 1);
    }
}
