//! Heading that holds with a poor gyro, on the simulator, with the default options.
//!
//! The thesis's phone measured a gyro bias of 0.5 °/s about Z at rest (3.3); cheap phones
//! reach several °/s (the IPIN 2023 SM-A520F logs: 3.6 °/s at their stops) and 1–2 % scale
//! errors. The bar is the issue's: default options, end error ≤ 3 % of the distance walked on
//! every seed, for biases 0.5 and 1 °/s and scale errors 1 % and 2 %, 6 s still at the start.

use krok_engine::Session;
use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::simulate::{SimOptions, Simulation, simulate};

fn session_of(sim: &Simulation, skip: &[&str]) -> Session {
    let files = sim
        .files
        .iter()
        .filter(|(n, _)| !skip.iter().any(|s| n.ends_with(&format!("-{s}.csv"))))
        .map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().into() })
        .collect();
    ingest(LogInput { files }, &IngestOptions { strict: true, ..IngestOptions::default() }).expect("simulated logs parse strictly").session
}

fn sim(scenario: &str, seed: u64, bias_dps: f64, scale: f64) -> Simulation {
    let opts = SimOptions { seed, gyro_bias_z_dps: Some(bias_dps), gyro_scale: Some(scale), still_s: Some(6.0), ..SimOptions::default() };
    simulate(scenario, &opts).unwrap()
}

/// End error as % of the distance walked, and the pipeline's heading source.
fn end_pct(sim: &Simulation, skip: &[&str]) -> (f64, String) {
    let s = session_of(sim, skip);
    let out = track(&s, &TrackOptions::default()).unwrap();
    let e = evaluate(&out.track, &s.checkpoints).unwrap();
    (e.end_error_m / sim.truth.path_length_m * 100.0, out.diagnostics.heading_source)
}

#[test]
fn fel_course_with_a_biased_and_mis_scaled_gyro_ends_within_3_percent_by_default() {
    // Measured (seeds 1–5, `cargo test --release -p krok-tests --test gyro_errors -- --nocapture`):
    // scale 1 %: 0.45–1.14 %; scale 2 %: 0.21–1.26 %, the same for 0.5 and 1 °/s (the bias is
    // measured at the stops and removed, the scale fitted to the compass over the turns).
    // Without the scale fit (`scale_prior_deg: 0`): 0.24–1.61 % / 1.39–2.72 %. The raw-gyro
    // `--attitude ahrs` (the old default): 0.76–2.31 % / 1.33–3.36 %; Madgwick 0.30–1.27 % /
    // 0.49–2.43 %; Fusion's rest estimator 0.88–2.29 % / 1.97–3.19 %.
    for bias in [0.5, 1.0] {
        for scale in [1.01, 1.02] {
            for seed in 1..=5 {
                let sim = sim("fel", seed, bias, scale);
                let (pct, source) = end_pct(&sim, &[]);
                println!("fel bias {bias} °/s scale {scale} seed {seed}: end error {pct:.2} % of {:.1} m", sim.truth.path_length_m);
                assert!(pct <= 3.0, "bias {bias} scale {scale} seed {seed}: {pct:.2} % ({source})");
                assert!(source.starts_with("auto:") && source.contains("rest stretches"), "{source}");
            }
        }
    }
}

/// The simulator's true Z bias over time (log clock s, °/s), from its `truthpose` file.
fn true_bias_z(sim: &Simulation) -> Vec<(f64, f64)> {
    let text = sim.file("truthpose").expect("truthpose");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (ct, cz) = (col("timestamp_ns"), col("gyro_bias_z"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[ct].parse::<f64>().unwrap() / 1e9, f[cz].parse::<f64>().unwrap().to_degrees())
        })
        .collect()
}

#[test]
fn the_measured_bias_is_the_phones_and_not_the_hands_wander() {
    // The still phases of the FEL course: the start (hand calm) and 6–8 s stops with the hand
    // wandering by 2° RMS, whose mean yaw rate over a stop reaches ±1.7 °/s (what the gyro
    // alone measures at the stops without the field: −0.95 to 1.69 °/s for a 1 °/s bias).
    // With the field the wander is taken out: every stretch within 0.1 °/s of the true bias
    // at that time (measured, seeds 1–5: −0.03 to +0.05 °/s off it).
    for seed in 1..=5 {
        for bias in [0.5, 1.0] {
            let sim = sim("fel", seed, bias, 1.0);
            let s = session_of(&sim, &[]);
            let (imu, _) = krok_engine::align::align(&s).unwrap();
            let att = krok_engine::attitude::estimate(&imu, krok_engine::attitude::AttitudeMode::Auto).unwrap();
            assert!(att.rest.len() >= 3, "seed {seed}: {} rest stretches", att.rest.len());
            assert!(att.rest[0].range.start == 0 && att.rest.iter().all(|e| e.with_mag));
            let truth = true_bias_z(&sim);
            for e in &att.rest {
                let (t0, t1) = (imu.t[e.range.start], imu.t[e.range.end - 1]);
                let during: Vec<f64> = truth.iter().filter(|(t, _)| (t0..=t1).contains(t)).map(|(_, b)| *b).collect();
                let want = during.iter().sum::<f64>() / during.len() as f64;
                let z = e.bias.z.to_degrees();
                println!("seed {seed} bias {bias}: stretch at {:.0} s z {z:.3} °/s, truth {want:.3}", t0 - imu.t[0]);
                assert!((z - want).abs() < 0.1, "seed {seed}: {z:.3} °/s vs {want:.3}");
            }
        }
    }
}

#[test]
fn no_magnetometer_still_walks_on_the_gyro_alone() {
    // HuMoLiRe-style logs carry accelerometer and gyro only: the heading is the debiased
    // gyro's, relative to the start (which the FEL course returns to). The stops' yaw wander
    // cannot be measured without a compass, so the calm stretches carry the estimate.
    // Measured, 1 °/s bias, 1 % scale, seeds 1–5: end error 1.37–4.94 % (the raw-gyro
    // `--attitude ahrs`: 38–39 %); with a 2 % scale error, which nothing can see without a
    // compass, 3.9–9.0 % (not asserted).
    for seed in 1..=5 {
        let sim = sim("fel", seed, 1.0, 1.01);
        let (pct, source) = end_pct(&sim, &["magnetometer", "orientation"]);
        println!("fel, no magnetometer, seed {seed}: end error {pct:.2} % ({source})");
        assert!(source.contains("no compass") && source.contains("gravity only"), "{source}");
        assert!(pct <= 5.5, "seed {seed}: {pct:.2} %");
    }
}
