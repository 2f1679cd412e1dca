use super::*;
use crate::live::{LiveAzimuth, LiveCheckpoint, LiveGnss, LivePressure, LiveStep};
use crate::pipeline::Start;

const T0: f64 = 1_700_000_000.0;

/// A walk of `secs` seconds as one-second batches: steps every ~0.52 s with a 3 s pause
/// every 100 s, azimuth at 20 Hz turning now and then, pressure at 5 Hz with a storey
/// climbed at 200 s, a GNSS fix a second, a checkpoint at the start and every 120 s.
fn walk(secs: usize) -> Vec<Batch> {
    (0..secs)
        .map(|i| {
            let t = T0 + i as f64;
            let paused = i % 100 >= 97;
            let steps = if paused { vec![] } else { vec![t + 0.013, t + 0.537] };
            let az = (0..20)
                .map(|k| {
                    let tt = t + k as f64 * 0.05 + 0.002;
                    let base = 40.0 + 90.0 * ((i / 60) % 4) as f64;
                    LiveAzimuth { t: tt, azimuth_deg: base + ((i * 20 + k) % 11) as f64 * 0.7 - 3.0, pitch_deg: None, roll_deg: None }
                })
                .collect();
            let pressure = (0..5)
                .map(|k| LivePressure { t: t + k as f64 * 0.2, hpa: 985.12 - if i >= 200 { 0.4 } else { 0.0 } + ((i * 5 + k) % 5) as f64 * 0.01 })
                .collect();
            let gnss = vec![LiveGnss {
                t: t + 0.12,
                lat: 49.2 + i as f64 * 1e-5,
                lon: 16.6 + i as f64 * 1e-5,
                accuracy_m: Some(8.0),
                altitude_m: Some(230.0),
                speed_mps: None,
                bearing_deg: None,
                provider: Some("gps".into()),
            }];
            let checkpoints = if i % 120 == 0 {
                vec![LiveCheckpoint {
                    t,
                    lat: Some(49.2 + i as f64 * 1e-5),
                    lon: Some(16.6 + i as f64 * 1e-5),
                    east_m: None,
                    north_m: None,
                    floor: Some((i >= 200) as i32),
                    up_m: None,
                    label: None,
                }]
            } else {
                vec![]
            };
            Batch {
                seq: i as u64 + 1,
                clock_unix_offset_s: None,
                steps: steps.into_iter().map(|t| LiveStep { t, length_m: None }).collect(),
                azimuth: az,
                pressure,
                gnss,
                wifi: vec![],
                checkpoints,
            }
        })
        .collect()
}

fn opts(start: Start) -> TrackOptions {
    TrackOptions { system: System::A, start, ..TrackOptions::default() }
}

fn whole(batches: &[Batch], o: &TrackOptions) -> TrackOutput {
    pipeline::track(&to_session(batches), o).unwrap()
}

/// Bit for bit (Debug prints every f64 exactly), naming the first point that differs.
fn assert_same(a: &TrackOutput, b: &TrackOutput, what: &str) {
    for (i, (p, q)) in a.track.points.iter().zip(&b.track.points).enumerate() {
        assert_eq!(format!("{p:?}"), format!("{q:?}"), "{what}: point {i}");
    }
    assert_eq!(format!("{a:?}"), format!("{b:?}"), "{what}");
}

#[test]
fn extended_batch_by_batch_is_the_whole_track_bit_for_bit() {
    let all = walk(1500);
    let (mut rounds, mut restarts) = (0, 0);
    for o in [opts(Start::Geodetic { lat: 49.2, lon: 16.6 }), opts(Start::FirstCheckpoint)] {
        let (mut st, out) = LiveTrack::start(&all[..30], &o).unwrap();
        assert_same(&out, &whole(&all[..30], &o), "start");
        let mut at = 30;
        for (round, k) in [1usize, 1, 3, 10, 1, 25, 60, 1, 2, 120, 7, 200, 1, 1, 5].into_iter().cycle().enumerate() {
            if at >= all.len() {
                break;
            }
            let to = (at + k).min(all.len());
            let out = match st.extend(&all[at..to]) {
                Ok(out) => out,
                // What the server does then: start over from all the batches.
                Err(Refused::NotSettled) => {
                    restarts += 1;
                    let (s, out) = LiveTrack::start(&all[..to], &o).unwrap();
                    st = s;
                    out
                }
                Err(e) => panic!("round {round}: {e}"),
            };
            rounds += 1;
            assert_same(&out, &whole(&all[..to], &o), &format!("{:?} round {round}, batches ..{to}", o.start));
            at = to;
        }
        assert!(st.r > 0 && st.marks.is_some(), "the heading was committed");
        assert_eq!(st.max_seq(), 1500);
    }
    eprintln!("{rounds} rounds, {restarts} of them started over (the smoother had not settled)");
    assert!(restarts * 10 <= rounds, "{restarts} restarts in {rounds} rounds");
}

