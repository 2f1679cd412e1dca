//! Mean and standard deviation over the runs of one strategy × system (the thesis reports
//! five runs of each course as mean ± std).

use super::Run;
use crate::stats;
use crate::track::System;
use serde::Serialize;

/// Mean ± sample standard deviation over runs; `n` runs had the value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    pub mean: f64,
    /// Sample standard deviation (n − 1); 0 for a single run.
    pub std: f64,
    pub n: usize,
}

impl MeanStd {
    pub fn of(values: &[f64]) -> Option<MeanStd> {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        let mean = stats::mean(&v)?;
        let std = if v.len() > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt() } else { 0.0 };
        Some(MeanStd { mean, std, n: v.len() })
    }
}

/// The whole-run rows of Table 27 (and the error statistics over checkpoints).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    Steps,
    /// Detected vs true steps, % (logs with step truth).
    StepErrorPct,
    WalkedM,
    EndErrorM,
    EndErrorPct,
    MeanErrorM,
    MedianErrorM,
    P75ErrorM,
    P95ErrorM,
    RmseM,
    IpinScoreM,
}

impl Metric {
    pub const ALL: [Metric; 11] = [
        Metric::Steps,
        Metric::StepErrorPct,
        Metric::WalkedM,
        Metric::EndErrorM,
        Metric::EndErrorPct,
        Metric::MeanErrorM,
        Metric::MedianErrorM,
        Metric::P75ErrorM,
        Metric::P95ErrorM,
        Metric::RmseM,
        Metric::IpinScoreM,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Metric::Steps => "steps",
            Metric::StepErrorPct => "step count error (% of true steps)",
            Metric::WalkedM => "walked distance (m)",
            Metric::EndErrorM => "end-point error (m)",
            Metric::EndErrorPct => "end-point error (% of distance)",
            Metric::MeanErrorM => "mean error at checkpoints (m)",
            Metric::MedianErrorM => "median error (m)",
            Metric::P75ErrorM => "P75 error (m)",
            Metric::P95ErrorM => "P95 error (m)",
            Metric::RmseM => "RMSE / ATE (m)",
            Metric::IpinScoreM => "IPIN score (m)",
        }
    }

    fn of(self, r: &Run) -> Option<f64> {
        if self == Metric::StepErrorPct {
            return r.step_count.as_ref().map(|c| c.error_pct);
        }
        let e = r.eval.as_ref()?;
        Some(match self {
            Metric::StepErrorPct => return None,
            Metric::Steps => e.steps as f64,
            Metric::WalkedM => e.walked_m,
            Metric::EndErrorM => e.end_error_m,
            Metric::EndErrorPct => e.end_error_pct,
            Metric::MeanErrorM => e.errors.mean,
            Metric::MedianErrorM => e.errors.median,
            Metric::P75ErrorM => e.errors.p75,
            Metric::P95ErrorM => e.errors.p95,
            Metric::RmseM => e.errors.rmse,
            Metric::IpinScoreM => e.ipin_score_m?,
        })
    }
}

/// Per-segment means (Table 28), when every run of the group has the same segments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentGroup {
    pub from: usize,
    pub to: usize,
    pub measured_m: MeanStd,
    /// True walked length over the runs whose log knows it (see `SegmentReport`).
    pub truth_walked_m: Option<MeanStd>,
    /// Straight line between the checkpoints (of the first run).
    pub straight_m: f64,
    /// The same as `straight_m` (the field's old name).
    pub truth_m: f64,
    /// Every run's segment was straight.
    pub straight: bool,
    /// `SegmentReport::walked_straight_ratio` over the runs.
    pub walked_straight_ratio: Option<MeanStd>,
    /// What the distance error is against, when every run agrees.
    pub distance_basis: Option<crate::eval::DistanceBasis>,
    /// Over the runs whose segment has a distance error (`SegmentReport::distance_error_pct`).
    pub distance_error_pct: Option<MeanStd>,
    pub azimuth_deg: MeanStd,
    pub truth_azimuth_deg: f64,
    pub height_change_m: Option<MeanStd>,
    pub truth_height_change_m: Option<f64>,
    pub end_error_m: MeanStd,
    pub end_error_pct: MeanStd,
    /// Fraction of runs with the floor right at the segment's end.
    pub floor_correct: Option<f64>,
}

/// Every run of one strategy × system.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    pub strategy: String,
    pub system: System,
    pub runs: usize,
    pub metrics: Vec<(Metric, MeanStd)>,
    /// Over every scored checkpoint of every run (pooled, not averaged).
    pub pooled_median_m: f64,
    pub pooled_p75_m: f64,
    pub segments: Vec<SegmentGroup>,
}

impl Group {
    pub fn metric(&self, m: Metric) -> Option<MeanStd> {
        self.metrics.iter().find(|(k, _)| *k == m).map(|(_, v)| *v)
    }
}

