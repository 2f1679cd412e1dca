//! Where the phone stands still, and the gyro bias those stretches reveal.
//!
//! A phone standing still in a hand is never motionless: the hand wanders by a few degrees
//! over tens of seconds, and the mean gyro rate over a stop is the bias *plus* the wander's
//! net rotation (Fusion's rest estimator learns both, which made the simulated FEL course
//! worse). Here the wander is measured and taken out: while the phone does not move from the
//! spot, gravity and the magnetic field are fixed in the earth frame (even a disturbed field,
//! as long as the iron does not move), so the phone's true rotation from the start to the end
//! of the stretch is what rotates those two vectors (TRIAD). Whatever the integrated gyro says
//! beyond that rotation, divided by the stretch's length, is the bias. With no magnetometer
//! the rotation about gravity is unobservable: the gyro's median rate about gravity stands in
//! (a turn in place is outvoted, the wander is not), weighted by how little that rate moves
//! during the stop (a phone on a table or held calm counts, a wandering hand hardly).
//!
//! Rest is judged on the accelerometer alone, so that the detector does not depend on the
//! bias it is there to find: over a one-second window, the spread of the specific force's
//! magnitude stays far below what footfalls make (walking: ≥ 1 m/s²).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Rest detector and bias estimator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RestSettings {
    /// Length of the window the accelerometer's spread is judged over, s.
    pub window_s: f64,
    /// Largest standard deviation of |a| over the window at rest, m/s².
    pub accel_sd_max: f64,
    /// Shortest stretch that yields a bias estimate, s.
    pub min_rest_s: f64,
    /// Kept from the motion on either side of a stretch, s.
    pub margin_s: f64,
    /// The ends of a stretch whose vectors are averaged for its start and end attitude, s.
    pub end_average_s: f64,
    /// Time constant of the weighting that carries rest estimates to other times, s: the bias
    /// of a warm phone changes over minutes.
    pub carry_s: f64,
}

impl Default for RestSettings {
    fn default() -> Self {
        RestSettings { window_s: 1.0, accel_sd_max: 0.5, min_rest_s: 3.0, margin_s: 1.0, end_average_s: 0.5, carry_s: 300.0 }
    }
}

/// One stretch of rest and the bias it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RestEstimate {
    /// Samples of the stretch.
    pub range: Range<usize>,
    /// Bias, device axes, rad/s.
    pub bias: Vector3<f64>,
    /// Inverse variance of the estimate, (rad/s)⁻²: grows with the stretch's length squared
    /// (the end attitudes' errors are divided by it), shrinks with the rotation it saw (scale
    /// errors) and, without a magnetometer, with the hand's wander about gravity.
    pub weight: f64,
    /// Whether the magnetometer measured the rotation about gravity.
    pub with_mag: bool,
}

/// Stretches where the phone rests: the accelerometer's magnitude stays steady.
pub fn rest_intervals(fs: f64, acc: &[Vector3<f64>], s: &RestSettings) -> Vec<Range<usize>> {
    let n = acc.len();
    let half = ((s.window_s * fs / 2.0).round() as usize).max(1);
    if n < 2 * half + 1 {
        return Vec::new();
    }
    // Running sums of |a| and |a|² for a centred window at every sample.
    let mag: Vec<f64> = acc.iter().map(|a| a.norm()).collect();
    let mut c1 = vec![0.0; n + 1];
    let mut c2 = vec![0.0; n + 1];
    for i in 0..n {
        c1[i + 1] = c1[i] + mag[i];
        c2[i + 1] = c2[i] + mag[i] * mag[i];
    }
    let still: Vec<bool> = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(n));
            let m = (hi - lo) as f64;
            let mean = (c1[hi] - c1[lo]) / m;
            let var = ((c2[hi] - c2[lo]) / m - mean * mean).max(0.0);
            mag[i].is_finite() && var.sqrt() < s.accel_sd_max
        })
        .collect();
    let min_len = (s.min_rest_s * fs).ceil() as usize;
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if !still[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && still[i] {
            i += 1;
        }
        // Every sample here has a calm window around it, but a walk starts and ends gently
        // (the first footfall comes after the body has begun to move): a margin is kept from
        // the motion on either side, not from the ends of the log.
        let margin = ((s.margin_s * fs).round() as usize).min(n);
        let a = if start == 0 { 0 } else { start + margin };
        let b = if i == n { n } else { i.saturating_sub(margin) };
        if b > a && b - a >= min_len {
            out.push(a..b);
        }
    }
    out
}

