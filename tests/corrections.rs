//! Corrections (issue #4) on the vendored real logs: IPIN trials and MSFT paths, with WiFi
//! radio maps built leave-one-out from the other logs' checkpoint-corrected tracks.
//!
//! The first checkpoint is the only truth a non-checkpoint strategy sees (`correct` hands
//! the others a one-checkpoint slice). Run with `--nocapture` for the tables.

use krok_engine::correct::{self, CorrectOptions, RadioMap, Strategy};
use krok_engine::eval::evaluate;
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::{Session, Track};
use krok_tests::{data_files, data_or_skip, load, msft_site, stem};
use std::collections::BTreeMap;
use std::path::Path;

struct Log {
    name: String,
    session: Session,
    pdr: Track,
}

fn logs(data: &Path, sub: &str) -> Vec<Log> {
    data_files(data, sub)
        .into_iter()
        .map(|p| {
            let session = load(&p).session;
            // An MSFT path heads by the declination at its plan's site, as `krok` does.
            let plan = sub.starts_with("msft").then(|| msft_plan(data, &msft_site(&p)));
            let pdr = track(&session, &TrackOptions::default().sited_by(plan.as_ref())).unwrap_or_else(|e| panic!("{}: {e}", p.display())).track;
            let name = stem(&p);
            Log { name: format!("{}{}", if sub.starts_with("msft") { format!("{} ", msft_site(&p)) } else { String::new() }, name), session, pdr }
        })
        .collect()
}

/// Radio map from every log but `skip`.
fn loo_map(logs: &[&Log], skip: usize) -> RadioMap {
    loo_map_with(logs, skip, correct::ScanFilter::default())
}

fn loo_map_with(logs: &[&Log], skip: usize, filter: correct::ScanFilter) -> RadioMap {
    let mut m = RadioMap::new(None);
    m.filter = filter;
    for (_, l) in logs.iter().enumerate().filter(|(j, _)| *j != skip) {
        m.add_session(&l.session, &l.pdr, Some(l.name.clone())).expect("map from checkpoints");
    }
    m
}

fn run(l: &Log, s: Strategy, map: Option<&RadioMap>) -> (f64, f64, correct::Corrected) {
    run_with(l, &CorrectOptions { strategy: s, ..Default::default() }, map)
}

fn run_with(l: &Log, o: &CorrectOptions, map: Option<&RadioMap>) -> (f64, f64, correct::Corrected) {
    let c = correct::correct(&l.session, &l.pdr, map, o).unwrap();
    let e = evaluate(&c.track, &l.session.checkpoints).unwrap();
    (e.ipin_score_m.unwrap_or(e.errors.p75), e.errors.mean, c)
}

/// Measured IPIN scores (m) per trial, in file order (01, 04, 22, 25, 52); the asserts allow
/// 10 % over them (re-measured when the default attitude became `auto`: trial 25's PDR
/// went from 11.11 m to 2.67 m, trial 04's from 1.56 m to 1.90 m; and when the default step
/// detector became the adaptive one, 2026-12-22: PDR 7.55 / 1.90 / 1.75 / 2.67 / 2.97 ->
/// 3.22 / 3.78 / 1.61 / 4.73 / 4.80 m (trials 04 and 25 count steps while the walker
/// shuffles or turns at a landmark, docs/steps.md; trial 01 no longer misses gentle steps),
/// gnss = fused 4.63 / 1.84 / 2.92 / 7.60 / 3.17 -> 1.24 / 1.84 / 1.31 / 5.42 / 3.58 m; and when
/// a GNSS fix's claimed error became error that may persist, 2026-12-23: -> 1.76 / 1.88 /
/// 1.54 / 2.18 / 4.07 m). Issue target: fused ≤ 5 m on every trial: met since then (trial 25
/// was 5.42 m: GNSS only from t = 56 s, on a basement floor where the fixes are 8–17 m off
/// while claiming 8 m); no WiFi: the five trials walk different parts of the museum (their
/// checkpoints are 18–70 m apart on a shared floor), so a leave-one-out map's own
/// cross-validation says its fixes would be 20–35 m off and it gives none; wifi = pdr and
/// fused = gnss on every trial).
const IPIN_PDR: [f64; 5] = [3.22, 3.78, 1.61, 4.73, 4.80];
const IPIN_GNSS: [f64; 5] = [1.76, 1.88, 1.54, 2.18, 4.07];
const IPIN_WIFI: [f64; 5] = IPIN_PDR;
const IPIN_FUSED: [f64; 5] = IPIN_GNSS;
const IPIN_RAW: [f64; 5] = [3.10, 6.90, 10.60, 16.18, 7.62];
/// `fused` with the live (forward-only) filter.
const IPIN_FUSED_LIVE: [f64; 5] = [1.88, 2.33, 1.60, 3.57, 4.15];

#[test]
fn ipin_trials_scores_per_strategy() {
    let d = data_or_skip!();
    let all = logs(&d, "ipin2023/logs");
    assert_eq!(all.len(), 5);
    let refs: Vec<&Log> = all.iter().collect();
    println!("{:<42} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}", "IPIN score (m)", "raw", "pdr", "gnss", "wifi", "fused", "cp", "cp-rst");
    let mut fused_all = vec![];
    for (i, l) in all.iter().enumerate() {
        let map = loo_map(&refs, i);
        let raw = correct::score::raw_fix_score(&l.session, &l.pdr).and_then(|r| r.ipin_score_m).unwrap();
        let (pdr, ..) = run(l, Strategy::Pdr, None);
        let (gnss, _, cg) = run(l, Strategy::Gnss, None);
        let (wifi, ..) = run(l, Strategy::Wifi, Some(&map));
        let (fused, _, cf) = run(l, Strategy::Fused, Some(&map));
        assert!(cf.wifi.is_empty(), "{}: {} WiFi fixes from a map that does not cover the trial", l.name, cf.wifi.len());
        let (cp, ..) = run(l, Strategy::Checkpoints, None);
        let (cpr, ..) = run(l, Strategy::CheckpointsReset, None);
        let (fcp, ..) = run(l, Strategy::FusedCheckpoints, Some(&map));
        let live_opts = CorrectOptions { strategy: Strategy::Fused, smoothing: correct::Smoothing::ForwardOnly, ..Default::default() };
        let (live, ..) = run_with(l, &live_opts, Some(&map));
        let used = cg.gnss.iter().filter(|v| v.used).count();
        println!(
            "{:<42} {raw:>7.2} {pdr:>7.2} {gnss:>7.2} {wifi:>7.2} {fused:>7.2} {cp:>7.2} {cpr:>7.2}   fused+cp {fcp:.2}; fused live (forward only) {live:.2}; GNSS used {used}/{}; WiFi fixes used {}/{}; map {} fingerprints",
            l.name,
            cg.gnss.len(),
            cf.wifi.iter().filter(|w| w.used).count(),
            cf.wifi.len(),
            map.fingerprints.len()
        );
        let near = |x: f64, m: f64, what: &str| assert!(x <= 1.1 * m + 0.05, "{}: {what} {x:.2} m, measured {m:.2} m", l.name);
        near(pdr, IPIN_PDR[i], "pdr");
        near(gnss, IPIN_GNSS[i], "gnss");
        near(wifi, IPIN_WIFI[i], "wifi");
        near(fused, IPIN_FUSED[i], "fused");
        near(live, IPIN_FUSED_LIVE[i], "fused live");
        assert!((raw - IPIN_RAW[i]).abs() < 0.05, "{}: raw fixes {raw:.2} m, measured {:.2} m", l.name, IPIN_RAW[i]);
        // Distributing beats resetting, and both end on the checkpoints.
        // fused+checkpoints measured 0.3–1.0 m: a checkpoint is a 0.3 m fix on the nearest step.
        assert!(cp < cpr && cp < 0.2 && fcp < 1.2, "{}: distributed {cp:.2} m, reset {cpr:.2} m, fused+cp {fcp:.2} m", l.name);
        // Every fix is listed with its verdict (ingest already dropped the exact copies).
        assert_eq!(cg.gnss.len(), l.session.gnss.len());
        let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
        for v in &cg.gnss {
            *reasons.entry(v.reason.map_or("used".into(), |r| format!("{r:?}"))).or_default() += 1;
        }
        println!("    verdicts {reasons:?}");
        fused_all.push(fused);
    }
    let n_ok = fused_all.iter().filter(|f| **f <= 5.0).count();
    assert_eq!(n_ok, 5, "fused ≤ 5 m on {n_ok} of 5 trials (measured: all five, the worst 4.07 m)");
    // Fused beats PDR on average: measured fused 2.29 m against PDR 3.63 m (it did not while
    // fixes claiming 8–17 m were taken as independent each second: fused 4.03 m).
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!("mean IPIN score: fused {:.2} m, pdr {:.2} m", mean(&fused_all), mean(&IPIN_PDR));
    assert!(mean(&fused_all) < mean(&IPIN_PDR), "fused {:.2} m against pdr {:.2} m", mean(&fused_all), mean(&IPIN_PDR));
}

