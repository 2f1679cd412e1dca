//! The `krok` command line contract, driven as a user would.

use std::path::Path;
use std::process::{Command, Output};

fn krok(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_krok")).args(args).output().expect("run krok")
}

fn tmp(name: &str) -> krok_testdata::Scratch {
    krok_testdata::scratch(&format!("cli-{name}"))
}

/// A real log in the data directory (`KROK_DATA_DIR`), as stored (`.txt` or `.txt.gz`).
fn data(d: &Path, rel: &str) -> String {
    krok_testdata::find(d, rel).display().to_string()
}

fn stdout(o: &Output) -> String {
    assert!(o.status.success(), "krok failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

#[test]
fn simulate_then_track_writes_the_documented_csv() {
    let dir = tmp("fel");
    let sim = dir.join("fel");
    stdout(&krok(&["simulate", "--scenario", "fel", "--seed", "2", "--out", sim.to_str().unwrap()]));
    let csv = stdout(&krok(&["track", sim.to_str().unwrap()]));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,lat,lon,east_m,north_m,up_m,floor,heading_deg"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // One row for the start and one per step (the course has 316 steps; within 2 %).
    assert!((310..=322).contains(&rows.len()), "{} rows", rows.len());
    // The start is the first checkpoint: Prague, floor 4, at the origin of its local frame.
    let first = &rows[0];
    let (lat, lon): (f64, f64) = (first[1].parse().unwrap(), first[2].parse().unwrap());
    assert!((lat - 50.1029).abs() < 1e-6 && (lon - 14.3925).abs() < 1e-6, "{first:?}");
    assert_eq!(first[6], "4");
    assert!(rows.iter().all(|r| r.len() == 8 && r[5].parse::<f64>().is_ok()));

    let geo = stdout(&krok(&["track", sim.to_str().unwrap(), "--output", "geojson"]));
    let v: serde_json::Value = serde_json::from_str(&geo).unwrap();
    assert_eq!(v["type"], "FeatureCollection");
    let gpx = stdout(&krok(&["track", sim.to_str().unwrap(), "--output", "gpx", "--system", "a"]));
    assert!(gpx.contains("<gpx") && gpx.contains("<trkpt"));
}

#[test]
fn msft_track_is_in_the_waypoint_frame_without_lat_lon() {
    let d = krok_testdata::data_or_skip!();
    let f = data(&d, "msft-indoor/site2/F8/path_data_files/5ddbb912c5b77e0006b17a4d.txt.gz");
    let csv = stdout(&krok(&["track", &f]));
    let start: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    // MSFT: t in unix seconds, no geodetic anchor, east/north = the first waypoint.
    assert!(start[0].parse::<f64>().unwrap() > 1.5e9);
    assert_eq!((start[1], start[2]), ("", ""));
    assert!(start[3].parse::<f64>().unwrap() > 0.0);
    // GeoJSON needs an anchor: a clear error, not an empty file.
    let o = krok(&["track", &f, "--output", "geojson"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("anchor") || String::from_utf8_lossy(&o.stderr).contains("--start"));
}

#[test]
fn eval_json_has_the_thesis_summary() {
    let d = krok_testdata::data_or_skip!();
    let f = data(&d, "ipin2023/logs/IPIN2023_T3_TrainingTrial01_repetition01.txt.gz");
    let out = stdout(&krok(&["eval", &f, "--json"]));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let log = &v["logs"][0];
    for key in ["steps", "walked_m", "end_error_m", "end_error_pct", "checkpoints", "errors"] {
        assert!(!log[key].is_null(), "missing {key} in {log}");
    }
    for key in ["mean", "median", "p75", "p95"] {
        assert!(log["errors"][key].as_f64().is_some(), "errors.{key}");
    }
    let text = stdout(&krok(&["eval", &f, "--system", "a"]));
    assert!(text.contains("end-point error") && text.contains("median"));
}

/// The simulated FEL course: the staircase segments (checkpoints 1.2 m apart at the foot and
/// head of a U-shaped stair) are compared with the simulator's true walked length, not the
/// straight line; text and JSON print the same columns.
#[test]
fn eval_compares_segments_with_the_walked_truth() {
    let dir = tmp("fel-eval");
    let sim = dir.join("fel");
    stdout(&krok(&["simulate", "--scenario", "fel", "--out", sim.to_str().unwrap()]));
    // The simulator's own per-step truth, summed between the checkpoints' times.
    let file = |suffix: &str| {
        let p = std::fs::read_dir(&sim).unwrap().flatten().map(|e| e.path()).find(|p| p.to_string_lossy().ends_with(suffix)).unwrap();
        std::fs::read_to_string(p).unwrap()
    };
    let cp_t: Vec<i64> = file("-checkpoints.csv").lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    let steps: Vec<(i64, f64)> = file("-truth.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[7].parse().unwrap())
        })
        .collect();
    let walked = |a: i64, b: i64| steps.iter().filter(|(t, _)| *t > a && *t <= b).map(|s| s.1).sum::<f64>();
    let v: serde_json::Value = serde_json::from_str(&stdout(&krok(&["eval", sim.to_str().unwrap(), "--json"]))).unwrap();
    let segs = v["logs"][0]["segments"].as_array().unwrap();
    assert_eq!(segs.len(), cp_t.len() - 1);
    let stairs: Vec<&serde_json::Value> = segs.iter().filter(|g| g["straight_m"].as_f64().unwrap() < 2.0).collect();
    assert_eq!(stairs.len(), 2, "two staircase segments");
    for g in segs {
        let (i, j) = (g["from"].as_u64().unwrap() as usize, g["to"].as_u64().unwrap() as usize);
        let truth = g["truth_walked_m"].as_f64().unwrap();
        // Within a step of the truth summed here (a checkpoint can fall inside a step).
        assert!((truth - walked(cp_t[i], cp_t[j])).abs() < 0.8, "{g}");
        assert_eq!(g["distance_basis"], "walked", "{g}");
        let pct = g["distance_error_pct"].as_f64().unwrap();
        let measured = g["measured_m"].as_f64().unwrap();
        assert!((pct - 100.0 * (measured - truth) / truth).abs() < 1e-6, "{g}");
    }
    for g in &stairs {
        assert_eq!(g["straight"], false, "{g}");
        assert!(g["walked_straight_ratio"].as_f64().unwrap() > 10.0, "{g}");
        assert!(g["distance_error_pct"].as_f64().unwrap().abs() < 200.0, "against the walked length, not thousands of %: {g}");
    }
    let text = stdout(&krok(&["eval", sim.to_str().unwrap()]));
    let header = text.lines().find(|l| l.contains("segment")).unwrap();
    for col in ["measured_m", "truth_walked_m", "straight_m", "walk/str", "vs", "dist_err%"] {
        assert!(header.split_whitespace().any(|c| c == col), "{col} in {header}");
    }
    let row = text.lines().find(|l| l.trim_start().starts_with(&format!("{}-{}", stairs[0]["from"], stairs[0]["to"]))).unwrap();
    assert!(row.contains("walked") && row.contains(&format!("{:.2}", stairs[0]["truth_walked_m"].as_f64().unwrap())), "{row}");
}

#[test]
fn bad_input_is_a_clear_error_with_the_line_number() {
    let d = krok_testdata::data_or_skip!();
    let dir = tmp("bad");
    // No motion data at all.
    let f = dir.join("gnss-only.txt");
    std::fs::copy(data(&d, "gnsslogger/pixel6.txt"), &f).unwrap();
    let o = krok(&["track", f.to_str().unwrap(), "--start", "37.4,-122.1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no usable motion data"), "{}", String::from_utf8_lossy(&o.stderr));
    // A corrupt number: skipped by default, fatal with --strict, naming file and line.
    let sim = dir.join("sim");
    stdout(&krok(&["simulate", "--scenario", "straight", "--out", sim.to_str().unwrap()]));
    let acc = std::fs::read_dir(&sim).unwrap().flatten().map(|e| e.path()).find(|p| p.to_string_lossy().ends_with("-accelerometer.csv")).unwrap();
    let text = std::fs::read_to_string(&acc).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[10] = "1493893267100000000,0.1,zz,9.8".into();
    std::fs::write(&acc, lines.join("\n") + "\n").unwrap();
    stdout(&krok(&["track", sim.to_str().unwrap()]));
    let o = krok(&["track", sim.to_str().unwrap(), "--strict"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("accelerometer.csv:11:") && err.contains("\"zz\" is not a number"), "{err}");
    // Bad options name themselves.
    let o = krok(&["track", sim.to_str().unwrap(), "--start", "91,0"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("latitude"));
}

#[test]
fn several_logs_go_to_an_out_dir_in_parallel() {
    let d = krok_testdata::data_or_skip!();
    let dir = tmp("many");
    let a = data(&d, "msft-indoor/site2/F8/path_data_files/5ddbb912c5b77e0006b17a4d.txt.gz");
    let b = data(&d, "msft-indoor/site2/F8/path_data_files/5ddbb8dac5b77e0006b17a3f.txt.gz");
    let o = krok(&["track", &a, &b]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--out-dir"));
    let out = dir.join("out");
    stdout(&krok(&["track", &a, &b, "--out-dir", out.to_str().unwrap(), "--jobs", "2"]));
    for n in ["5ddbb912c5b77e0006b17a4d.csv", "5ddbb8dac5b77e0006b17a3f.csv"] {
        let one = std::fs::read_to_string(out.join(n)).unwrap();
        assert!(one.starts_with("t,lat,lon"));
    }
    // Same result as one log at a time.
    assert_eq!(std::fs::read_to_string(out.join("5ddbb912c5b77e0006b17a4d.csv")).unwrap(), stdout(&krok(&["track", &a])));
}

#[test]
fn radiomap_build_then_eval_with_a_strategy() {
    let d = krok_testdata::data_or_skip!();
    let dir = tmp("radiomap");
    let map = dir.join("map.json");
    let trial = |n: &str| data(&d, &format!("ipin2023/logs/IPIN2023_T3_TrainingTrial{n}.txt.gz"));
    let (a, b, c) = (trial("04_repetition03"), trial("25_repetition03"), trial("52_repetition01"));
    let o = krok(&["radiomap", "build", &a, &b, "--out", map.to_str().unwrap(), "--site", "ipin"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&map).unwrap()).unwrap();
    assert_eq!(m["site"], "ipin");
    assert!(m["fingerprints"].as_array().unwrap().len() > 100);
    let out = stdout(&krok(&["eval", &c, "--strategy", "fused", "--radio-map", map.to_str().unwrap(), "--json"]));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["strategy"], "fused");
    let log = &v["logs"][0];
    assert!(log["ipin_score_m"].as_f64().unwrap() < 10.0);
    // Every fix with its verdict, as in the API's report, and the aids' sums agree with them.
    let (gnss, wifi) = (log["gnss_fixes"].as_array().unwrap(), log["wifi_fixes"].as_array().unwrap());
    assert!(!gnss.is_empty() && !wifi.is_empty(), "{log}");
    for f in gnss.iter().chain(wifi) {
        if f["used"].as_bool().unwrap() {
            assert!(f["effective_sd_m"].as_f64().unwrap() > 0.0, "{f}");
        } else if f.get("accuracy_m").is_some() {
            assert!(f["reason"].is_string(), "a refused GNSS fix says why: {f}");
        }
    }
    let used = |fixes: &[serde_json::Value]| fixes.iter().filter(|f| f["used"] == true).count();
    let aid = |name: &str| log["aids"].as_array().unwrap().iter().find(|a| a["aid"] == name).cloned().unwrap();
    for (name, fixes) in [("gnss", gnss), ("wifi", wifi)] {
        assert_eq!(aid(name)["offered"].as_u64().unwrap() as usize, fixes.len(), "{name}");
        assert_eq!(aid(name)["used"].as_u64().unwrap() as usize, used(fixes), "{name}");
    }
    assert!(used(gnss) > 0 && used(wifi) > 0);
    let text = stdout(&krok(&["eval", &c, "--strategy", "fused", "--radio-map", map.to_str().unwrap()]));
    assert!(text.contains(&format!("aid wifi: {} of {} fixes used", used(wifi), wifi.len())), "{text}");
    // wifi without a map is refused with a message naming the option.
    let o = krok(&["eval", &c, "--strategy", "wifi"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--radio-map"));
}

/// `krok radiomap build --from-fused` grows a map (`--radio-map`) from a log with no
/// checkpoint but its start, placed on its fused track.
#[test]
fn radiomap_grows_from_a_log_nobody_surveyed() {
    let d = krok_testdata::data_or_skip!();
    let dir = tmp("crowd");
    let (seed, grown) = (dir.join("seed.json"), dir.join("grown.json"));
    let a = data(&d, "ipin2023/logs/IPIN2023_T3_TrainingTrial01_repetition01.txt.gz");
    assert!(krok(&["radiomap", "build", &a, "--out", seed.to_str().unwrap()]).status.success());
    // Repetition 02 with its first POSI (the start) only.
    let text = String::from_utf8(krok_testdata::read_plain(&krok_testdata::find(&d, "ipin2023/more/IPIN2023_T3_TrainingTrial01_repetition02.txt.gz"))).unwrap();
    let mut seen = false;
    let kept: Vec<&str> = text
        .lines()
        .filter(|l| {
            let posi = l.starts_with("POSI;");
            let keep = !posi || !seen;
            seen |= posi;
            keep
        })
        .collect();
    let crowd = dir.join("unsurveyed.txt");
    std::fs::write(&crowd, kept.join("\n") + "\n").unwrap();
    let c = crowd.to_str().unwrap();
    // Without --from-fused it is refused, saying why.
    let o = krok(&["radiomap", "build", c, "--out", grown.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("checkpoint"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = krok(&["radiomap", "build", "--radio-map", seed.to_str().unwrap(), "--from-fused", c, "--out", grown.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("placed by its fused track"), "{err}");
    let count = |p: &Path| -> Vec<serde_json::Value> {
        let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        m["fingerprints"].as_array().unwrap().clone()
    };
    let (s, g) = (count(&seed), count(&grown));
    assert!(g.len() > s.len() + 20, "{} -> {} fingerprints: {err}", s.len(), g.len());
    // Every fingerprint has its UTC time (IPIN logs map to UTC): June 2023.
    assert!(g.iter().all(|f| f["t_unix"].as_f64().is_some_and(|t| (1.685e9..1.688e9).contains(&t))));
    // A bad option names itself.
    let o = krok(&["radiomap", "build", "--from-fused", "--max-pos-sd-m", "0", c, "--out", grown.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--max-pos-sd-m"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn evaluate_leave_one_trial_out_fits_on_the_other_trials() {
    let d = krok_testdata::data_or_skip!();
    let out = tmp("folds");
    let logs = d.join("ipin2023/logs");
    let o = krok(&["evaluate", logs.to_str().unwrap(), "--folds", "trial", "--systems", "b", "--out", out.to_str().unwrap()]);
    let md = stdout(&o);
    assert!(md.contains("## Leave one trial out"), "{md}");
    // The five trials of ipin2023/logs, each held out once, then the pooled and the
    // labelled in-sample rows.
    for t in ["01", "04", "22", "25", "52"] {
        assert!(md.contains(&format!("| trial {t} | 1 |")), "trial {t} missing:\n{md}");
    }
    assert!(md.contains("| **all, held out** | 5 |") && md.contains("in-sample (fitted on these logs)"), "{md}");
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (log, fold) = (0, header.iter().position(|h| *h == "fold").expect("fold column"));
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let trial = &f[log][f[log].find("Trial").unwrap() + 5..][..2];
        assert_eq!(f[fold], format!("trial {trial}"), "{l}");
    }
    // A grouping the logs cannot tell is a clear error naming it.
    let o = krok(&["evaluate", logs.to_str().unwrap(), "--folds", "walker", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("walker"), "{err}");
}

/// `krok evaluate` holds `fused` to the best of its single aids per log (issue #11's "within
/// 5 % of the best aid"), in report.md and report.json, from the runs it scored.
#[test]
fn evaluate_compares_fused_with_its_best_aid() {
    let dir = tmp("fused-vs-best");
    let (logs, out) = (dir.join("logs"), dir.join("out"));
    for s in ["turns", "straight"] {
        stdout(&krok(&["simulate", "--scenario", s, "--out", logs.join(s).to_str().unwrap()]));
    }
    let md = stdout(&krok(&["evaluate", logs.to_str().unwrap(), "--strategies", "pdr,gnss,fused", "--systems", "b", "--out", out.to_str().unwrap()]));
    assert!(md.contains("## fused against its best aid") && md.contains("of its best aid (pdr, gnss) or better on"), "{md}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = v["fused_vs_best"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    let score = |log: &str, strategy: &str| {
        let run = v["runs"].as_array().unwrap().iter().find(|r| r["log"] == log && r["strategy"] == strategy).unwrap();
        run["eval"]["ipin_score_m"].as_f64().unwrap()
    };
    for r in rows {
        let log = r["log"].as_str().unwrap();
        let (pdr, gnss, fused) = (score(log, "pdr"), score(log, "gnss"), score(log, "fused"));
        let best = pdr.min(gnss);
        assert_eq!(r["best_aid"], if gnss < pdr { "gnss" } else { "pdr" }, "{r}");
        assert!((r["best_m"].as_f64().unwrap() - best).abs() < 1e-9 && (r["fused_m"].as_f64().unwrap() - fused).abs() < 1e-9, "{r}");
        assert_eq!(r["within"], fused <= 1.05 * best, "{r}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## fused against its best aid"), "{report}");
}

/// `krok evaluate --baseline` scores each log × strategy × system against an earlier
/// evaluation's runs.csv: the same options give the same scores (nothing better or worse),
/// other options give each run's before (the baseline's score) and after (this one's).
#[test]
fn evaluate_against_a_baseline_matches_every_run_before_and_after() {
    let dir = tmp("baseline");
    let (logs, first, same, other) = (dir.join("logs"), dir.join("first"), dir.join("same"), dir.join("other"));
    for s in ["turns", "straight"] {
        stdout(&krok(&["simulate", "--scenario", s, "--out", logs.join(s).to_str().unwrap()]));
    }
    let evaluate = |out: &Path, extra: &[&str]| {
        let mut args = vec!["evaluate", logs.to_str().unwrap(), "--strategies", "pdr,gnss", "--systems", "b", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        stdout(&krok(&args));
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
    };
    let base = evaluate(&first, &[]);
    let score = |v: &serde_json::Value, log: &str, strategy: &str| {
        let run = v["runs"].as_array().unwrap().iter().find(|r| r["log"] == log && r["strategy"] == strategy).unwrap();
        run["eval"]["ipin_score_m"].as_f64().unwrap()
    };
    // The same options against the folder: every run matched, nothing moved.
    let v = evaluate(&same, &["--baseline", first.to_str().unwrap()]);
    let groups = v["baseline"]["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2, "{groups:?}");
    for g in groups {
        assert_eq!((g["runs"].as_u64(), g["better"].as_u64(), g["worse"].as_u64()), (Some(2), Some(0), Some(0)), "{g}");
        assert!((g["mean_before"].as_f64().unwrap() - g["mean_after"].as_f64().unwrap()).abs() < 1e-3, "{g}");
    }
    assert_eq!((v["baseline"]["only_now"].as_u64(), v["baseline"]["only_before"].as_u64()), (Some(0), Some(0)));
    // Other options against the file: before is the baseline's score (to the CSV's 3
    // decimals), after this evaluation's.
    let v = evaluate(&other, &["--baseline", first.join("runs.csv").to_str().unwrap(), "--step-detector", "thesis"]);
    let runs = v["baseline"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "{runs:?}");
    for r in runs {
        let (log, strategy) = (r["log"].as_str().unwrap(), r["strategy"].as_str().unwrap());
        assert_eq!(r["metric"], "ipin_score_m");
        assert!((r["before"].as_f64().unwrap() - score(&base, log, strategy)).abs() < 6e-4, "{r}");
        assert!((r["after"].as_f64().unwrap() - score(&v, log, strategy)).abs() < 1e-9, "{r}");
    }
    let md = std::fs::read_to_string(other.join("report.md")).unwrap();
    assert!(md.contains("## Against the baseline (") && md.contains("| pdr | b | ipin_score_m | 2 |"), "{md}");
    // A baseline that cannot be read stops before any run, naming the line and column.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "log,strategy,system,mean_m\nturns,pdr,b,1.0\nstraight,pdr,b,far\n").unwrap();
    let o = krok(&["evaluate", logs.to_str().unwrap(), "--systems", "b", "--out", dir.join("never").to_str().unwrap(), "--baseline", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("line 3") && err.contains("mean_m is \"far\""), "{err}");
    assert!(!dir.join("never").exists());
}

/// MSFT's waypoints are metres in the frame of a WGS84 plan (true north); with the plans
/// beside the logs the headings take the declination at the plan's site (−5.7°). Leave one
/// floor out, System B, pooled median at the waypoints F4 / F8 / F1, measured 2026-12-24:
/// 1.99 / 3.07 / 2.63 m with it, 2.67 / 3.02 / 2.79 m with magnetic headings (`--declination
/// off`, the same as without the plans). Issue #10's ≤ 3 m per floor: missed on F8, whose
/// field is turned ~9° west over the floor (docs/corrections.md). Bars: measured + ~10 %.
#[test]
fn evaluate_msft_leave_one_floor_out_heads_by_the_plans_declination() {
    let d = krok_testdata::data_or_skip!();
    let msft = d.join("msft-indoor");
    let run = |name: &str, extra: &[&str]| {
        let out = tmp(name);
        let mut args = vec!["evaluate", msft.to_str().unwrap(), "--folds", "floor", "--systems", "b", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let md = stdout(&krok(&args));
        // Rows `| site/F4 | logs | model | fit | steps | step error | distance error | median / P75 | score |`.
        let median = |floor: &str| -> f64 {
            let row = md.lines().find(|l| l.split('|').nth(1).is_some_and(|c| c.trim().ends_with(floor))).unwrap_or_else(|| panic!("{floor} missing:\n{md}"));
            row.split('|').nth(8).and_then(|c| c.split('/').next()).and_then(|v| v.trim().parse().ok()).unwrap_or_else(|| panic!("{row}"))
        };
        (["/F4", "/F8", "/F1"].map(median), std::fs::read_to_string(out.join("runs.csv")).unwrap())
    };
    let (sited, sited_runs) = run("msft-sited", &["--plans-beside-logs"]);
    let (magnetic, magnetic_runs) = run("msft-magnetic", &["--plans-beside-logs", "--declination", "off"]);
    let (_, plain_runs) = run("msft-plain", &[]);
    println!("F4 / F8 / F1 median: declination at the plan's site {sited:.2?}, magnetic {magnetic:.2?}");
    assert_eq!(magnetic_runs, plain_runs, "without the declination the plans change nothing (PDR alone)");
    assert_ne!(sited_runs, plain_runs);
    for (floor, m, bar) in [("F4", sited[0], 2.2), ("F8", sited[1], 3.4), ("F1", sited[2], 2.9)] {
        assert!(m <= bar, "{floor}: median {m:.2} m, bar {bar} m");
    }
    assert!(sited[0] < magnetic[0] && sited[2] < magnetic[2], "F4 and F1 gain: {sited:?} vs {magnetic:?}");
    // Without a plan the track says its headings are magnetic; with one, it does not.
    let floor = msft.join("site2/F8");
    let log = data(&d, "msft-indoor/site2/F8/path_data_files/5dd5f976d48f840006f14b95.txt");
    let plan = floor.join("geojson_map.json");
    let warned = |extra: &[&str]| {
        let mut args = vec!["eval", log.as_str(), "--json"];
        args.extend_from_slice(extra);
        let v: serde_json::Value = serde_json::from_str(&stdout(&krok(&args))).unwrap();
        v["logs"][0]["warnings"].as_array().expect("warnings").iter().any(|w| w.as_str().is_some_and(|w| w.starts_with("headings are magnetic")))
    };
    assert!(warned(&[]), "no plan: magnetic headings are said");
    assert!(!warned(&["--floor-plan", plan.to_str().unwrap()]), "the plan's site gives the declination");
    assert!(!warned(&["--declination", "off"]), "asked for magnetic headings: nothing to warn of");
}

#[test]
fn simulate_a_poor_gyro_and_eval_says_how_the_heading_was_made() {
    let sim = tmp("poor-gyro");
    let dir = sim.to_str().unwrap();
    stdout(&krok(&["simulate", "--scenario", "fel", "--seed", "3", "--gyro-bias-dps", "1", "--gyro-scale", "1.02", "--still", "6", "--out", dir]));
    let v: serde_json::Value = serde_json::from_str(&stdout(&krok(&["eval", dir, "--json"]))).unwrap();
    let source = v["logs"][0]["heading_source"].as_str().unwrap();
    assert!(source.starts_with("auto:") && source.contains("rest stretches") && source.contains("magnetometer compass"), "{source}");
    let text = stdout(&krok(&["eval", dir, "--attitude", "ahrs"]));
    assert!(text.contains("heading: AHRS (no magnetometer), raw gyro"), "{text}");
    let o = krok(&["simulate", "--scenario", "fel", "--gyro-scale", "3", "--out", dir]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--gyro-scale must be between 0.5 and 1.5"));
}
