//! End-to-end checks of simulated logs, read back from the CSV text the simulator writes.

use super::*;
use std::collections::HashMap;

/// A parsed CSV: numeric columns by name (non-numbers are NaN) and raw text cells.
struct Csv {
    cols: HashMap<String, Vec<f64>>,
    text: HashMap<String, Vec<String>>,
}

impl Csv {
    fn parse(s: &str) -> Csv {
        let mut lines = s.lines();
        let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
        let mut cols: HashMap<String, Vec<f64>> = header.iter().map(|h| (h.clone(), Vec::new())).collect();
        let mut text: HashMap<String, Vec<String>> = header.iter().map(|h| (h.clone(), Vec::new())).collect();
        for line in lines {
            let cells: Vec<&str> = line.split(',').collect();
            assert_eq!(cells.len(), header.len(), "row width: {line}");
            for (h, c) in header.iter().zip(cells) {
                cols.get_mut(h).unwrap().push(c.parse().unwrap_or(f64::NAN));
                text.get_mut(h).unwrap().push(c.to_string());
            }
        }
        Csv { cols, text }
    }
    fn col(&self, name: &str) -> &[f64] {
        self.cols.get(name).unwrap_or_else(|| panic!("no column {name}"))
    }
    /// Seconds from the session start of `timestamp_ns`.
    fn t(&self, start_ns: i64) -> Vec<f64> {
        self.text["timestamp_ns"].iter().map(|s| (s.parse::<i64>().unwrap() - start_ns) as f64 / 1e9).collect()
    }
    fn len(&self) -> usize {
        self.text["timestamp_ns"].len()
    }
}

fn sim(name: &str, seed: u64) -> Simulation {
    simulate(name, &SimOptions { seed, ..Default::default() }).unwrap()
}

fn csv(s: &Simulation, sensor: &str) -> Csv {
    Csv::parse(s.file(sensor).unwrap_or_else(|| panic!("no {sensor} file")))
}

fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v.into_iter().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n as f64
}

