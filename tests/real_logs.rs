//! Accuracy on the real logs (`KROK_DATA_DIR`), with no correction, from the first checkpoint.
//!
//! The bar is the competition's reference PDR run on the same files (`bench/REFERENCE.md`:
//! a NumPy re-implementation, pooled median of the error at every later checkpoint):
//! MSFT 27 paths 5.74 m, IPIN 5 trials 5.13 m. The thresholds below are Krok's measured
//! figures (`krok eval $KROK_DATA_DIR/msft-indoor/*/*/path_data_files/*.txt`, `krok eval
//! $KROK_DATA_DIR/ipin2023/logs/*.txt`) plus about 10 % so that a regression fails and noise does not:
//! System B measured MSFT median 3.23 m / P75 4.51 m, IPIN median 4.46 m / P75 7.87 m;
//! System A measured MSFT median 4.45 m, IPIN median 4.40 m.

use krok_engine::eval::evaluate;
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::{System, stats};
use krok_tests::{data_files, data_or_skip, load, msft_site};
use std::collections::BTreeMap;

const MSFT_REFERENCE_MEDIAN_M: f64 = 5.74;
const IPIN_REFERENCE_MEDIAN_M: f64 = 5.13;

/// Checkpoint errors of each log (every checkpoint after the first).
fn errors(files: &[std::path::PathBuf], system: System) -> Vec<(std::path::PathBuf, Vec<f64>)> {
    let opts = TrackOptions { system, ..TrackOptions::default() };
    files
        .iter()
        .map(|p| {
            let s = load(p).session;
            let t = track(&s, &opts).unwrap_or_else(|e| panic!("{}: {e}", p.display())).track;
            let e = evaluate(&t, &s.checkpoints).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert_eq!(e.checkpoints.len(), s.checkpoints.len() - 1, "{}: every later checkpoint scored", p.display());
            (p.clone(), e.checkpoints.iter().map(|c| c.error_m).collect())
        })
        .collect()
}

fn pooled(per_log: &[(std::path::PathBuf, Vec<f64>)]) -> Vec<f64> {
    per_log.iter().flat_map(|(_, e)| e.iter().copied()).collect()
}

fn median(v: &[f64]) -> f64 {
    stats::percentile(v, 50.0).expect("some checkpoints")
}

#[test]
fn msft_system_b_beats_the_reference_pdr_pooled_and_on_two_of_three_sites() {
    let d = data_or_skip!();
    let files = data_files(&d, "msft-indoor");
    assert_eq!(files.len(), 27, "the 27 vendored MSFT paths");
    let per_log = errors(&files, System::B);
    let all = pooled(&per_log);
    let (m, p75) = (median(&all), stats::percentile(&all, 75.0).unwrap());
    println!("MSFT System B: n {} median {m:.2} m P75 {p75:.2} m", all.len());
    assert!(m < MSFT_REFERENCE_MEDIAN_M, "median {m:.2} m vs reference {MSFT_REFERENCE_MEDIAN_M} m");
    // Measured 3.01 / 4.24 m with the adaptive detector (the thesis's: 3.20 / 4.63 m).
    assert!(m <= 3.6, "median {m:.2} m regressed (measured 3.01 m)");
    assert!(p75 <= 5.0, "P75 {p75:.2} m regressed (measured 4.24 m; reference 9.70 m)");
    // Per site, against the reference's per-site medians (site1/F1 8.89, site2/F4 3.80, site2/F8 2.92).
    let mut by_site: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (p, e) in &per_log {
        by_site.entry(msft_site(p)).or_default().extend(e);
    }
    let reference = [("site1/F1", 8.89), ("site2/F4", 3.80), ("site2/F8", 2.92)];
    for (site, r) in reference {
        let m = median(&by_site[site]);
        println!("  {site}: median {m:.2} m (reference {r} m)");
        // site2/F8 is the one site where the reference is better (3.53 m vs 2.92 m measured);
        // the pooled figure is what the issue asks for, so F8 is held to its own measurement.
        let bar = if site == "site2/F8" { 3.8 } else { r };
        assert!(m < bar, "{site}: median {m:.2} m, bar {bar} m");
    }
}

#[test]
fn ipin_system_b_beats_the_reference_pdr() {
    let d = data_or_skip!();
    let files = data_files(&d, "ipin2023/logs");
    assert_eq!(files.len(), 5);
    let all = pooled(&errors(&files, System::B));
    let m = median(&all);
    println!("IPIN System B: n {} median {m:.2} m", all.len());
    assert!(m < IPIN_REFERENCE_MEDIAN_M, "median {m:.2} m vs reference {IPIN_REFERENCE_MEDIAN_M} m");
    // Measured 2.99 m (the thesis's detector 1.90 m: the default constants were fitted with
    // its step times on logs that include these five, docs/steps.md).
    assert!(m <= 4.9, "median {m:.2} m regressed (measured 2.99 m)");
}

#[test]
fn ipin_walkers_standing_at_a_landmark_walk_little() {
    // The 37 walks stop 39 times: two consecutive checkpoints at one spot. Whatever the
    // detector counts there is walked distance that never happened (the walker shuffles or
    // turns in place). Measured: 66 steps in all with the adaptive detector (113 before the
    // session-cycle floor; the thesis's detector, which misses gentle steps, 17).
    let d = data_or_skip!();
    let mut files = data_files(&d, "ipin2023/logs");
    files.extend(data_files(&d, "ipin2023/more"));
    assert_eq!(files.len(), 37);
    let (mut stops, mut steps) = (0, 0);
    for p in &files {
        let s = load(p).session;
        let t = track(&s, &TrackOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", p.display())).track;
        let e = evaluate(&t, &s.checkpoints).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        for g in e.segments.iter().filter(|g| g.straight_m < 1.0) {
            stops += 1;
            steps += g.steps;
        }
    }
    println!("IPIN: {steps} steps counted over {stops} stops at a landmark");
    assert_eq!(stops, 39);
    assert!(steps <= 73, "{steps} steps while standing (measured 66)");
}

#[test]
fn system_a_runs_on_every_real_log_and_holds_its_measured_accuracy() {
    let d = data_or_skip!();
    let msft = pooled(&errors(&data_files(&d, "msft-indoor"), System::A));
    let ipin = pooled(&errors(&data_files(&d, "ipin2023/logs"), System::A));
    let (m, i) = (median(&msft), median(&ipin));
    println!("System A: MSFT median {m:.2} m, IPIN median {i:.2} m");
    // Measured 4.04 m and 4.39 m (with the thesis's step detector on the logs without Android
    // step events: 4.45 / 4.21 m): the thesis's compass + gyro filter, weaker than System B.
    assert!(m <= 4.9, "MSFT median {m:.2} m");
    assert!(i <= 4.9, "IPIN median {i:.2} m");
}

#[test]
fn gnsslogger_excerpts_without_motion_data_are_a_clear_error_not_an_empty_track() {
    // The vendored GnssLogger excerpts hold GNSS and raw measurements, and at most a fraction
    // of a second of IMU: no walk to dead-reckon.
    let d = data_or_skip!();
    let files = data_files(&d, "gnsslogger");
    assert_eq!(files.len(), 3);
    let opts = TrackOptions { start: "37.42,-122.08".parse().unwrap(), ..TrackOptions::default() };
    for p in files {
        let s = load(&p).session;
        let err = track(&s, &opts).expect_err("no walk in these excerpts").to_string();
        assert!(err.contains("motion") || err.contains("accelerometer"), "{}: {err}", p.display());
    }
}
