//! HuMoLiRe walks (hand-held OnePlus 6, accelerometer + gyroscope only, keypoints tapped as
//! the walker passed them): the track starts at the starting position heading the starting
//! heading, and every keypoint is scored.
//!
//! Measured with this code (System B, default linear step length, no correction;
//! `krok eval --system b` on each folder gives the same figures), error at the keypoints,
//! median / P75, and walked distance against the straight-line keypoint path:
//!   1/forward  3.78 / 5.51 m, 207.0 m of 238.9 m
//!   3/forward  6.53 / 8.84 m, 195.4 m of 238.9 m
//!   1/8_shape  2.20 / 2.71 m, 100.0 m of 113.5 m
//! The thresholds are those plus ~10 %. The walked distance falls 13–18 % short of a path
//! that is itself a lower bound: the default step length is short for these walkers
//! (1.80–1.86 m tall).

use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::session::{CheckpointPos, Session};
use krok_engine::track::Track;
use std::path::Path;

fn load(data: &Path, seq: &str) -> Session {
    let root = data.join("humolire/data");
    let mut files: Vec<LogFile<'static>> = std::fs::read_dir(root.join("imus").join(seq))
        .unwrap()
        .flatten()
        .map(|e| LogFile { name: format!("imus/{seq}/{}", e.file_name().to_string_lossy()), data: std::fs::read(e.path()).unwrap().into() })
        .collect();
    files.push(LogFile { name: "participant.txt".into(), data: std::fs::read(root.join("participant.txt")).unwrap().into() });
    ingest(LogInput { files }, &IngestOptions::default()).unwrap_or_else(|e| panic!("{seq}: {e}")).session
}

const CASES: [(&str, usize, f64, f64); 3] = [("1/forward", 16, 4.2, 6.1), ("3/forward", 16, 7.2, 9.7), ("1/8_shape", 8, 2.45, 3.0)];

fn wrap180(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

#[test]
fn every_keypoint_is_scored_from_the_starting_position() {
    let data = krok_testdata::data_or_skip!();
    for (seq, keypoints, median_max, p75_max) in CASES {
        let s = load(&data, seq);
        let out = track(&s, &TrackOptions::default()).unwrap_or_else(|e| panic!("{seq}: {e}"));
        let t = &out.track;
        assert_eq!(out.diagnostics.start_source, "first checkpoint");
        assert!(out.diagnostics.warnings.is_empty(), "{seq}: {:?}", out.diagnostics.warnings);
        // Starts at the starting position, in the map's frame, without lat/lon.
        let start = &t.points[0];
        assert_eq!(
            Some((start.east_m, start.north_m)),
            match s.checkpoints[0].pos {
                CheckpointPos::Local { east_m, north_m } => Some((east_m, north_m)),
                _ => None,
            }
        );
        assert!(t.anchor.is_none());
        let e = evaluate(t, &s.checkpoints).unwrap();
        assert_eq!(e.checkpoints.len(), keypoints, "{seq}: every keypoint scored");
        assert!(e.errors.median <= median_max && e.errors.p75 <= p75_max, "{seq}: median {:.2} m, p75 {:.2} m", e.errors.median, e.errors.p75);
        // The first leg walks the starting heading (+x): within 10° (measured 2–3°).
        assert!(e.segments[0].azimuth_error_deg.abs() < 10.0, "{seq}: first leg off by {:.1}°", e.segments[0].azimuth_error_deg);
    }
}

/// Heading of the track's step nearest `t`.
fn heading_at(t: &Track, at: f64) -> f64 {
    let i = t.points.partition_point(|p| p.t < at).min(t.points.len() - 1);
    t.points[i].heading_deg
}

#[test]
fn the_map_frame_is_east_north_the_gyro_turns_the_way_the_route_does() {
    // An image frame with y down would mirror the route: every left turn a right one. The
    // gyroscope (no compass here) decides: at each keypoint where the route turns by more
    // than 45°, the track's heading must change the same way between the middles of the
    // legs before and after it.
    let data = krok_testdata::data_or_skip!();
    for (seq, ..) in CASES {
        let s = load(&data, seq);
        let t = track(&s, &TrackOptions::default()).unwrap().track;
        let pts: Vec<(f64, f64, f64)> = s
            .checkpoints
            .iter()
            .map(|c| match c.pos {
                CheckpointPos::Local { east_m, north_m } => (c.t, east_m, north_m),
                _ => unreachable!("HuMoLiRe checkpoints are local"),
            })
            .collect();
        let (mut turns, mut agree) = (0, 0);
        for w in pts.windows(3) {
            let az = |a: (f64, f64, f64), b: (f64, f64, f64)| (b.1 - a.1).atan2(b.2 - a.2).to_degrees();
            let route = wrap180(az(w[1], w[2]) - az(w[0], w[1]));
            if route.abs() < 45.0 {
                continue;
            }
            turns += 1;
            let gyro = wrap180(heading_at(&t, (w[1].0 + w[2].0) / 2.0) - heading_at(&t, (w[0].0 + w[1].0) / 2.0));
            if gyro.signum() == route.signum() {
                agree += 1;
            }
        }
        // Measured: every turn agrees (both forward walks 10 of 10, 8_shape 7 of 7).
        assert!(turns >= 7 && agree == turns, "{seq}: {agree} of {turns} turns agree");
        // And the mirrored frame scores far worse than the frame as read (measured median
        // 23.9 / 22.4 / 26.8 m against 3.78 / 6.53 / 2.20 m).
        let mut mirrored = s.clone();
        for c in &mut mirrored.checkpoints {
            if let CheckpointPos::Local { north_m, .. } = &mut c.pos {
                *north_m = -*north_m;
            }
        }
        mirrored.meta.start_heading_deg = s.meta.start_heading_deg.map(|h| 180.0 - h);
        let as_read = evaluate(&t, &s.checkpoints).unwrap().errors.median;
        let m = evaluate(&track(&mirrored, &TrackOptions::default()).unwrap().track, &mirrored.checkpoints).unwrap().errors.median;
        assert!(m > 3.0 * as_read, "{seq}: mirrored median {m:.1} m vs {as_read:.1} m as read");
    }
}

#[test]
fn without_the_starting_heading_the_track_warns_and_heads_arbitrarily() {
    let data = krok_testdata::data_or_skip!();
    let mut s = load(&data, "1/forward");
    s.meta.start_heading_deg = None;
    let out = track(&s, &TrackOptions::default()).unwrap();
    assert!(out.diagnostics.warnings.iter().any(|w| w.contains("no starting heading")), "{:?}", out.diagnostics.warnings);
}
