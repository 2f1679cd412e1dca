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

/// The normalised autocorrelation of every window at every searched lag, kept up to date as
/// the window slides: the lagged products of the overlap are updated by the samples that
/// leave and enter (2 × hop per lag instead of a whole window), the window's own sums come
/// from its prefix sums. The mean is removed algebraically, as the direct formula would.
struct SlidingAcf<'z> {
    z: &'z [f64],
    n: usize,
    /// Lags kept, `klo..=khi`.
    klo: usize,
    /// Σ z_j z_{j+k} over the overlap of the window at `start`, per lag.
    prod: Vec<f64>,
    start: usize,
    /// Windows since `prod` was last summed directly (rounding does not accumulate).
    since_exact: usize,
    /// The window's prefix sums of z and z².
    cs: Vec<f64>,
    cs2: Vec<f64>,
}

/// A sliding update runs this many windows at most before the sums are redone directly.
const EXACT_EVERY: usize = 16;

impl<'z> SlidingAcf<'z> {
    fn new(z: &'z [f64], n: usize, klo: usize, khi: usize) -> Self {
        let mut s = SlidingAcf { z, n, klo, prod: vec![0.0; khi + 1 - klo], start: 0, since_exact: 0, cs: vec![0.0; n + 1], cs2: vec![0.0; n + 1] };
        s.exact();
        s
    }

    fn exact(&mut self) {
        let w = &self.z[self.start..self.start + self.n];
        for (j, p) in self.prod.iter_mut().enumerate() {
            let k = self.klo + j;
            *p = w[..self.n - k].iter().zip(&w[k..]).map(|(a, b)| a * b).sum();
        }
        self.since_exact = 0;
    }

    /// Slide the window `hop` samples on (its end must stay within `z`).
    fn advance(&mut self, hop: usize) {
        let (i, n, z) = (self.start, self.n, self.z);
        self.start += hop;
        self.since_exact += 1;
        let khi = self.klo + self.prod.len() - 1;
        if self.since_exact >= EXACT_EVERY || hop >= n - khi {
            self.exact();
            return;
        }
        for (j, p) in self.prod.iter_mut().enumerate() {
            let k = self.klo + j;
            let out: f64 = z[i..i + hop].iter().zip(&z[i + k..i + k + hop]).map(|(a, b)| a * b).sum();
            let e = i + n - k;
            let inn: f64 = z[e..e + hop].iter().zip(&z[e + k..e + k + hop]).map(|(a, b)| a * b).sum();
            *p += inn - out;
        }
    }

    /// r(k) of the current window for `klo..=khi`, into `r`; also the window's mean and RMS.
    fn correlations(&mut self, r: &mut Vec<f64>) -> (f64, f64) {
        let n = self.n;
        let w = &self.z[self.start..self.start + n];
        for (j, v) in w.iter().enumerate() {
            self.cs[j + 1] = self.cs[j] + v;
            self.cs2[j + 1] = self.cs2[j] + v * v;
        }
        let m = self.cs[n] / n as f64;
        // Σ (w − m)², directly: the reference for what is rounding noise below.
        let energy: f64 = w.iter().map(|v| (v - m) * (v - m)).sum();
        let rms = (energy / n as f64).sqrt();
        r.clear();
        for (j, p) in self.prod.iter().enumerate() {
            let k = self.klo + j;
            let l = n - k;
            let (a, b) = (self.cs[l], self.cs[n] - self.cs[k]);
            let (qa, qb) = (self.cs2[l], self.cs2[n] - self.cs2[k]);
            let lm2 = l as f64 * m * m;
            let ab = p - m * (a + b) + lm2;
            let aa = qa - 2.0 * m * a + lm2;
            let bb = qb - 2.0 * m * b + lm2;
            // Halves with (next to) no energy correlate with nothing, as in the direct sum.
            let floor = 1e-12 * energy;
            r.push(if aa > floor && bb > floor { ab / (aa * bb).sqrt() } else { 0.0 });
        }
        (m, rms)
    }
}

/// (lag in samples, r) of every local maximum of `r` (indexed from lag `k0`).
fn peaks(r: &[f64], k0: usize) -> Vec<(usize, f64)> {
    (1..r.len().saturating_sub(1)).filter(|&i| r[i] > r[i - 1] && r[i] >= r[i + 1]).map(|i| (i + k0, r[i])).collect()
}

