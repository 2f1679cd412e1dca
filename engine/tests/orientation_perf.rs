//! Throughput of the per-sample filters. Run in release:
//! `cargo test -p krok-engine --release --test orientation_perf -- --ignored --nocapture`

use std::hint::black_box;
use std::time::Instant;

use krok_engine::dsp::{SosFilter, step_bandpass};
use krok_engine::orientation::{Ahrs, AhrsSettings, GyroBias, GyroBiasSettings, Madgwick, MadgwickSettings};
use nalgebra::Vector3;

/// One hour at 200 Hz.
const N: usize = 720_000;

fn inputs(k: usize) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let t = k as f64 * 0.005;
    let g = Vector3::new(0.01 * (t * 1.3).sin(), 0.02 * (t * 0.7).cos(), 0.3 * (t * 0.1).sin());
    let a = Vector3::new(0.3 * (t * 11.0).sin(), 2.0 + 0.5 * (t * 12.0).cos(), 9.5);
    let m = Vector3::new(1.0 + 5.0 * (t * 0.1).sin(), 20.0, -41.0);
    (g, a, m)
}

fn time_ns(mut f: impl FnMut(usize)) -> f64 {
    let start = Instant::now();
    for k in 0..N {
        f(k);
    }
    start.elapsed().as_nanos() as f64 / N as f64
}

#[test]
#[ignore = "timing; run in release"]
fn ns_per_update() {
    let data: Vec<_> = (0..N).map(inputs).collect();
    let mut mg = Madgwick::new(MadgwickSettings::default());
    let t_madg = time_ns(|k| {
        let (g, a, m) = &data[k];
        mg.update(g, a, m, 0.005);
    });
    let mut mi = Madgwick::new(MadgwickSettings::default());
    let t_imu = time_ns(|k| {
        let (g, a, _) = &data[k];
        mi.update_imu(g, a, 0.005);
    });
    let gated = AhrsSettings { expected_field_ut: Some(46.0), expected_dip_deg: Some(63.0), ..AhrsSettings::default() };
    let mut ah = Ahrs::new(gated);
    let mut gb = GyroBias::new(GyroBiasSettings::default());
    let t_ahrs = time_ns(|k| {
        let (g, a, m) = &data[k];
        let gc = gb.update(g, 0.005);
        ah.update(&gc, a, m, 0.005);
    });
    let mut bp = SosFilter::new(step_bandpass(200.0).unwrap());
    let mut acc = 0.0;
    let t_bp = time_ns(|k| acc += bp.process(data[k].1.z));
    black_box((mg.attitude(), mi.attitude(), ah.attitude(), acc));
    eprintln!(
        "ns/update over {N} updates: Madgwick MARG {t_madg:.1}, Madgwick IMU {t_imu:.1}, \
         GyroBias+AHRS (gated) {t_ahrs:.1}, step band-pass (3 sections) {t_bp:.1}"
    );
    // Budget: the whole 1-hour pipeline in < 1 s; one filter must stay far below 1 µs/update.
    assert!(t_madg < 500.0 && t_ahrs < 500.0);
}
