//! Attitude over a whole session: which way is up in device axes at every sample, from the
//! thesis's Madgwick filter, Krok's Fusion-style AHRS, or a plain low-pass of gravity; and
//! the gyro the heading integrates, with the bias its rest stretches revealed removed.

use crate::align::ImuSeries;
use crate::dsp::{self, FilterError};
use crate::orientation::rest::{RestEstimate, RestSettings, rest_bias};
use crate::orientation::{Ahrs, AhrsSettings, Attitude, GyroBias, GyroBiasSettings, Madgwick, MadgwickSettings};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Where the attitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeMode {
    /// Chosen per log from what it carries: no gyro → `LowPass`; a gyro → the AHRS on the
    /// gyro with the bias of every rest stretch removed ([`crate::orientation::rest`]: the
    /// hand's wander measured by gravity and the field, when the field is the earth's, and
    /// taken out), or on the raw gyro when the log has no stretch of rest; the AHRS's up is
    /// then levelled by the accelerometer's mean direction in its own earth frame.
    /// [`AttitudeSeries::source`] says which and why (with the heading's own choices, the
    /// pipeline's `heading_source`).
    #[default]
    Auto,
    /// A Fusion-style AHRS with acceleration rejection on the raw gyro. The bias about the
    /// vertical is left to the heading's compass-drift term.
    Ahrs,
    /// As `Ahrs`, with the gyro bias learnt whenever the phone rests (x-io Fusion's
    /// stationary estimator): for phones laid down or mounted.
    AhrsRestBias,
    /// The thesis's Madgwick MARG filter with its decaying gain.
    Madgwick,
    /// Gravity as the 0.5 Hz low-passed accelerometer (no gyro needed).
    LowPass,
}

impl std::str::FromStr for AttitudeMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "ahrs" => Ok(Self::Ahrs),
            "ahrs-rest-bias" => Ok(Self::AhrsRestBias),
            "madgwick" => Ok(Self::Madgwick),
            "lowpass" | "low-pass" => Ok(Self::LowPass),
            _ => Err(format!("unknown attitude `{s}` (expected auto, ahrs, ahrs-rest-bias, madgwick or lowpass)")),
        }
    }
}

/// Per-sample attitude products.
#[derive(Debug, Clone, Default)]
pub struct AttitudeSeries {
    /// Earth up in device axes (unit).
    pub up: Vec<Vector3<f64>>,
    /// Device → ENU rotation; empty for [`AttitudeMode::LowPass`].
    pub quat: Vec<Attitude>,
    /// The gyro the heading integrates: rest bias removed in `Auto` and `AhrsRestBias` modes
    /// (empty without a gyro).
    pub gyro: Vec<Vector3<f64>>,
    /// The mode that ran (`Auto` resolved).
    pub mode: AttitudeMode,
    /// The rest stretches and the biases they measured (`Auto` only).
    pub rest: Vec<RestEstimate>,
    /// What made the attitude, for the pipeline's diagnostics.
    pub source: String,
}

/// Cut-off of the gravity low-pass, Hz: below the ~2 Hz step rate, above slow hand motion.
const GRAVITY_CUTOFF_HZ: f64 = 0.5;

fn low_pass_up(imu: &ImuSeries) -> Result<Vec<Vector3<f64>>, FilterError> {
    let sos = dsp::butter_lowpass(2, GRAVITY_CUTOFF_HZ, imu.fs)?;
    let axis = |k: usize| -> Result<Vec<f64>, FilterError> {
        let x: Vec<f64> = imu.acc.iter().map(|a| a[k]).collect();
        dsp::sosfiltfilt(&sos, &x)
    };
    let (x, y, z) = (axis(0)?, axis(1)?, axis(2)?);
    Ok(x.iter()
        .zip(&y)
        .zip(&z)
        .map(|((&x, &y), &z)| {
            let v = Vector3::new(x, y, z);
            let n = v.norm();
            if n > 1e-9 { v / n } else { Vector3::z() }
        })
        .collect())
}

/// Cut-off of the earth-frame gravity smoother, Hz: a few strides, so that footfalls average out.
const LEVELLING_CUTOFF_HZ: f64 = 0.2;

/// "Up" of the AHRS corrected by the accelerometer's mean direction in the AHRS's own earth
/// frame. Why: Fusion's acceleration rejection drops the samples far from the prediction, and
/// footfalls are not symmetric, so while walking its up settles a few degrees off (2–3° of
/// pitch on the simulated walk), which tilts the compass by up to twice that (dip 63°). In
/// the earth frame the phone's own rotation is gone and the walking accelerations average to
/// zero over a few strides: the zero-phase low-passed specific force is gravity as the
/// filter's frame sees it, and its tilt from vertical is the filter's tilt error.
fn levelled_up(imu: &ImuSeries, quat: &[Attitude]) -> Result<Vec<Vector3<f64>>, FilterError> {
    let sos = dsp::butter_lowpass(2, LEVELLING_CUTOFF_HZ, imu.fs)?;
    let enu: Vec<Vector3<f64>> = quat.iter().zip(&imu.acc).map(|(q, a)| q * a).collect();
    let axis = |k: usize| dsp::sosfiltfilt(&sos, &enu.iter().map(|v| v[k]).collect::<Vec<_>>());
    let (x, y, z) = (axis(0)?, axis(1)?, axis(2)?);
    Ok(quat
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let g = Vector3::new(x[i], y[i], z[i]);
            match g.try_normalize(1e-6) {
                Some(g) if g.z > 0.5 => q.inverse_transform_vector(&g),
                _ => up_of(q),
            }
        })
        .collect())
}

