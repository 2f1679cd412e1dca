//! What a new user meets: outputs that are whole or untouched, a start found without being
//! told, errors that name the CLI's own flag, and the HuMoLiRe folder format.

use krok_engine::simulate::{GnssLoggerLayout, SimOptions, simulate, to_gnsslogger_uncal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn krok(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_krok")).args(args).output().expect("run krok")
}

fn tmp(name: &str) -> krok_testdata::Scratch {
    krok_testdata::scratch(&format!("cli2-{name}"))
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "krok failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The simulator's `turns` walk as a GnssLogger log (uncalibrated IMU + fixes), and the same
/// without its fixes.
fn gnsslogger_logs(dir: &Path) -> (PathBuf, PathBuf) {
    let sim = simulate("turns", &SimOptions { seed: 3, ..SimOptions::default() }).unwrap();
    let text = to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1).unwrap();
    let with = dir.join("with_fixes.txt");
    std::fs::write(&with, &text).unwrap();
    let without = dir.join("no_fixes.txt");
    std::fs::write(&without, text.lines().filter(|l| !l.starts_with("Fix,")).map(|l| format!("{l}\n")).collect::<String>()).unwrap();
    (with, without)
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn a_log_with_fixes_starts_at_its_first_good_fix_without_start() {
    let dir = tmp("fix");
    let (with, _) = gnsslogger_logs(&dir);
    let csv = ok(&krok(&["track", with.to_str().unwrap()]));
    let first: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    // The first Fix line of the log (GnssLogger v3.1 column 3, 4).
    let text = std::fs::read_to_string(&with).unwrap();
    let fix: Vec<&str> = text.lines().find(|l| l.starts_with("Fix,")).unwrap().split(',').collect();
    let close = |a: &str, b: &str| (a.parse::<f64>().unwrap() - b.parse::<f64>().unwrap()).abs() < 1e-6;
    assert!(close(first[1], fix[2]) && close(first[2], fix[3]), "{first:?} vs {fix:?}");
    assert!(csv.lines().count() > 90, "a walk, not a one-row track");
    // GPX needs an anchor: the fix is one.
    assert!(ok(&krok(&["track", with.to_str().unwrap(), "--output", "gpx"])).contains("<trkpt"));
}

#[test]
fn no_start_names_the_flag_and_a_failed_run_leaves_the_old_file() {
    let dir = tmp("keep");
    let (with, without) = gnsslogger_logs(&dir);
    let out = dir.join("track.csv");
    std::fs::write(&out, "the previous track\n").unwrap();
    let o = krok(&["track", without.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("no usable GNSS fix") && err.contains("--start LAT,LON"), "{err}");
    assert!(!err.contains("start_lat"), "the API's fields are not the CLI's: {err}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "the previous track\n");
    // A run that succeeds replaces it, and leaves no temporary file behind.
    ok(&krok(&["track", with.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("t,lat,lon"));
    assert_eq!(names(&dir), ["no_fixes.txt", "track.csv", "with_fixes.txt"]);
}

#[test]
fn an_output_that_fails_while_written_leaves_the_old_file() {
    // A local-frame log (the simulator's walk with checkpoints in local metres only) has no
    // lat/lon: GeoJSON fails once writing has begun. The old file must survive that too.
    let dir = tmp("anchor");
    let sim = simulate("straight", &SimOptions::default()).unwrap();
    let log = dir.join("walk");
    std::fs::create_dir_all(&log).unwrap();
    for (name, text) in &sim.files {
        let text = if name.ends_with("-checkpoints.csv") {
            // Keep east_m/north_m only: a log whose ground truth is in its own frame.
            text.lines()
                .map(|l| {
                    let f: Vec<&str> = l.split(',').collect();
                    format!("{},{},{}\n", f[0], f[3], f[4])
                })
                .collect()
        } else if name.ends_with("-gnss.csv") {
            continue;
        } else {
            text.clone()
        };
        std::fs::write(log.join(name), text).unwrap();
    }
    let out = dir.join("walk.geojson");
    std::fs::write(&out, "{}\n").unwrap();
    let o = krok(&["track", log.to_str().unwrap(), "--output", "geojson", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("anchor") && stderr(&o).contains("--start LAT,LON"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "{}\n");
    assert_eq!(names(&dir), ["walk", "walk.geojson"]);
}

#[test]
fn out_dir_keeps_the_previous_output_of_a_log_that_fails() {
    let dir = tmp("outdir");
    let (with, without) = gnsslogger_logs(&dir);
    let outs = dir.join("out");
    std::fs::create_dir_all(&outs).unwrap();
    std::fs::write(outs.join("no_fixes.csv"), "old\n").unwrap();
    let o = krok(&["track", with.to_str().unwrap(), without.to_str().unwrap(), "--out-dir", outs.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("1 of 2 logs failed"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(outs.join("no_fixes.csv")).unwrap(), "old\n");
    assert!(std::fs::read_to_string(outs.join("with_fixes.csv")).unwrap().starts_with("t,lat,lon"));
    assert_eq!(names(&outs), ["no_fixes.csv", "with_fixes.csv"]);
}

#[test]
fn humolire_folders_track_and_eval_at_every_keypoint() {
    let data = krok_testdata::data_or_skip!();
    let seq = data.join("humolire/data/imus/1/forward");
    let csv = ok(&krok(&["track", seq.to_str().unwrap()]));
    // Starts at keypoints.json's starting_position, in the map's metres, no lat/lon.
    let first: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!((first[1], first[2]), ("", ""));
    assert!((first[3].parse::<f64>().unwrap() - 7.21875).abs() < 1e-3 && (first[4].parse::<f64>().unwrap() - 6.4296875).abs() < 1e-3, "{first:?}");
    let v: serde_json::Value = serde_json::from_str(&ok(&krok(&["eval", seq.to_str().unwrap(), "--format", "humolire", "--json"]))).unwrap();
    let log = &v["logs"][0];
    assert_eq!(log["checkpoints"].as_array().unwrap().len(), 16, "every keypoint scored");
    // Measured 3.78 m (tests/humolire.rs has the per-walk figures).
    assert!(log["errors"]["median"].as_f64().unwrap() < 4.2, "{}", log["errors"]);
    let o = krok(&["track", seq.to_str().unwrap(), "--output", "gpx"]);
    assert!(!o.status.success() && stderr(&o).contains("--start"));
}
