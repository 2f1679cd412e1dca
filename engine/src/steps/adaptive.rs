//! Krok's adaptive step detector: no fixed amplitude threshold; the signal's own rhythm and
//! amplitude decide.
//!
//! 1. Where the phone walks: sliding-window autocorrelation ([`super::period`]) — a window
//!    is walking when the signal repeats at a gait period (periodicity ≥ `min_periodicity`)
//!    above the sensor's noise floor. Hand jitter, a phone picked up or put down, do not
//!    repeat; a gentle walk repeats as well as a brisk one whatever its amplitude.
//! 2. How fast: the step period of the walking windows (the stride's half where left and
//!    right steps differ, as in a pocket).
//! 3. Which steps: in each walking stretch the signal is band-passed around that stretch's
//!    step frequency, which turns a pocket's two-peaked step, or a swinging arm's stride
//!    wave, into one cycle per step; each cycle (a Schmitt trigger at ±15 % of the local RMS)
//!    whose height is at least `min_cycle_fraction` of the local median cycle, and 0.3 of
//!    the session's median step cycle (shuffling in place at a landmark is a stretch whose
//!    local median is its own), is a step, at the cycle's maximum.

use super::DetectedStep;
use super::period::{GaitWindow, PeriodSearch, gait_windows};
use crate::dsp::{self, FilterError};
use serde::{Deserialize, Serialize};

/// Which acceleration the adaptive detector reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepSignal {
    /// Along the attitude's up direction, gravity removed.
    Vertical,
    /// |a| − its mean: needs no attitude.
    Magnitude,
}

/// Parameters of the adaptive detector. They are rhythm and shape constants, not amplitudes:
/// the only amplitude is the noise floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveParams {
    pub signal: StepSignal,
    /// Autocorrelation window and hop, seconds.
    pub window_s: f64,
    pub hop_s: f64,
    /// Step periods searched, seconds.
    pub min_step_s: f64,
    pub max_step_s: f64,
    /// Normalised autocorrelation at the gait period for a window to be walking.
    pub min_periodicity: f64,
    /// RMS below which a window is still whatever it correlates (accelerometer noise), m/s².
    pub noise_rms: f64,
    /// A window whose RMS is below this fraction of the session's walking RMS is not walking.
    pub min_rms_fraction: f64,
    /// Band around the step frequency f: [f / band, f · band].
    pub band: f64,
    /// A cycle lower than this fraction of the local median cycle is not a step.
    pub min_cycle_fraction: f64,
    /// How far either side of a walking window's centre is walking, in windows (0.5: the
    /// whole window).
    pub reach: f64,
}

impl AdaptiveParams {
    pub const DEFAULT: AdaptiveParams = AdaptiveParams {
        signal: StepSignal::Magnitude,
        window_s: 4.0,
        hop_s: 0.25,
        min_step_s: 0.3,
        max_step_s: 1.1,
        min_periodicity: 0.5,
        noise_rms: 0.05,
        min_rms_fraction: 0.3,
        band: 1.7,
        min_cycle_fraction: 0.35,
        reach: 0.5,
    };