/// Group runs by strategy × system, in the order they first appear.
pub fn aggregate(runs: &[Run]) -> Vec<Group> {
    let mut keys: Vec<(String, System)> = Vec::new();
    for r in runs {
        let k = (r.strategy.clone(), r.system);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(strategy, system)| {
            let rs: Vec<&Run> = runs.iter().filter(|r| r.strategy == strategy && r.system == system).collect();
            let metrics = Metric::ALL
                .iter()
                .filter_map(|&m| {
                    let v: Vec<f64> = rs.iter().filter_map(|r| m.of(r)).collect();
                    MeanStd::of(&v).map(|s| (m, s))
                })
                .collect();
            let pooled: Vec<f64> = rs.iter().flat_map(|r| r.scored().iter().map(|c| c.error_m)).collect();
            Group {
                runs: rs.len(),
                pooled_median_m: stats::percentile(&pooled, 50.0).unwrap_or(f64::NAN),
                pooled_p75_m: stats::percentile(&pooled, 75.0).unwrap_or(f64::NAN),
                segments: segments(&rs),
                metrics,
                strategy,
                system,
            }
        })
        .collect()
}

fn segments(rs: &[&Run]) -> Vec<SegmentGroup> {
    let Some(evals) = rs.iter().map(|r| r.eval.as_ref()).collect::<Option<Vec<_>>>() else { return Vec::new() };
    let Some(first) = evals.first() else { return Vec::new() };
    let n = first.segments.len();
    if evals.iter().any(|e| e.segments.len() != n) {
        return Vec::new(); // different courses: no per-segment table
    }
    (0..n)
        .filter_map(|i| {
            let segs: Vec<_> = evals.iter().map(|e| &e.segments[i]).collect();
            let col = |f: &dyn Fn(&crate::eval::SegmentReport) -> f64| MeanStd::of(&segs.iter().map(|s| f(s)).collect::<Vec<_>>());
            let heights: Vec<f64> = segs.iter().filter_map(|s| s.measured_height_change_m).collect();
            let floors: Vec<bool> = segs.iter().filter_map(|s| s.floor_correct).collect();
            Some(SegmentGroup {
                from: segs[0].from,
                to: segs[0].to,
                measured_m: col(&|s| s.measured_m)?,
                truth_walked_m: MeanStd::of(&segs.iter().filter_map(|s| s.truth_walked_m).collect::<Vec<_>>()),
                straight_m: segs[0].straight_m,
                truth_m: segs[0].straight_m,
                straight: segs.iter().all(|s| s.straight),
                walked_straight_ratio: MeanStd::of(&segs.iter().filter_map(|s| s.walked_straight_ratio).collect::<Vec<_>>()),
                distance_basis: segs[0].distance_basis.filter(|b| segs.iter().all(|s| s.distance_basis == Some(*b))),
                distance_error_pct: MeanStd::of(&segs.iter().filter_map(|s| s.distance_error_pct).collect::<Vec<_>>()),
                // Azimuths averaged on the circle, spread as the std of wrapped differences.
                azimuth_deg: circular(&segs.iter().map(|s| s.measured_azimuth_deg).collect::<Vec<_>>())?,
                truth_azimuth_deg: segs[0].truth_azimuth_deg,
                height_change_m: MeanStd::of(&heights),
                truth_height_change_m: segs[0].truth_height_change_m,
                end_error_m: col(&|s| s.end_error_m)?,
                end_error_pct: col(&|s| s.end_error_pct)?,
                floor_correct: (!floors.is_empty()).then(|| floors.iter().filter(|f| **f).count() as f64 / floors.len() as f64),
            })
        })
        .collect()
}

fn circular(deg: &[f64]) -> Option<MeanStd> {
    let mean = crate::orientation::quat::circular_mean_deg(deg.iter().copied())?;
    let d: Vec<f64> = deg.iter().map(|a| crate::orientation::quat::wrap_180(a - mean)).collect();
    let spread = MeanStd::of(&d)?;
    Some(MeanStd { mean: mean.rem_euclid(360.0), std: spread.std, n: spread.n })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std_by_hand() {
        let m = MeanStd::of(&[1.0, 2.0, 3.0, 4.0, f64::NAN]).unwrap();
        assert_eq!(m.n, 4);
        assert!((m.mean - 2.5).abs() < 1e-12);
        // Σ(x − 2.5)² = 5; / (n − 1) = 5/3.
        assert!((m.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(MeanStd::of(&[7.0]).unwrap().std, 0.0);
        assert!(MeanStd::of(&[]).is_none());
    }

    #[test]
    fn circular_mean_of_azimuths_across_north() {
        let m = circular(&[350.0, 10.0]).unwrap();
        assert!(m.mean.abs() < 1e-9 || (m.mean - 360.0).abs() < 1e-9, "{m:?}");
        assert!((m.std - 200f64.sqrt()).abs() < 1e-9);
    }
}
