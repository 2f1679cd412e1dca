//! Heading of the walk: the gyroscope's relative yaw, anchored to magnetic north by a
//! quality-weighted average of the compass over a wide window.
//!
//! Why: on the vendored MSFT logs the phone's own rotation-vector heading errs by a median
//! 11° per segment, and the error is mostly a per-walk offset (building steel near the
//! start biases any "initial heading"), while the gyroscope's *relative* heading agrees with
//! the truth to ~5°. Integrating the gyro about the earth vertical and estimating one slowly
//! varying offset to the compass from every clean magnetometer sample of the walk (clean:
//! field magnitude and dip close to the undisturbed field) keeps the gyro's shape and the
//! compass's absolute reference, and carries the heading through disturbed stretches.

use crate::align::ImuSeries;
use crate::attitude::AttitudeSeries;
use crate::dsp;
use crate::orientation::complementary_headings;
use crate::orientation::quat::{wrap_180, wrap_360};
use crate::session::Session;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Parameters of the heading estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadingParams {
    /// Time constant of the two-sided exponential window that averages the compass offset,
    /// seconds. Long enough to average out disturbance patches, short enough to follow the
    /// gyro's residual drift over an hour.
    pub offset_window_s: f64,
    /// Field magnitude deviation (µT) at which a compass sample's weight drops to e^-1/2.
    pub field_sigma_ut: f64,
    /// Dip-angle deviation (degrees) at which a sample's weight drops to e^-1/2.
    pub dip_sigma_deg: f64,
    /// System A: time constant of the complementary filter, seconds (α = τ / (τ + Δt)).
    pub system_a_tau_s: f64,
    /// Lever arm (s) of the prior that shrinks the offset's drift term to zero; 0 fits a
    /// local constant only.
    pub drift_prior_s: f64,
    /// Compass samples this far (degrees) from the first fit get no weight in a second fit
    /// (0: no second fit; on the IPIN logs it discards good compass data after turns).
    pub outlier_deg: f64,
    /// Compass residual (degrees) the gyro-scale fit assumes: the larger, the more turning it
    /// needs before it corrects the scale (0: no scale fit). 30° leaves the real logs'
    /// figures within 0.05 m (IPIN, MSFT) and removes a simulated 2 % scale error.
    #[serde(default = "default_scale_prior_deg")]
    pub scale_prior_deg: f64,
}

fn default_scale_prior_deg() -> f64 {
    30.0
}

impl Default for HeadingParams {
    fn default() -> Self {
        HeadingParams {
            offset_window_s: 60.0,
            field_sigma_ut: 4.0,
            dip_sigma_deg: 5.0,
            system_a_tau_s: 5.0,
            drift_prior_s: 20.0,
            outlier_deg: 0.0,
            scale_prior_deg: default_scale_prior_deg(),
        }
    }
}

/// The undisturbed field the compass is judged against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceField {
    pub magnitude_ut: f64,
    /// Inclination, degrees, positive downwards (northern hemisphere).
    pub dip_deg: f64,
}

/// Relative compass heading (degrees clockwise, starting at 0) from integrating the gyro's
/// rate about the earth vertical. `up` is the earth's up direction in device axes (unit).
/// Not wrapped: it is continuous.
pub fn relative_yaw(fs: f64, gyro: &[Vector3<f64>], up: &[Vector3<f64>]) -> Vec<f64> {
    let dt = 1.0 / fs;
    let mut h = 0.0;
    gyro.iter()
        .zip(up)
        .map(|(w, u)| {
            let out = h;
            // Gyro positive is counter-clockwise about `up`; compass headings grow clockwise.
            h -= w.dot(u).to_degrees() * dt;
            out
        })
        .collect()
}

/// A tilt-compensated compass reading: azimuth of device +Y (degrees clockwise from magnetic
/// north), field magnitude and dip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassSample {
    pub azimuth_deg: f64,
    pub magnitude_ut: f64,
    pub dip_deg: f64,
}