/// Error of one end attitude of a stretch from gravity and field averaged over half a second,
/// degrees.
const END_ATTITUDE_ERR_DEG: f64 = 0.5;
/// Gyro scale error a turn at rest is allowed to carry into the bias (fraction).
const SCALE_ERR: f64 = 0.02;

/// Standard deviation of the `k`-sample moving average of `x`.
fn smoothed_sd(x: &[f64], k: usize) -> f64 {
    if x.len() < k + 1 {
        return 0.0;
    }
    let mut acc: f64 = x[..k].iter().sum();
    let mut avg = vec![acc / k as f64];
    for i in k..x.len() {
        acc += x[i] - x[i - k];
        avg.push(acc / k as f64);
    }
    let m = avg.iter().sum::<f64>() / avg.len() as f64;
    (avg.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / avg.len() as f64).sqrt()
}

/// Orthonormal triad (columns) of gravity and field in device axes: the device's attitude
/// up to a fixed earth rotation. `None` when the two are parallel or zero.
fn triad(g: &Vector3<f64>, m: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let u1 = g.try_normalize(1e-9)?;
    let u2 = g.cross(m).try_normalize(1e-9)?;
    let u3 = u1.cross(&u2);
    Some(Matrix3::from_columns(&[u1, u2, u3]))
}

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

/// The bias one rest stretch measured (see the module docs), with its weight.
pub fn estimate_rest(
    fs: f64,
    acc: &[Vector3<f64>],
    gyro: &[Vector3<f64>],
    mag: Option<&[Vector3<f64>]>,
    range: Range<usize>,
    s: &RestSettings,
) -> Option<RestEstimate> {
    let k = ((s.end_average_s * fs).round() as usize).max(1);
    if range.end > acc.len() || range.end > gyro.len() || range.len() < 2 * k + 2 {
        return None;
    }
    let (a0, a1) = (range.start..range.start + k, range.end - k..range.end);
    // Gyro integrated from the middle of the first averaging block to the middle of the last:
    // the device's rotation from then to then, as its own axes saw it (body increments).
    let (i0, i1) = (range.start + k / 2, range.end - k + k / 2);
    let dt = 1.0 / fs;
    let t = (i1 - i0) as f64 * dt;
    let (g0, g1) = (mean(&acc[a0.clone()]), mean(&acc[a1.clone()]));
    // An earth-fixed vector seen at the start (v0) and at the end (v1): v0 = R v1 for the true
    // body rotation R over the stretch.
    let with_mag = mag.is_some_and(|m| m.len() >= range.end);
    let r = match mag.filter(|_| with_mag) {
        Some(m) => {
            let (m0, m1) = (mean(&m[a0]), mean(&m[a1]));
            let (f0, f1) = (triad(&g0, &m0)?, triad(&g1, &m1)?);
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(f0 * f1.transpose()))
        }
        // Gravity alone: the rotation taking g1 to g0, with no part about gravity (that part
        // is set from the gyro's median rate below).
        None => UnitQuaternion::rotation_between(&g1, &g0).unwrap_or_else(UnitQuaternion::identity),
    };
    let up = (g0 + g1).try_normalize(1e-9)?;
    // The debiased gyro's rotation q should equal R: R⁻¹·q is exp(residual bias · t) to first
    // order; a few Gauss-Newton passes remove the second-order terms (a bias of degrees per
    // second turns with the device while it wanders).
    let mut bias = Vector3::zeros();
    for _ in 0..3 {
        let mut q = UnitQuaternion::identity();
        for w in &gyro[i0..i1] {
            q *= UnitQuaternion::from_scaled_axis((w - bias) * dt);
        }
        bias += (r.inverse() * q).scaled_axis() / t;
    }
    // Inverse-variance weight, (rad/s)⁻². The end attitudes err by ~0.5° each, divided by t;
    // a stretch that turned sees the gyro's scale error (up to ~2 %) as bias.
    let end_err = END_ATTITUDE_ERR_DEG.to_radians() / t;
    let mut var = end_err * end_err;
    let mut turned = r.angle();
    if !with_mag {
        // About gravity nothing measures the true rotation: a turn in place would pass for
        // bias, and so would the hand's wander. The median rate about gravity ignores a turn
        // that takes under half the stop; the wander stays, and its size is read from how
        // much the (one-second smoothed) rate about gravity moves during the stop.
        let about: Vec<f64> = gyro[i0..i1].iter().map(|w| w.dot(&up)).collect();
        let total = about.iter().sum::<f64>() * dt;
        let mut sorted = about.clone();
        let mid = sorted.len() / 2;
        sorted.select_nth_unstable_by(mid, f64::total_cmp);
        let median = sorted[mid];
        bias += up * (median - bias.dot(&up));
        turned = turned.max((total - median * t).abs());
        let sd = smoothed_sd(&about, (fs.round() as usize).max(1));
        var += sd * sd;
    }
    let scale = SCALE_ERR * turned / t;
    var += scale * scale;
    if !bias.iter().all(|b| b.is_finite()) || var.is_nan() || var <= 0.0 {
        return None;
    }
    let weight = 1.0 / var;
    Some(RestEstimate { range, bias, weight, with_mag })
}

