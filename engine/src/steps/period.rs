//! The gait's own rhythm: over sliding windows, the normalised autocorrelation of the
//! acceleration tells whether the phone moves periodically (walking) and with which step
//! period (Rai et al., "Zee", MobiCom 2012; Zhang et al. "autocorrelation step counting").
//!
//! A stride (two steps) is the signal's true period: in a pocket or a swinging hand the left
//! and right steps look different, so the autocorrelation peaks higher at the stride lag than
//! at the step lag. A symmetric signal (hand, bag) peaks at both. The step period is therefore
//! the shortest lag whose peak is nearly as high as the best one, halved when that lag is
//! longer than any walking step unless the half lag is anti-correlated (one slow step).

/// What one analysis window found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitWindow {
    /// Centre of the window, seconds.
    pub t: f64,
    /// Step period, seconds (meaningful when `periodicity` is high).
    pub step_s: f64,
    /// Normalised autocorrelation at the gait period, −1..1.
    pub periodicity: f64,
    /// RMS of the window's signal, m/s².
    pub rms: f64,
}

/// Lags searched, and how the stride/step ambiguity is settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodSearch {
    pub window_s: f64,
    pub hop_s: f64,
    /// Shortest and longest step period, seconds (cadence 200 and 55 steps/min).
    pub min_step_s: f64,
    pub max_step_s: f64,
}

impl PeriodSearch {
    pub const DEFAULT: PeriodSearch = PeriodSearch { window_s: 4.0, hop_s: 0.25, min_step_s: 0.3, max_step_s: 1.1 };
}

/// A peak at least this fraction of the best is "nearly as high" (picks the shortest lag).
const NEAR_BEST: f64 = 0.8;
/// Up to this lag a peak is a step whatever else the autocorrelation shows: as a stride it
/// would be a cadence of 150 /min or more, a run. Walking cadences are 70–140 /min.
const SURE_STEP_S: f64 = 0.8;
/// Autocorrelation at half the lag below which the lag is one slow step, not a stride.
const SLOW_WALK_HALF_R: f64 = -0.3;

/// Normalised autocorrelation of `z` at lag `k` over the overlapping part.
fn acf(z: &[f64], k: usize) -> f64 {
    let n = z.len();
    if k >= n {
        return 0.0;
    }
    let (a, b) = (&z[..n - k], &z[k..]);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    let d = (aa * bb).sqrt();
    if d > 0.0 { ab / d } else { 0.0 }
}

/// (lag in samples, r) of every local maximum of `r` (indexed from lag `k0`).
fn peaks(r: &[f64], k0: usize) -> Vec<(usize, f64)> {
    (1..r.len().saturating_sub(1))
        .filter(|&i| r[i] > r[i - 1] && r[i] >= r[i + 1])
        .map(|i| (i + k0, r[i]))
        .collect()
}

/// Step period (samples) and periodicity of one window, or `None` without any peak.
fn window_period(z: &[f64], fs: f64, p: &PeriodSearch) -> Option<(f64, f64)> {
    let k0 = ((p.min_step_s * fs).floor() as usize).max(1);
    let k1 = ((2.0 * p.max_step_s * fs).ceil() as usize).min(z.len() / 2);
    if k1 <= k0 + 2 {
        return None;
    }
    let r: Vec<f64> = (k0 - 1..=k1 + 1).map(|k| acf(z, k)).collect();
    let pk = peaks(&r, k0 - 1);
    let best = pk.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    if !best.is_finite() || best <= 0.0 {
        return None;
    }
    let &(lag, rl) = pk.iter().find(|q| q.1 >= NEAR_BEST * best)?;
    let lag_s = lag as f64 / fs;
    // Refine to sub-sample by a parabola through the peak.
    let refine = |lag: usize| -> f64 {
        let i = lag + 1 - k0;
        let (a, b, c) = (r[i - 1], r[i], r[i + 1]);
        let den = a - 2.0 * b + c;
        let off = if den < 0.0 { (0.5 * (a - c) / den).clamp(-0.5, 0.5) } else { 0.0 };
        (lag as f64 + off) / fs
    };
    // A lag past SURE_STEP_S is taken for a stride unless the half lag is clearly
    // anti-correlated (a slow, symmetric walk): a stride's two steps need not be equally
    // spaced in the signal (a back pocket sees its own leg's strike and push-off), so no
    // peak need be at the half lag.
    let step = if lag_s <= SURE_STEP_S || lag_s / 2.0 < p.min_step_s {
        refine(lag)
    } else {
        let h = ((lag as f64) / 2.0).round() as usize;
        let rh = r.get(h + 1 - k0).copied().unwrap_or(0.0);
        if rh < SLOW_WALK_HALF_R { refine(lag) } else { refine(lag) / 2.0 }
    };
    (step <= p.max_step_s).then_some((step, rl))
}