/// Compass from the magnetometer and the up direction (Android getRotationMatrix: east =
/// m × up, north = up × east). `None` when the field is parallel to up or zero.
pub fn compass(mag: &Vector3<f64>, up: &Vector3<f64>) -> Option<CompassSample> {
    let east = mag.cross(up);
    let en = east.norm();
    let mn = mag.norm();
    if en < 1e-9 || mn < 1e-9 {
        return None;
    }
    let east = east / en;
    let north = up.cross(&east);
    Some(CompassSample {
        azimuth_deg: wrap_360(east.y.atan2(north.y).to_degrees()),
        magnitude_ut: mn,
        dip_deg: (-mag.dot(up) / mn).clamp(-1.0, 1.0).asin().to_degrees(),
    })
}

/// The median field magnitude and dip of a session: the undisturbed field when no model
/// value is known (most of a walk is away from steel).
pub fn median_field(samples: &[CompassSample]) -> Option<ReferenceField> {
    let med = |mut v: Vec<f64>| {
        if v.is_empty() {
            return None;
        }
        let m = v.len() / 2;
        v.select_nth_unstable_by(m, f64::total_cmp);
        Some(v[m])
    };
    Some(ReferenceField { magnitude_ut: med(samples.iter().map(|s| s.magnitude_ut).collect())?, dip_deg: med(samples.iter().map(|s| s.dip_deg).collect())? })
}

/// Weight of a compass sample: near 1 in the undisturbed field, near 0 in a disturbance.
pub fn compass_weight(s: &CompassSample, r: &ReferenceField, p: &HeadingParams) -> f64 {
    let dm = (s.magnitude_ut - r.magnitude_ut) / p.field_sigma_ut;
    let dd = (s.dip_deg - r.dip_deg) / p.dip_sigma_deg;
    (-0.5 * (dm * dm + dd * dd)).exp()
}

/// The offset compass − gyro yaw (degrees) at every sample: a weighted local-linear fit
/// over a two-sided exponential window of time constant `window_s`, so a slowly drifting
/// gyro bias (a hand-held phone is never still long enough to learn it) is followed, not
/// lagged. The slope is shrunk towards zero by a prior on the drift (`drift_prior_s`) so a
/// short walk does not fit noise; one Tukey reweighting pass drops compass samples that
/// disagree with the fit by tens of degrees (disturbances the field gates missed), when
/// `p.outlier_deg` asks for it. `causal`: the window's past half only (live sessions).
pub fn compass_offset(fs: f64, rel: &[f64], compass: &[Option<CompassSample>], weights: &[f64], p: &HeadingParams, causal: bool) -> Vec<f64> {
    let n = rel.len();
    let raw: Vec<Option<f64>> = (0..n)
        .map(|i| match compass[i] {
            Some(c) if weights[i] > 0.0 && c.azimuth_deg.is_finite() => Some(c.azimuth_deg - rel[i]),
            _ => None,
        })
        .collect();
    let (gc, gs) = raw.iter().zip(weights).fold((0.0, 0.0), |a, (d, w)| match d {
        Some(d) => (a.0 + w * d.to_radians().cos(), a.1 + w * d.to_radians().sin()),
        None => a,
    });
    if gc == 0.0 && gs == 0.0 {
        return vec![0.0; n];
    }
    let global = gs.atan2(gc).to_degrees();
    let mut w: Vec<f64> = raw.iter().zip(weights).map(|(d, w)| if d.is_some() { *w } else { 0.0 }).collect();
    // A local circular mean first, so the linear fit below only sees small residuals and
    // never straddles the ±180° wrap.
    let base = local_circular_mean(fs, &raw, &w, p.offset_window_s, causal, global);
    let y: Vec<f64> = raw.iter().zip(&base).map(|(d, b)| d.map_or(0.0, |d| wrap_180(d - b))).collect();
    let mut fit = local_linear(fs, &y, &w, p, causal);
    if p.outlier_deg > 0.0 {
        for i in 0..n {
            if w[i] > 0.0 {
                let u = (wrap_180(y[i] - fit[i]) / p.outlier_deg).min(1.0);
                w[i] *= (1.0 - u * u).powi(2);
            }
        }
        if w.iter().any(|w| *w > 0.0) {
            fit = local_linear(fs, &y, &w, p, causal);
        }
    }
    base.iter().zip(fit).map(|(b, f)| b + f).collect()
}

