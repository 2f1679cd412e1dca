//! GnssLogger logs whose motion streams are only the uncalibrated ones: the simulator's
//! walk written in GnssLogger's layout (`simulate::to_gnsslogger_uncal`, both column
//! variants), read back, dead-reckoned with the biases applied, and scored against the
//! simulator's truth. No checkpoint is in the log: the track starts at the first good fix.

use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, Ingested, LogFile, LogInput, ingest};
use krok_engine::pipeline::{Start, TrackOptions, track};
use krok_engine::session::{Checkpoint, CheckpointPos, Format};
use krok_engine::simulate::{GnssLoggerLayout, SimOptions, Simulation, simulate, to_gnsslogger_uncal};

fn sim() -> Simulation {
    simulate("turns", &SimOptions { seed: 3, ..SimOptions::default() }).unwrap()
}

fn rows(sim: &Simulation, sensor: &str) -> usize {
    sim.file(sensor).unwrap().lines().skip(1).filter(|l| !l.is_empty()).count()
}

fn read(text: &str) -> Ingested {
    ingest(LogInput::single("gnss_log.txt", text.as_bytes()), &IngestOptions::default()).unwrap()
}

/// The simulator's checkpoints (WGS84) to score a track with.
fn truth_checkpoints(sim: &Simulation) -> Vec<Checkpoint> {
    sim.truth
        .checkpoints
        .iter()
        .map(|c| Checkpoint {
            t: c.timestamp_ns as f64 / 1e9,
            pos: CheckpointPos::Geodetic { lat: c.lat_deg, lon: c.lon_deg },
            floor: None,
            label: Some(c.label.clone()),
            up_m: None,
            walked_m: None,
        })
        .collect()
}

#[test]
fn both_column_variants_read_as_uncalibrated_streams_only() {
    let sim = sim();
    for layout in [GnssLoggerLayout::V3_0, GnssLoggerLayout::V3_1] {
        let r = read(&to_gnsslogger_uncal(&sim, layout).unwrap());
        let s = &r.session;
        assert_eq!(r.report.format, Some(Format::Gnsslogger));
        assert_eq!(r.report.malformed, 0, "{layout:?}: {:?}", r.report.issues);
        assert!(s.accel.is_empty() && s.gyro.is_empty() && s.mag.is_empty(), "{layout:?}: no calibrated streams");
        // The simulator's gyroscope repeats readings (the thesis's S4): exact repeats are
        // dropped, so compare with its distinct rows.
        assert_eq!(s.accel_uncal.len(), rows(&sim, "accelerometer"), "{layout:?}");
        assert_eq!(s.mag_uncal.len(), rows(&sim, "magnetometer"), "{layout:?}");
        assert!(s.gyro_uncal.len() <= rows(&sim, "gyroscope") && s.gyro_uncal.len() > rows(&sim, "gyroscope") / 3, "{layout:?}");
        assert_eq!(s.gnss.len(), rows(&sim, "gnss"), "{layout:?}");
        // The header declares CalibrationAccuracy in v3.1: nothing extra, nothing skipped.
        assert!(r.report.ignored.is_empty(), "{layout:?}: {:?}", r.report.ignored);
        assert_eq!(s.accel_uncal[0].bias.as_slice(), &krok_engine::simulate::ACCEL_BIAS);
    }
}

#[test]
fn calibration_accuracy_without_its_header_is_an_extra_column_not_an_error() {
    // A v3.1 body under an older header (or no header line for the type at all).
    let sim = sim();
    let v31 = to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1).unwrap();
    let headless: String = v31.lines().filter(|l| !l.starts_with("# Uncal")).map(|l| format!("{l}\n")).collect();
    let r = read(&headless);
    assert_eq!(r.report.malformed, 0, "{:?}", r.report.issues);
    let n = rows(&sim, "accelerometer") as u64;
    assert_eq!(r.report.ignored.get("column:UncalAccel.extra"), Some(&n), "{:?}", r.report.ignored);
    assert_eq!(r.session.accel_uncal.len() as u64, n);
}

/// The same walk in the native format (calibrated streams), started at the same fix.
fn native_track(sim: &Simulation, lat: f64, lon: f64) -> krok_engine::track::Track {
    let files = sim.files.iter().map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().to_vec().into() }).collect();
    let s = ingest(LogInput { files }, &IngestOptions::default()).unwrap().session;
    track(&s, &TrackOptions { start: Start::Geodetic { lat, lon }, ..TrackOptions::default() }).unwrap().track
}