/// Gait windows over `z` (uniform at `fs`, band-limited, zero-mean enough).
pub fn gait_windows(z: &[f64], t0: f64, fs: f64, p: &PeriodSearch) -> Vec<GaitWindow> {
    let n = (p.window_s * fs).round() as usize;
    let hop = ((p.hop_s * fs).round() as usize).max(1);
    if z.len() < n || n < 8 {
        return Vec::new();
    }
    let mut out = Vec::with_capacity((z.len() - n) / hop + 1);
    let mut buf = vec![0.0; n];
    let mut i = 0;
    while i + n <= z.len() {
        let w = &z[i..i + n];
        let mean = w.iter().sum::<f64>() / n as f64;
        for (b, x) in buf.iter_mut().zip(w) {
            *b = x - mean;
        }
        let rms = (buf.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
        let (step_s, periodicity) = window_period(&buf, fs, p).unwrap_or((f64::NAN, 0.0));
        out.push(GaitWindow { t: t0 + (i as f64 + n as f64 / 2.0) / fs, step_s, periodicity, rms });
        i += hop;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn wave(fs: f64, secs: f64, f: impl Fn(f64) -> f64) -> Vec<f64> {
        (0..(fs * secs) as usize).map(|i| f(i as f64 / fs)).collect()
    }

    fn median_step(w: &[GaitWindow]) -> f64 {
        let mut v: Vec<f64> = w.iter().map(|g| g.step_s).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    #[test]
    fn symmetric_steps_give_the_step_period() {
        let z = wave(50.0, 20.0, |t| (2.0 * PI * 1.8 * t).sin());
        let w = gait_windows(&z, 0.0, 50.0, &PeriodSearch::DEFAULT);
        assert!((median_step(&w) - 1.0 / 1.8).abs() < 0.01, "{}", median_step(&w));
        assert!(w.iter().all(|g| g.periodicity > 0.95));
    }

    #[test]
    fn unequal_left_and_right_steps_give_half_the_stride() {
        // Pocket-like: a heel-strike pulse every 0.55 s, the phone's leg's twice the other's,
        // on a sway at the stride period (1.1 s), so the stride lag correlates best.
        let z = wave(50.0, 20.0, |t| {
            let k = (t / 0.55).round();
            let a = if (k as i64) % 2 == 0 { 1.0 } else { 0.5 };
            a * (-((t - k * 0.55) / 0.06).powi(2)).exp() + 0.3 * (2.0 * PI * t / 1.1).sin()
        });
        let w = gait_windows(&z, 0.0, 50.0, &PeriodSearch::DEFAULT);
        assert!((median_step(&w) - 0.55).abs() < 0.02, "{}", median_step(&w));
    }

    #[test]
    fn a_slow_symmetric_walk_is_not_halved() {
        // 0.9 s steps: the half lag is anti-correlated.
        let z = wave(50.0, 20.0, |t| (2.0 * PI * t / 0.9).sin());
        let w = gait_windows(&z, 0.0, 50.0, &PeriodSearch::DEFAULT);
        assert!((median_step(&w) - 0.9).abs() < 0.02, "{}", median_step(&w));
    }
}