/// Relative correction κ of the gyro's scale about up (true ≈ (1 + κ)·rel) from how the
/// compass offset moves with the gyro's own turning inside the offset window: a gyro that
/// reads 2 % too much turn makes the offset fall by 2 % of every turn, which the window's
/// local fit only follows with a lag (1.4–2.7 % end error on the simulated FEL course with
/// a 2 % scale error, 0.2–1.3 % with κ). A ridge prior keeps κ near zero unless the turning
/// says otherwise: compass errors that depend on the heading (residual hard iron, tilt) look
/// like a scale error too, so the prior assumes compass residuals of `p.scale_prior_deg`,
/// correlated over 2 s, against a 2 % prior on the scale. 0 turns the fit off.
pub fn gyro_scale_correction(fs: f64, rel: &[f64], compass: &[Option<CompassSample>], weights: &[f64], p: &HeadingParams) -> f64 {
    if p.scale_prior_deg <= 0.0 {
        return 0.0;
    }
    let n = rel.len();
    let raw: Vec<Option<f64>> = (0..n)
        .map(|i| match compass[i] {
            Some(c) if weights[i] > 0.0 && c.azimuth_deg.is_finite() => Some(c.azimuth_deg - rel[i]),
            _ => None,
        })
        .collect();
    let w: Vec<f64> = raw.iter().zip(weights).map(|(d, w)| if d.is_some() { *w } else { 0.0 }).collect();
    let base = local_circular_mean(fs, &raw, &w, p.offset_window_s, false, 0.0);
    // A gyro of scale s turns the offset (compass − gyro) by 1/s − 1 per degree it reads:
    // that slope, of the offset's deviation from its local mean against the gyro heading's
    // deviation from its own, is κ, and (1 + κ)·rel is the true turn.
    let sums = window_sums(n, fs, p.offset_window_s, false, |i| [w[i], w[i] * rel[i]]);
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for i in 0..n {
        let Some(d) = raw[i] else { continue };
        if sums[i][0] <= 0.0 {
            continue;
        }
        let x = rel[i] - sums[i][1] / sums[i][0];
        let y = wrap_180(d - base[i]);
        sxy += w[i] * x * y;
        sxx += w[i] * x * x;
    }
    let lambda = (p.scale_prior_deg / SCALE_PRIOR).powi(2) * fs * SCALE_CORRELATION_S;
    (sxy / (sxx + lambda)).clamp(-MAX_SCALE_CORRECTION, MAX_SCALE_CORRECTION)
}

/// Prior standard deviation of the gyro's scale error (fraction).
const SCALE_PRIOR: f64 = 0.02;
/// Time over which compass residuals are taken to be correlated, s.
const SCALE_CORRELATION_S: f64 = 2.0;
/// Largest scale correction applied (fraction).
const MAX_SCALE_CORRECTION: f64 = 0.05;

/// Weighted circular mean of `d` (degrees) under the two-sided exponential window; `global`
/// where no sample is near.
fn local_circular_mean(fs: f64, d: &[Option<f64>], w: &[f64], window_s: f64, causal: bool, global: f64) -> Vec<f64> {
    let sums = window_sums(d.len(), fs, window_s, causal, |i| match d[i] {
        Some(a) if w[i] > 0.0 => [w[i] * a.to_radians().cos(), w[i] * a.to_radians().sin()],
        _ => [0.0, 0.0],
    });
    let total: f64 = w.iter().sum::<f64>().max(1e-12);
    sums.iter().map(|&[c, s]| if (c * c + s * s).sqrt() < 1e-6 * total.max(1.0) { global } else { s.atan2(c).to_degrees() }).collect()
}

/// Sums of `term(j)` over every sample j, weighted e^(−|i − j| / (τ·fs)), at every sample i
/// (`causal`: j ≤ i only). O(n): one forward and one backward recursion.
fn window_sums<const N: usize>(n: usize, fs: f64, window_s: f64, causal: bool, term: impl Fn(usize) -> [f64; N]) -> Vec<[f64; N]> {
    let k = (-1.0 / (window_s.max(1e-3) * fs)).exp();
    let mut sums = vec![[0.0; N]; n];
    let mut acc = [0.0; N];
    for (i, sum) in sums.iter_mut().enumerate() {
        let t = term(i);
        for j in 0..N {
            acc[j] = acc[j] * k + t[j];
        }
        *sum = acc;
    }
    if !causal {
        let mut acc = [0.0; N];
        for i in (0..n).rev() {
            for j in 0..N {
                sums[i][j] += acc[j]; // strictly after i, so sample i is counted once
            }
            let t = term(i);
            for j in 0..N {
                acc[j] = acc[j] * k + t[j];
            }
        }
    }
    sums
}