/// Gyro bias at every sample from every rest stretch: a weighted average of the stretches'
/// estimates, each carried to other times with a two-sided exponential weight
/// (`carry_s`). Zero where no stretch was found. Also returns the estimates.
pub fn rest_bias(
    fs: f64,
    acc: &[Vector3<f64>],
    gyro: &[Vector3<f64>],
    mag: Option<&[Vector3<f64>]>,
    s: &RestSettings,
) -> (Vec<Vector3<f64>>, Vec<RestEstimate>) {
    let n = gyro.len().min(acc.len());
    let est: Vec<RestEstimate> = rest_intervals(fs, &acc[..n], s).into_iter().filter_map(|r| estimate_rest(fs, acc, gyro, mag, r, s)).collect();
    if est.is_empty() {
        return (vec![Vector3::zeros(); n], est);
    }
    // Σ wₑ·e^(−|t − mₑ|/τ) and the same with wₑ·bₑ, at every sample, by one forward and one
    // backward recursion over impulses at the stretches' midpoints (O(n), however many stops
    // a day-long log has).
    let k = (-1.0 / (s.carry_s.max(1e-3) * fs)).exp();
    let mut impulse = vec![(0.0, Vector3::zeros()); n];
    for e in &est {
        let m = ((e.range.start + e.range.end) / 2).min(n - 1);
        impulse[m].0 += e.weight;
        impulse[m].1 += e.bias * e.weight;
    }
    let mut sums = vec![(0.0, Vector3::zeros()); n];
    let mut acc = (0.0, Vector3::zeros());
    for i in 0..n {
        acc = (acc.0 * k + impulse[i].0, acc.1 * k + impulse[i].1);
        sums[i] = acc;
    }
    let mut acc = (0.0, Vector3::zeros());
    for i in (0..n).rev() {
        sums[i].0 += acc.0;
        sums[i].1 += acc.1;
        acc = (acc.0 * k + impulse[i].0, acc.1 * k + impulse[i].1);
    }
    // A stretch's own samples weigh its estimate in full, not decayed from its midpoint.
    for e in &est {
        let m = (e.range.start + e.range.end) / 2;
        for i in e.range.clone().take_while(|i| *i < n) {
            let lost = 1.0 - k.powi((i as i64 - m as i64).unsigned_abs() as i32);
            sums[i].0 += e.weight * lost;
            sums[i].1 += e.bias * (e.weight * lost);
        }
    }
    let out = sums.into_iter().map(|(w, b)| if w > 0.0 { b / w } else { Vector3::zeros() }).collect();
    (out, est)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Accelerometer, gyro and magnetometer samples.
    type Streams = (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<Vector3<f64>>);

    /// A still phone tilted by `pitch` about X, field of 46 µT at 63° dip pointing at azimuth
    /// `az` of device +Y, with a slow yaw wander, sampled at `fs` with the given gyro bias.
    fn still_phone(fs: f64, secs: f64, bias: Vector3<f64>, wander_deg: f64, with_mag: bool) -> Streams {
        let n = (fs * secs) as usize;
        let pitch = 30f64.to_radians();
        let (mut acc, mut gyro, mut mag) = (Vec::new(), Vec::new(), Vec::new());
        let dip = 63f64.to_radians();
        let field_enu = Vector3::new(0.0, 46.0 * dip.cos(), -46.0 * dip.sin());
        for i in 0..n {
            let t = i as f64 / fs;
            // Yaw about earth up: wander_deg·sin(2πt/20 s); rate its derivative.
            let w = std::f64::consts::TAU / 20.0;
            let yaw = wander_deg.to_radians() * (w * t).sin();
            let yaw_rate = wander_deg.to_radians() * w * (w * t).cos();
            let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch);
            acc.push(q.inverse_transform_vector(&Vector3::new(0.0, 0.0, 9.81)));
            mag.push(q.inverse_transform_vector(&field_enu));
            // Body rate of a yaw about earth up, in device axes.
            gyro.push(q.inverse_transform_vector(&Vector3::new(0.0, 0.0, yaw_rate)) + bias);
        }
        (acc, gyro, if with_mag { mag } else { Vec::new() })
    }

    #[test]
    fn a_still_phone_is_one_rest_stretch_and_footfalls_are_not() {
        let fs = 50.0;
        let (mut acc, _, _) = still_phone(fs, 20.0, Vector3::zeros(), 0.0, false);
        // Steps from 8 s to 12 s: ±2 m/s² along the vertical at 2 Hz.
        for (i, a) in acc.iter_mut().enumerate() {
            let t = i as f64 / fs;
            if (8.0..12.0).contains(&t) {
                *a *= 1.0 + 0.2 * (std::f64::consts::TAU * 2.0 * t).sin();
            }
        }
        let r = rest_intervals(fs, &acc, &RestSettings::default());
        assert_eq!(r.len(), 2, "{r:?}");
        assert!(r[0].start == 0 && (r[0].end as f64 / fs - 6.5).abs() < 0.2, "{r:?}");
        assert!((r[1].start as f64 / fs - 13.5).abs() < 0.2 && r[1].end == acc.len(), "{r:?}");
    }

    #[test]
    fn bias_is_found_and_hand_wander_is_not_taken_for_it() {
        let fs = 100.0;
        let bias = Vector3::new(-0.05, 0.03, 1f64.to_radians());
        // 8 s still with a 3° yaw wander (periods of tens of seconds): its net rotation over
        // the stretch (up to ~1.5°/s) is as large as the bias; the mean gyro would be off.
        let (acc, gyro, mag) = still_phone(fs, 8.0, bias, 3.0, true);
        let s = RestSettings::default();
        let r = 0..acc.len();
        let naive = mean(&gyro);
        assert!((naive - bias).norm() > 0.2f64.to_radians(), "the test's wander must matter: {naive:?}");
        let e = estimate_rest(fs, &acc, &gyro, Some(&mag), r.clone(), &s).unwrap();
        assert!((e.bias - bias).norm() < 0.005f64.to_radians(), "{:?} vs {bias:?}", e.bias);
        assert!(e.with_mag);
        // Without a magnetometer the tilt part is still exact; about gravity the wander stays.
        let g = estimate_rest(fs, &acc, &gyro, None, r, &s).unwrap();
        let up = acc[0].normalize();
        let horiz = |v: Vector3<f64>| v - up * v.dot(&up);
        assert!((horiz(g.bias) - horiz(bias)).norm() < 0.005f64.to_radians(), "{:?}", g.bias);
        assert!(g.weight < e.weight);
    }

    #[test]
    fn rest_bias_is_carried_to_the_walk() {
        let fs = 50.0;
        let bias = Vector3::new(0.0, 0.0, 0.5f64.to_radians());
        let (acc, gyro, mag) = still_phone(fs, 10.0, bias, 0.0, true);
        let (b, est) = rest_bias(fs, &acc, &gyro, Some(&mag), &RestSettings::default());
        assert_eq!(est.len(), 1);
        assert!((b[b.len() / 2] - bias).norm() < 1e-3f64.to_radians());
        // Nothing still: no estimate, zero bias.
        let moving: Vec<_> = (0..500).map(|i| Vector3::new(0.0, 0.0, 9.81 + 3.0 * (i as f64 * 0.25).sin())).collect();
        let (b, est) = rest_bias(fs, &moving, &vec![bias; 500], None, &RestSettings::default());
        assert!(est.is_empty() && b.iter().all(|v| v.norm() == 0.0));
    }
}