// Measured (turns, seed 3; both layouts alike): 96 of 97 steps, 68.9 m walked of 65.5 m,
// error at the simulator's checkpoints median 3.98 m, max 5.17 m, nearly all of it the first
// fix's own error (the same walk from its first checkpoint errs 1.55 m median). Tracked from
// the native files at the same start, every point lies within 0.78 m: the native gyroscope
// keeps the simulated drift, which the log's drift columns remove here (median 4.32 m there).
// Ignoring the bias columns (raw read as calibrated): median 32.0 m, max 37.0 m.
#[test]
fn an_uncalibrated_only_walk_is_tracked_with_its_biases_applied() {
    let sim = sim();
    let truth_steps = sim.truth.steps.len() as f64;
    let truth_m = sim.truth.path_length_m;
    let cps = truth_checkpoints(&sim);
    for layout in [GnssLoggerLayout::V3_0, GnssLoggerLayout::V3_1] {
        let s = read(&to_gnsslogger_uncal(&sim, layout).unwrap()).session;
        // No checkpoint and no start position: the first good fix is the start.
        let out = track(&s, &TrackOptions::default()).unwrap_or_else(|e| panic!("{layout:?}: {e}"));
        assert_eq!(out.diagnostics.start_source, "first good GNSS fix");
        let t = &out.track;
        let first_fix = &s.gnss[0];
        assert_eq!(
            t.lat_lon(&t.points[0]).map(|(a, b)| ((a * 1e7).round(), (b * 1e7).round())),
            Some(((first_fix.lat * 1e7).round(), (first_fix.lon * 1e7).round())),
            "{layout:?}: starts at the first fix"
        );
        let (steps, walked) = (t.steps() as f64, t.distance_m());
        assert!((steps - truth_steps).abs() / truth_steps < 0.03, "{layout:?}: {steps} steps of {truth_steps}");
        assert!((walked - truth_m).abs() / truth_m < 0.10, "{layout:?}: {walked:.1} m of {truth_m:.1}");
        let e = evaluate(t, &cps).unwrap();
        assert!(e.errors.max < 6.0, "{layout:?}: max checkpoint error {:.2} m", e.errors.max);
        // Bias removed, the signal is the simulator's own: the native track, less its gyro drift.
        let native = native_track(&sim, first_fix.lat, first_fix.lon);
        assert_eq!(native.steps(), t.steps(), "{layout:?}");
        let worst = native.points.iter().zip(&t.points).map(|(a, b)| (a.east_m - b.east_m).hypot(a.north_m - b.north_m)).fold(0.0, f64::max);
        assert!(worst < 1.0, "{layout:?}: {worst:.3} m from the native track");
    }
    // The control: the same walk with the bias columns zeroed, i.e. raw taken as calibrated.
    let mut s = read(&to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_0).unwrap()).session;
    for u in s.accel_uncal.iter_mut().chain(s.gyro_uncal.iter_mut()).chain(s.mag_uncal.iter_mut()) {
        u.bias = nalgebra::Vector3::zeros();
    }
    // Krok copes with much of that itself now (`auto` measures the gyro's bias at rest and
    // drops a magnetometer whose field is implausible, as the hard iron makes it), so what
    // shows the bias columns are applied is the heading source and the distance from the
    // native track, not the checkpoint error alone.
    let out = track(&s, &TrackOptions::default()).unwrap();
    let first_fix = &s.gnss[0];
    let native = native_track(&sim, first_fix.lat, first_fix.lon);
    let worst = native.points.iter().zip(&out.track.points).map(|(a, b)| (a.east_m - b.east_m).hypot(a.north_m - b.north_m)).fold(0.0, f64::max);
    let raw = evaluate(&out.track, &cps).unwrap();
    println!("bias columns zeroed: {worst:.2} m from the native track, max checkpoint error {:.2} m; {}", raw.errors.max, out.diagnostics.heading_source);
    // The hard iron left in, the field reads 325 µT: not the earth's, so no compass.
    assert!(out.diagnostics.heading_source.contains("magnetometer ignored"), "{}", out.diagnostics.heading_source);
    let applied = track(&read(&to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_0).unwrap()).session, &TrackOptions::default()).unwrap();
    assert!(!applied.diagnostics.heading_source.contains("magnetometer ignored"), "{}", applied.diagnostics.heading_source);
}

#[test]
fn without_fixes_or_checkpoints_there_is_no_start_and_the_error_names_no_flag() {
    let sim = sim();
    let text = to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1).unwrap();
    let no_fix: String = text.lines().filter(|l| !l.starts_with("Fix,")).map(|l| format!("{l}\n")).collect();
    let s = read(&no_fix).session;
    let e = track(&s, &TrackOptions::default()).unwrap_err();
    assert_eq!(e, krok_engine::pipeline::PipelineError::NoStart);
    // Each caller says how to give a start (CLI flag, API fields); the engine names neither.
    let msg = e.to_string();
    assert!(msg.contains("start") && !msg.contains("--start") && !msg.contains("start_lat"), "{msg}");
    // Given one, it walks.
    let t = &sim.truth.checkpoints[0];
    assert!(track(&s, &TrackOptions { start: Start::Geodetic { lat: t.lat_deg, lon: t.lon_deg }, ..TrackOptions::default() }).is_ok());
}
