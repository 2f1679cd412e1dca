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
    assert!(m <= 3.6, "median {m:.2} m regressed (measured 3.23 m)");
    assert!(p75 <= 5.0, "P75 {p75:.2} m regressed (measured 4.51 m; reference 9.70 m)");
    // Per site, against the reference's per-site medians (site1/F1 8.89, site2/F4 3.80, site2/F8 2.92).
    let mut by_site: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (p, e) in &per_log {
        by_site.entry(msft_site(p)).or_default().extend(e);
    }
    let reference = [("site1/F1", 8.89), ("site2/F4", 3.80), ("site2/F8", 2.92)];
    for (site, r) in reference {
        let m = median(&by_site[site]);
        println!("  {site}: median {m:.2} m (reference {r} m)");
        // site2/F8 is the one site where the reference is better (3.46 m vs 2.92 m measured);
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
    assert!(m <= 4.9, "median {m:.2} m regressed (measured 4.46 m)");
}

#[test]
fn system_a_runs_on_every_real_log_and_holds_its_measured_accuracy() {
    let d = data_or_skip!();
    let msft = pooled(&errors(&data_files(&d, "msft-indoor"), System::A));
    let ipin = pooled(&errors(&data_files(&d, "ipin2023/logs"), System::A));
    let (m, i) = (median(&msft), median(&ipin));
    println!("System A: MSFT median {m:.2} m, IPIN median {i:.2} m");
    // Measured 4.45 m and 4.40 m: the thesis's compass + gyro filter, weaker than System B
    // on MSFT (as in the thesis), level with it on IPIN; ~10 % margin.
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