/// Weighted local-linear regression of `y` on time with exponential weights e^(−|Δt|/τ),
/// evaluated at every sample (O(n): forward and backward recursive sums).
fn local_linear(fs: f64, y: &[f64], w: &[f64], p: &HeadingParams, causal: bool) -> Vec<f64> {
    // Sums of w, w·x, w·x², w·y, w·x·y with x the time in seconds.
    let sums = window_sums(y.len(), fs, p.offset_window_s, causal, |i| {
        let x = i as f64 / fs;
        [w[i], w[i] * x, w[i] * x * x, w[i] * y[i], w[i] * x * y[i]]
    });
    let total: f64 = w.iter().sum::<f64>().max(1e-12);
    let mut last = 0.0;
    sums.iter()
        .enumerate()
        .map(|(i, s)| {
            let [s0, s1, s2, sy, sxy] = *s;
            if s0 < 1e-6 * total.max(1.0) {
                return last; // no compass nearby: carry the last offset
            }
            let xm = s1 / s0;
            let ym = sy / s0;
            let sxx = (s2 - s0 * xm * xm).max(0.0);
            let sxy_c = sxy - s0 * xm * ym;
            let b = if p.drift_prior_s > 0.0 { sxy_c / (sxx + s0 * p.drift_prior_s * p.drift_prior_s) } else { 0.0 };
            last = ym + b * (i as f64 / fs - xm);
            last
        })
        .collect()
}

/// Compass readings on the IMU grid: the magnetometer tilt-compensated with `up`.
fn magnetometer_compass(imu: &ImuSeries, up: &[Vector3<f64>]) -> Vec<Option<CompassSample>> {
    imu.mag.iter().zip(up).map(|(m, u)| compass(m, u)).collect()
}

/// The phone's own orientation azimuth resampled on the IMU grid (nearest earlier sample).
fn orientation_compass(imu: &ImuSeries, session: &Session) -> Vec<Option<f64>> {
    let o = &session.orientation;
    if o.is_empty() {
        return Vec::new();
    }
    let mut j = 0;
    imu.t
        .iter()
        .map(|&t| {
            while j + 1 < o.len() && o[j + 1].t <= t {
                j += 1;
            }
            // Before the first reading, or a gap over a second: no compass.
            let s = &o[j];
            ((s.t <= t || j == 0) && (t - s.t).abs() <= 1.0).then_some(s.azimuth_deg)
        })
        .collect()
}

