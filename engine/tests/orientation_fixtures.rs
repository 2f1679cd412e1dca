//! Orientation filters on a synthetic sequence, against x-io's imufusion 1.3.3
//! (engine/tests/fixtures/gen_ahrs.py, generated once) and against the true attitude.

use krok_engine::orientation::quat::{angle_diff_deg, azimuth_deg};
use krok_engine::orientation::{Ahrs, AhrsSettings, Attitude, Madgwick, MadgwickSettings};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

/// Declination used by the generator: the filters measure magnetic azimuth.
const DECLINATION_DEG: f64 = 3.0;

struct Seq {
    dt: f64,
    gyro: Vec<Vector3<f64>>,
    accel: Vec<Vector3<f64>>,
    mag: Vec<Vector3<f64>>,
    truth: Vec<Attitude>,
    fusion: Vec<Attitude>,
}

fn vec3(v: &Value) -> Vector3<f64> {
    let a: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    Vector3::new(a[0], a[1], a[2])
}

fn quat(v: &Value) -> Attitude {
    let a: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    UnitQuaternion::from_quaternion(Quaternion::new(a[0], a[1], a[2], a[3]))
}

fn load() -> Seq {
    let path = format!("{}/tests/fixtures/ahrs_sequence.json", env!("CARGO_MANIFEST_DIR"));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let list = |k: &str| v[k].as_array().unwrap().clone();
    Seq {
        dt: v["dt"].as_f64().unwrap(),
        gyro: list("gyro_rad_s").iter().map(vec3).collect(),
        accel: list("accel_m_s2").iter().map(vec3).collect(),
        mag: list("mag_ut").iter().map(vec3).collect(),
        truth: list("truth_wxyz").iter().map(quat).collect(),
        fusion: list("fusion_wxyz").iter().map(quat).collect(),
    }
}

fn fusion_like() -> AhrsSettings {
    AhrsSettings { gyro_range_rad_s: 2000f64.to_radians(), ..AhrsSettings::default() }
}

fn run_ahrs(seq: &Seq, settings: AhrsSettings) -> Vec<Attitude> {
    let mut a = Ahrs::new(settings);
    (0..seq.gyro.len())
        .map(|k| {
            a.update(&seq.gyro[k], &seq.accel[k], &seq.mag[k], seq.dt);
            a.attitude()
        })
        .collect()
}

fn run_madgwick(seq: &Seq) -> Vec<Attitude> {
    let mut m = Madgwick::new(MadgwickSettings::default());
    (0..seq.gyro.len())
        .map(|k| {
            m.update(&seq.gyro[k], &seq.accel[k], &seq.mag[k], seq.dt);
            m.attitude()
        })
        .collect()
}

/// Magnetic-azimuth error of device +Y, degrees.
fn heading_error(est: &Attitude, truth: &Attitude) -> f64 {
    angle_diff_deg(azimuth_deg(est), azimuth_deg(truth) - DECLINATION_DEG)
}

fn max_over(range: std::ops::Range<f64>, dt: f64, f: impl Fn(usize) -> f64) -> f64 {
    let (a, b) = ((range.start / dt) as usize, (range.end / dt) as usize);
    (a..b).map(f).fold(0.0, f64::max)
}

#[test]
fn ahrs_matches_imufusion() {
    let seq = load();
    let ours = run_ahrs(&seq, fusion_like());
    // imufusion runs in f32; the same algorithm in f64 agrees to ~1e-4° (tolerance 0.01°),
    // including its rejection of the disturbance (45.2–50.2 s), its recovery after the 5 s
    // trigger period, the second rejection when the field returns and the final recovery.
    let diff = |k: usize| ours[k].angle_to(&seq.fusion[k]).to_degrees();
    let worst = max_over(0.0..70.0, seq.dt, diff);
    eprintln!("max attitude difference vs imufusion: {worst:.4}°");
    assert!(worst < 0.01, "max attitude difference vs imufusion {worst}°");
}

#[test]
fn disturbance_patch_ahrs_holds_heading_madgwick_is_pulled() {
    let seq = load();
    let gated = run_ahrs(&seq, AhrsSettings { expected_field_ut: Some(46.0), expected_dip_deg: Some(63.0), ..fusion_like() });
    let plain = run_ahrs(&seq, fusion_like());
    let madg = run_madgwick(&seq);
    let err = |est: &[Attitude], k: usize| heading_error(&est[k], &seq.truth[k]).abs();

    // Before the patch all three track the true (magnetic) heading through both turns.
    let pre_gated = max_over(5.0..45.0, seq.dt, |k| err(&gated, k));
    let pre_madg = max_over(5.0..45.0, seq.dt, |k| err(&madg, k));
    eprintln!("heading error 5–45 s: AHRS {pre_gated:.2}°, Madgwick {pre_madg:.2}°");
    assert!(pre_gated < 1.5, "AHRS before patch {pre_gated}");
    assert!(pre_madg < 5.0, "Madgwick before patch {pre_madg}");

    // During and after the patch (45–56 s, field +15 E, −10 N, −12 U µT): the gated AHRS
    // carries heading on the gyro; plain Madgwick follows the disturbed field.
    let gated_patch = max_over(45.0..70.0, seq.dt, |k| err(&gated, k));
    let madg_patch = max_over(45.0..70.0, seq.dt, |k| err(&madg, k));
    let plain_hold = max_over(45.0..50.0, seq.dt, |k| err(&plain, k));
    eprintln!("heading error 45–70 s: gated AHRS {gated_patch:.2}°, Madgwick {madg_patch:.2}°; ungated AHRS 45–50 s {plain_hold:.2}°");
    assert!(gated_patch < 3.0, "gated AHRS during patch {gated_patch}");
    assert!(plain_hold < 3.0, "ungated AHRS before its recovery {plain_hold}");
    assert!(madg_patch > 20.0, "Madgwick should be pulled off, max error only {madg_patch}");
}