fn up_of(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.inverse_transform_vector(&Vector3::z())
}

/// Remove the gyro bias estimated whenever the phone rests.
fn debiased_gyro(imu: &ImuSeries) -> Vec<Vector3<f64>> {
    let dt = 1.0 / imu.fs;
    let mut bias = GyroBias::new(GyroBiasSettings::default());
    imu.gyro.iter().map(|g| bias.update(g, dt)).collect()
}

/// The gyro with the bias of its rest stretches removed, the stretches, and a summary.
fn rest_debiased_gyro(imu: &ImuSeries, s: &RestSettings) -> (Vec<Vector3<f64>>, Vec<RestEstimate>, String) {
    // The field is a reference only if it is the earth's (see `heading`): a stuck or
    // unscaled magnetometer would pass a turn at rest off as no rotation.
    let mut norms: Vec<f64> = imu.mag.iter().map(|m| m.norm()).collect();
    let plausible = !norms.is_empty() && {
        let mid = norms.len() / 2;
        (15.0..=90.0).contains(norms.select_nth_unstable_by(mid, f64::total_cmp).1)
    };
    let mag = (imu.mag.len() == imu.t.len() && plausible).then_some(&imu.mag[..]);
    let (bias, est) = rest_bias(imu.fs, &imu.acc, &imu.gyro, mag, s);
    let gyro = imu.gyro.iter().zip(&bias).map(|(g, b)| g - b).collect();
    let still_s: f64 = est.iter().map(|e| e.range.len() as f64 / imu.fs).sum();
    let summary = if est.is_empty() {
        "no rest stretch: raw gyro".to_string()
    } else {
        let w: f64 = est.iter().map(|e| e.weight).sum();
        let mean = est.iter().map(|e| e.bias * e.weight).sum::<Vector3<f64>>() / w;
        let by = if est.iter().any(|e| e.with_mag) { "gravity + field" } else { "gravity only" };
        format!("gyro bias {:.2} °/s from {} rest stretches ({still_s:.0} s; wander measured by {by})", mean.norm().to_degrees(), est.len())
    };
    (gyro, est, summary)
}

/// Estimate the attitude of every sample of `imu` (default rest settings).
pub fn estimate(imu: &ImuSeries, mode: AttitudeMode) -> Result<AttitudeSeries, FilterError> {
    estimate_with(imu, mode, &RestSettings::default())
}