fn std(v: &[f64]) -> f64 {
    let m = mean(v.iter().copied());
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// End of the initial still phase: the first step's start.
fn first_move(s: &Simulation) -> f64 {
    let st = &s.truth.steps[0];
    st.t - st.period_s
}

#[test]
fn same_seed_same_bytes_other_seed_other_log() {
    let a = sim("straight", 7);
    let b = sim("straight", 7);
    let c = sim("straight", 8);
    assert_eq!(a.files, b.files);
    assert_ne!(a.file("accelerometer"), c.file("accelerometer"));
    assert_ne!(a.truth.steps, c.truth.steps);
}

#[test]
fn files_follow_the_native_naming_and_are_time_ordered() {
    let s = sim("straight", 1);
    let names: Vec<&str> = s.files.iter().map(|(n, _)| n.as_str()).collect();
    for want in ["accelerometer", "gyroscope", "magnetometer", "pressure", "orientation", "stepdetector", "checkpoints", "gnss", "truth"] {
        assert!(names.contains(&format!("2017-05-04--10-21-07-{want}.csv").as_str()), "{want} missing from {names:?}");
    }
    for (name, text) in &s.files {
        let c = Csv::parse(text);
        let t = c.t(s.truth.start_unix_ns);
        assert!(t.windows(2).all(|w| w[1] >= w[0]), "{name} out of order");
        assert!(t.first().is_some_and(|&x| x >= 0.0), "{name} starts before the session");
    }
    // With the quirk on, some rows come out of order.
    let q = simulate("straight", &SimOptions { out_of_order_fraction: 0.01, ..Default::default() }).unwrap();
    let t = csv(&q, "accelerometer").t(q.truth.start_unix_ns);
    let late = t.windows(2).filter(|w| w[1] < w[0]).count();
    assert!(late > 10 && late < t.len() / 50, "{late} late rows of {}", t.len());
}

#[test]
fn fel_truth_matches_the_thesis_course() {
    let s = sim("fel", 3);
    let cps = &s.truth.checkpoints;
    let labels: Vec<&str> = cps.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(labels, ["1", "2", "3", "4", "1"]);
    let floors: Vec<i32> = cps.iter().map(|c| c.floor).collect();
    assert_eq!(floors, [4, 4, 7, 7, 4]);
    let leg = |a: &TruthCheckpoint, b: &TruthCheckpoint| {
        let (de, dn) = (b.east_m - a.east_m, b.north_m - a.north_m);
        (de.hypot(dn), de.atan2(dn).to_degrees().rem_euclid(360.0), b.up_m - a.up_m)
    };
    let (d12, az12, h12) = leg(&cps[0], &cps[1]);
    assert!((d12 - 39.0).abs() < 1e-6 && (az12 - 40.0).abs() < 1e-6 && h12.abs() < 1e-9, "1-2: {d12} m at {az12}°");
    let (_, _, h23) = leg(&cps[1], &cps[2]);
    assert!((h23 - 10.8).abs() < 1e-9, "2-3 rise {h23}");
    let (d34, az34, _) = leg(&cps[2], &cps[3]);
    assert!((d34 - 39.0).abs() < 1e-6 && (az34 - 220.0).abs() < 1e-6, "3-4: {d34} m at {az34}°");
    let (d41, _, h41) = leg(&cps[0], &cps[4]);
    assert!(d41 < 1e-6 && h41.abs() < 1e-9, "does not close: {d41} m, {h41} m");

    // Step counts per leg as in Table 28 (B 59.8 / 81.2 / 59.8 / 116.6, MiBand 316 total).
    let steps = &s.truth.steps;
    let between = |a: f64, b: f64| steps.iter().filter(|st| st.t > a && st.t <= b).count();
    let per_leg: Vec<usize> = cps.windows(2).map(|w| between(w[0].t, w[1].t)).collect();
    assert!((56..=63).contains(&per_leg[0]) && (56..=63).contains(&per_leg[2]), "{per_leg:?}");
    assert!((76..=86).contains(&per_leg[1]) && (108..=124).contains(&per_leg[3]), "{per_leg:?}");
    assert!((300..=320).contains(&steps.len()), "{} steps", steps.len());

    // The walker's own step-length model over its cadence gives the thesis's measured
    // 210–217 m (its a + b·f over-estimates stair steps, as the thesis found).
    let w = &s.truth.walker;
    let model: f64 = steps.iter().map(|st| w.model_length(1.0 / st.period_s)).sum();
    assert!((205.0..=222.0).contains(&model), "model length {model}");
    // Cadence as the thesis measured: 522 ms flat and up, 388 ms down.
    for (terrain, want) in [(Terrain::Flat, 0.522), (Terrain::StairsUp, 0.522), (Terrain::StairsDown, 0.388)] {
        let m = mean(steps.iter().filter(|st| st.terrain == terrain).map(|st| st.period_s));
        assert!((m - want).abs() < 0.01, "{terrain:?} period {m}");
    }
}

#[test]
fn truth_steps_integrate_to_their_positions_and_checkpoints() {
    for name in ["fel", "turns", "stairs"] {
        let s = sim(name, 5);
        let c = csv(&s, "truth");
        let (e, n, h, l) = (c.col("east_m"), c.col("north_m"), c.col("heading_deg"), c.col("step_length_m"));
        let (mut x, mut y) = (0.0, 0.0);
        for i in 0..c.len() {
            x += l[i] * h[i].to_radians().sin();
            y += l[i] * h[i].to_radians().cos();
            assert!((x - e[i]).abs() < 1e-3 && (y - n[i]).abs() < 1e-3, "{name} step {i}: ({x}, {y}) vs ({}, {})", e[i], n[i]);
        }
        // At a checkpoint's time the walker is where the checkpoint says: between the
        // surrounding steps' end points.
        for cp in &s.truth.checkpoints {
            let before = s.truth.steps.iter().rev().find(|st| st.t <= cp.t);
            let after = s.truth.steps.iter().find(|st| st.t >= cp.t);
            let (pb, pa) = (before.map_or((0.0, 0.0), |b| (b.east_m, b.north_m)), after.map(|a| (a.east_m, a.north_m)).unwrap_or((x, y)));
            let seg = (pa.0 - pb.0).hypot(pa.1 - pb.1);
            let d = (cp.east_m - pb.0).hypot(cp.north_m - pb.1) + (cp.east_m - pa.0).hypot(cp.north_m - pa.1);
            assert!(d - seg < 0.05, "{name} checkpoint {} off the track by {}", cp.label, d - seg);
        }
    }
}

#[test]
fn turns_and_stairs_checkpoints_sit_on_the_corners() {
    let s = sim("turns", 2);
    let want = [(0.0, 0.0), (0.0, 20.0), (12.0, 20.0), (12.0, 0.0), (0.0, 0.0)];
    assert_eq!(s.truth.checkpoints.len(), want.len());
    for (cp, (e, n)) in s.truth.checkpoints.iter().zip(want) {
        assert!((cp.east_m - e).abs() < 1e-6 && (cp.north_m - n).abs() < 1e-6, "{} at ({}, {})", cp.label, cp.east_m, cp.north_m);
    }
    let st = sim("stairs", 2);
    let top = &st.truth.checkpoints[2];
    assert_eq!((top.label.as_str(), top.floor), ("C", 4));
    assert!((top.up_m - 10.8).abs() < 1e-9);
    let up_steps = st.truth.steps.iter().filter(|s| s.terrain == Terrain::StairsUp).count();
    assert_eq!(up_steps, 6 * 11 + 5 * 3, "66 risers and 5 three-step landings");
}

#[test]
fn accelerometer_at_rest_reads_the_s4_gravity_with_its_clock() {
    let s = sim("fel", 11);
    let c = csv(&s, "accelerometer");
    let t = c.t(s.truth.start_unix_ns);
    let still = first_move(&s) - 0.1;
    let (x, y, z) = (c.col("x"), c.col("y"), c.col("z"));
    let rest: Vec<usize> = (0..c.len()).filter(|&i| t[i] < still).collect();
    let g = mean(rest.iter().map(|&i| (x[i] * x[i] + y[i] * y[i] + z[i] * z[i]).sqrt()));
    assert!((g - 9.855).abs() < 0.005, "rest |a| = {g}");
    let zr: Vec<f64> = rest.iter().map(|&i| z[i]).collect();
    assert!((0.007..0.016).contains(&std(&zr)), "rest noise {}", std(&zr));
    let dt: Vec<f64> = t.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    let (m, sd) = (mean(dt.iter().copied()), std(&dt));
    assert!((m - 10.01).abs() < 0.1 && (sd - 1.67).abs() < 0.1, "period {m} ± {sd} ms");
    // (Nanosecond rounding of the timestamps can move a clamped period by 1 ns.)
    assert!(dt.iter().all(|&d| (3.999_99..=18.000_01).contains(&d)));
    // Walking: vertical peak-to-peak of a few m/s² (the phone is nearly flat, so z ≈ up).
    let walk: Vec<f64> = (0..c.len()).filter(|&i| t[i] > still + 5.0 && t[i] < still + 20.0).map(|i| z[i]).collect();
    let mut sorted = walk.clone();
    sorted.sort_by(f64::total_cmp);
    let p2p = sorted[sorted.len() * 98 / 100] - sorted[sorted.len() * 2 / 100];
    assert!((3.0..=5.5).contains(&p2p), "walking p2p {p2p}");
}

#[test]
fn gyroscope_shows_its_bias_at_rest_and_logs_values_twice() {
    let s = sim("fel", 12);
    let c = csv(&s, "gyroscope");
    let t = c.t(s.truth.start_unix_ns);
    let still = first_move(&s) - 0.1;
    let (x, y, z) = (c.col("x"), c.col("y"), c.col("z"));
    // Unique values only (duplicates would understate the noise of the mean).
    let uniq: Vec<usize> = (0..c.len()).filter(|&i| t[i] < still && (i == 0 || (x[i], y[i], z[i]) != (x[i - 1], y[i - 1], z[i - 1]))).collect();
    let tol = 5.0 * 0.005 / (uniq.len() as f64).sqrt();
    let bias = s.truth.phone.gyro_bias;
    for (k, v) in [x, y, z].iter().enumerate() {
        let m = mean(uniq.iter().map(|&i| v[i]));
        assert!((m - bias[k]).abs() < tol, "axis {k}: {m} vs {} (±{tol})", bias[k]);
    }
    // Runs of equal consecutive values: 99 % are pairs.
    let mut runs = Vec::new();
    let mut run = 1;
    for i in 1..c.len() {
        if (x[i], y[i], z[i]) == (x[i - 1], y[i - 1], z[i - 1]) {
            run += 1;
        } else {
            runs.push(run);
            run = 1;
        }
    }
    let pairs = runs.iter().filter(|&&r| r == 2).count() as f64 / runs.len() as f64;
    assert!((0.98..=1.0).contains(&pairs) && runs.iter().all(|&r| r <= 2), "pairs {pairs}");
    let rate = c.len() as f64 / s.truth.duration_s;
    assert!((190.0..=200.0).contains(&rate), "{rate} rows/s");
}

#[test]
fn gyro_bias_drifts_the_azimuth_by_about_minus_2_5_degrees_a_minute() {
    // The true bias in the pose track, over a 10-minute walk.
    let s = simulate("walk", &SimOptions { seed: 4, ..Default::default() }).unwrap();
    let c = csv(&s, "truthpose");
    let t = c.t(s.truth.start_unix_ns);
    let bz = c.col("gyro_bias_z");
    let b0 = s.truth.phone.gyro_bias[2];
    let drift: f64 = (1..c.len()).map(|i| (bz[i] - b0) * (t[i] - t[i - 1])).sum::<f64>();
    // Azimuth error (clockwise) after calibrating the initial bias away.
    let per_min = -drift.to_degrees() / (t[c.len() - 1] / 60.0);
    assert!((-4.5..=-0.8).contains(&per_min), "{per_min} °/min");
    assert!(bz.iter().any(|&b| (b - b0 - 0.000727).abs() > 5e-5), "drift is not a constant");
}

#[test]
fn magnetometer_reads_the_prague_field_and_the_compass_its_azimuth() {
    let s = sim("straight", 13);
    let start = s.truth.start_unix_ns;
    let still = first_move(&s) - 0.1;
    let m = csv(&s, "magnetometer");
    let a = csv(&s, "accelerometer");
    let rest_mean = |c: &Csv, k: &str| {
        let t = c.t(start);
        mean((0..c.len()).filter(|&i| t[i] < still).map(|i| c.col(k)[i]))
    };
    let b = nalgebra::Vector3::new(rest_mean(&m, "x"), rest_mean(&m, "y"), rest_mean(&m, "z"));
    let g = nalgebra::Vector3::new(rest_mean(&a, "x"), rest_mean(&a, "y"), rest_mean(&a, "z"));
    assert!((b.norm() - 46.0).abs() < 0.3, "|B| {}", b.norm());
    let incl = (-b.dot(&g) / (b.norm() * g.norm())).asin().to_degrees();
    assert!((incl - 63.0).abs() < 0.5, "inclination {incl}");
    // Everywhere on this outdoor walk (no disturbances) the magnitude stays 46 µT.
    let (x, y, z) = (m.col("x"), m.col("y"), m.col("z"));
    let mags: Vec<f64> = (0..m.len()).map(|i| (x[i] * x[i] + y[i] * y[i] + z[i] * z[i]).sqrt()).collect();
    assert!((mean(mags.iter().copied()) - 46.0).abs() < 0.1);

    // Compass: magnetic azimuth = true device azimuth − declination; 0.38° noise at rest,
    // over ten degrees walking.
    let o = csv(&s, "orientation");
    let p = csv(&s, "truthpose");
    let (to, tp) = (o.t(start), p.t(start));
    let err: Vec<(f64, f64, bool)> = (0..o.len())
        .map(|i| {
            let j = ((to[i] * 10.0).round() as usize).min(p.len() - 1);
            let truth = p.col("device_azimuth_deg")[j] - s.truth.field.declination_deg;
            let e = (o.col("azimuth_deg")[i] - truth + 540.0).rem_euclid(360.0) - 180.0;
            (to[i], e, p.col("walking")[j] > 0.5 && (tp[j] - to[i]).abs() < 0.06)
        })
        .collect();
    let rest: Vec<f64> = err.iter().filter(|e| e.0 < still - 0.1).map(|e| e.1).collect();
    let walk: Vec<f64> = err.iter().filter(|e| e.2 && e.0 > still + 3.0).map(|e| e.1).collect();
    assert!(mean(rest.iter().copied()).abs() < 0.6, "rest bias {}", mean(rest.iter().copied()));
    assert!((0.25..=0.6).contains(&std(&rest)), "rest std {}", std(&rest));
    assert!(std(&walk) > 6.0, "walking std {}", std(&walk));
}

#[test]
fn disturbance_patches_bend_the_field_where_configured() {
    let s = sim("fel", 14);
    let m = csv(&s, "magnetometer");
    let (x, y, z) = (m.col("x"), m.col("y"), m.col("z"));
    let max = (0..m.len()).map(|i| (x[i] * x[i] + y[i] * y[i] + z[i] * z[i]).sqrt()).fold(0.0, f64::max);
    assert!(max > 90.0 && max < 125.0, "peak {max} µT");
}

#[test]
fn pressure_falls_by_ten_point_eight_metres_over_the_fel_stairs() {
    let s = sim("fel", 15);
    let c = csv(&s, "pressure");
    let t = c.t(s.truth.start_unix_ns);
    let p = c.col("pressure_hpa");
    let cps = &s.truth.checkpoints;
    // Average the reported values over the standing time around checkpoints 2 and 3.
    let around = |tc: f64| mean((0..c.len()).filter(|&i| (t[i] - tc).abs() < 3.0).map(|i| p[i]));
    let dp = around(cps[1].t) - around(cps[2].t);
    let atm = s.truth.atmosphere;
    let want = atm.pressure_hpa(0.0, 0.0) - atm.pressure_hpa(10.8, 0.0);
    assert!((want - 1.27).abs() < 0.01, "hypsometric {want}");
    assert!((dp - want).abs() < 0.25, "Δp {dp} vs {want}");
    // Logged every ~180 ms, changing about once a second.
    let period = mean(t.windows(2).map(|w| w[1] - w[0]));
    assert!((period - 0.18).abs() < 0.01);
    let changes = p.windows(2).filter(|w| w[1] != w[0]).count() as f64 / s.truth.duration_s;
    assert!((0.9..=1.05).contains(&changes), "{changes} changes/s");
}

#[test]
fn step_detector_starts_late_in_every_walk() {
    let s = sim("rest", 16);
    let ev = csv(&s, "stepdetector").t(s.truth.start_unix_ns);
    let steps = &s.truth.steps;
    // Two walks separated by the 20 s rest.
    let rest_at = s.truth.checkpoints[1].t;
    for (lo, hi) in [(0.0, rest_at), (rest_at, f64::INFINITY)] {
        let truth: Vec<f64> = steps.iter().filter(|st| st.t > lo && st.t < hi).map(|st| st.t).collect();
        let got: Vec<f64> = ev.iter().copied().filter(|&e| e > lo && e < hi).collect();
        let missed = truth.len() - got.len();
        assert!((3..=8).contains(&missed), "missed {missed}");
        // Each event follows its step by a short latency.
        for (e, st) in got.iter().zip(&truth[missed..]) {
            assert!((0.02..0.5).contains(&(e - st)), "latency {}", e - st);
        }
    }
}

#[test]
fn gnss_is_metres_off_outdoors_and_silent_indoors() {
    let s = sim("straight", 17);
    let g = csv(&s, "gnss");
    let t = g.t(s.truth.start_unix_ns);
    let rate = g.len() as f64 / s.truth.duration_s;
    assert!((0.9..=1.05).contains(&rate), "{rate} Hz");
    let p = csv(&s, "truthpose");
    let site = s.truth.site;
    for (i, ti) in t.iter().enumerate() {
        let j = ((ti * 10.0).round() as usize).min(p.len() - 1);
        let (lat, lon) = site.to_geodetic(p.col("east_m")[j], p.col("north_m")[j]);
        let dn = (g.col("latitude")[i] - lat).to_radians() * 6.371e6;
        let de = (g.col("longitude")[i] - lon).to_radians() * 6.371e6 * site.lat_deg.to_radians().cos();
        assert!(de.hypot(dn) < 20.0, "fix {i} is {} m off", de.hypot(dn));
        assert!((1.0..=8.0).contains(&g.col("accuracy_m")[i]));
    }
    // Forced on indoors, the receiver gets nothing.
    let fel = simulate("fel", &SimOptions { gnss: Some(Some(GnssOptions::default())), ..Default::default() }).unwrap();
    assert_eq!(csv(&fel, "gnss").len(), 0);
    assert!(sim("fel", 1).file("gnss").is_none());
}

#[test]
fn indoor_fixes_are_tens_of_metres_off_and_claim_a_few() {
    let g = GnssOptions { indoor_fixes: Some(super::IndoorFixes::default()), ..GnssOptions::default() };
    let s = simulate("fel", &SimOptions { gnss: Some(Some(g)), ..Default::default() }).unwrap();
    let f = csv(&s, "gnss");
    let t = f.t(s.truth.start_unix_ns);
    assert!(f.len() as f64 > 0.9 * s.truth.duration_s, "{} fixes in {} s", f.len(), s.truth.duration_s);
    let p = csv(&s, "truthpose");
    let site = s.truth.site;
    for (i, ti) in t.iter().enumerate() {
        let j = ((ti * 10.0).round() as usize).min(p.len() - 1);
        let (lat, lon) = site.to_geodetic(p.col("east_m")[j], p.col("north_m")[j]);
        let dn = (f.col("latitude")[i] - lat).to_radians() * 6.371e6;
        let de = (f.col("longitude")[i] - lon).to_radians() * 6.371e6 * site.lat_deg.to_radians().cos();
        // 20–40 m of offset, and the receiver's own few metres.
        assert!((12.0..50.0).contains(&de.hypot(dn)), "fix {i} is {} m off", de.hypot(dn));
        assert!((5.0..=11.0).contains(&f.col("accuracy_m")[i]), "claims {}", f.col("accuracy_m")[i]);
    }
}

#[test]
fn duration_stretches_or_is_refused() {
    let w = simulate("walk", &SimOptions { duration_s: Some(300.0), ..Default::default() }).unwrap();
    assert!((w.truth.duration_s - 300.0).abs() < 15.0, "walk lasted {}", w.truth.duration_s);
    let f = simulate("fel", &SimOptions { duration_s: Some(380.0), ..Default::default() }).unwrap();
    let labels: Vec<&str> = f.truth.checkpoints.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(labels, ["1", "2", "3", "4", "1", "2", "3", "4", "1"], "two courses");
    let st = simulate("straight", &SimOptions { duration_s: Some(90.0), ..Default::default() }).unwrap();
    assert!((st.truth.duration_s - 90.0).abs() < 6.0, "straight lasted {}", st.truth.duration_s);
    assert!(matches!(simulate("stairs", &SimOptions { duration_s: Some(100.0), ..Default::default() }), Err(SimError::Duration(_))));
    assert!(matches!(simulate("rest", &SimOptions { duration_s: Some(5.0), ..Default::default() }), Err(SimError::Duration(_))));
    assert!(matches!(simulate("walk", &SimOptions { duration_s: Some(-1.0), ..Default::default() }), Err(SimError::Duration(_))));
    assert!(matches!(simulate("nope", &SimOptions::default()), Err(SimError::UnknownScenario(_))));
}

#[test]
fn wmm_field_for_prague_is_close_to_the_thesis_values() {
    let date = time::Date::from_calendar_date(2025, time::Month::May, 4).unwrap();
    let f = EarthField::from_wmm(&Site::fel_prague(), date).unwrap();
    assert!((45.0..=52.0).contains(&f.total_ut) && (60.0..=70.0).contains(&f.inclination_deg) && (2.0..=7.0).contains(&f.declination_deg), "{f:?}");
}

#[test]
fn gyro_bias_scale_and_still_overrides() {
    let opts = SimOptions { seed: 4, gyro_bias_z_dps: Some(1.0), gyro_scale: Some(1.02), still_s: Some(6.0), ..SimOptions::default() };
    let s = simulate("turns", &opts).unwrap();
    assert!((first_move(&s) - 6.0).abs() < 0.05, "first move at {}", first_move(&s));
    assert_eq!(s.truth.phone.gyro_scale, [1.02; 3]);
    let c = csv(&s, "gyroscope");
    let t = c.t(s.truth.start_unix_ns);
    let z = c.col("z");
    let still: Vec<f64> = (0..c.len()).filter(|&i| t[i] < 5.9).map(|i| z[i]).collect();
    assert!((mean(still.iter().copied()).to_degrees() - 1.0).abs() < 0.05, "z bias {}", mean(still.iter().copied()).to_degrees());
    // One clockwise loop of the rectangle (−360° about up, the phone near flat): the gyro's
    // integral is 2 % more than the truth's, on top of the bias.
    let base = simulate("turns", &SimOptions { gyro_scale: None, ..opts.clone() }).unwrap();
    let integral = |s: &Simulation| {
        let c = csv(s, "gyroscope");
        let (t, z) = (c.t(s.truth.start_unix_ns), c.col("z"));
        (1..c.len()).filter(|&i| t[i] > t[i - 1]).map(|i| z[i] * (t[i] - t[i - 1])).sum::<f64>().to_degrees()
    };
    let bias_deg = 1.0 * s.truth.duration_s;
    let (a, b) = (integral(&s) - bias_deg, integral(&base) - bias_deg);
    assert!((a / b - 1.02).abs() < 0.003, "scaled {a:.1}° vs {b:.1}°");
    for bad in [
        SimOptions { gyro_scale: Some(0.0), ..opts.clone() },
        SimOptions { gyro_bias_z_dps: Some(f64::NAN), ..opts.clone() },
        SimOptions { still_s: Some(-1.0), ..opts },
    ] {
        assert!(matches!(simulate("turns", &bad), Err(SimError::Phone(_))), "{bad:?}");
    }
}
