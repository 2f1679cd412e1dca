//! Step-length calibration from stretches with known true distance (checkpoints or good
//! GNSS): a scale for the walker's model and, when the stretches differ in pace, a refit
//! `L = a + b·f` (the thesis's linear model) for the walker profile.

use crate::step_length::FREQ_RANGE_HZ;
use crate::track::TrackPoint;
use serde::Serialize;

/// Consecutive straight anchor pairs are pooled into stretches of at least this true
/// length, metres (shorter ones are mostly the anchors' own error).
pub const MIN_SEGMENT_M: f64 = 15.0;
/// An anchor pair is used only if its PDR path is this straight (chord / path): the true
/// distance between two known points is the chord, which undercounts a curved walk.
pub const MIN_STRAIGHTNESS: f64 = 0.9;

/// A fitted calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepCalibration {
    /// True / PDR distance over the used stretches: multiply the model's lengths by it.
    pub scale: f64,
    /// Refit linear model, when the stretches' paces differ enough to separate a and b.
    pub a: Option<f64>,
    pub b: Option<f64>,
    pub segments: usize,
    pub true_distance_m: f64,
}

/// A stretch of a walk with a known true length: `steps` detected steps whose step
/// frequencies sum to `sum_freq_hz`, `pdr_m` long by the model, `truth_m` in fact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stretch {
    pub steps: f64,
    pub sum_freq_hz: f64,
    pub pdr_m: f64,
    pub truth_m: f64,
}

/// Fit from `anchors` (t, east, north) of known positions along `pts` (the PDR track).
/// Anchors closer than `min_pair_m` to the previous one used are skipped (GNSS fixes 1 s
/// apart measure noise, not distance: use ~15 m; checkpoints: 0). `None` without a usable
/// stretch.
pub fn calibrate(pts: &[TrackPoint], anchors: &[(f64, f64, f64)], min_pair_m: f64) -> Option<StepCalibration> {
    fit(&stretches(pts, anchors, min_pair_m))
}

/// The stretches of known length along `pts` (see [`calibrate`]).
pub fn stretches(pts: &[TrackPoint], anchors: &[(f64, f64, f64)], min_pair_m: f64) -> Vec<Stretch> {
    let mut kept: Vec<(f64, f64, f64)> = Vec::with_capacity(anchors.len());
    for &a in anchors {
        if kept.last().is_none_or(|k: &(f64, f64, f64)| (a.1 - k.1).hypot(a.2 - k.2) >= min_pair_m) {
            kept.push(a);
        }
    }
    let anchors = &kept;
    // Per stretch: steps n, Σ f, PDR length, true length. A stretch is a run of consecutive
    // anchor pairs each walked straight (PDR chord / path ≥ MIN_STRAIGHTNESS, so the true
    // chord is the true distance), closed once its true length reaches MIN_SEGMENT_M.
    let mut rows: Vec<Stretch> = Vec::new();
    let zero = Stretch { steps: 0.0, sum_freq_hz: 0.0, pdr_m: 0.0, truth_m: 0.0 };
    let mut acc = zero;
    for w in anchors.windows(2) {
        let (s, a) = (w[0], w[1]);
        let seg: Vec<&TrackPoint> = pts.iter().filter(|p| p.t > s.0 && p.t <= a.0).collect();
        let (mut path, mut sum_f, mut n) = (0.0, 0.0, 0.0);
        let mut prev_t = pts.iter().rev().find(|p| p.t <= s.0).map_or(s.0, |p| p.t);
        for p in &seg {
            let Some(l) = p.step_length_m else { continue };
            path += l;
            let dt = p.t - prev_t;
            sum_f += if dt > 0.0 { (1.0 / dt).clamp(FREQ_RANGE_HZ.0, FREQ_RANGE_HZ.1) } else { FREQ_RANGE_HZ.1 };
            prev_t = p.t;
            n += 1.0;
        }
        let chord = match (seg.first(), seg.last()) {
            (Some(p0), Some(p1)) => {
                // From the position at the first anchor's time (the step before the pair).
                let start = pts.iter().rev().find(|p| p.t <= s.0).unwrap_or(p0);
                (p1.east_m - start.east_m).hypot(p1.north_m - start.north_m)
            }
            _ => 0.0,
        };
        if n < 3.0 || path <= 0.0 || chord / path < MIN_STRAIGHTNESS {
            acc = zero; // a turn or a stop breaks the stretch
            continue;
        }
        let truth = (a.1 - s.1).hypot(a.2 - s.2);
        acc = Stretch { steps: acc.steps + n, sum_freq_hz: acc.sum_freq_hz + sum_f, pdr_m: acc.pdr_m + path, truth_m: acc.truth_m + truth };
        if acc.truth_m >= MIN_SEGMENT_M {
            rows.push(acc);
            acc = zero;
        }
    }
    rows
}

/// Fit a calibration to stretches: the scale true / PDR over them all, and `L = a + b·f`
/// by least squares (truth_j = a·n_j + b·F_j) when their paces differ enough to separate a
/// and b. `None` without a stretch.
pub fn fit(rows: &[Stretch]) -> Option<StepCalibration> {
    if rows.is_empty() {
        return None;
    }
    let pdr: f64 = rows.iter().map(|r| r.pdr_m).sum();
    let truth: f64 = rows.iter().map(|r| r.truth_m).sum();
    let (mut snn, mut snf, mut sff, mut snt, mut sft) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for r in rows {
        let (n, f, t) = (r.steps, r.sum_freq_hz, r.truth_m);
        snn += n * n;
        snf += n * f;
        sff += f * f;
        snt += n * t;
        sft += f * t;
    }
    let det = snn * sff - snf * snf;
    // Mean step frequencies must differ for a and b to separate; relative determinant test.
    let (a, b) = if rows.len() >= 3 && det > 1e-4 * snn * sff {
        let a = (snt * sff - sft * snf) / det;
        let b = (snn * sft - snf * snt) / det;
        if a.is_finite() && b.is_finite() && b > 0.0 { (Some(a), Some(b)) } else { (None, None) }
    } else {
        (None, None)
    };
    Some(StepCalibration { scale: truth / pdr, a, b, segments: rows.len(), true_distance_m: truth })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_of_a_walk_with_short_steps() {
        // 100 steps of 0.6 m east at 2 Hz; truth 0.75 m per step.
        let pts: Vec<_> = (0..=100)
            .map(|i| TrackPoint {
                t: i as f64 * 0.5,
                east_m: 0.6 * i as f64,
                north_m: 0.0,
                up_m: None,
                floor: None,
                heading_deg: 90.0,
                step_length_m: (i > 0).then_some(0.6),
            })
            .collect();
        let anchors: Vec<_> = (0..=4).map(|j| (j as f64 * 12.5, 0.75 * 25.0 * j as f64, 0.0)).collect();
        let c = calibrate(&pts, &anchors, 0.0).unwrap();
        assert_eq!(c.segments, 4);
        assert!((c.scale - 1.25).abs() < 1e-9, "{c:?}");
        assert_eq!(c.a, None, "one pace: a and b cannot be separated");
    }
}