/// System B (Krok) walking heading at every IMU sample, degrees clockwise from magnetic
/// north: the debiased gyro's yaw about up, plus the weighted compass offset. With no
/// magnetometer the phone's orientation azimuth is the compass; with neither, the heading is
/// relative to the start. Also says which compass it used and how much of it.
pub fn walking_heading(imu: &ImuSeries, att: &AttitudeSeries, session: &Session, p: &HeadingParams) -> (Vec<f64>, String) {
    let gyro = if att.gyro.len() == imu.t.len() { &att.gyro } else { &Vec::new() };
    if gyro.is_empty() {
        return (system_a_heading(imu, att, session, p), "no gyroscope: compass complementary filter".into());
    }
    let rel = relative_yaw(imu.fs, gyro, &att.up);
    let mag_comp = (imu.mag.len() == imu.t.len()).then(|| magnetometer_compass(imu, &att.up));
    let reference = mag_comp.as_ref().and_then(|c| median_field(&c.iter().flatten().copied().collect::<Vec<_>>()));
    // The earth's field is 22–67 µT everywhere: a median outside that (a stuck, unscaled or
    // hard-iron-swamped magnetometer) is no compass.
    let plausible = reference.is_some_and(|r| (EARTH_FIELD_UT.0..=EARTH_FIELD_UT.1).contains(&r.magnitude_ut));
    let mut rejected = String::new();
    if let (Some(r), false) = (reference, plausible) {
        rejected = format!("magnetometer ignored (median field {:.0} µT is not the earth's); ", r.magnitude_ut);
    }
    let (comp, weights, what): (Vec<Option<CompassSample>>, Vec<f64>, &str) = if let (Some(comp), Some(r), true) = (mag_comp, reference, plausible) {
        let w = comp.iter().map(|c| c.map_or(0.0, |c| compass_weight(&c, &r, p))).collect();
        (comp, w, "magnetometer")
    } else {
        let oc = orientation_compass(imu, session);
        let comp: Vec<_> = (0..imu.t.len())
            .map(|i| oc.get(i).copied().flatten().map(|az| CompassSample { azimuth_deg: az, magnitude_ut: f64::NAN, dip_deg: f64::NAN }))
            .collect();
        let w = comp.iter().map(|c| if c.is_some() { 1.0 } else { 0.0 }).collect();
        (comp, w, "orientation sensor")
    };
    if weights.iter().all(|w| *w <= 0.0) {
        return (rel.into_iter().map(wrap_360).collect(), format!("{rejected}gyro about up, relative to the start (no compass)"));
    }
    let kappa = gyro_scale_correction(imu.fs, &rel, &comp, &weights, p);
    let rel: Vec<f64> = rel.iter().map(|r| r * (1.0 + kappa)).collect();
    let off = compass_offset(imu.fs, &rel, &comp, &weights, p, false);
    let share = weights.iter().sum::<f64>() / weights.len().max(1) as f64 * 100.0;
    let note = format!(
        "{rejected}gyro about up (scale {:+.1} % from the compass) + {what} compass offset (±{:.0} s window; samples weigh {share:.0} % on average by field steadiness)",
        kappa * 100.0,
        p.offset_window_s
    );
    (rel.iter().zip(&off).map(|(r, o)| wrap_360(r + o)).collect(), note)
}

/// System A heading (thesis eq. 33): the complementary filter of the gyro's rate about up
/// and the compass, smoothed by the thesis's 50th-order least-squares FIR. The compass is the
/// phone's orientation sensor where the log has one, else the tilt-compensated magnetometer.
pub fn system_a_heading(imu: &ImuSeries, att: &AttitudeSeries, session: &Session, p: &HeadingParams) -> Vec<f64> {
    let n = imu.t.len();
    let oc = orientation_compass(imu, session);
    let mut comp: Vec<f64> = if oc.iter().any(Option::is_some) {
        oc.iter().map(|c| c.unwrap_or(f64::NAN)).collect()
    } else if imu.mag.len() == n {
        magnetometer_compass(imu, &att.up).iter().map(|c| c.map_or(f64::NAN, |c| c.azimuth_deg)).collect()
    } else {
        vec![f64::NAN; n]
    };
    // Low-pass the compass as a unit vector (no wrap to get wrong); gaps keep their NaN.
    // The thesis smoothed with a 50th-order FIR at its compass rate; at a 100 Hz grid a
    // 51-tap FIR cannot hold a 0.5 Hz pass band (its DC gain drifts from 1), so this is a
    // zero-phase Butterworth instead.
    if comp.iter().all(|c| c.is_finite())
        && let Ok(sos) = dsp::butter_lowpass(2, COMPASS_CUTOFF_HZ, imu.fs)
    {
        let sin: Vec<f64> = comp.iter().map(|c| c.to_radians().sin()).collect();
        let cos: Vec<f64> = comp.iter().map(|c| c.to_radians().cos()).collect();
        if let (Ok(s), Ok(c)) = (dsp::sosfiltfilt(&sos, &sin), dsp::sosfiltfilt(&sos, &cos)) {
            comp = s.iter().zip(&c).map(|(s, c)| wrap_360(s.atan2(*c).to_degrees())).collect();
        }
    }
    let dt = 1.0 / imu.fs;
    let gyro = if att.gyro.len() == n { att.gyro.clone() } else { vec![Vector3::zeros(); n] };
    let rate: Vec<f64> = gyro.iter().zip(&att.up).map(|(g, u)| g.dot(u)).collect();
    let alpha = p.system_a_tau_s / (p.system_a_tau_s + dt);
    complementary_headings(alpha, 5.0, &rate, &comp, &vec![dt; n]).unwrap_or_else(|| relative_yaw(imu.fs, &gyro, &att.up).into_iter().map(wrap_360).collect())
}