    fn search(&self) -> PeriodSearch {
        PeriodSearch { window_s: self.window_s, hop_s: self.hop_s, min_step_s: self.min_step_s, max_step_s: self.max_step_s }
    }
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Rate the rhythm analysis runs at, Hz (the gait is below 5 Hz).
const ANALYSIS_HZ: f64 = 50.0;
/// Pre-filter of the rhythm analysis, Hz: drift and posture below, impacts above.
const PRE_LOW_HZ: f64 = 0.3;
const PRE_HIGH_HZ: f64 = 5.0;
/// Periodicity of a window that is surely a walk (for the session's walking amplitude).
const SURE_GAIT_R: f64 = 0.7;
/// Seconds between two windows that must agree on the step period.
const STABLE_S: f64 = 1.0;
/// Schmitt-trigger half-width, a fraction of the local RMS of the band-passed signal.
const HYSTERESIS: f64 = 0.15;
/// Seconds either side for the local RMS and the local median cycle.
const LOCAL_RMS_S: f64 = 1.0;
const LOCAL_CYCLES_S: f64 = 5.0;

/// A stretch of walking: sample indices, its core, and the step period.
#[derive(Debug, Clone, Copy)]
struct Stretch {
    /// Everything within `reach` windows of a walking window's centre.
    i0: usize,
    i1: usize,
    /// Within [`CORE_REACH`] of the outermost walking windows' centres: surely walking.
    c0: usize,
    c1: usize,
    step_s: f64,
}

/// How far either side of the outermost walking windows' centres is surely walking, in
/// windows. Beyond it, up to `reach`, a window may hold the walk's last steps or the
/// walker already standing (a phone swaying in the hand, a pouch swinging on): there a
/// cycle is a step only while the cycles keep the walk's height and period.
const CORE_REACH: f64 = 0.25;
/// Beyond the core, a cycle is a step when it is at least this fraction of the height of
/// the core's nearest cycles, lasts 0.6–1.6 step periods, and every cycle between it and
/// the core was a step.
const EDGE_FRACTION: f64 = 0.5;
/// A cycle lower than this fraction of the session's median step cycle is not a step.
/// Chosen on the Oxford recordings (all 36, foot-sensor truth: 0 → 0.3 → 0.35 → 0.4 gives
/// mean / max |error| 0.61 / 2.42, 0.59 / 2.17, 0.72 / 2.43, 0.91 / 2.54 %) and MSFT; the
/// IPIN walks, where the stops were seen, were not used to choose it.
const SESSION_FRACTION: f64 = 0.3;

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let m = v.len() / 2;
    v.select_nth_unstable_by(m, f64::total_cmp);
    Some(v[m])
}

/// Walking stretches: the union of the walking windows, each with the median step period
/// of its windows.
fn stretches(win: &[GaitWindow], t: &[f64], p: &AdaptiveParams) -> Vec<Stretch> {
    // The walk's own amplitude: the median RMS of the clearly periodic windows. A window far
    // below it is the walker standing (body sway, a phone held up to read) however periodic.
    let sure: Vec<f64> = win.iter().filter(|w| w.periodicity >= SURE_GAIT_R && w.rms >= p.noise_rms).map(|w| w.rms).collect();
    let floor = median(sure).map_or(p.noise_rms, |m| (p.min_rms_fraction * m).max(p.noise_rms));
    let periodic = |w: &GaitWindow| w.periodicity >= p.min_periodicity && w.rms >= floor && w.step_s.is_finite();
    // A gait keeps its period: a window also needs one a second before or after it with
    // the same step period (±15 %). Noise correlates at random lags that jump about.
    let hops = ((STABLE_S / p.hop_s).round() as usize).max(1);
    let same = |a: &GaitWindow, b: Option<&GaitWindow>| b.is_some_and(|b| periodic(b) && (a.step_s - b.step_s).abs() <= 0.15 * a.step_s);
    let walking: Vec<&GaitWindow> = win
        .iter()
        .enumerate()
        .filter(|(i, w)| periodic(w) && (same(w, i.checked_sub(hops).and_then(|j| win.get(j))) || same(w, win.get(i + hops))))
        .map(|(_, w)| w)
        .collect();
    let half = p.window_s * p.reach;
    let core = p.window_s * CORE_REACH.min(p.reach);
    // (first centre, last centre, step periods)
    let mut spans: Vec<(f64, f64, Vec<f64>)> = Vec::new();
    for w in walking {
        match spans.last_mut() {
            Some(last) if w.t - half <= last.1 + half => {
                last.1 = w.t;
                last.2.push(w.step_s);
            }
            _ => spans.push((w.t, w.t, vec![w.step_s])),
        }
    }
    let idx = |x: f64| t.partition_point(|&s| s < x).min(t.len().saturating_sub(1));
    spans
        .into_iter()
        .filter_map(|(a, b, steps)| Some(Stretch { i0: idx(a - half), i1: idx(b + half), c0: idx(a - core), c1: idx(b + core), step_s: median(steps)? }))
        .filter(|s| s.i1 > s.i0)
        .collect()
}

