//! System B's heading on real walks nobody tuned it on: IPIN 2023 (37 walks, 13 trials, two
//! phones) and MSFT (27 paths, 3 floors), read from the shared data directory
//! (`krok_testdata`; skipped with one line where it is absent).
//!
//! Before `--attitude auto` the default (`--attitude ahrs`: the raw gyro) lost the heading
//! after a stop on three SM-A520F walks, whose gyro is 3.6 °/s off at rest (Trial26 rep03,
//! Trial27 rep01/02: IPIN scores 22.0 / 31.7 / 19.8 m, segments 94–158° off), and scored IPIN
//! median 3.73 m, mean 6.10 m over the 37 walks. Nothing below was tuned on these logs: the
//! rest detector's constants were set on the simulator (and one look at a Trial27 stop for
//! the accelerometer spread), and a leave-one-trial-out choice of the spread threshold over
//! 0.2–1.0 m/s² gives the same figures (median 3.25 m, mean 4.12–4.19 m). The gyro-scale
//! fit's prior (30°) was set with these logs in view: it was chosen as the value that leaves
//! them unchanged (IPIN median 3.31 → 3.32 m, MSFT within 0.02 m per floor) while removing the
//! simulator's 2 % scale error.

use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::{Session, stats};
use krok_testdata::{data_or_skip, logs_under, read_plain, stem};
use std::collections::BTreeMap;
use std::path::Path;

/// As `krok eval` reads a log for System B.
fn load(path: &Path) -> Session {
    let opts = IngestOptions { skip_uncalibrated: true, skip_radio: true, skip_orientation: true, ..IngestOptions::default() };
    ingest(LogInput::single(stem(path), read_plain(path)), &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display())).session
}

fn median(v: &[f64]) -> f64 {
    stats::percentile(v, 50.0).expect("values")
}

#[test]
fn ipin_walks_hold_their_heading_after_stops() {
    let root = data_or_skip!();
    let mut files = logs_under(&root, "ipin2023/logs");
    files.extend(logs_under(&root, "ipin2023/more"));
    assert_eq!(files.len(), 37, "the 37 IPIN 2023 training walks");
    let mut scores = BTreeMap::new();
    let mut worst_turn: (f64, String) = (0.0, String::new());
    for p in &files {
        let s = load(p);
        let out = track(&s, &TrackOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(out.diagnostics.heading_source.contains("rest stretches"), "{}: {}", p.display(), out.diagnostics.heading_source);
        let e = evaluate(&out.track, &s.checkpoints).unwrap();
        let name = stem(p).trim_start_matches("IPIN2023_T3_Training").to_string();
        // A flip: a segment of at least 3 m walked whose direction is off by over 60°. A
        // segment between two checkpoints at one spot (the walker stood there) has no true
        // direction: steps counted there are the detector's error, not the heading's.
        for g in e.segments.iter().filter(|g| g.measured_m >= 3.0 && g.truth_m >= 1.0) {
            let d = ((g.measured_azimuth_deg - g.truth_azimuth_deg + 540.0) % 360.0 - 180.0).abs();
            if d > worst_turn.0 {
                worst_turn = (d, format!("{name} {}-{}", g.from, g.to));
            }
        }
        scores.insert(name, e.ipin_score_m.expect("IPIN logs have floors"));
    }
    let v: Vec<f64> = scores.values().copied().collect();
    let (m, mean) = (median(&v), v.iter().sum::<f64>() / v.len() as f64);
    println!("IPIN 37 walks: median {m:.2} m, mean {mean:.2} m, worst segment {:.1}° off ({})", worst_turn.0, worst_turn.1);
    for (k, s) in &scores {
        println!("  {k}: {s:.2} m");
    }
    // Measured (`cargo test --release -p krok-tests --test heading_real -- --nocapture`),
    // default options (the adaptive step detector, the default step-length constants):
    // median 3.74 m, mean 4.10 m, worst 13.98 m (Trial03 rep02); worst segment 44.0° off.
    // With `--step-detector thesis` (the default until 2026-12-22): median 3.32 m, mean 4.09 m;
    // the constants were fitted with its step times (docs/steps.md). The project's target
    // is a median ≤ 4.0 m with no flip.
    assert!(m <= 4.0, "median {m:.2} m (measured 3.74 m; thesis detector 3.32 m; baseline 3.73 m)");
    assert!(mean <= 4.5, "mean {mean:.2} m (measured 4.10 m; baseline 6.10 m)");
    assert!(worst_turn.0 <= 60.0, "a flip: {:.1}° off on {}", worst_turn.0, worst_turn.1);
    // The three walks that flipped: measured 4.17 / 2.45 / 2.46 m.
    for k in ["Trial26_repetition03", "Trial27_repetition01", "Trial27_repetition02"] {
        assert!(scores[k] <= 5.0, "{k}: {:.2} m", scores[k]);
    }
}

#[test]
fn msft_floors_keep_their_accuracy() {
    let root = data_or_skip!();
    let files = logs_under(&root, "msft-indoor");
    assert_eq!(files.len(), 27, "the 27 MSFT paths");
    let mut by_floor: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for p in &files {
        let s = load(p);
        let out = track(&s, &TrackOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let e = evaluate(&out.track, &s.checkpoints).unwrap();
        let parts: Vec<_> = p.iter().map(|c| c.to_string_lossy().into_owned()).collect();
        let i = parts.iter().position(|c| c == "path_data_files").expect("MSFT layout");
        by_floor.entry(format!("{}/{}", parts[i - 2], parts[i - 1])).or_default().extend(e.checkpoints.iter().map(|c| c.error_m));
    }
    // Measured medians at the later waypoints (same command as above): site1/F1 3.15 m,
    // site2/F4 3.14 m, site2/F8 3.50 m (baseline 3.16 / 3.32 / 3.46 m). MSFT paths start
    // walking, so no rest stretch: what changed is the levelled up of the AHRS (F4) and the
    // gyro-scale fit (+0.01 m). The project's
    // target (≤ 3 m on every floor) is not met; the bars are the measurements + ~10 %.
    for (floor, bar) in [("site1/F1", 3.5), ("site2/F4", 3.45), ("site2/F8", 3.85)] {
        let m = median(&by_floor[floor]);
        println!("MSFT {floor}: median {m:.2} m over {} waypoints", by_floor[floor].len());
        assert!(m <= bar, "{floor}: median {m:.2} m, bar {bar} m");
    }
}