/// Lags searched in a window of `n` samples: `k0..=k1` (the correlations are kept one lag
/// either side, for the peaks and their refinement), or `None` when the window is too short.
fn lag_range(n: usize, fs: f64, p: &PeriodSearch) -> Option<(usize, usize)> {
    let k0 = ((p.min_step_s * fs).floor() as usize).max(1);
    let k1 = ((2.0 * p.max_step_s * fs).ceil() as usize).min(n / 2);
    (k1 > k0 + 2).then_some((k0, k1))
}

/// Step period (s) and periodicity of one window from its correlations `r` at lags
/// `k0 - 1..=k1 + 1`, or `None` without any peak.
fn window_period(r: &[f64], k0: usize, fs: f64, p: &PeriodSearch) -> Option<(f64, f64)> {
    let pk = peaks(r, k0 - 1);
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
    let lags = lag_range(n, fs, p);
    let mut acf = lags.map(|(k0, k1)| SlidingAcf::new(z, n, k0 - 1, k1 + 1));
    let mut r = Vec::new();
    let mut out = Vec::with_capacity((z.len() - n) / hop + 1);
    let mut i = 0;
    while i + n <= z.len() {
        let (rms, found) = match (&mut acf, lags) {
            (Some(acf), Some((k0, _))) => {
                let (_, rms) = acf.correlations(&mut r);
                (rms, window_period(&r, k0, fs, p))
            }
            _ => {
                let w = &z[i..i + n];
                let m = w.iter().sum::<f64>() / n as f64;
                ((w.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64).sqrt(), None)
            }
        };
        let (step_s, periodicity) = found.unwrap_or((f64::NAN, 0.0));
        out.push(GaitWindow { t: t0 + (i as f64 + n as f64 / 2.0) / fs, step_s, periodicity, rms });
        i += hop;
        if let (true, Some(acf)) = (i + n <= z.len(), &mut acf) {
            acf.advance(hop);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The direct sum, as the sliding sums must reproduce it.
    fn direct_acf(z: &[f64], k: usize) -> f64 {
        let n = z.len();
        let m = z.iter().sum::<f64>() / n as f64;
        let (a, b) = (&z[..n - k], &z[k..]);
        let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
        for (x, y) in a.iter().zip(b) {
            ab += (x - m) * (y - m);
            aa += (x - m) * (x - m);
            bb += (y - m) * (y - m);
        }
        let d = (aa * bb).sqrt();
        if d > 0.0 { ab / d } else { 0.0 }
    }

    #[test]
    fn sliding_correlations_equal_the_direct_sums() {
        // A drifting, offset, noisy gait-like signal (an LCG for the noise), hops that do and
        // do not divide the window, past several exact re-summations.
        let mut s = 7u64;
        let z: Vec<f64> = (0..3000)
            .map(|i| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let t = i as f64 / 50.0;
                3.0 + 0.01 * t + (2.0 * PI * 1.7 * t).sin() + 0.5 * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
            .collect();
        let (n, klo, khi) = (200, 14, 111);
        for hop in [1, 13, 50] {
            let mut acf = SlidingAcf::new(&z, n, klo, khi);
            let mut r = Vec::new();
            let mut i = 0;
            let mut worst: f64 = 0.0;
            while i + n <= z.len() {
                acf.correlations(&mut r);
                for (j, v) in r.iter().enumerate() {
                    worst = worst.max((v - direct_acf(&z[i..i + n], klo + j)).abs());
                }
                i += hop;
                if i + n <= z.len() {
                    acf.advance(hop);
                }
            }
            assert!(worst < 1e-10, "hop {hop}: worst difference {worst:e}");
        }
    }

    #[test]
    fn a_flat_window_correlates_with_nothing() {
        let z = vec![2.5; 400];
        let w = gait_windows(&z, 0.0, 50.0, &PeriodSearch::DEFAULT);
        assert!(!w.is_empty() && w.iter().all(|g| g.periodicity == 0.0 && g.step_s.is_nan() && g.rms < 1e-9), "{w:?}");
    }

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