/// Range of the earth's total field, µT (WMM: ~22 µT over South America to ~67 µT near the
/// south magnetic pole), widened by a third for calibration offsets.
const EARTH_FIELD_UT: (f64, f64) = (15.0, 90.0);

/// Pass and stop edges of System A's compass smoother, Hz: walking heading changes are slower
/// than the ~2 Hz sway of a hand-held phone.
pub(crate) const COMPASS_CUTOFF_HZ: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;

    /// Field of 46 µT, dip 63°, pointing magnetic north, as device axes see it when the
    /// device lies flat with +Y at compass azimuth `az`.
    fn field_flat(az: f64, mag: f64, dip: f64) -> Vector3<f64> {
        let (a, d) = (az.to_radians(), dip.to_radians());
        // Earth frame: north component mag·cos(dip), down mag·sin(dip).
        let n = mag * d.cos();
        // Device Y points at azimuth a: device components of north: y = cos a, x = -sin a.
        Vector3::new(-n * a.sin(), n * a.cos(), -mag * d.sin())
    }

    #[test]
    fn flat_compass_reads_azimuth_magnitude_and_dip() {
        let up = Vector3::z();
        for az in [0.0, 40.0, 90.0, 220.0, 359.0] {
            let c = compass(&field_flat(az, 46.0, 63.0), &up).unwrap();
            assert!(wrap_180(c.azimuth_deg - az).abs() < 1e-9, "{az} -> {}", c.azimuth_deg);
            assert!((c.magnitude_ut - 46.0).abs() < 1e-9);
            assert!((c.dip_deg - 63.0).abs() < 1e-9);
        }
        assert!(compass(&Vector3::zeros(), &up).is_none());
    }

    #[test]
    fn gyro_about_up_integrates_to_clockwise_heading() {
        // Turning clockwise (negative rate about up) at 10°/s for 9 s: +90°.
        let fs = 100.0;
        let n = 901;
        let gyro = vec![Vector3::new(0.0, 0.0, -10f64.to_radians()); n];
        let up = vec![Vector3::z(); n];
        let h = relative_yaw(fs, &gyro, &up);
        assert!((h[n - 1] - 90.0).abs() < 1e-9);
    }

    #[test]
    fn offset_follows_a_drifting_gyro() {
        // True heading 40°; the gyro's yaw drifts at 20 °/min (a 6 mrad/s bias left in):
        // the local-linear offset tracks it, a local constant lags by ~τ·rate = 20°.
        let fs = 50.0;
        let n = (fs * 300.0) as usize;
        let rate = 20.0 / 60.0;
        let rel: Vec<f64> = (0..n).map(|i| rate * i as f64 / fs).collect();
        let comp: Vec<_> = (0..n).map(|_| compass(&field_flat(40.0, 46.0, 63.0), &Vector3::z())).collect();
        let w = vec![1.0; n];
        let p = HeadingParams::default();
        let off = compass_offset(fs, &rel, &comp, &w, &p, false);
        for i in [n / 4, n / 2, 3 * n / 4] {
            let heading = rel[i] + off[i];
            assert!(wrap_180(heading - 40.0).abs() < 1.0, "at {} s: {heading}", i as f64 / fs);
        }
        // The two ends see only one side of the window: still within a few degrees.
        assert!(wrap_180(rel[0] + off[0] - 40.0).abs() < 5.0);
        assert!(wrap_180(rel[n - 1] + off[n - 1] - 40.0).abs() < 5.0);
    }

    #[test]
    fn scale_fit_recovers_a_gyro_that_overreads_turns() {
        // A walk turning back and forth by 180° every 20 s, true heading 40° + turn; the gyro
        // reads 2 % too much turn. κ = 1/1.02 − 1 = −1.96 %; with no turning, no correction.
        let fs = 50.0;
        let n = (fs * 300.0) as usize;
        let truth: Vec<f64> = (0..n).map(|i| if ((i as f64 / fs / 20.0) as usize).is_multiple_of(2) { 0.0 } else { 180.0 }).collect();
        let rel: Vec<f64> = truth.iter().map(|h| h * 1.02).collect();
        let comp: Vec<_> = truth.iter().map(|h| compass(&field_flat(40.0 + h, 46.0, 63.0), &Vector3::z())).collect();
        let w = vec![1.0; n];
        // A weak prior (compass residuals of 1°): the slope itself.
        let k = gyro_scale_correction(fs, &rel, &comp, &w, &HeadingParams { scale_prior_deg: 1.0, ..HeadingParams::default() });
        assert!((k - (1.0 / 1.02 - 1.0)).abs() < 0.001, "{k}");
        // The default prior (30°) shrinks it: seven 180° turns are weak evidence against
        // heading-dependent compass errors (a staircase's 1000° of turning is not).
        let p = HeadingParams::default();
        let shrunk = gyro_scale_correction(fs, &rel, &comp, &w, &p);
        assert!(shrunk < 0.0 && shrunk > k, "{shrunk} vs {k}");
        let still = vec![0.0; n];
        let comp0: Vec<_> = (0..n).map(|_| compass(&field_flat(40.0, 46.0, 63.0), &Vector3::z())).collect();
        assert_eq!(gyro_scale_correction(fs, &still, &comp0, &w, &p), 0.0);
        assert_eq!(gyro_scale_correction(fs, &rel, &comp, &w, &HeadingParams { scale_prior_deg: 0.0, ..p }), 0.0);
    }

    #[test]
    fn a_field_that_is_not_the_earths_is_no_compass() {
        // A flat phone turning at 10 °/s, its magnetometer stuck at 300 µT (hard iron): the
        // heading is the gyro's alone, and the note says why.
        let fs = 50.0;
        let n = 500;
        let imu = ImuSeries {
            fs,
            t: (0..n).map(|i| i as f64 / fs).collect(),
            acc: vec![Vector3::new(0.0, 0.0, 9.81); n],
            gyro: vec![Vector3::new(0.0, 0.0, -10f64.to_radians()); n],
            mag: vec![Vector3::new(0.0, 20.0, -300.0); n],
        };
        let att = AttitudeSeries { up: vec![Vector3::z(); n], gyro: imu.gyro.clone(), ..AttitudeSeries::default() };
        let (h, note) = walking_heading(&imu, &att, &Session::default(), &HeadingParams::default());
        assert!(note.contains("magnetometer ignored") && note.contains("no compass"), "{note}");
        assert!((h[n - 1] - 99.8).abs() < 1e-6, "{}", h[n - 1]);
        // The same field at 46 µT is a compass.
        let imu = ImuSeries { mag: vec![field_flat(40.0, 46.0, 63.0); n], ..imu };
        let (_, note) = walking_heading(&imu, &att, &Session::default(), &HeadingParams::default());
        assert!(note.contains("magnetometer compass offset") && !note.contains("ignored"), "{note}");
    }

    #[test]
    fn disturbed_patch_does_not_pull_the_offset() {
        // True heading 40°, gyro says 0° (offset +40). A 20 s patch in a 60 s walk reads
        // 80° with a 70 µT field: weighted out.
        let fs = 50.0;
        let n = 3000;
        let r = ReferenceField { magnitude_ut: 46.0, dip_deg: 63.0 };
        let p = HeadingParams::default();
        let rel = vec![0.0; n];
        let comp: Vec<_> = (0..n)
            .map(|i| {
                let patch = (1000..2000).contains(&i);
                let m = if patch { field_flat(80.0, 70.0, 50.0) } else { field_flat(40.0, 46.0, 63.0) };
                compass(&m, &Vector3::z())
            })
            .collect();
        let w: Vec<_> = comp.iter().map(|c| c.map_or(0.0, |c| compass_weight(&c, &r, &p))).collect();
        let off = compass_offset(fs, &rel, &comp, &w, &p, false);
        for &o in [&off[0], &off[1500], &off[n - 1]] {
            assert!(wrap_180(o - 40.0).abs() < 0.5, "{o}");
        }
        // Without weights the patch drags the middle towards 80°.
        let naive = compass_offset(fs, &rel, &comp, &vec![1.0; n], &p, false);
        assert!(wrap_180(naive[1500] - 40.0) > 5.0);
    }
}