/// One cycle of the band-passed signal: sample indices of its start, maximum and minimum.
#[derive(Debug, Clone, Copy)]
struct Cycle {
    start: usize,
    end: usize,
    peak: usize,
    trough: usize,
    height: f64,
}

/// Cycles of `y` between upward crossings of +h(t), re-armed below −h(t).
fn cycles(y: &[f64], fs: f64) -> Vec<Cycle> {
    let mut cum = vec![0.0; y.len() + 1];
    for (i, v) in y.iter().enumerate() {
        cum[i + 1] = cum[i] + v * v;
    }
    let w = (LOCAL_RMS_S * fs).round() as usize;
    let h = |i: usize| {
        let (a, b) = (i.saturating_sub(w), (i + w + 1).min(y.len()));
        HYSTERESIS * ((cum[b] - cum[a]) / (b - a) as f64).sqrt()
    };
    let mut starts = Vec::new();
    let mut armed = false;
    for (i, &v) in y.iter().enumerate() {
        let hi = h(i);
        if v < -hi {
            armed = true;
        } else if armed && v > hi {
            armed = false;
            starts.push(i);
        }
    }
    starts
        .windows(2)
        .map(|s| {
            let seg = &y[s[0]..s[1]];
            let (mut pk, mut tr) = (0, 0);
            for (k, v) in seg.iter().enumerate() {
                if *v > seg[pk] {
                    pk = k;
                }
                if *v < seg[tr] {
                    tr = k;
                }
            }
            Cycle { start: s[0], end: s[1], peak: s[0] + pk, trough: s[0] + tr, height: seg[pk] - seg[tr] }
        })
        .collect()
}

