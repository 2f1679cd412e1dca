//! System B's step detector (thesis 3.4.2): on the band-passed vertical acceleration, a local
//! maximum followed by a local minimum is a step when they differ by at least
//! `min_peak_to_valley` and are between `min_interval` and `max_interval` apart.

use serde::{Deserialize, Serialize};

/// Thresholds of the peak/valley detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectorParams {
    /// m/s² between the peak and the following valley (thesis: 1.8).
    pub min_peak_to_valley: f64,
    /// Seconds between peak and valley, from step rates of 1–3 Hz with 40 % tolerance
    /// (thesis: 0.100 and 0.714).
    pub min_interval_s: f64,
    pub max_interval_s: f64,
    /// Two steps closer than this are one step (the later, weaker one is dropped).
    pub min_step_period_s: f64,
}

impl DetectorParams {
    /// The thesis's thresholds.
    pub const THESIS: DetectorParams = DetectorParams { min_peak_to_valley: 1.8, min_interval_s: 0.100, max_interval_s: 0.714, min_step_period_s: 0.25 };
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self::THESIS
    }
}

/// A detected step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectedStep {
    /// Time of the peak (seconds).
    pub t: f64,
    /// Time of the valley that completed it.
    pub t_valley: f64,
    /// Peak minus valley, m/s².
    pub range: f64,
}

#[derive(Clone, Copy)]
struct Extremum {
    t: f64,
    v: f64,
    is_max: bool,
}

/// Alternating local extrema: of consecutive extrema of one kind only the most extreme is
/// kept, so every maximum is followed by a minimum.
fn extrema(t: &[f64], x: &[f64]) -> Vec<Extremum> {
    let mut out: Vec<Extremum> = Vec::new();
    for i in 1..x.len().saturating_sub(1) {
        let (a, b, c) = (x[i - 1], x[i], x[i + 1]);
        // `>=` on one side only, so a flat top of two equal samples yields one extremum.
        let is_max = b > a && b >= c;
        let is_min = b < a && b <= c;
        if !(is_max || is_min) {
            continue;
        }
        let e = Extremum { t: t[i], v: b, is_max };
        match out.last_mut() {
            Some(last) if last.is_max == is_max => {
                if (is_max && b > last.v) || (!is_max && b < last.v) {
                    *last = e;
                }
            }
            _ => out.push(e),
        }
    }
    out
}

/// Detect steps in a filtered vertical-acceleration signal `x` sampled at times `t`.
pub fn detect(t: &[f64], x: &[f64], p: &DetectorParams) -> Vec<DetectedStep> {
    let ext = extrema(t, x);
    let mut steps: Vec<DetectedStep> = Vec::new();
    for w in ext.windows(2) {
        let (peak, valley) = (w[0], w[1]);
        if !peak.is_max {
            continue;
        }
        let dt = valley.t - peak.t;
        let range = peak.v - valley.v;
        if range < p.min_peak_to_valley || dt < p.min_interval_s || dt > p.max_interval_s {
            continue;
        }
        let step = DetectedStep { t: peak.t, t_valley: valley.t, range };
        match steps.last_mut() {
            Some(last) if step.t - last.t < p.min_step_period_s => {
                if step.range > last.range {
                    *last = step;
                }
            }
            _ => steps.push(step),
        }
    }
    steps
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn signal(fs: f64, secs: f64, f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let n = (fs * secs) as usize;
        let t: Vec<f64> = (0..n).map(|i| i as f64 / fs).collect();
        let x = t.iter().map(|&t| f(t)).collect();
        (t, x)
    }

    #[test]
    fn counts_one_step_per_cycle_of_a_walking_wave() {
        // 2 Hz steps, ±1.5 m/s² (3 m/s² peak to valley) for 10 s: 20 steps.
        let (t, x) = signal(100.0, 10.0, |t| 1.5 * (2.0 * PI * 2.0 * t).sin());
        let steps = detect(&t, &x, &DetectorParams::THESIS);
        assert_eq!(steps.len(), 20);
        for s in &steps {
            assert!((s.range - 3.0).abs() < 0.01);
            assert!((s.t_valley - s.t - 0.25).abs() < 0.011);
        }
    }

    #[test]
    fn rejects_small_waves_slow_waves_and_noise_wiggles() {
        let p = DetectorParams::THESIS;
        // 0.8 m/s² amplitude: 1.6 peak to valley, below 1.8.
        let (t, x) = signal(100.0, 10.0, |t| 0.8 * (2.0 * PI * 2.0 * t).sin());
        assert!(detect(&t, &x, &p).is_empty());
        // 0.5 Hz: peak to valley 1 s apart, above 0.714 s.
        let (t, x) = signal(100.0, 10.0, |t| 2.0 * (2.0 * PI * 0.5 * t).sin());
        assert!(detect(&t, &x, &p).is_empty());
        // A small 20 Hz ripple on a 2 Hz step wave does not add steps.
        let (t, x) = signal(100.0, 10.0, |t| 1.5 * (2.0 * PI * 2.0 * t).sin() + 0.1 * (2.0 * PI * 20.0 * t).sin());
        assert_eq!(detect(&t, &x, &p).len(), 20);
    }
}
