//! Orientation filters on synthetic Rust-generated motion: static convergence, decaying-gain
//! convergence time, yaw tracking with a biased gyro.

use krok_engine::orientation::quat::{angle_diff_deg, attitude_from_android_angles, azimuth_deg, vertical_rate};
use krok_engine::orientation::{Ahrs, AhrsSettings, Attitude, ComplementaryHeading, GyroBias, GyroBiasSettings, Madgwick, MadgwickSettings};
use nalgebra::Vector3;

const DT: f64 = 0.01;
/// Thesis's Galaxy S4 gyro bias (3.3), rad/s.
const BIAS: [f64; 3] = [0.0061, -0.0086, 0.0087];

/// Prague field in ENU (µT): 46 µT, inclination 63°, declination +3°.
fn prague_field() -> Vector3<f64> {
    let (inc, dec, f) = (63f64.to_radians(), 3f64.to_radians(), 46.0);
    let h = f * inc.cos();
    Vector3::new(h * dec.sin(), h * dec.cos(), -f * inc.sin())
}

/// Noise-free readings for attitude `q`.
fn readings(q: &Attitude) -> (Vector3<f64>, Vector3<f64>) {
    let inv = q.inverse();
    (inv * Vector3::new(0.0, 0.0, 9.81), inv * prague_field())
}

/// Magnetic azimuth of the truth (the filters see magnetic north).
fn magnetic_azimuth(q: &Attitude) -> f64 {
    azimuth_deg(q) - 3.0
}

/// Seconds until the attitude error stays below `tol_deg` (None if never within `max_s`).
fn convergence_time(mut step: impl FnMut() -> Attitude, truth: &Attitude, tol_deg: f64, max_s: f64) -> Option<f64> {
    let n = (max_s / DT) as usize;
    let mut last_bad = 0;
    for k in 1..=n {
        let err = step().angle_to(truth).to_degrees();
        if err >= tol_deg {
            last_bad = k;
        }
    }
    // Magnetic vs true north is part of the "truth" the filter cannot know: compare against
    // the magnetic attitude instead (see callers).
    if last_bad == n { None } else { Some(last_bad as f64 * DT) }
}

/// True attitude rotated to magnetic north (what a magnetometer-based filter converges to).
fn magnetic_truth(az: f64, pitch: f64, roll: f64) -> Attitude {
    attitude_from_android_angles(az - 3.0, pitch, roll)
}

#[test]
fn static_convergence_and_decaying_gain_speed() {
    let (az, pitch, roll) = (120.0, -30f64.to_radians(), 10f64.to_radians());
    let truth = attitude_from_android_angles(az, pitch, roll);
    let target = magnetic_truth(az, pitch, roll);
    let (a, m) = readings(&truth);
    let z = Vector3::zeros();

    let mut mg = Madgwick::new(MadgwickSettings::default());
    let t_decay = convergence_time(
        || {
            mg.update(&z, &a, &m, DT);
            mg.attitude()
        },
        &target,
        1.0,
        30.0,
    )
    .unwrap();
    let mut slow = Madgwick::new(MadgwickSettings { beta_initial: 0.05, ..MadgwickSettings::default() });
    let t_fixed = convergence_time(
        || {
            slow.update(&z, &a, &m, DT);
            slow.attitude()
        },
        &target,
        1.0,
        60.0,
    );
    let mut ahrs = Ahrs::new(AhrsSettings::default());
    let t_ahrs = convergence_time(
        || {
            ahrs.update(&z, &a, &m, DT);
            ahrs.attitude()
        },
        &target,
        1.0,
        30.0,
    )
    .unwrap();
    eprintln!("time to < 1°: Madgwick decaying {t_decay:.2} s, fixed β=0.05 {t_fixed:?} s, AHRS {t_ahrs:.2} s");
    // Thesis: initialisation ~1 s with the decaying gain, tens of seconds at a low fixed gain.
    assert!(t_decay < 1.5, "decaying gain took {t_decay} s");
    assert!(t_fixed.is_none_or(|t| t > 10.0), "fixed low gain converged in {t_fixed:?} s");
    assert!(t_ahrs < 3.5, "AHRS took {t_ahrs} s");
    // And they end on the magnetic attitude.
    assert!(mg.attitude().angle_to(&target).to_degrees() < 0.01);
    assert!(ahrs.attitude().angle_to(&target).to_degrees() < 0.01);
    assert!((angle_diff_deg(azimuth_deg(&mg.attitude()), magnetic_azimuth(&truth))).abs() < 0.01);
}

#[test]
fn init_from_first_sample_starts_converged() {
    let truth = attitude_from_android_angles(250.0, -0.4, 0.1);
    let (a, m) = readings(&truth);
    let mut mg = Madgwick::new(MadgwickSettings { init_from_first_sample: true, ..MadgwickSettings::default() });
    mg.update(&Vector3::zeros(), &a, &m, DT);
    assert!(mg.attitude().angle_to(&magnetic_truth(250.0, -0.4, 0.1)).to_degrees() < 0.1);
}