/// Detect steps in `x` (gravity-free acceleration, m/s², uniform at `fs` on times `t`).
/// `range_of` is the signal whose peak-to-valley per step is reported (for step-length
/// models), e.g. the band-passed vertical acceleration.
pub fn detect(t: &[f64], fs: f64, x: &[f64], range_of: &[f64], p: &AdaptiveParams) -> Result<Vec<DetectedStep>, FilterError> {
    let pre = dsp::butter_bandpass(2, PRE_LOW_HZ, PRE_HIGH_HZ.min(0.45 * fs), fs)?;
    let xb = dsp::sosfiltfilt(&pre, x)?;
    let k = ((fs / ANALYSIS_HZ).floor() as usize).max(1);
    let z: Vec<f64> = xb.iter().step_by(k).copied().collect();
    let t0 = t.first().copied().unwrap_or(0.0);
    let win = gait_windows(&z, t0, fs / k as f64, &p.search());
    let pad = fs.round() as usize;
    let mut found: Vec<(DetectedStep, f64, f64)> = Vec::new();
    for st in stretches(&win, t, p) {
        let f = 1.0 / st.step_s;
        let (a, b) = (st.i0.saturating_sub(pad), (st.i1 + pad + 1).min(x.len()));
        let band = dsp::butter_bandpass(3, f / p.band, (f * p.band).min(0.45 * fs), fs)?;
        let y = match dsp::sosfiltfilt(&band, &xb[a..b]) {
            Ok(y) => y,
            Err(FilterError::TooShort { .. }) => continue,
            Err(e) => return Err(e),
        };
        let cyc: Vec<Cycle> = cycles(&y, fs).into_iter().filter(|c| (st.i0..=st.i1).contains(&(a + c.peak))).collect();
        let reach = LOCAL_CYCLES_S * fs;
        let in_core = |c: &Cycle| (st.c0..=st.c1).contains(&(a + c.peak));
        // The cycles do not overlap, so they are in peak order and a cycle's neighbours are
        // one window of them: linear, where comparing every pair hung on long stretches.
        let peaks: Vec<f64> = cyc.iter().map(|c| c.peak as f64).collect();
        let core: Vec<&Cycle> = cyc
            .iter()
            .filter(|c| in_core(c))
            .filter(|c| {
                let pc = c.peak as f64;
                let (lo, hi) = (peaks.partition_point(|&q| q < pc - reach), peaks.partition_point(|&q| q <= pc + reach));
                let near: Vec<f64> = cyc[lo..hi].iter().filter(|d| in_core(d)).map(|d| d.height).collect();
                c.height >= p.min_cycle_fraction * median(near).unwrap_or(c.height)
            })
            .collect();
        // Outward from the core, while the cycles keep the walk's height and period.
        let period = st.step_s * fs;
        let edge = |outward: &mut dyn Iterator<Item = &Cycle>, nearest: &[&Cycle]| -> Vec<Cycle> {
            let Some(h) = median(nearest.iter().map(|c| c.height).collect()) else { return Vec::new() };
            outward
                .take_while(|c| {
                    let len = (c.end - c.start) as f64;
                    c.height >= EDGE_FRACTION * h && (0.6 * period..=1.6 * period).contains(&len)
                })
                .copied()
                .collect()
        };
        let n = core.len();
        let mut keep: Vec<Cycle> = core.iter().map(|c| **c).collect();
        keep.extend(edge(&mut cyc.iter().rev().filter(|c| a + c.peak < st.c0), &core[..n.min(4)]));
        keep.extend(edge(&mut cyc.iter().filter(|c| a + c.peak > st.c1), &core[n.saturating_sub(4)..]));
        keep.sort_by_key(|c| c.peak);
        for c in &keep {
            let r = &range_of[a + c.start..(a + c.end).min(range_of.len())];
            let range = r.iter().copied().fold(f64::NEG_INFINITY, f64::max) - r.iter().copied().fold(f64::INFINITY, f64::min);
            found.push((DetectedStep { t: t[a + c.peak], t_valley: t[a + c.trough], range }, c.height, st.step_s));
        }
    }
    // The local median is the walk's own only where the walker walks: a stretch of
    // shuffling in place at a landmark is its own low neighbourhood. Against the session's
    // steps its cycles are a third as high (IPIN stops: median 0.33, walking 5th percentile
    // 0.53).
    let session = median(found.iter().map(|f| f.1).collect()).unwrap_or(0.0);
    let mut out: Vec<DetectedStep> = Vec::new();
    for (step, height, step_s) in found {
        if height < SESSION_FRACTION * session {
            continue;
        }
        // Stretches overlap by at most their padding: a step seen twice is one.
        match out.last() {
            Some(last) if step.t - last.t < 0.5 * step_s => {}
            _ => out.push(step),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const FS: f64 = 100.0;

    fn run(x: &[f64]) -> Vec<DetectedStep> {
        let t: Vec<f64> = (0..x.len()).map(|i| i as f64 / FS).collect();
        detect(&t, FS, x, x, &AdaptiveParams::DEFAULT).unwrap()
    }

    /// Deterministic pseudo-random noise in −1..1 (an LCG: tests need no RNG crate).
    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    /// `secs` of walking at `period` s per step: each step a heel-strike pulse of height
    /// `amp` followed `dt2` later by a second pulse of `amp2` (0 for single-peaked steps).
    fn walk(secs: f64, period: f64, amp: f64, dt2: f64, amp2: f64) -> Vec<f64> {
        let n = (secs * FS) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / FS;
                let k = (t / period).floor();
                let u = t - k * period;
                let g = |c: f64, w: f64| (-((u - c) / w).powi(2)).exp();
                amp * g(0.1 * period, 0.05) + amp2 * g(0.1 * period + dt2, 0.04) - 0.35 * amp * g(0.6 * period, 0.12)
            })
            .collect()
    }

    #[test]
    fn a_gentle_walk_of_0_6_m_s2_swings_counts_every_step() {
        // 60 s at 1.8 steps/s, a sinusoid of 0.6 m/s² peak to valley (the thesis's 1.8 m/s²
        // threshold sees none of them) plus 0.05 m/s² noise.
        let nz = noise(6000, 1);
        let x: Vec<f64> = (0..6000).map(|i| 0.3 * (2.0 * PI * 1.8 * i as f64 / FS).sin() + 0.05 * nz[i]).collect();
        let n = run(&x).len() as i64;
        assert!((n - 108).abs() <= 2, "{n} of 108");
        assert!(super::super::detector::detect(&(0..6000).map(|i| i as f64 / FS).collect::<Vec<_>>(), &x, &super::super::DetectorParams::THESIS).is_empty());
    }

    #[test]
    fn pocket_steps_with_two_peaks_count_once() {
        // Two peaks 0.18 s apart in every 0.55 s step, the second 80 % of the first.
        let x = walk(60.0, 0.55, 3.0, 0.18, 2.4);
        let n = run(&x).len() as i64;
        let truth = (60.0 / 0.55) as i64;
        assert!((n - truth).abs() <= 2, "{n} of {truth}");
    }

    #[test]
    fn stop_and_go_counts_the_walks_only() {
        // 20 s walking (0.5 s steps: 40), 15 s standing with hand jitter, 20 s walking.
        let jitter = noise(1500, 7);
        let mut x = walk(20.0, 0.5, 2.5, 0.0, 0.0);
        x.extend(jitter.iter().map(|j| 0.15 * j));
        x.extend(walk(20.0, 0.5, 2.5, 0.0, 0.0));
        let steps = run(&x);
        let n = steps.len() as i64;
        assert!((n - 80).abs() <= 3, "{n} of 80");
        let still = steps.iter().filter(|s| s.t > 21.0 && s.t < 34.0).count();
        assert_eq!(still, 0, "no steps while standing");
    }

    #[test]
    fn shuffling_in_place_between_two_walks_is_not_walking() {
        // 30 s walking (0.5 s steps: 60), 10 s shuffling in place at a landmark (a steady
        // rhythm a fifth as high), 30 s walking; then a walk whose steps fade to 40 % of their
        // height, all of them steps. (On this clean signal the walking-RMS floor already
        // refuses the shuffle; the session-cycle floor is measured on IPIN's real stops in
        // tests/real_logs.rs.)
        let mut x = walk(30.0, 0.5, 2.5, 0.0, 0.0);
        x.extend(walk(10.0, 0.55, 0.5, 0.0, 0.0));
        x.extend(walk(30.0, 0.5, 2.5, 0.0, 0.0));
        let steps = run(&x);
        let shuffled = steps.iter().filter(|s| s.t > 31.5 && s.t < 38.5).count();
        assert_eq!(shuffled, 0, "steps while shuffling in place");
        assert!((steps.len() as i64 - 120).abs() <= 4, "{} of 120", steps.len());

        let mut y = walk(30.0, 0.5, 2.5, 0.0, 0.0);
        y.extend(walk(30.0, 0.5, 1.0, 0.0, 0.0));
        let n = run(&y).len() as i64;
        assert!((n - 120).abs() <= 3, "{n} of 120 with the steps fading to 40 %");
    }

    #[test]
    fn standing_with_hand_jitter_or_a_pick_up_is_no_walk() {
        // 60 s of ±0.3 m/s² jitter, with the phone picked up (a 4 m/s², 1 s swing) at 30 s.
        let nz = noise(6000, 3);
        let x: Vec<f64> = (0..6000)
            .map(|i| {
                let t = i as f64 / FS;
                let lift = if (30.0..31.0).contains(&t) { 4.0 * (2.0 * PI * (t - 30.0)).sin() } else { 0.0 };
                0.3 * nz[i] + lift
            })
            .collect();
        let steps = run(&x);
        assert!(steps.len() <= 1, "{} steps while standing", steps.len());
    }
}
