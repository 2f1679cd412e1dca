//! The evaluation's plots: tracks against the truth, error against distance walked, and the
//! error CDF per strategy.

use super::Run;
use super::svg::{Chart, Mark, Series};
use crate::eval::checkpoint_in_frame;

/// Every run of one log (one line per strategy × system) with the checkpoints, in the log's
/// metric frame.
pub fn tracks_svg(log: &str, runs: &[&Run]) -> String {
    let mut series: Vec<Series> = runs
        .iter()
        .map(|r| Series {
            name: format!("{} / {}", r.strategy, r.system.to_string().to_uppercase()),
            points: r.track.points.iter().map(|p| (p.east_m, p.north_m)).collect(),
            mark: Mark::Line,
        })
        .collect();
    if let Some(r) = runs.first() {
        let truth = r.checkpoints.iter().enumerate().filter_map(|(i, c)| checkpoint_in_frame(&r.track, c, i).ok()).collect();
        series.push(Series { name: "checkpoints (truth)".into(), points: truth, mark: Mark::LineAndPoints });
    }
    Chart { title: format!("{log}: tracks"), x_label: "east (m)".into(), y_label: "north (m)".into(), series, equal_axes: true }.render()
}

/// Error at each checkpoint against the distance walked to it, one series per
/// strategy × system (all logs pooled).
pub fn error_vs_distance_svg(runs: &[Run]) -> String {
    let mut series: Vec<Series> = Vec::new();
    for r in runs {
        let name = format!("{} / {}", r.strategy, r.system.to_string().to_uppercase());
        let pts = r.error_by_distance();
        match series.iter_mut().find(|s| s.name == name) {
            Some(s) => s.points.extend(pts),
            None => series.push(Series { name, points: pts, mark: Mark::Points }),
        }
    }
    Chart { title: "Error against distance walked".into(), x_label: "distance walked (m)".into(), y_label: "error (m)".into(), series, equal_axes: false }
        .render()
}

/// Empirical CDF of the checkpoint errors per strategy × system.
pub fn error_cdf_svg(runs: &[Run]) -> String {
    let mut groups: Vec<(String, Vec<f64>)> = Vec::new();
    for r in runs {
        let name = format!("{} / {}", r.strategy, r.system.to_string().to_uppercase());
        let errs = r.scored().iter().map(|c| c.error_m);
        match groups.iter_mut().find(|(n, _)| *n == name) {
            Some((_, v)) => v.extend(errs),
            None => groups.push((name, errs.collect())),
        }
    }
    let series = groups
        .into_iter()
        .map(|(name, mut v)| {
            v.retain(|x| x.is_finite());
            v.sort_by(f64::total_cmp);
            let n = v.len() as f64;
            let mut points = vec![(0.0, 0.0)];
            for (i, x) in v.iter().enumerate() {
                points.push((*x, i as f64 / n));
                points.push((*x, (i + 1) as f64 / n));
            }
            Series { name, points, mark: Mark::Line }
        })
        .collect();
    Chart { title: "Error CDF".into(), x_label: "error (m)".into(), y_label: "fraction of checkpoints".into(), series, equal_axes: false }.render()
}