/// Estimate the attitude of every sample of `imu`.
pub fn estimate_with(imu: &ImuSeries, mode: AttitudeMode, rest: &RestSettings) -> Result<AttitudeSeries, FilterError> {
    let have_gyro = imu.gyro.len() == imu.t.len() && !imu.gyro.is_empty();
    let asked = mode;
    let mode = match (have_gyro, mode) {
        (false, _) => AttitudeMode::LowPass,
        (true, AttitudeMode::Auto) => AttitudeMode::Ahrs,
        (true, m) => m,
    };
    let (gyro, rest_est, bias_note) = match (have_gyro, asked, mode) {
        (false, _, _) => (Vec::new(), Vec::new(), "no gyroscope".to_string()),
        (true, AttitudeMode::Auto, _) => rest_debiased_gyro(imu, rest),
        (true, _, AttitudeMode::AhrsRestBias) => (debiased_gyro(imu), Vec::new(), "Fusion's at-rest bias estimator".to_string()),
        (true, _, _) => (imu.gyro.clone(), Vec::new(), "raw gyro".to_string()),
    };
    let have_mag = imu.mag.len() == imu.t.len();
    let dt = 1.0 / imu.fs;
    let quat: Vec<Attitude> = match mode {
        AttitudeMode::LowPass => Vec::new(),
        AttitudeMode::Madgwick => {
            let mut f = Madgwick::new(MadgwickSettings::default());
            (0..imu.t.len())
                .map(|i| {
                    // The thesis's filter gets the raw gyro: bias handling is Krok's addition.
                    if have_mag {
                        f.update(&imu.gyro[i], &imu.acc[i], &imu.mag[i], dt);
                    } else {
                        f.update_imu(&imu.gyro[i], &imu.acc[i], dt);
                    }
                    f.attitude()
                })
                .collect()
        }
        AttitudeMode::Auto | AttitudeMode::Ahrs | AttitudeMode::AhrsRestBias => {
            // Heading comes from `heading::walking_heading`; the AHRS only has to get "up"
            // right, so it runs without the magnetometer (a disturbed field cannot tilt it).
            let mut f = Ahrs::new(AhrsSettings::default());
            gyro.iter()
                .zip(&imu.acc)
                .map(|(g, a)| {
                    f.update_no_mag(g, a, dt);
                    f.attitude()
                })
                .collect()
        }
    };
    let up = if quat.is_empty() {
        low_pass_up(imu)?
    } else if asked == AttitudeMode::Auto {
        levelled_up(imu, &quat)?
    } else {
        quat.iter().map(up_of).collect()
    };
    let name = match mode {
        AttitudeMode::LowPass => "gravity low-pass",
        AttitudeMode::Madgwick => "Madgwick MARG",
        _ => "AHRS (no magnetometer)",
    };
    let source = if asked == AttitudeMode::Auto { format!("auto: {name}, {bias_note}") } else { format!("{name}, {bias_note}") };
    Ok(AttitudeSeries { up, quat, gyro, mode, rest: rest_est, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted_still(fs: f64, secs: f64, tilt_deg: f64) -> ImuSeries {
        // Phone pitched up by `tilt` about device X: gravity reaction has +Y and +Z parts.
        let th = tilt_deg.to_radians();
        let n = (fs * secs) as usize;
        ImuSeries {
            fs,
            t: (0..n).map(|i| i as f64 / fs).collect(),
            acc: vec![Vector3::new(0.0, 9.81 * th.sin(), 9.81 * th.cos()); n],
            gyro: vec![Vector3::new(0.004, -0.003, 0.002); n],
            mag: Vec::new(),
        }
    }

    #[test]
    fn every_mode_finds_up_on_a_tilted_still_phone() {
        let imu = tilted_still(50.0, 20.0, 30.0);
        let truth = Vector3::new(0.0, 30f64.to_radians().sin(), 30f64.to_radians().cos());
        for mode in [AttitudeMode::Auto, AttitudeMode::Ahrs, AttitudeMode::AhrsRestBias, AttitudeMode::Madgwick, AttitudeMode::LowPass] {
            let a = estimate(&imu, mode).unwrap();
            let last = a.up[a.up.len() - 1];
            assert!(last.angle(&truth).to_degrees() < 1.0, "{mode:?}: {last:?}");
        }
    }

    #[test]
    fn auto_debiases_the_gyro_at_rest_and_says_so() {
        let imu = tilted_still(50.0, 20.0, 30.0);
        let a = estimate(&imu, AttitudeMode::Auto).unwrap();
        assert_eq!(a.mode, AttitudeMode::Ahrs);
        assert_eq!(a.rest.len(), 1);
        assert!(a.gyro[a.gyro.len() / 2].norm() < 1e-6, "{:?}", a.gyro[a.gyro.len() / 2]);
        assert!(a.source.starts_with("auto:") && a.source.contains("1 rest stretches") && a.source.contains("gravity only"), "{}", a.source);
        let mut no_gyro = imu.clone();
        no_gyro.gyro.clear();
        let b = estimate(&no_gyro, AttitudeMode::Auto).unwrap();
        assert_eq!(b.mode, AttitudeMode::LowPass);
        assert!(b.gyro.is_empty() && b.source.contains("no gyroscope"), "{}", b.source);
    }

    #[test]
    fn levelling_takes_a_steady_tilt_error_out_of_the_filters_up() {
        // The filter believes the phone flat while the accelerometer says 30° of pitch, plus
        // a 2 Hz "footfall" along the true vertical: the levelled up is the true one.
        let mut imu = tilted_still(50.0, 30.0, 30.0);
        let truth = imu.acc[0].normalize();
        for (i, a) in imu.acc.iter_mut().enumerate() {
            *a += truth * 3.0 * (std::f64::consts::TAU * 2.0 * i as f64 / 50.0).sin();
        }
        let quat = vec![Attitude::identity(); imu.t.len()];
        let up = levelled_up(&imu, &quat).unwrap();
        let mid = up[up.len() / 2];
        assert!(mid.angle(&truth).to_degrees() < 0.2, "{mid:?} vs {truth:?}");
    }

    #[test]
    fn rest_bias_mode_removes_the_bias_of_a_still_gyro_and_ahrs_keeps_it() {
        let imu = tilted_still(50.0, 20.0, 0.0);
        let a = estimate(&imu, AttitudeMode::AhrsRestBias).unwrap();
        assert!(a.gyro[a.gyro.len() - 1].norm() < 1e-4);
        let raw = estimate(&imu, AttitudeMode::Ahrs).unwrap();
        assert_eq!(raw.gyro[raw.gyro.len() - 1], imu.gyro[imu.gyro.len() - 1]);
    }
}