/// A phone held tilted (pitch −25°) turning at a constant 10 °/s about the vertical after a
/// 5 s still phase, with the thesis's gyro bias. Returns per-sample (truth, gyro, accel, mag).
type Sample = (Attitude, Vector3<f64>, Vector3<f64>, Vector3<f64>);

fn turning_sequence(seconds: f64) -> Vec<Sample> {
    let n = (seconds / DT) as usize;
    let rate = 10f64.to_radians();
    let bias = Vector3::from(BIAS);
    (0..n)
        .map(|k| {
            let t = k as f64 * DT;
            let turning = t >= 5.0;
            let az = 40.0 + if turning { 10.0 * (t - 5.0) } else { 0.0 };
            let q = attitude_from_android_angles(az, -25f64.to_radians(), 0.05);
            // Clockwise turn = negative rate about ENU up, seen in the device frame.
            let w_earth = Vector3::new(0.0, 0.0, if turning { -rate } else { 0.0 });
            let gyro = q.inverse() * w_earth + bias;
            let (a, m) = readings(&q);
            (q, gyro, a, m)
        })
        .collect()
}

#[test]
fn constant_yaw_rate_with_biased_gyro() {
    let seq = turning_sequence(65.0);
    let mut ahrs = Ahrs::new(AhrsSettings::default());
    let mut ahrs_raw = Ahrs::new(AhrsSettings::default());
    let mut imu_raw = Madgwick::new(MadgwickSettings::default());
    let mut imu_cal = Madgwick::new(MadgwickSettings::default());
    let mut bias = GyroBias::new(GyroBiasSettings::default());
    let mut comp = ComplementaryHeading::new(0.98, 5.0);
    let (mut worst_ahrs, mut worst_raw, mut worst_comp) = (0.0f64, 0.0f64, 0.0f64);
    let mut start_offset = None;
    for (k, (q, g, a, m)) in seq.iter().enumerate() {
        let gc = bias.update(g, DT);
        ahrs.update(&gc, a, m, DT);
        ahrs_raw.update(g, a, m, DT);
        imu_raw.update_imu(g, a, DT);
        imu_cal.update_imu(&gc, a, DT);
        let compass = magnetic_azimuth(q);
        let h = comp.update(vertical_rate(g, a).unwrap(), compass, DT);
        let t = k as f64 * DT;
        if t >= 5.0 {
            worst_ahrs = worst_ahrs.max(angle_diff_deg(azimuth_deg(&ahrs.attitude()), compass).abs());
            worst_raw = worst_raw.max(angle_diff_deg(azimuth_deg(&ahrs_raw.attitude()), compass).abs());
            if let Some(h) = h {
                worst_comp = worst_comp.max(angle_diff_deg(h, compass).abs());
            }
            // Gyro-only heading is relative: remember its offset when the turn starts.
            if start_offset.is_none() {
                start_offset = Some((angle_diff_deg(azimuth_deg(&imu_raw.attitude()), compass), angle_diff_deg(azimuth_deg(&imu_cal.attitude()), compass)));
            }
        }
    }
    let (off_raw, off_cal) = start_offset.unwrap();
    let truth_end = magnetic_azimuth(&seq.last().unwrap().0);
    let drift_raw = angle_diff_deg(azimuth_deg(&imu_raw.attitude()) - off_raw, truth_end);
    let drift_cal = angle_diff_deg(azimuth_deg(&imu_cal.attitude()) - off_cal, truth_end);
    eprintln!(
        "10°/s turn, biased gyro: AHRS max error {worst_ahrs:.2}° (bias-corrected gyro) / {worst_raw:.2}° (raw), \
         complementary {worst_comp:.2}°, \
         IMU-only drift over 60 s raw {drift_raw:.1}° / bias-corrected {drift_cal:.2}°; bias est {:?}",
        bias.offset()
    );
    assert!(worst_ahrs < 1.0, "AHRS error {worst_ahrs}");
    // On the raw gyro the bias leaves a steady tilt/heading error of about |bias|/gain
    // (~1°), which shows up as a few degrees of device-Y azimuth on a tilted phone.
    assert!(worst_raw < 5.0, "AHRS error on raw gyro {worst_raw}");
    assert!(worst_comp < 1.0, "complementary error {worst_comp}");
    // Uncorrected: bias·up ≈ 0.0040 rad/s for this attitude, i.e. 13.6° over 60 s; corrected by
    // the still-phase estimate: small.
    assert!((drift_raw.abs() - 13.6).abs() < 1.5, "raw drift {drift_raw}");
    assert!(drift_cal.abs() < 3.0, "bias-corrected drift {drift_cal}");
}
