//! `fused` against the best of its single aids, per log: whether combining every aid did at
//! least as well as the best one alone would have (within 5 %), the check issue #11 asks of it.

use super::Run;
use crate::track::System;
use serde::Serialize;
use std::collections::HashMap;
use std::fmt::Write;

/// The single-aid strategies `fused` is compared with (the checkpoint strategies use every
/// checkpoint, which `fused` does not see, so they are no aid to compare with).
pub const AIDS: [&str; 4] = ["pdr", "gnss", "wifi", "plan"];

/// `fused` within this share of its best aid counts as "as good".
pub const TOLERANCE: f64 = 0.05;

/// One log and system: each aid's score, fused's, and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusedVsBest {
    pub log: String,
    pub system: System,
    /// `ipin_score_m` where every run of the log has one (its checkpoints carry floors), else
    /// `mean_m` (the mean error at the checkpoints).
    pub metric: &'static str,
    /// (strategy, score) of the aids evaluated, in [`AIDS`] order.
    pub aids: Vec<(String, f64)>,
    pub best_aid: String,
    pub best_m: f64,
    pub fused_m: f64,
    /// `fused_m` ≤ (1 + [`TOLERANCE`]) × `best_m`.
    pub within: bool,
}

/// Every (log, system) with a `fused` run and at least one aid's, in the runs' order.
pub fn fused_vs_best(runs: &[Run]) -> Vec<FusedVsBest> {
    // The first scored run of each (log, system, strategy): a job may hold thousands of runs.
    let mut scored_runs: HashMap<(&str, System, &str), &Run> = HashMap::new();
    for r in runs.iter().filter(|r| r.eval.is_some()) {
        scored_runs.entry((r.log.as_str(), r.system, r.strategy.as_str())).or_insert(r);
    }
    let mut out = Vec::new();
    for fused in runs.iter().filter(|r| r.strategy == "fused") {
        let Some(fe) = &fused.eval else { continue };
        let aids: Vec<&Run> = AIDS.iter().filter_map(|a| scored_runs.get(&(fused.log.as_str(), fused.system, *a)).copied()).collect();
        if aids.is_empty() {
            continue;
        }
        let ipin = fe.ipin_score_m.is_some() && aids.iter().all(|r| r.eval.as_ref().is_some_and(|e| e.ipin_score_m.is_some()));
        let score = |r: &Run| r.eval.as_ref().map_or(f64::NAN, |e| if ipin { e.ipin_score_m.unwrap_or(f64::NAN) } else { e.errors.mean });
        let scored: Vec<(String, f64)> = aids.iter().map(|r| (r.strategy.clone(), score(r))).collect();
        let Some((best_aid, best_m)) = scored.iter().filter(|a| a.1.is_finite()).min_by(|a, b| a.1.total_cmp(&b.1)).cloned() else { continue };
        let fused_m = score(fused);
        out.push(FusedVsBest {
            log: fused.log.clone(),
            system: fused.system,
            metric: if ipin { "ipin_score_m" } else { "mean_m" },
            aids: scored,
            best_aid,
            best_m,
            fused_m,
            within: fused_m <= (1.0 + TOLERANCE) * best_m,
        });
    }
    out
}

/// A Markdown section: the count per system, then one row per log. Empty without a `fused`
/// run to compare.
pub fn markdown(rows: &[FusedVsBest]) -> String {
    let mut out = String::new();
    if rows.is_empty() {
        return out;
    }
    let _ = writeln!(out, "\n## fused against its best aid\n");
    let mut systems: Vec<System> = Vec::new();
    for r in rows {
        if !systems.contains(&r.system) {
            systems.push(r.system);
        }
    }
    for s in &systems {
        let of: Vec<&FusedVsBest> = rows.iter().filter(|r| r.system == *s).collect();
        let within = of.iter().filter(|r| r.within).count();
        let _ = writeln!(
            out,
            "System {}: `fused` within {:.0} % of its best aid ({}) or better on **{within} of {}** logs.",
            s.to_string().to_uppercase(),
            100.0 * TOLERANCE,
            AIDS.iter().filter(|a| of.iter().any(|r| r.aids.iter().any(|x| x.0 == **a))).copied().collect::<Vec<_>>().join(", "),
            of.len()
        );
    }
    let _ = writeln!(out, "\n| log | system | score | aids (m) | best aid | fused (m) | fused − best (m) | within 5 % |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for r in rows {
        let aids: Vec<String> = r.aids.iter().map(|(a, v)| format!("{a} {v:.2}")).collect();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.2} | {:+.2} | {} |",
            r.log,
            r.system.to_string().to_uppercase(),
            r.metric,
            aids.join(", "),
            r.best_aid,
            r.fused_m,
            r.fused_m - r.best_m,
            if r.within { "yes" } else { "no" }
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::Evaluation;
    use crate::stats::Summary;
    use crate::track::Track;

    fn run(log: &str, strategy: &str, mean: f64, ipin: Option<f64>) -> Run {
        let eval = Evaluation {
            steps: 10,
            walked_m: 10.0,
            checkpoint_path_m: 10.0,
            end_error_m: mean,
            end_error_pct: 10.0 * mean,
            errors: Summary::of(&[mean]).unwrap(),
            ipin_score_m: ipin,
            checkpoints: vec![],
            segments: vec![],
            distance: None,
        };
        Run {
            log: log.into(),
            strategy: strategy.into(),
            system: System::B,
            track: Track::empty(System::B),
            checkpoints: vec![],
            eval: Some(eval),
            step_count: None,
            fold: None,
        }
    }

    #[test]
    fn fused_is_held_to_its_best_aid_within_five_percent() {
        let runs = vec![
            // Best aid wifi 2.0; fused 2.09 is within 5 % (2.1), 2.11 would not be.
            run("a", "pdr", 3.0, Some(3.0)),
            run("a", "gnss", 2.5, Some(2.5)),
            run("a", "wifi", 2.0, Some(2.0)),
            run("a", "fused", 2.09, Some(2.09)),
            run("b", "pdr", 3.0, Some(3.0)),
            run("b", "wifi", 2.0, Some(2.0)),
            run("b", "fused", 2.11, Some(2.11)),
            // No floors on one run: the mean error decides (pdr 1.0 best, fused 1.5).
            run("c", "pdr", 1.0, None),
            run("c", "wifi", 4.0, Some(0.5)),
            run("c", "fused", 1.5, Some(0.4)),
            // The checkpoint strategies are not aids; a log without fused is not listed.
            run("d", "checkpoints", 0.1, Some(0.1)),
            run("d", "pdr", 1.0, Some(1.0)),
        ];
        let rows = fused_vs_best(&runs);
        assert_eq!(rows.len(), 3);
        let (a, b, c) = (&rows[0], &rows[1], &rows[2]);
        assert_eq!((a.best_aid.as_str(), a.within, a.metric), ("wifi", true, "ipin_score_m"));
        assert_eq!((b.best_aid.as_str(), b.within), ("wifi", false));
        assert_eq!((c.best_aid.as_str(), c.within, c.metric), ("pdr", false, "mean_m"));
        assert!((c.fused_m - 1.5).abs() < 1e-12);
        let md = markdown(&rows);
        assert!(md.contains("within 5 % of its best aid (pdr, gnss, wifi) or better on **1 of 3** logs"), "{md}");
        assert!(md.contains("| b | B | ipin_score_m | pdr 3.00, wifi 2.00 | wifi | 2.11 | +0.11 | no |"), "{md}");
        assert!(markdown(&fused_vs_best(&runs[10..])).is_empty());
    }
}
