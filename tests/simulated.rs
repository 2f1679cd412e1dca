//! The simulator's FEL course (the thesis's test course, with its phone's rates and noise)
//! through System B, over several noise seeds.
//!
//! Issue bar: steps within 2 % of the truth, end-point error within 3 % of the distance
//! walked (the thesis measured 5.9 % on the real course). Measured with the default
//! options on seeds 1–5: steps 313–314 of 316 (0.6–0.9 %), end error 0.46–0.62 % of the
//! 157.7 m walked (0.4–1.4 % before `--attitude auto` debiased the gyro at the stops and
//! levelled the AHRS).

use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::simulate::{SimOptions, simulate};
use krok_engine::{Session, System};

fn session_of(sim: &krok_engine::simulate::Simulation) -> Session {
    let files = sim.files.iter().map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().into() }).collect();
    let ing = ingest(LogInput { files }, &IngestOptions { strict: true, ..IngestOptions::default() }).expect("simulated logs parse strictly");
    ing.session
}

#[test]
fn fel_course_system_b_counts_steps_within_2_percent_and_ends_within_3_percent() {
    for seed in 1..=5 {
        let sim = simulate("fel", &SimOptions { seed, ..SimOptions::default() }).unwrap();
        let s = session_of(&sim);
        let t = track(&s, &TrackOptions { system: System::B, ..TrackOptions::default() }).unwrap().track;
        let e = evaluate(&t, &s.checkpoints).unwrap();
        let true_steps = sim.truth.steps.len() as f64;
        let step_err = (e.steps as f64 - true_steps).abs() / true_steps * 100.0;
        let walked = sim.truth.path_length_m;
        let end_pct = e.end_error_m / walked * 100.0;
        println!("seed {seed}: steps {} of {true_steps} ({step_err:.2} %), end error {:.2} m = {end_pct:.2} % of {walked:.1} m", e.steps, e.end_error_m);
        assert!(step_err <= 2.0, "seed {seed}: {} steps vs {true_steps}", e.steps);
        assert!(end_pct <= 3.0, "seed {seed}: end error {:.2} m is {end_pct:.2} % of {walked:.1} m", e.end_error_m);
        // The course climbs and descends three floors: the barometer must see each floor.
        let max_floor = t.points.iter().filter_map(|p| p.floor).max().unwrap();
        assert_eq!(max_floor - t.points[0].floor.unwrap(), 3, "seed {seed}: three floors up");
    }
}

#[test]
fn system_a_uses_the_android_step_detector_on_the_fel_course() {
    let sim = simulate("fel", &SimOptions { seed: 7, ..SimOptions::default() }).unwrap();
    let s = session_of(&sim);
    let out = track(&s, &TrackOptions { system: System::A, ..TrackOptions::default() }).unwrap();
    assert_eq!(out.diagnostics.step_source, "android step detector");
    // Android's detector misses the first steps of every walk (3–8 here), as the thesis saw.
    let steps = out.track.steps() as f64;
    let truth = sim.truth.steps.len() as f64;
    assert!(steps < truth && steps > 0.9 * truth, "{steps} of {truth}");
    // The thesis's System A ended 8.55 % of the distance off on the real course (Table 27);
    // measured here 5.6 % ± 0.7 % over seeds 1–5 (of the 157.7 m walked: 7.6 %).
    let e = evaluate(&out.track, &s.checkpoints).unwrap();
    let pct = e.end_error_m / sim.truth.path_length_m * 100.0;
    assert!(pct < 8.55, "end error {:.2} m = {pct:.2} % of {:.1} m", e.end_error_m, sim.truth.path_length_m);
}

#[test]
fn straight_walk_heading_and_length_match_the_truth() {
    // The simulated walker's steps are shorter than the default constants' (0.68 m against
    // 0.72 m at its cadence): with them the walk comes out 53.3 m (+6.5 %) although every one
    // of its 74 steps is detected. A user calibrates once (a walker profile); so does this
    // test, on another walk (seed 1) of the same walker, and tracks seed 3 with it.
    let calib = {
        let s = session_of(&simulate("straight", &SimOptions { seed: 1, ..SimOptions::default() }).unwrap());
        let pdr = track(&s, &TrackOptions::default()).unwrap().track;
        krok_engine::correct::calibrate_from_checkpoints(&s, &pdr).expect("the calibration walk has checkpoints")
    };
    let (a, b) = match TrackOptions::default().step_length {
        krok_engine::step_length::StepLengthModel::Linear { a, b } => (a, b),
        other => panic!("default step model {other:?}"),
    };
    let profile = krok_engine::step_length::StepLengthModel::Linear { a: a * calib.scale, b: b * calib.scale };
    let sim = simulate("straight", &SimOptions { seed: 3, ..SimOptions::default() }).unwrap();
    let s = session_of(&sim);
    let t = track(&s, &TrackOptions { step_length: profile, ..TrackOptions::default() }).unwrap().track;
    let (first, last) = (t.points.first().unwrap(), t.points.last().unwrap());
    let (de, dn) = (last.east_m - first.east_m, last.north_m - first.north_m);
    let az = de.atan2(dn).to_degrees().rem_euclid(360.0);
    let len = de.hypot(dn);
    println!("straight: {len:.2} m at {az:.1}° (calibration scale {:.3} from seed 1)", calib.scale);
    // Truth: 50 m at 60° true (the track is corrected by WMM declination once anchored).
    assert!((az - 60.0).abs() < 4.0, "azimuth {az:.1}°");
    assert!((len - 50.0).abs() < 0.05 * 50.0, "length {len:.2} m");
}