#[test]
fn late_batches_and_compass_gaps_are_refused_and_a_fresh_start_goes_on() {
    let o = opts(Start::Geodetic { lat: 49.2, lon: 16.6 });
    let mut all = walk(600);
    let (mut st, _) = LiveTrack::start(&all[..200], &o).unwrap();
    // A seq already folded in, and one before the last one's time.
    assert!(matches!(st.extend(&all[50..51]), Err(Refused::LateSeq { seq: 51, .. })));
    let mut early = all[200].clone();
    early.seq = 1000;
    early.steps[0].t = T0 + 10.0;
    assert!(matches!(st.extend(&[early]), Err(Refused::LateTime { .. })));
    // Refusals left the state as it was.
    assert_same(&st.extend(&all[200..220]).unwrap(), &whole(&all[..220], &o), "after refusals");
    assert!(st.marks.is_some());
    // Three seconds without a compass reading: the whole walk is no longer smoothed.
    for b in &mut all[230..233] {
        b.azimuth.clear();
    }
    assert_eq!(st.extend(&all[220..240]).unwrap_err(), Refused::CompassGap);
    let (mut st, out) = LiveTrack::start(&all[..240], &o).unwrap();
    assert_same(&out, &whole(&all[..240], &o), "restarted");
    for to in [241, 250, 400, 600] {
        let from = st.max_seq() as usize;
        assert_same(&st.extend(&all[from..to]).unwrap(), &whole(&all[..to], &o), &format!("unsmoothed ..{to}"));
    }
    assert!(!st.no_gap && st.r > 0);
    // A start from GNSS fixes looks ahead: not for this path.
    let mut no_cp = walk(60);
    no_cp.iter_mut().for_each(|b| b.checkpoints.clear());
    assert!(matches!(LiveTrack::start(&no_cp, &opts(Start::FirstCheckpoint)), Err(Refused::Unsupported(_))));
}

/// Step 1 of the work on issue 13: which earlier points of the whole pipeline change when
/// batches are appended, by their age at the shorter walk's end. Printed for
/// `server/BENCH.md`; asserted where it is a finding.
#[test]
fn prefix_stability() {
    let o = opts(Start::Geodetic { lat: 49.2, lon: 16.6 });
    const AGES: [f64; 5] = [2.0, 5.0, 20.0, SETTLE_S, f64::INFINITY];
    // Largest position (m) and heading (deg) change per age bucket, over prefixes of `all`.
    let changes = |all: &[Batch]| {
        let full = whole(all, &o);
        let mut worst = [(0.0f64, 0.0f64); 5];
        for k in [50usize, 150, 250, 320, 450, 600, 1000] {
            let part = whole(&all[..k], &o);
            let end = part.track.points.last().unwrap().t;
            for (p, q) in part.track.points.iter().zip(&full.track.points) {
                assert_eq!(p.t, q.t);
                let b = AGES.iter().position(|a| end - p.t < *a).unwrap();
                let d = (p.east_m - q.east_m).hypot(p.north_m - q.north_m);
                let dh = crate::orientation::quat::wrap_180(p.heading_deg - q.heading_deg).abs();
                worst[b] = (worst[b].0.max(d), worst[b].1.max(dh));
            }
        }
        worst
    };
    let steady = changes(&walk(1500));
    // The same walk, slower from 400 s on (one step every 0.8 s): the median period changes.
    let mut slowing = walk(1500);
    for (i, b) in slowing.iter_mut().enumerate().skip(400) {
        if !b.steps.is_empty() {
            let t = T0 + i as f64;
            b.steps = if i % 4 == 0 { vec![LiveStep { t: t + 0.1, length_m: None }] } else { vec![LiveStep { t: t + 0.2 * (i % 4) as f64, length_m: None }] };
        }
    }
    let slow = changes(&slowing);
    for (name, w) in [("steady", steady), ("slowing", slow)] {
        for (b, (d, dh)) in w.iter().enumerate() {
            let lo = if b == 0 { 0.0 } else { AGES[b - 1] };
            eprintln!("{name}: points {lo}-{} s before the prefix's end move up to {d:.3e} m, heading {dh:.3e} deg", AGES[b]);
        }
    }
    // The end moves (smoother, height); a change of the median step period moves points of
    // any age (the first step's length and every step's after a pause).
    assert!(steady[0].0 > 0.0);
    assert!(slow[4].0 > 0.01, "{slow:?}");
}

/// The engine's part of refreshing an hour-long live session after 10 more batches: whole
/// (parse every batch body, rebuild the session, run the pipeline) against extended (parse
/// the 10, extend). `cargo test --release -p krok-engine --lib cost_of_an_hour -- --ignored
/// --nocapture`.
#[test]
#[ignore]
fn cost_of_an_hour() {
    let o = opts(Start::Geodetic { lat: 49.2, lon: 16.6 });
    let bodies: Vec<String> = walk(3700).iter().map(|b| serde_json::to_string(b).unwrap()).collect();
    let parse = |b: &[String]| b.iter().map(|s| serde_json::from_str::<Batch>(s).unwrap()).collect::<Vec<_>>();
    let (mut st, _) = LiveTrack::start(&parse(&bodies[..3600]), &o).unwrap();
    let (mut whole_ms, mut ext_ms) = (Vec::new(), Vec::new());
    for k in 0..10 {
        let to = 3600 + 10 * (k + 1);
        let t = std::time::Instant::now();
        let a = st.extend(&parse(&bodies[to - 10..to])).unwrap();
        ext_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = std::time::Instant::now();
        let b = pipeline::track(&to_session(&parse(&bodies[..to])), &o).unwrap();
        whole_ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    eprintln!(
        "hour + 10 batches, engine only: whole {:.1} ms, extended {:.1} ms (medians of 10; state {} KiB)",
        med(&mut whole_ms),
        med(&mut ext_ms),
        st.approx_bytes() / 1024
    );
}