/// Measured mean IPIN score over the 36 walks with another repetition, WiFi alone, each
/// walk on a map of the other repetitions of its trial: (phones' offsets learned, not).
/// With the fixes' σ from the map's error model (`WknnParams::sd_from_model`, the default
/// before 2026-12-22): 2.61 / 2.79 m; with the WiFi bias at σ 3 m (the default before
/// 2026-12-23): 2.26 / 2.39 m; before the beacons joined the scans (2026-12-25): 1.98 / 2.33 m;
/// with the neighbours ranked by the RMS dB distance (before the powed Sørensen, the same
/// day): 1.96 / 2.17 m.
const IPIN_REPETITIONS_WIFI: (f64, f64) = (1.96, 2.19);

/// The 37 IPIN 2023 walks (`logs/` and the repetitions in `more/`), by name.
fn ipin_walks(data: &Path) -> Vec<Log> {
    let mut all = logs(data, "ipin2023/logs");
    all.extend(logs(data, "ipin2023/more"));
    all.sort_by(|a, b| a.name.cmp(&b.name));
    assert_eq!(all.len(), 37);
    all
}

/// Each IPIN walk with the other repetitions of its trial (a trial walked once is left out).
fn same_trial_others(all: &[Log]) -> Vec<(&Log, Vec<&Log>)> {
    let trial = |l: &Log| l.name.split("_repetition").next().unwrap_or_default().to_string();
    all.iter()
        .map(|l| (l, all.iter().filter(|o| trial(o) == trial(l) && o.name != l.name).collect::<Vec<_>>()))
        .filter(|(_, others)| !others.is_empty())
        .collect()
}

/// The IPIN repetitions walk each route three times on two phones, which read the same
/// APs 5–8 dB apart. With the phones' offsets learned (the map's surveys brought to one
/// level from where they were taken together, the session's own from its scans), WiFi
/// alone does better on walks whose map is another phone's or a mix.
#[test]
fn ipin_repetitions_wifi_learns_each_phones_offset() {
    let d = data_or_skip!();
    let all = ipin_walks(&d);
    let (mut on, mut off) = (vec![], vec![]);
    let mut by_phone: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (l, others) in same_trial_others(&all) {
        let map = loo_map(&others, usize::MAX);
        let score = |learn: bool| {
            let mut o = CorrectOptions { strategy: Strategy::Wifi, ..Default::default() };
            o.wknn.learn_device_offset = learn;
            let c = correct::correct(&l.session, &l.pdr, Some(&map), &o).unwrap();
            // IPIN tracks are on Earth: every fix says where in WGS84, and why it was not used.
            assert!(c.wifi.iter().all(|w| w.lat.is_some() && w.lon.is_some() && w.used == w.reason.is_none()), "{}", l.name);
            (evaluate(&c.track, &l.session.checkpoints).unwrap().ipin_score_m.unwrap(), c.wifi_device_offset_db)
        };
        let ((a, off_db), (b, _)) = (score(true), score(false));
        println!(
            "{:<44} {:>14} wifi {a:.2} m (offset {:+.1} dB), without {b:.2} m",
            l.name,
            l.session.meta.device.clone().unwrap_or_default(),
            off_db.unwrap_or(f64::NAN)
        );
        on.push(a);
        off.push(b);
        by_phone.entry(l.session.meta.device.clone().unwrap_or_default()).or_default().extend(off_db);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (a, b) = (mean(&on), mean(&off));
    println!("{} walks: mean IPIN score, wifi with offsets learned {a:.2} m, without {b:.2} m", on.len());
    assert_eq!(on.len(), 36, "trial 52 has one repetition");
    // The offset is the phone's, not the walk's: each SM-A520F walk reads above the map's
    // average phone, each SM-G930F walk below (measured +3.0…+5.2 dB and −6.0…−0.8 dB).
    let range = |p: &str| {
        let v = by_phone.iter().find(|(k, _)| k.contains(p)).map(|(_, v)| v.clone()).unwrap_or_default();
        assert!(v.len() >= 10, "{p}: {} offsets", v.len());
        (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
    };
    let (a520, g930) = (range("SM-A520F"), range("SM-G930F"));
    assert!(a520.0 > g930.1, "SM-A520F {a520:?} dB vs SM-G930F {g930:?} dB");
    assert!(a < b, "learning the phones' offsets must help: {a:.2} m vs {b:.2} m");
    assert!(a <= 1.05 * IPIN_REPETITIONS_WIFI.0 && (b - IPIN_REPETITIONS_WIFI.1).abs() < 0.05, "{a:.2} / {b:.2} m, measured {:?}", IPIN_REPETITIONS_WIFI);
}

/// Measured on the 36 IPIN walks with another repetition, each on a map of its trial's other
/// repetitions (first checkpoint only): mean / median IPIN score of `wifi` and `fused` with the
/// beacons in the scans (the default) and without (`beacon_window_s` 0). On maps of all 36
/// other walks (`krok evaluate … --leave-one-out-maps`, docs/corrections.md) `wifi` 2.36 / 2.10
/// → 2.23 / 2.06 m and `fused` 2.07 / 1.98 → 1.97 / 1.81 m (too slow for this suite). With the
/// neighbours ranked by the RMS dB distance (before the powed Sørensen, 2026-12-25): (1.96,
/// 1.71), (1.80, 1.64), (1.98, 1.72), (1.84, 1.67).
const IPIN_BEACONS: [(f64, f64); 4] = [(1.96, 1.67), (1.80, 1.55), (1.98, 1.78), (1.85, 1.72)];

/// Bluetooth beacons join the WiFi scans (`correct::beacons`): the IPIN phones log six
/// beacons (two on the ground floor, four in the basement) between their WiFi scans, and a
/// map that hears them too places a walk better where they are.
#[test]
fn ipin_beacons_in_the_radio_map() {
    let d = data_or_skip!();
    let all = ipin_walks(&d);
    let off = correct::ScanFilter { beacon_window_s: 0.0, ..correct::ScanFilter::default() };
    let (mut with, mut without) = ([vec![], vec![]], [vec![], vec![]]);
    let beacons = |m: &RadioMap| m.fingerprints.iter().filter(|f| f.rssi.keys().any(|b| b.starts_with(correct::beacons::BEACON_PREFIX))).count();
    for (l, others) in same_trial_others(&all) {
        assert!(!l.session.ble.is_empty(), "{}: no beacon sightings", l.name);
        let (on, no) = (loo_map(&others, usize::MAX), loo_map_with(&others, usize::MAX, off));
        assert!(beacons(&on) > 0 && beacons(&no) == 0, "{}: {} / {} fingerprints hear a beacon", l.name, beacons(&on), beacons(&no));
        for (k, s) in [Strategy::Wifi, Strategy::Fused].into_iter().enumerate() {
            with[k].push(run(l, s, Some(&on)).0);
            without[k].push(run(l, s, Some(&no)).0);
        }
        let i = with[0].len() - 1;
        println!("{:<44} wifi {:.2} → {:.2} m, fused {:.2} → {:.2} m (without → with beacons)", l.name, without[0][i], with[0][i], without[1][i], with[1][i]);
    }
    assert_eq!(with[0].len(), 36, "trial 52 has one repetition");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        (v[(v.len() - 1) / 2] + v[v.len() / 2]) / 2.0
    };
    let got = [
        (mean(&with[0]), median(&with[0])),
        (mean(&with[1]), median(&with[1])),
        (mean(&without[0]), median(&without[0])),
        (mean(&without[1]), median(&without[1])),
    ];
    println!(
        "mean / median IPIN score: wifi {:.2} / {:.2} → {:.2} / {:.2} m, fused {:.2} / {:.2} → {:.2} / {:.2} m",
        got[2].0, got[2].1, got[0].0, got[0].1, got[3].0, got[3].1, got[1].0, got[1].1
    );
    for (g, m) in got.iter().zip(IPIN_BEACONS) {
        assert!(g.0 <= m.0 + 0.03 && g.1 <= m.1 + 0.03, "{got:?}, measured {IPIN_BEACONS:?}");
    }
    // With the beacons both aids do better on the whole.
    assert!(got[0].0 < got[2].0 && got[1].0 < got[3].0, "{got:?}");
}

/// Crowdsourced radio maps: a trial's map seeded by one surveyed walk (checkpoints) and
/// grown from its other walks placed by their own fused tracks (first checkpoint only, the
/// seed map's WiFi, GNSS; scans kept where the track's σ ≤ 2 m), against the seed alone and
/// against a map of every other walk surveyed. Each walk is scored on maps without it.
/// `CROWD_SD=1.5` tries another σ gate (1 m: grown 1.88 / 2.28 m, 1.5 m: 1.84 / 2.31 m,
/// 3 m: 2.08 / 2.47 m).
#[test]
fn ipin_radio_map_grows_from_walks_nobody_surveyed() {
    let d = data_or_skip!();
    let all = ipin_walks(&d);
    let opts = correct::BuildOptions { from_fused: true, max_pos_sd_m: envf("CROWD_SD", 2.0), ..Default::default() };
    let score = |l: &Log, s: Strategy, map: &RadioMap| {
        let mut o = CorrectOptions { strategy: s, ..Default::default() };
        o.wknn.sd_from_model = envf("WIFI_SD_FROM_MODEL", 0.0) > 0.5;
        let c = correct::correct(&l.session, &l.pdr, Some(map), &o).unwrap();
        evaluate(&c.track, &l.session.checkpoints).unwrap().ipin_score_m.unwrap()
    };
    let (mut seed_s, mut grown_s, mut surveyed_s) = (vec![], vec![], vec![]);
    let (mut kept, mut offered) = (0usize, 0usize);
    let (mut placed_kept, mut placed_dropped) = (vec![], vec![]);
    for (h, others) in same_trial_others(&all) {
        if others.len() < 2 {
            continue;
        }
        let seed = loo_map(&others[..1], usize::MAX);
        let mut grown = seed.clone();
        for o in &others[1..] {
            let unsurveyed = Session { checkpoints: o.session.checkpoints[..1].to_vec(), ..o.session.clone() };
            // Where the fused track put each scan against where the walk's checkpoints say
            // it was, split by the σ gate.
            let fused = correct::correct(&unsurveyed, &o.pdr, Some(&grown), &CorrectOptions { strategy: Strategy::Fused, ..Default::default() }).unwrap();
            let truth = correct::correct(&o.session, &o.pdr, None, &CorrectOptions { strategy: Strategy::Checkpoints, ..Default::default() }).unwrap().track;
            let (t0, t1) = (o.session.checkpoints[0].t, o.session.checkpoints.last().unwrap().t);
            for w in o.session.wifi.iter().filter(|w| w.t >= t0 && w.t <= t1) {
                let i = fused.track.points.partition_point(|p| p.t <= w.t).min(fused.track.points.len() - 1);
                let (Some(a), Some(b)) = (fused.track.position_at(w.t), truth.position_at(w.t)) else { continue };
                let err = (a.0 - b.0).hypot(a.1 - b.1);
                if fused.estimates[i].pos_sd_m <= opts.max_pos_sd_m { placed_kept.push(err) } else { placed_dropped.push(err) }
            }
            let (n, how) = grown.add_session_with(&unsurveyed, &o.pdr, None, &opts, Some(o.name.clone())).unwrap();
            assert_eq!(how, correct::Placement::Fused);
            kept += n;
            offered += o.session.wifi.len();
        }
        grown.finish_build(&opts);
        let surveyed = loo_map(&others, usize::MAX);
        let row = |m: &RadioMap| (score(h, Strategy::Wifi, m), score(h, Strategy::Fused, m));
        let (a, b, c) = (row(&seed), row(&grown), row(&surveyed));
        println!(
            "{:<44} {} seed {} wifi / fused IPIN score: seed {:.2} / {:.2}, grown {:.2} / {:.2}, surveyed {:.2} / {:.2} m ({} + {} fingerprints)",
            h.name,
            h.session.meta.device.clone().unwrap_or_default().chars().rev().take(8).collect::<String>(),
            others.iter().map(|o| o.session.meta.device.clone().unwrap_or_default().chars().rev().take(8).collect::<String>()).collect::<Vec<_>>().join(","),
            a.0,
            a.1,
            b.0,
            b.1,
            c.0,
            c.1,
            seed.fingerprints.len(),
            grown.fingerprints.len() - seed.fingerprints.len()
        );
        seed_s.push(a);
        grown_s.push(b);
        surveyed_s.push(c);
    }
    let med = |v: &[(f64, f64)], i: usize| {
        let mut x: Vec<f64> = v.iter().map(|p| if i == 0 { p.0 } else { p.1 }).collect();
        x.sort_by(f64::total_cmp);
        x[x.len() / 2]
    };
    let mean = |v: &[(f64, f64)], i: usize| v.iter().map(|p| if i == 0 { p.0 } else { p.1 }).sum::<f64>() / v.len() as f64;
    for (name, v) in [("seed", &seed_s), ("grown", &grown_s), ("surveyed", &surveyed_s)] {
        println!("{name:>9}: wifi median {:.2} mean {:.2} m, fused median {:.2} mean {:.2} m", med(v, 0), mean(v, 0), med(v, 1), mean(v, 1));
    }
    println!("{} walks; crowd scans kept {kept} of {offered} (position sigma <= {} m)", seed_s.len(), opts.max_pos_sd_m);
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (pk, pd) = (median(placed_kept.clone()), median(placed_dropped.clone()));
    println!("crowd scans placed {pk:.2} m from the truth (median, {} kept), {pd:.2} m ({} dropped)", placed_kept.len(), placed_dropped.len());
    // Measured: the σ gate keeps the better placements (2.24 m against 2.49 m), but they are
    // still metres off, and on a route the seed walk already covers they only dilute it:
    // wifi median / mean seed 1.88 / 2.27 m, grown 2.08 / 2.47 m, surveyed 1.98 / 2.26 m.
    assert!(pk < pd, "the σ gate must keep the better placements: {pk:.2} vs {pd:.2} m");
    assert_eq!(seed_s.len(), 36);
    let grown_mean = mean(&grown_s, 0);
    assert!(grown_mean <= 1.05 * 2.47, "grown wifi mean {grown_mean:.2} m, measured 2.47 m");
}

/// The SM-A520F trials' cached-provider fixes (UTC ~19 s older) are refused as stale, and
/// held positions (the same coordinates again at a newer time) as frozen.
#[test]
fn ipin_stale_cached_and_frozen_fixes_are_rejected() {
    use krok_engine::correct::RejectReason;
    let d = data_or_skip!();
    let l = logs(&d, "ipin2023/logs").into_iter().next().unwrap();
    assert!(l.session.meta.device.as_deref().is_some_and(|d| d.contains("SM-A520F")));
    let c = correct::correct(&l.session, &l.pdr, None, &CorrectOptions { strategy: Strategy::Gnss, ..Default::default() }).unwrap();
    let count = |r| c.gnss.iter().filter(|v| v.reason == Some(r)).count();
    let (stale, frozen) = (count(RejectReason::StaleClock), count(RejectReason::Frozen));
    println!("trial 01: {stale} stale and {frozen} frozen of {} fixes", c.gnss.len());
    // Measured: 11 stale, 90 frozen of 243.
    assert!(stale >= 5 && frozen >= 50, "{stale} stale, {frozen} frozen");
    let used: Vec<_> = c.gnss.iter().filter(|v| v.used).collect();
    assert!(used.windows(2).all(|w| (w[0].lat, w[0].lon) != (w[1].lat, w[1].lon)), "a held position used twice in a row");
}

/// Strategies other than the checkpoint ones must not see the checkpoints after the first:
/// removing them from the session changes nothing.
#[test]
fn non_checkpoint_strategies_ignore_later_checkpoints() {
    let d = data_or_skip!();
    let all = logs(&d, "ipin2023/logs");
    let refs: Vec<&Log> = all.iter().collect();
    let map = loo_map(&refs, 0);
    let l = &all[0];
    let mut first_only = l.session.clone();
    first_only.checkpoints.truncate(1);
    for s in [Strategy::Pdr, Strategy::Gnss, Strategy::Wifi, Strategy::Fused] {
        let o = CorrectOptions { strategy: s, ..Default::default() };
        let a = correct::correct(&l.session, &l.pdr, Some(&map), &o).unwrap();
        let b = correct::correct(&first_only, &l.pdr, Some(&map), &o).unwrap();
        assert_eq!(a.track, b.track, "{s}");
    }
    let o = CorrectOptions { strategy: Strategy::Checkpoints, ..Default::default() };
    let a = correct::correct(&l.session, &l.pdr, None, &o).unwrap();
    let b = correct::correct(&first_only, &l.pdr, None, &o).unwrap();
    assert_ne!(a.track, b.track, "the checkpoint strategy does read them");
}

/// MSFT mean error at the waypoints per floor, leave-one-out radio maps (no GNSS indoors,
/// so fused = wifi). Measured (m): pdr 3.03 / 3.73 / 4.49, wifi and fused 2.98 / 3.78 /
/// 4.45 for site1/F1, site2/F4, site2/F8 (neighbours ranked by the powed Sørensen distance
/// since 2026-12-25; by the RMS dB distance 2.96 / 3.78 / 4.39; headings turned by the
/// declination at the plan's site, −5.7°, since 2026-12-24; before: pdr 3.06 / 4.11 / 4.21,
/// wifi 2.96 / 4.14 / 4.06)
/// (with the thesis's step detector, the default until
/// 2026-12-22: pdr 3.34 / 4.27 / 4.17, wifi 3.19 / 4.30 / 4.04). Issue target ≤ 3 m: MISSED, and out of reach of
/// any fingerprinting on these maps: the other paths of a floor pass within 3 m of only a
/// few paths, and even a perfect fix at every scan taken within 3 m of a fingerprint gives
/// 2.44 / 3.40 / 3.29 m (`msft_coverage_bound`). Each map's cross-validated error model
/// refuses the fixes it expects over 20 m off. Asserted: within 10 % of
/// the measurement, and never worse than PDR by more than 10 % on a floor.
const MSFT_WIFI: [(&str, f64, f64); 3] = [("site1/F1", 3.03, 2.98), ("site2/F4", 3.73, 3.78), ("site2/F8", 4.49, 4.45)];

fn msft_floors(all: &[Log]) -> BTreeMap<String, Vec<&Log>> {
    let mut by_site: BTreeMap<String, Vec<&Log>> = BTreeMap::new();
    for l in all {
        by_site.entry(l.name.split(' ').next().unwrap().to_string()).or_default().push(l);
    }
    by_site
}

/// Measurement (not a check): the best a leave-one-out map could do. Each scan taken within
/// `r` metres of a map fingerprint gets a perfect fix (the checkpoint-corrected position,
/// sd 1.5 m) through the same filter. `cargo test --release -p krok-tests --test
/// corrections msft_coverage_bound -- --ignored --nocapture`; measured: r = 3 m 2.44 /
/// 3.40 / 3.29 m, r = 6 m 2.36 / 3.39 / 3.29 m, every scan (a map covering every path)
/// 0.97 / 1.19 / 0.91 m.
#[test]
#[ignore]
fn msft_coverage_bound() {
    use correct::ekf;
    let d = data_or_skip!();
    let all = logs(&d, "msft-indoor");
    for r in [3.0, 6.0, f64::INFINITY] {
        let mut line = vec![];
        for (site, ls) in msft_floors(&all) {
            let mut errs = vec![];
            for (i, l) in ls.iter().enumerate() {
                let map = loo_map(&ls, i);
                let frame = correct::TrackFrame::of(&l.pdr);
                let fps: Vec<(f64, f64)> = map.fingerprints.iter().filter_map(|f| frame.place(&f.pos)).collect();
                let truth = run(l, Strategy::Checkpoints, None).2.track;
                let cps = &l.session.checkpoints;
                let (t0, t1) = (cps[0].t, cps[cps.len() - 1].t);
                let meas: Vec<ekf::Measurement> = l
                    .session
                    .wifi
                    .iter()
                    .filter(|w| w.t >= t0 && w.t <= t1)
                    .filter_map(|w| {
                        let (e, n) = truth.position_at(w.t)?;
                        let near = fps.iter().map(|(a, b)| (a - e).hypot(b - n)).fold(f64::INFINITY, f64::min);
                        (near <= r).then_some(ekf::Measurement { t: w.t, east_m: e, north_m: n, sd_m: 1.5, gate: false, source: 2 })
                    })
                    .collect();
                let gate = ekf::Gate { chi2: f64::INFINITY, reopen_after_s: 0.0 };
                let fusion = ekf::fuse(&l.pdr.points, &meas, &Default::default(), gate, ekf::Smoothing::Rts);
                let mut t = l.pdr.clone();
                for (p, e) in t.points.iter_mut().zip(&fusion.estimates) {
                    (p.east_m, p.north_m) = (e.east_m, e.north_m);
                }
                errs.push(evaluate(&t, cps).unwrap().errors.mean);
            }
            line.push(format!("{site} {:.2}", errs.iter().sum::<f64>() / errs.len() as f64));
        }
        println!("perfect fixes within {r} m of a fingerprint: mean error {}", line.join(", "));
    }
}

#[test]
fn msft_paths_wifi_leave_one_out() {
    let d = data_or_skip!();
    let all = logs(&d, "msft-indoor");
    assert_eq!(all.len(), 27);
    let by_site = msft_floors(&all);
    for (site, pdr_m, wifi_m) in MSFT_WIFI {
        let ls = &by_site[site];
        let (mut p, mut w, mut f) = (vec![], vec![], vec![]);
        for (i, l) in ls.iter().enumerate() {
            let map = loo_map(ls, i);
            p.push(run(l, Strategy::Pdr, None).1);
            w.push(run(l, Strategy::Wifi, Some(&map)).1);
            f.push(run(l, Strategy::Fused, Some(&map)).1);
        }
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (p, w, f) = (m(&p), m(&w), m(&f));
        println!("{site}: mean error pdr {p:.2} m, wifi {w:.2} m, fused {f:.2} m ({} paths)", ls.len());
        assert!((p - pdr_m).abs() < 0.05, "{site}: pdr {p:.2} m, measured {pdr_m}");
        assert!(w <= 1.1 * wifi_m && f <= 1.1 * wifi_m, "{site}: wifi {w:.2} m fused {f:.2} m, measured {wifi_m}");
        assert!(w <= 1.1 * p, "{site}: wifi {w:.2} m vs pdr {p:.2} m");
    }
}

/// The floor plan of an MSFT floor (lon/lat, placed in the waypoint frame by floor_info.json).
fn msft_plan(data: &Path, site: &str) -> correct::FloorPlan {
    let dir = data.join("msft-indoor").join(site);
    let size = correct::floor_info_size(&std::fs::read_to_string(dir.join("floor_info.json")).unwrap()).unwrap();
    correct::FloorPlan::from_geojson(&std::fs::read_to_string(dir.join("geojson_map.json")).unwrap(), Some(size)).unwrap()
}

/// MSFT mean error at the waypoints with the floor's plan: `plan` (walls alone) and `fused`
/// (walls + the leave-one-out radio map), leave-one-path-out maps; the particle filter's
/// defaults were chosen on these same paths (label: fitted). Measured (m), site1/F1,
/// site2/F4, site2/F8, four clouds from seed 1 (the default since 2026-12-25): plan 2.25 /
/// 3.05 / 1.95, fused 2.06 / 3.08 / 1.92 (pdr 3.03 / 3.73 / 4.49; fused 2.05 / 3.08 / 1.89
/// before the beacons and the powed WiFi ranking, 2026-12-25); from seeds 1, 101, 201,
/// 301 (`KROK_PARTICLE_SEEDS=1,101,201,301` runs them) plan 2.25–2.30 / 3.05–3.19 /
/// 1.89–1.95, fused 2.03–2.09 / 3.08–3.22 / 1.89–1.99. One cloud, as before: seed 1 plan
/// 2.76 / 2.84 / 1.93, fused 2.25 / 2.87 / 1.85; seeds 1–4 plan 2.20–2.76 / 2.81–3.40 /
/// 1.88–2.29, fused 2.00–2.25 / 2.84–3.43 / 1.85–2.01 (seed 1's F4 was luck: see
/// `msft_four_clouds_are_less_luck_than_one`). Before the walker's scale was shared (a free
/// scale per particle, no re-spread): plan 2.76 / 3.24 / 1.92, fused 2.38 / 3.26 / 1.95, and
/// the matched walks were 7.6 % shorter than the dead-reckoned ones (median); now −3.4 …
/// +0.1 % (plan, per floor, the four seed sets), asserted within 5 %. The ≤ 2.5 m per-floor
/// target of issue #11 is met on F1 and F8 on every seed set and MISSED on F4 by 0.6 m (two
/// short paths start 40° and 63° off in heading, beyond what the walls undo; a wider heading
/// prior made other paths take wrong corridors).
const MSFT_PLAN: [(&str, f64, f64); 3] = [("site1/F1", 2.25, 2.06), ("site2/F4", 3.05, 3.08), ("site2/F8", 1.95, 1.92)];

#[test]
fn msft_paths_floor_plan_map_matching() {
    let d = data_or_skip!();
    let all = logs(&d, "msft-indoor");
    let seeds: Vec<u64> = std::env::var("KROK_PARTICLE_SEEDS").ok().map_or(vec![1], |v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    // Every floor is measured (and printed) before the first miss fails the test.
    let mut failed = Vec::new();
    for seed in seeds {
        for (site, plan_m, fused_m) in MSFT_PLAN {
            let ls = &msft_floors(&all)[site];
            let plan = msft_plan(&d, site);
            let (mut p, mut pl, mut f) = (vec![], vec![], vec![]);
            let mut met = 0;
            let mut changes = Vec::new();
            let mut vs_truth = Vec::new();
            for (i, l) in ls.iter().enumerate() {
                let map = loo_map(ls, i);
                let aids = correct::Aids { radio_map: Some(&map), floor_plan: Some(&plan) };
                let mean = |s: Strategy| {
                    let mut o = CorrectOptions { strategy: s, ..Default::default() };
                    o.particles.seed = seed;
                    o.particles.scale_sd = envf("PF_SCALE_SD", o.particles.scale_sd);
                    o.particles.step_len_sd = envf("PF_LEN_SD", o.particles.step_len_sd);
                    o.particles.respread_pos_sd_m = envf("PF_RESPREAD_M", o.particles.respread_pos_sd_m);
                    let c = correct::correct_with(&l.session, &l.pdr, aids, &o).unwrap();
                    assert!(s == Strategy::Pdr || c.walls.is_some(), "{}: {s} did not use the plan", l.name);
                    let ev = evaluate(&c.track, &l.session.checkpoints).unwrap();
                    (ev.errors.mean, c.walls.unwrap_or_default(), ev.checkpoint_path_m)
                };
                let (e_pdr, _, truth_m) = mean(Strategy::Pdr);
                let (e_plan, w_plan, _) = mean(Strategy::Plan);
                let (e_fused, w_fused, _) = mean(Strategy::Fused);
                // Against the waypoints' polyline (a lower bound of the true walk).
                let off = |m: f64| 100.0 * (m / truth_m - 1.0);
                vs_truth.push((off(w_plan.walked_before_m), off(w_plan.walked_after_m), off(w_fused.walked_after_m)));
                let change = |w: correct::WallStats| 100.0 * (w.walked_after_m / w.walked_before_m - 1.0);
                println!(
                    "  {}: pdr {e_pdr:.2} plan {e_plan:.2} fused {e_fused:.2} m; walked {:.1} m, plan {:+.1} %, fused {:+.1} %; re-spreads {} / {}, through walls {} / {}; contradicted steps {} / {} of {}, plan trust {:.2} / {:.2}",
                    l.name,
                    w_plan.walked_before_m,
                    change(w_plan),
                    change(w_fused),
                    w_plan.respreads,
                    w_fused.respreads,
                    w_plan.steps_through_walls,
                    w_fused.steps_through_walls,
                    w_plan.steps_contradicted,
                    w_fused.steps_contradicted,
                    w_plan.steps_on_plan,
                    w_plan.plan_trust,
                    w_fused.plan_trust
                );
                // With their own plans no path contradicts its walls (seed 1: bound ≤ 0.24):
                // the posterior check must leave every match whole.
                if seed == 1 && !(w_plan.plan_trust == 1.0 && w_fused.plan_trust == 1.0) {
                    failed.push(format!("{}: the plan check fired on its own plan: {w_plan:?} {w_fused:?}", l.name));
                }
                // A walk may stay clear of every wall (an open hall); most do not.
                changes.push((change(w_plan), change(w_fused)));
                met += usize::from(w_plan.steps_constrained > 0 && w_fused.steps_constrained > 0);
                p.push(e_pdr);
                pl.push(e_plan);
                f.push(e_fused);
            }
            if 5 * met < 4 * ls.len() {
                failed.push(format!("{site}: only {met} of {} paths met a wall", ls.len()));
            }
            let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (p, pl, f) = (m(&p), m(&pl), m(&f));
            let med = |mut v: Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let (ch_plan, ch_fused) = (med(changes.iter().map(|c| c.0).collect()), med(changes.iter().map(|c| c.1).collect()));
            let (t_pdr, t_plan, t_fused) =
                (med(vs_truth.iter().map(|c| c.0).collect()), med(vs_truth.iter().map(|c| c.1).collect()), med(vs_truth.iter().map(|c| c.2).collect()));
            println!(
                "seed {seed} {site}: mean error pdr {p:.2} m, plan {pl:.2} m, fused (plan + wifi) {f:.2} m ({} paths); walked distance change, median: plan {ch_plan:+.1} %, fused {ch_fused:+.1} %; against the waypoints: pdr {t_pdr:+.1} %, plan {t_plan:+.1} %, fused {t_fused:+.1} %",
                ls.len()
            );
            if ch_plan.abs() > 5.0 {
                failed.push(format!("seed {seed} {site}: the walls changed the walked distance by {ch_plan:+.1} % (median)"));
            }
            if seed == 1 && !(pl <= 1.1 * plan_m && f <= 1.1 * fused_m) {
                failed.push(format!("{site}: plan {pl:.2} m fused {f:.2} m, measured {plan_m} / {fused_m}"));
            }
            if !(pl < p && f < p) {
                failed.push(format!("{site}: the walls must help: pdr {p:.2} plan {pl:.2} fused {f:.2}"));
            }
            // Issue #11's target, met on F1 and F8 (every seed set), missed on F4.
            if site != "site2/F4" && f > 2.5 {
                failed.push(format!("seed {seed} {site}: fused {f:.2} m, target ≤ 2.5 m"));
            }
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("; "));
}

/// One particle cloud's track is luck on a short walk: which corridor the cloud settles in
/// is a coin toss that resampling makes for the whole walk (site2/F4 path 5dd3bbd6, 15
/// steps: 0.95, 0.75, 6.15, 5.97 m for seeds 1–4). The default averages four clouds
/// (`ParticleParams::runs`). Measured, `plan` mean error on site2/F4 over four seed sets
/// (one cloud: seeds 1, 2, 3, 4; four clouds: seeds from 1, 101, 201, 301): one cloud
/// 2.81–3.40 m, four 3.05–3.19 m. Asserted: the four clouds' spread over the seed sets is
/// under half of one cloud's.
#[test]
fn msft_four_clouds_are_less_luck_than_one() {
    let d = data_or_skip!();
    let all = logs(&d, "msft-indoor");
    let site = "site2/F4";
    let ls = &msft_floors(&all)[site];
    let plan = msft_plan(&d, site);
    let floor_mean = |runs: usize, seed: u64| {
        let mut o = CorrectOptions { strategy: Strategy::Plan, ..Default::default() };
        (o.particles.runs, o.particles.seed) = (runs, seed);
        let errors: Vec<f64> = ls
            .iter()
            .map(|l| {
                let c = correct::correct_with(&l.session, &l.pdr, correct::Aids { radio_map: None, floor_plan: Some(&plan) }, &o).unwrap();
                evaluate(&c.track, &l.session.checkpoints).unwrap().errors.mean
            })
            .collect();
        errors.iter().sum::<f64>() / errors.len() as f64
    };
    let spread = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max) - v.iter().copied().fold(f64::MAX, f64::min);
    let one: Vec<f64> = [1, 2, 3, 4].map(|s| floor_mean(1, s)).to_vec();
    let four: Vec<f64> = [1, 101, 201, 301].map(|s| floor_mean(4, s)).to_vec();
    println!("{site} plan mean error: one cloud {one:.2?} (spread {:.2} m), four clouds {four:.2?} (spread {:.2} m)", spread(&one), spread(&four));
    assert!(spread(&four) < 0.5 * spread(&one), "one cloud {one:?}, four {four:?}");
}

fn envf(k: &str, d: f64) -> f64 {
    std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

/// Tuning harness (not a check): IPIN scores of one strategy with parameters from the
/// environment, e.g. `INFL=2 FUSED=1 cargo test --release -p krok-tests --test corrections
/// sweep -- --ignored --nocapture`.
#[test]
#[ignore]
fn sweep_gnss() {
    let d = data_or_skip!();
    let all = logs(&d, "ipin2023/logs");
    let refs: Vec<&Log> = all.iter().collect();
    let mut o = CorrectOptions { strategy: Strategy::Gnss, ..Default::default() };
    o.gates.accuracy_inflation = envf("INFL", o.gates.accuracy_inflation);
    o.gates.max_accuracy_m = envf("MAXACC", o.gates.max_accuracy_m);
    o.gates.innovation_chi2 = envf("CHI2", o.gates.innovation_chi2);
    o.ekf.step_pos_sd_m = envf("POSSD", o.ekf.step_pos_sd_m);
    o.ekf.heading_rw_deg = envf("HRW", o.ekf.heading_rw_deg);
    o.ekf.scale_rw = envf("SRW", o.ekf.scale_rw);
    o.ekf.init_heading_bias_sd_deg = envf("HB0", o.ekf.init_heading_bias_sd_deg);
    o.wknn.base_sd_m = envf("WSD", o.wknn.base_sd_m);
    o.ekf.gnss_bias_sd_m = envf("GBSD", o.ekf.gnss_bias_sd_m);
    o.ekf.gnss_bias_tau_s = envf("TAU", o.ekf.gnss_bias_tau_s);
    o.ekf.init_scale_sd = envf("S0", o.ekf.init_scale_sd);
    o.ekf.wifi_bias_sd_m = envf("WBSD", o.ekf.wifi_bias_sd_m);
    o.ekf.wifi_bias_tau_s = envf("WTAU", o.ekf.wifi_bias_tau_s);
    o.wknn.max_distance_db = envf("WDB", o.wknn.max_distance_db);
    o.wknn.offset_invariant = std::env::var("OFFINV").is_ok();
    if std::env::var("FUSED").is_ok() {
        o.strategy = Strategy::Fused;
    }
    if std::env::var("WIFI").is_ok() {
        o.strategy = Strategy::Wifi;
    }
    let mut v = vec![];
    for (i, l) in all.iter().enumerate() {
        let mut f = correct::ScanFilter::default();
        f.max_age_s = envf("AGE", f.max_age_s);
        f.min_rssi_dbm = envf("MINRSSI", f.min_rssi_dbm);
        let map = loo_map_with(&refs, i, f);
        let c = correct::correct(&l.session, &l.pdr, Some(&map), &o).unwrap();
        let e = evaluate(&c.track, &l.session.checkpoints).unwrap();
        v.push(e.ipin_score_m.unwrap());
    }
    println!("SWEEP {:?} max {:.2}", v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>(), v.iter().cloned().fold(0.0, f64::max));
}

mod simulated {
    use super::*;
    use krok_engine::correct::RejectReason;
    use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
    use krok_engine::simulate::{GnssOptions, Multipath, Route, SimOptions, run, scenario};

    /// A simulated walk run through ingest, the PDR and `fused`, with its per-step truth in
    /// the track's frame.
    struct Fused {
        session: Session,
        pdr: Track,
        plan: Option<correct::FloorPlan>,
        c: correct::Corrected,
        /// (Unix time, east, north) per true step.
        truth: Vec<(f64, f64, f64)>,
    }

    impl Fused {
        fn of(sc: &krok_engine::simulate::Scenario, opts: &SimOptions) -> Self {
            Self::with_plan(sc, opts, None)
        }

        /// With a floor plan whose walls are `walls` (polylines in the simulator's metres).
        fn with_plan(sc: &krok_engine::simulate::Scenario, opts: &SimOptions, walls: Option<&[Vec<(f64, f64)>]>) -> Self {
            let sim = run(sc, opts).unwrap();
            let files = sim.files.iter().map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().into() }).collect();
            let s = ingest(LogInput { files }, &IngestOptions::default()).unwrap().session;
            let pdr = track(&s, &TrackOptions::default()).unwrap().track;
            let plan = walls.map(|walls| {
                let lines: Vec<String> = walls
                    .iter()
                    .map(|l| {
                        let pts: Vec<String> = l
                            .iter()
                            .map(|&(e, n)| {
                                let (lat, lon) = sim.truth.site.to_geodetic(e, n);
                                format!("[{lon},{lat}]")
                            })
                            .collect();
                        format!(r#"{{"type":"Feature","properties":{{}},"geometry":{{"type":"LineString","coordinates":[{}]}}}}"#, pts.join(","))
                    })
                    .collect();
                correct::FloorPlan::from_geojson(&format!(r#"{{"type":"FeatureCollection","features":[{}]}}"#, lines.join(",")), None).unwrap()
            });
            let c = correct::correct_with(
                &s,
                &pdr,
                correct::Aids { radio_map: None, floor_plan: plan.as_ref() },
                &CorrectOptions { strategy: Strategy::Fused, ..Default::default() },
            )
            .unwrap();
            let frame = correct::TrackFrame::of(&pdr);
            let t0 = sim.truth.start_unix_ns as f64 / 1e9;
            let truth = sim
                .truth
                .steps
                .iter()
                .map(|x| {
                    let (lat, lon) = sim.truth.site.to_geodetic(x.east_m, x.north_m);
                    let (e, n) = frame.from_geodetic(lat, lon).unwrap();
                    (x.t + t0, e, n)
                })
                .collect();
            Fused { session: s, pdr, plan, c, truth }
        }

        /// The same walk corrected with `strategy`, the map matcher's random numbers seeded
        /// with `particle_seed`.
        fn recorrect(&self, strategy: Strategy, particle_seed: u64) -> correct::Corrected {
            let particles = correct::ParticleParams { seed: particle_seed, ..Default::default() };
            let aids = correct::Aids { radio_map: None, floor_plan: self.plan.as_ref() };
            correct::correct_with(&self.session, &self.pdr, aids, &CorrectOptions { strategy, particles, ..Default::default() }).unwrap()
        }

        /// Where the walker truly was at `t` (the last step at or before it).
        fn truth_at(&self, t: f64) -> (f64, f64) {
            let i = self.truth.partition_point(|x| x.0 <= t).min(self.truth.len() - 1);
            (self.truth[i].1, self.truth[i].2)
        }
    }

    /// Outdoors 120 m, indoors (no GNSS) 90 m, outdoors 120 m, with multipath jumps; the
    /// fused error along the walk (against the simulator's per-step truth) and the verdicts.
    #[test]
    fn fused_stays_bounded_through_an_outage_and_rejects_multipath_jumps() {
        let mut worst_fused: f64 = 0.0;
        for seed in 1..=3 {
            let opts = SimOptions { seed, duration_s: Some(600.0), ..SimOptions::default() };
            let mut sc = scenario("walk", &opts).unwrap();
            let mut r = Route::new(90.0, 0, 3.0);
            r.mark("start");
            r.walk_to(120.0, 0.0, 3.0).unwrap();
            r.set_indoor(true);
            r.walk_to(120.0, 45.0, 3.0).unwrap();
            r.walk_to(75.0, 45.0, 3.0).unwrap();
            r.set_indoor(false);
            r.walk_to(75.0, 120.0, 3.0).unwrap();
            r.walk_to(-30.0, 120.0, 3.0).unwrap();
            r.mark("end");
            r.stop(1.0);
            sc.route = r;
            sc.gnss = Some(GnssOptions { multipath: Some(Multipath { mean_interval_s: 40.0, ..Multipath::default() }), ..GnssOptions::default() });
            let run = Fused::of(&sc, &opts);
            let (pdr, c) = (&run.pdr, &run.c);
            let truth_at = |t: f64| run.truth_at(t);
            let err = |tr: &Track| -> f64 {
                tr.points
                    .iter()
                    .skip(1)
                    .map(|p| {
                        let (e, n) = truth_at(p.t);
                        (p.east_m - e).hypot(p.north_m - n)
                    })
                    .fold(0.0, f64::max)
            };
            let (e_pdr, e_fused) = (err(pdr), err(&c.track));
            // Verdicts: a jumped fix is one more than 12 m from the truth (the receiver's own
            // error is 2.7 m per axis, so 12 m is 4.5σ); good ones are within 6 m.
            let (mut jumps, mut jumps_rejected, mut good, mut good_used) = (0, 0, 0, 0);
            for v in c.gnss.iter().filter(|v| v.reason != Some(RejectReason::OutsideTrack) && v.reason != Some(RejectReason::Duplicate)) {
                let (e, n) = truth_at(v.t);
                let d = (v.east_m.unwrap() - e).hypot(v.north_m.unwrap() - n);
                if d > 12.0 {
                    jumps += 1;
                    jumps_rejected += (!v.used) as usize;
                } else if d < 6.0 {
                    good += 1;
                    good_used += v.used as usize;
                }
            }
            println!(
                "seed {seed}: max error pdr {e_pdr:.2} m fused {e_fused:.2} m; jumps rejected {jumps_rejected}/{jumps}, good fixes used {good_used}/{good}, fixes {}",
                c.gnss.len()
            );
            assert!(jumps > 0, "the scenario must have multipath jumps");
            assert!(jumps_rejected as f64 >= 0.9 * jumps as f64, "seed {seed}: jumps rejected {jumps_rejected}/{jumps}");
            assert!(good_used as f64 >= 0.9 * good as f64, "seed {seed}: good fixes used {good_used}/{good}");
            worst_fused = worst_fused.max(e_fused);
        }
        // Measured max error over seeds 1–3: PDR 9.7–11.3 m, fused 3.6–5.8 m (the outage).
        assert!(worst_fused <= 7.0, "fused max error {worst_fused:.2} m (measured ≤ 6.14 m)");
    }

    /// 60 m east outdoors, then three times round a 40 × 35 m loop inside a building
    /// (x 20–60, y 5–40; the door at x = 60) whose GNSS fixes are 20–40 m off while claiming
    /// 8 m (`IndoorFixes`).
    fn lying_indoor_gnss(seed: u64) -> (krok_engine::simulate::Scenario, SimOptions) {
        use krok_engine::simulate::IndoorFixes;
        let opts = SimOptions { seed, duration_s: Some(700.0), ..SimOptions::default() };
        let mut sc = scenario("walk", &opts).unwrap();
        let mut r = Route::new(90.0, 0, 3.0);
        r.mark("start");
        r.walk_to(60.0, 0.0, 3.0).unwrap();
        r.set_indoor(true);
        for _ in 0..3 {
            r.walk_to(60.0, 40.0, 3.0).unwrap();
            r.walk_to(20.0, 40.0, 3.0).unwrap();
            r.walk_to(20.0, 5.0, 3.0).unwrap();
            r.walk_to(60.0, 5.0, 3.0).unwrap();
        }
        r.mark("end");
        r.stop(1.0);
        sc.route = r;
        sc.gnss = Some(GnssOptions { indoor_fixes: Some(IndoorFixes::default()), ..GnssOptions::default() });
        (sc, opts)
    }

    /// Indoor GNSS that lies: 60 m outdoors (good fixes), then 8 minutes inside a building
    /// whose fixes keep coming 20–40 m off while claiming 8 m. Issue #11's target: the fused
    /// track indoors within 1.05 × the PDR's error. Met since the filter tells a receiver's
    /// jump from the walker's move (`ekf`: fixes apart from the last admitted level are
    /// refused, and once held 20 s the new offset is the receiver's bias). Measured over
    /// seeds 1–12, mean error indoors: pdr 2.77–5.33 m, fused 1.29–3.22 m (before: fused
    /// 4.87–10.75 m, worse than pdr on every seed). The jump rule was shaped on these
    /// simulated seeds and the multipath test's (so these figures are fitted ones); the IPIN
    /// walks, not used for it, are unchanged (fused mean 2.086 -> 2.084 m).
    #[test]
    fn fused_is_not_dragged_by_indoor_fixes_that_claim_8_m_and_are_20_to_40_m_off() {
        for seed in 1..=12 {
            let (sc, opts) = lying_indoor_gnss(seed);
            let run = Fused::of(&sc, &opts);
            let (pdr, c) = (&run.pdr, &run.c);
            let truth_at = |t: f64| run.truth_at(t);
            // Indoors: from the first indoor fix's time on (the building's door at x = 60).
            let t_in = c.gnss.iter().find(|v| v.accuracy_m.is_some_and(|a| a > 6.0)).map(|v| v.t).expect("indoor fixes");
            let mean_err = |tr: &Track| -> f64 {
                let e: Vec<f64> = tr
                    .points
                    .iter()
                    .filter(|p| p.t >= t_in)
                    .map(|p| {
                        let (e, n) = truth_at(p.t);
                        (p.east_m - e).hypot(p.north_m - n)
                    })
                    .collect();
                e.iter().sum::<f64>() / e.len() as f64
            };
            let off: Vec<f64> = c
                .gnss
                .iter()
                .filter(|v| v.t >= t_in)
                .filter_map(|v| {
                    let (e, n) = truth_at(v.t);
                    Some((v.east_m? - e).hypot(v.north_m? - n))
                })
                .collect();
            let used = c.gnss.iter().filter(|v| v.t >= t_in && v.used).count();
            let (e_pdr, e_fused) = (mean_err(pdr), mean_err(&c.track));
            println!(
                "seed {seed}: indoors, mean error pdr {e_pdr:.2} m, fused {e_fused:.2} m; {} indoor fixes {:.0}–{:.0} m off, {used} used",
                off.len(),
                off.iter().copied().fold(f64::INFINITY, f64::min),
                off.iter().copied().fold(0.0, f64::max)
            );
            assert!(off.len() > 300, "the scenario must have indoor fixes");
            assert!(e_fused <= 1.05 * e_pdr, "seed {seed}: fused {e_fused:.2} m against pdr {e_pdr:.2} m");
        }
    }

    /// The same lying indoor GNSS in a building with a floor plan: a corridor 5.5–8 m wide
    /// round the loop the walker walks (which cuts its corners, so the corridors are as wide
    /// as its path is), entered by a door 10 m wide. `fused` is then the map matcher with the
    /// GNSS fixes; issue #11's target: its error indoors within 1.05 × the better of `plan`
    /// (the walls alone) and `pdr`. A map matcher's error varies with its random numbers
    /// (here one cloud's `plan` 2.02–2.75 m over particle seeds 1–4 of one walk), so each
    /// figure is the mean over particle seeds 1–4 (each the default's clouds from that seed).
    /// Measured, simulator seeds 1–6: pdr 2.77–5.33 m, plan 2.21–2.60 m, fused 2.06–2.42 m
    /// (fused ≤ plan on every seed; one cloud per seed: plan 2.18–2.61, fused 2.10–2.44 m;
    /// a walk this long gets fewer than four clouds, `ParticleParams::runs`). Before the map matcher
    /// had the EKF's GNSS bias (fixes taken as independent): fused 3.19–23.41 m (particle
    /// seed 1), worse than pdr on 5 of 6.
    #[test]
    fn the_map_matcher_is_not_dragged_by_indoor_fixes_that_claim_8_m_and_are_20_to_40_m_off() {
        // Outer wall with the door (55–65 m on its south side), and the inner block.
        let walls: Vec<Vec<(f64, f64)>> = vec![
            vec![(55.0, 1.5), (16.0, 1.5), (16.0, 44.5), (65.0, 44.5), (65.0, 1.5)],
            vec![(22.0, 7.0), (58.0, 7.0), (58.0, 36.5), (22.0, 36.5), (22.0, 7.0)],
        ];
        for seed in 1..=6 {
            let (sc, opts) = lying_indoor_gnss(seed);
            let (mut e_plan, mut e_fused, mut used) = (0.0, 0.0, 0);
            let walk = Fused::with_plan(&sc, &opts, Some(&walls));
            let t_in = walk.c.gnss.iter().find(|v| v.accuracy_m.is_some_and(|a| a > 6.0)).map(|v| v.t).expect("indoor fixes");
            let mean_err = |tr: &Track| -> f64 {
                let e: Vec<f64> = tr
                    .points
                    .iter()
                    .filter(|p| p.t >= t_in)
                    .map(|p| {
                        let (e, n) = walk.truth_at(p.t);
                        (p.east_m - e).hypot(p.north_m - n)
                    })
                    .collect();
                e.iter().sum::<f64>() / e.len() as f64
            };
            let e_pdr = mean_err(&walk.pdr);
            const PARTICLE_SEEDS: u64 = 4;
            for ps in 1..=PARTICLE_SEEDS {
                // Particle seed 1 is the default, which `with_plan` has run already.
                let other;
                let fused = if ps == 1 {
                    &walk.c
                } else {
                    other = walk.recorrect(Strategy::Fused, ps);
                    &other
                };
                let n = PARTICLE_SEEDS as f64;
                e_plan += mean_err(&walk.recorrect(Strategy::Plan, ps).track) / n;
                e_fused += mean_err(&fused.track) / n;
                used = fused.gnss.iter().filter(|v| v.t >= t_in && v.used).count();
            }
            println!("seed {seed}: indoors, mean error pdr {e_pdr:.2} m, plan {e_plan:.2} m, fused (plan + GNSS) {e_fused:.2} m; {used} indoor fixes used");
            assert!(used > 100, "seed {seed}: the indoor fixes must reach the filter ({used} used)");
            assert!(e_fused <= 1.05 * e_pdr.min(e_plan), "seed {seed}: fused {e_fused:.2} m against pdr {e_pdr:.2} m, plan {e_plan:.2} m");
        }
    }
}

/// Step-length calibration from a simulated outdoor walk's GNSS: the scale must bring the
/// PDR's walked distance to the true one.
#[test]
fn step_length_calibration_from_gnss_matches_the_simulated_truth() {
    use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
    use krok_engine::simulate::{SimOptions, simulate};
    let sim = simulate("walk", &SimOptions { seed: 4, duration_s: Some(600.0), ..SimOptions::default() }).unwrap();
    let files = sim.files.iter().map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().into() }).collect();
    let s = ingest(LogInput { files }, &IngestOptions::default()).unwrap().session;
    let pdr = track(&s, &TrackOptions::default()).unwrap().track;
    let c = correct::correct(&s, &pdr, None, &CorrectOptions { strategy: Strategy::Gnss, ..Default::default() }).unwrap();
    let cal = correct::calibrate_from_gnss(&pdr, &c, 10.0).expect("straight stretches with GNSS");
    let true_scale = sim.truth.path_length_m / pdr.distance_m();
    println!("calibration {cal:?}; true scale {true_scale:.3}");
    // Chords between fixes undercount curved walking, and fixes err by metres: 3 % allowed
    // (measured 0.964 against the true 0.953, 1.1 %).
    assert!((cal.scale - true_scale).abs() <= 0.03 * true_scale, "scale {:.3} vs true {true_scale:.3}", cal.scale);
}

/// Step-length calibration from the IPIN checkpoints (what the server saves to the walker
/// profile), applied to the same trial: the mean checkpoint error must not get worse by more
/// than 10 % on any trial and must improve on average.
#[test]
fn ipin_checkpoint_calibration_improves_the_walked_distance() {
    use krok_engine::step_length::StepLengthModel;
    let (mut before, mut after, mut fitted) = (0.0, 0.0, 0);
    let d = data_or_skip!();
    for l in logs(&d, "ipin2023/logs") {
        let Some(cal) = correct::calibrate_from_checkpoints(&l.session, &l.pdr) else {
            println!("{}: no straight stretch of 15 m between checkpoints", l.name);
            continue;
        };
        fitted += 1;
        let StepLengthModel::Linear { a, b } = StepLengthModel::default() else { unreachable!() };
        let opts = TrackOptions { step_length: StepLengthModel::Linear { a: a * cal.scale, b: b * cal.scale }, ..TrackOptions::default() };
        let again = track(&l.session, &opts).unwrap().track;
        let (e0, e1) = (evaluate(&l.pdr, &l.session.checkpoints).unwrap(), evaluate(&again, &l.session.checkpoints).unwrap());
        println!(
            "{}: scale {:.3} over {} stretches ({:.0} m); walked {:.1} → {:.1} m (checkpoint path {:.1} m); mean error {:.2} → {:.2} m",
            l.name, cal.scale, cal.segments, cal.true_distance_m, e0.walked_m, e1.walked_m, e0.checkpoint_path_m, e0.errors.mean, e1.errors.mean
        );
        assert!(e1.errors.mean <= 1.1 * e0.errors.mean, "{}", l.name);
        before += e0.errors.mean;
        after += e1.errors.mean;
    }
    assert!(after < before, "mean error {before:.2} → {after:.2} (sum over trials)");
    assert!(fitted >= 4, "calibrated {fitted} of 5 trials (measured 4: trial 52 has no straight 15 m)");
}
