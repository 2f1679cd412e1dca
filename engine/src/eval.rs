//! Evaluation of a track against the log's own checkpoints: the whole run (thesis Table 27)
//! and each segment between consecutive checkpoints (Table 28).
//!
//! The error at a checkpoint is the horizontal distance between the track's position at the
//! checkpoint's time (linear between steps) and the checkpoint. The first checkpoint is where
//! the track starts, so only the later ones are scored.

use crate::session::{Checkpoint, CheckpointPos};
use crate::stats::Summary;
use crate::track::{Frame, Track};
use serde::Serialize;

/// IPIN competition metric: metres added per floor of error.
pub const IPIN_FLOOR_PENALTY_M: f64 = 15.0;

/// Why a track cannot be scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("the log has {0} checkpoint(s); evaluation needs at least two (the start and one more)")]
    TooFewCheckpoints(usize),
    #[error("checkpoint {index} is in WGS84 but the track has no geodetic anchor")]
    NoAnchor { index: usize },
    #[error("checkpoint {index} is in the log's local frame but the track is not")]
    FrameMismatch { index: usize },
}

/// The error at one checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckpointError {
    pub index: usize,
    pub label: Option<String>,
    pub t: f64,
    pub truth_east_m: f64,
    pub truth_north_m: f64,
    pub est_east_m: f64,
    pub est_north_m: f64,
    pub error_m: f64,
    pub truth_floor: Option<i32>,
    pub est_floor: Option<i32>,
    /// |estimated − true floor| where both are known.
    pub floor_error: Option<i32>,
}

/// One segment between consecutive checkpoints (thesis Table 28).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentReport {
    /// Checkpoint indices (0 = the start).
    pub from: usize,
    pub to: usize,
    pub steps: usize,
    /// Sum of the step lengths in the segment, metres.
    pub measured_m: f64,
    /// True length walked between the two checkpoints, where the log knows it (their
    /// `walked_m`: the simulator's per-step truth, a checkpoints file's column).
    pub truth_walked_m: Option<f64>,
    /// Straight distance between the two checkpoints: a lower bound of the length walked.
    pub straight_m: f64,
    /// The same as `straight_m` (the field's old name, kept for existing readers).
    pub truth_m: f64,
    /// How far the path strays from a straight line: the true walked length over
    /// `straight_m` where the walked length is known, else the track's own path over its
    /// chord (so a step-length error does not count); near 1 for a straight segment,
    /// `None` where there is no line (both ends at one place).
    pub walked_straight_ratio: Option<f64>,
    /// The segment was walked straight, so that the straight line is the length walked: by
    /// the truth where it knows the walked length (straight ≥ [`STRAIGHT_CHORD_RATIO`] of
    /// it), else by the track (its chord ≥ that share of its path, on one floor).
    pub straight: bool,
    /// What `measured_m` is compared with: the true walked length where known, else the
    /// straight line where the segment is straight; `None`: nothing to compare with.
    pub distance_basis: Option<DistanceBasis>,
    /// (measured − compared) / compared, %; only with a `distance_basis`.
    pub distance_error_pct: Option<f64>,
    /// Direction of the track's displacement over the segment, degrees from north.
    pub measured_azimuth_deg: f64,
    /// Direction from one checkpoint to the next.
    pub truth_azimuth_deg: f64,
    /// measured − truth, wrapped to ±180°.
    pub azimuth_error_deg: f64,
    /// Barometric height change over the segment, where the track has heights.
    pub measured_height_change_m: Option<f64>,
    /// From the checkpoints' `up_m`, where both have one.
    pub truth_height_change_m: Option<f64>,
    /// Position error at the segment's end checkpoint (accumulated, as the track stands).
    pub end_error_m: f64,
    /// `end_error_m` as a % of the segment's length: the true walked one where known, else
    /// the straight line.
    pub end_error_pct: f64,
    /// Estimated floor at the end checkpoint equals its true floor (where both are known).
    pub floor_correct: Option<bool>,
}

/// The true length a segment's measured distance is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DistanceBasis {
    /// The length walked, from the log's truth.
    Walked,
    /// The straight line between the checkpoints, on a segment walked straight.
    Straight,
}

impl SegmentReport {
    /// The length `distance_error_pct` is against, metres.
    pub fn compared_m(&self) -> Option<f64> {
        match self.distance_basis? {
            DistanceBasis::Walked => self.truth_walked_m,
            DistanceBasis::Straight => Some(self.straight_m),
        }
    }
}

/// How a segment's distance can be scored (the one rule the CLI, API, tables and dashboard
/// all print from): whether it is straight, and what its measured length is compared with.
/// `track_chord_m`: the track's own displacement over the segment; `one_floor`: the
/// checkpoints do not say the floor changed.
pub fn distance_basis(truth_walked_m: Option<f64>, straight_m: f64, measured_m: f64, track_chord_m: f64, one_floor: bool) -> (bool, Option<DistanceBasis>) {
    let straight = match truth_walked_m {
        Some(w) if w > 0.0 => straight_m >= STRAIGHT_CHORD_RATIO * w,
        _ => one_floor && measured_m > 0.0 && track_chord_m >= STRAIGHT_CHORD_RATIO * measured_m,
    };
    let basis = match truth_walked_m {
        Some(w) if w >= MIN_DISTANCE_SEGMENT_M => Some(DistanceBasis::Walked),
        _ if straight && straight_m >= MIN_DISTANCE_SEGMENT_M => Some(DistanceBasis::Straight),
        _ => None,
    };
    (straight, basis)
}

/// Walked distance against the truth over the segments whose length is known (those with
/// a [`SegmentReport::distance_basis`]): the true walked length where the log has it, else
/// the straight line between checkpoints where that is the distance walked (the track
/// walked it straight and on one floor). A turn between checkpoints makes the straight line
/// a lower bound only, so such segments are left out, not scored short.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DistanceCheck {
    pub segments: usize,
    /// Sum of step lengths over those segments.
    pub measured_m: f64,
    /// Sum of their true lengths (walked, or straight).
    pub truth_m: f64,
    /// (measured − truth) / truth, %.
    pub error_pct: f64,
}

/// A segment counts as walked straight when the track's chord over it is at least this
/// share of its walked path (the same test step-length calibration uses).
pub const STRAIGHT_CHORD_RATIO: f64 = crate::correct::calibrate::MIN_STRAIGHTNESS;
/// Segments shorter than this (m) are left out of the distance check: the checkpoints' own
/// placement error is a large share of them.
pub const MIN_DISTANCE_SEGMENT_M: f64 = 2.0;

/// The thesis-style summary of one track.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    pub steps: usize,
    /// Sum of step lengths between the first and the last checkpoint, metres.
    pub walked_m: f64,
    /// Sum of straight distances between consecutive checkpoints (a lower bound of the truth).
    pub checkpoint_path_m: f64,
    /// Error at the last checkpoint.
    pub end_error_m: f64,
    /// `end_error_m` as a percentage of `walked_m`.
    pub end_error_pct: f64,
    /// Over the scored checkpoints (all but the first).
    pub errors: Summary,
    /// P75 of (2-D error + 15 m × floor error), the IPIN score; `None` without floors.
    pub ipin_score_m: Option<f64>,
    pub checkpoints: Vec<CheckpointError>,
    pub segments: Vec<SegmentReport>,
    /// Walked distance against the truth on the straight, one-floor segments; `None` when
    /// no segment qualifies.
    pub distance: Option<DistanceCheck>,
}

/// Detected against true steps over the span the truth covers (thesis-free: works for a log
/// without checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepCount {
    /// Detected steps within `from_t..=to_t`.
    pub detected: usize,
    /// True steps (all of them lie within the span).
    pub truth: usize,
    /// detected − truth.
    pub error: i64,
    /// 100 · error / truth.
    pub error_pct: f64,
    /// The span: the first true step minus one median true step interval to the last plus
    /// one, so that a detection a fraction of a step from its heel strike still counts.
    pub from_t: f64,
    pub to_t: f64,
}

/// Count `detected` step times against `truth` (sorted step times); `None` without truth.
pub fn step_count(detected: &[f64], truth: &[f64]) -> Option<StepCount> {
    let (&first, &last) = (truth.first()?, truth.last()?);
    let mut gaps: Vec<f64> = truth.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    gaps.sort_by(f64::total_cmp);
    // One step's margin; 0.5 s (a step at 2 Hz) when the truth has a single step.
    let margin = gaps.get(gaps.len() / 2).copied().unwrap_or(0.5).min(1.0);
    let (from_t, to_t) = (first - margin, last + margin);
    let n = detected.iter().filter(|&&t| t >= from_t && t <= to_t).count();
    let error = n as i64 - truth.len() as i64;
    Some(StepCount { detected: n, truth: truth.len(), error, error_pct: 100.0 * error as f64 / truth.len() as f64, from_t, to_t })
}

/// Where a checkpoint is in the track's frame.
pub fn checkpoint_in_frame(track: &Track, cp: &Checkpoint, index: usize) -> Result<(f64, f64), EvalError> {
    match cp.pos {
        CheckpointPos::Local { east_m, north_m } => match track.frame {
            Frame::LogLocal => Ok((east_m, north_m)),
            Frame::StartRelative => Err(EvalError::FrameMismatch { index }),
        },
        CheckpointPos::Geodetic { lat, lon } => {
            let anchor = track.anchor.ok_or(EvalError::NoAnchor { index })?;
            let frame = anchor.frame().map_err(|_| EvalError::NoAnchor { index })?;
            let [e, n, _] = frame.geodetic_to_enu(lat, lon, anchor.height_m);
            Ok((e + track.anchor_offset.0, n + track.anchor_offset.1))
        }
    }
}

/// Score `track` at `checkpoints` (the first is the start and is not scored).
pub fn evaluate(track: &Track, checkpoints: &[Checkpoint]) -> Result<Evaluation, EvalError> {
    if checkpoints.len() < 2 {
        return Err(EvalError::TooFewCheckpoints(checkpoints.len()));
    }
    let mut rows = Vec::with_capacity(checkpoints.len() - 1);
    let mut segments = Vec::with_capacity(checkpoints.len() - 1);
    let mut truth_path = 0.0;
    let mut prev = checkpoint_in_frame(track, &checkpoints[0], 0)?;
    for (index, cp) in checkpoints.iter().enumerate().skip(1) {
        let (te, tn) = checkpoint_in_frame(track, cp, index)?;
        let seg_truth = (te - prev.0).hypot(tn - prev.1);
        truth_path += seg_truth;
        let (ee, en) = track.position_at(cp.t).unwrap_or((f64::NAN, f64::NAN));
        let from = &checkpoints[index - 1];
        segments.push(segment(track, from, cp, index, prev, (te, tn), (ee, en)));
        prev = (te, tn);
        let est_floor = track.floor_at(cp.t);
        rows.push(CheckpointError {
            index,
            label: cp.label.clone(),
            t: cp.t,
            truth_east_m: te,
            truth_north_m: tn,
            est_east_m: ee,
            est_north_m: en,
            error_m: (ee - te).hypot(en - tn),
            truth_floor: cp.floor,
            est_floor,
            floor_error: cp.floor.zip(est_floor).map(|(a, b)| (a - b).abs()),
        });
    }
    let errs: Vec<f64> = rows.iter().map(|r| r.error_m).collect();
    let errors = Summary::of(&errs).ok_or(EvalError::TooFewCheckpoints(checkpoints.len()))?;
    let ipin: Option<Vec<f64>> = rows.iter().map(|r| r.floor_error.map(|f| r.error_m + IPIN_FLOOR_PENALTY_M * f as f64)).collect();
    let (t0, t1) = (checkpoints[0].t, checkpoints[checkpoints.len() - 1].t);
    let in_span = track.points.iter().filter(|p| p.t > t0 && p.t <= t1);
    let steps = in_span.clone().count();
    let walked_m: f64 = in_span.filter_map(|p| p.step_length_m).sum();
    let end_error_m = rows.last().map_or(f64::NAN, |r| r.error_m);
    let distance = distance_check(&segments);
    Ok(Evaluation {
        steps,
        walked_m,
        checkpoint_path_m: truth_path,
        end_error_m,
        end_error_pct: if walked_m > 0.0 { 100.0 * end_error_m / walked_m } else { f64::NAN },
        errors,
        ipin_score_m: ipin.and_then(|v| crate::stats::percentile(&v, 75.0)),
        checkpoints: rows,
        segments,
        distance,
    })
}

/// [`DistanceCheck`] over the segments that qualify.
fn distance_check(segments: &[SegmentReport]) -> Option<DistanceCheck> {
    let (mut n, mut measured, mut truth) = (0, 0.0, 0.0);
    for g in segments {
        if let Some(c) = g.compared_m() {
            n += 1;
            measured += g.measured_m;
            truth += c;
        }
    }
    (n > 0).then(|| DistanceCheck { segments: n, measured_m: measured, truth_m: truth, error_pct: 100.0 * (measured - truth) / truth })
}

fn azimuth_deg(de: f64, dn: f64) -> f64 {
    de.atan2(dn).to_degrees().rem_euclid(360.0)
}

/// Table 28's row for the segment from checkpoint `index − 1` to `index`.
fn segment(track: &Track, from: &Checkpoint, to: &Checkpoint, index: usize, truth_from: (f64, f64), truth_to: (f64, f64), est_to: (f64, f64)) -> SegmentReport {
    let in_seg = || track.points.iter().filter(|p| p.t > from.t && p.t <= to.t);
    let est_from = track.position_at(from.t).unwrap_or((f64::NAN, f64::NAN));
    let straight_m = (truth_to.0 - truth_from.0).hypot(truth_to.1 - truth_from.1);
    let measured_m: f64 = in_seg().filter_map(|p| p.step_length_m).sum();
    let measured_azimuth_deg = azimuth_deg(est_to.0 - est_from.0, est_to.1 - est_from.1);
    let truth_azimuth_deg = azimuth_deg(truth_to.0 - truth_from.0, truth_to.1 - truth_from.1);
    let end_error_m = (est_to.0 - truth_to.0).hypot(est_to.1 - truth_to.1);
    let truth_walked_m = to.walked_m.zip(from.walked_m).map(|(b, a)| (b - a).max(0.0));
    let chord = (est_to.0 - est_from.0).hypot(est_to.1 - est_from.1);
    let one_floor = match (from.floor, to.floor) {
        (Some(x), Some(y)) => x == y,
        _ => true,
    };
    let (straight, basis) = distance_basis(truth_walked_m, straight_m, measured_m, chord, one_floor);
    let length = truth_walked_m.filter(|w| *w > 0.0).unwrap_or(straight_m);
    let pct = |x: f64, of: f64| if of > 0.0 { 100.0 * x / of } else { f64::NAN };
    let mut seg = SegmentReport {
        from: index - 1,
        to: index,
        steps: in_seg().count(),
        measured_m,
        truth_walked_m,
        straight_m,
        truth_m: straight_m,
        walked_straight_ratio: match truth_walked_m {
            Some(w) => (straight_m > 0.0).then(|| w / straight_m),
            None => (chord > 0.0).then(|| measured_m / chord),
        },
        straight,
        distance_basis: basis,
        distance_error_pct: None,
        measured_azimuth_deg,
        truth_azimuth_deg,
        azimuth_error_deg: crate::orientation::quat::wrap_180(measured_azimuth_deg - truth_azimuth_deg),
        measured_height_change_m: track.up_at(to.t).zip(track.up_at(from.t)).map(|(b, a)| b - a),
        truth_height_change_m: to.up_m.zip(from.up_m).map(|(b, a)| b - a),
        end_error_m,
        end_error_pct: pct(end_error_m, length),
        floor_correct: to.floor.zip(track.floor_at(to.t)).map(|(a, b)| a == b),
    };
    seg.distance_error_pct = seg.compared_m().map(|c| pct(measured_m - c, c));
    seg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{System, TrackPoint};

    fn local(t: f64, e: f64, n: f64, floor: Option<i32>) -> Checkpoint {
        Checkpoint { t, pos: CheckpointPos::Local { east_m: e, north_m: n }, floor, label: None, up_m: None, walked_m: None }
    }

    fn track(points: &[(f64, f64, f64, i32)]) -> Track {
        Track {
            frame: Frame::LogLocal,
            points: points
                .iter()
                .enumerate()
                .map(|(i, &(t, e, n, f))| TrackPoint {
                    t,
                    east_m: e,
                    north_m: n,
                    up_m: None,
                    floor: Some(f),
                    heading_deg: 0.0,
                    step_length_m: (i > 0).then_some(1.0),
                })
                .collect(),
            ..Track::empty(System::B)
        }
    }

    #[test]
    fn hand_computed_errors_and_ipin_score() {
        // Track: (0,0) at t=0, (0,4) at t=4, (3,4) at t=7 (floor 1 from t=7).
        let tr = track(&[(0.0, 0.0, 0.0, 0), (4.0, 0.0, 4.0, 0), (7.0, 3.0, 4.0, 1)]);
        // Truth: start (0,0); at t=4 the walker was at (0,7) (error 3); at t=7 at (3,0),
        // floor 0 (error 4, one floor off).
        let cps = [local(0.0, 0.0, 0.0, Some(0)), local(4.0, 0.0, 7.0, Some(0)), local(7.0, 3.0, 0.0, Some(0))];
        let ev = evaluate(&tr, &cps).unwrap();
        assert_eq!(ev.checkpoints.len(), 2);
        assert!((ev.checkpoints[0].error_m - 3.0).abs() < 1e-12);
        assert!((ev.checkpoints[1].error_m - 4.0).abs() < 1e-12);
        assert_eq!(ev.checkpoints[1].floor_error, Some(1));
        assert!((ev.errors.mean - 3.5).abs() < 1e-12);
        assert!((ev.end_error_m - 4.0).abs() < 1e-12);
        assert_eq!(ev.steps, 2);
        assert!((ev.end_error_pct - 200.0).abs() < 1e-9); // 4 m over 2 m walked
        // Truth path: (0,0)→(0,7)→(3,0): 7 + sqrt(9+49).
        assert!((ev.checkpoint_path_m - (7.0 + 58f64.sqrt())).abs() < 1e-12);
        // IPIN: P75 of [3 + 0, 4 + 15] = 3 + 0.75·16 = 15.
        assert!((ev.ipin_score_m.unwrap() - 15.0).abs() < 1e-12);
        // Distance: both segments walked straight (one step each, chord = path), 1 m each
        // against truths of 7 m and √58 m, all on floor 0.
        let d = ev.distance.unwrap();
        assert_eq!(d.segments, 2);
        assert!((d.measured_m - 2.0).abs() < 1e-12 && (d.truth_m - (7.0 + 58f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn distance_check_leaves_out_turns_and_floor_changes() {
        // 0→1: east 4 m then north 4 m (chord 5.66 of 8 walked: a turn, left out);
        // 1→2: 3 m straight north, truth 3.3 m (scored: −9.09 %); 2→3: 2 m north but the
        // truth changes floor (left out).
        let tr = track(&[(0.0, 0.0, 0.0, 0), (1.0, 4.0, 0.0, 0), (2.0, 4.0, 4.0, 0), (3.0, 4.0, 7.0, 0), (4.0, 4.0, 9.0, 0)]);
        let mut tr = tr;
        for (p, l) in tr.points.iter_mut().zip([None, Some(4.0), Some(4.0), Some(3.0), Some(2.0)]) {
            p.step_length_m = l;
        }
        let cps = [local(0.0, 0.0, 0.0, Some(0)), local(2.0, 4.0, 4.0, Some(0)), local(3.0, 4.0, 7.3, Some(0)), local(4.0, 4.0, 9.0, Some(1))];
        let d = evaluate(&tr, &cps).unwrap().distance.unwrap();
        assert_eq!(d.segments, 1);
        assert!((d.measured_m - 3.0).abs() < 1e-12 && (d.truth_m - 3.3).abs() < 1e-9);
        assert!((d.error_pct - (-0.3 / 3.3 * 100.0)).abs() < 1e-9);
    }

    #[test]
    fn a_u_turn_is_scored_against_its_walked_truth_or_not_at_all() {
        // Out 4 m east, back 3 m west along the same line: the checkpoints are 1 m apart
        // (a staircase's foot and head), the track walked 7 m.
        let mut tr = track(&[(0.0, 0.0, 0.0, 0), (1.0, 4.0, 0.0, 0), (2.0, 1.0, 0.0, 0)]);
        for (p, l) in tr.points.iter_mut().zip([None, Some(4.0), Some(3.0)]) {
            p.step_length_m = l;
        }
        let mut cps = [local(0.0, 0.0, 0.0, Some(0)), local(2.0, 1.0, 0.0, Some(0))];
        // Only the straight line known: not straight (ratio 7), no percentage, no check.
        let ev = evaluate(&tr, &cps).unwrap();
        let g = &ev.segments[0];
        assert!(!g.straight && g.distance_basis.is_none() && g.distance_error_pct.is_none(), "{g:?}");
        assert!((g.straight_m - 1.0).abs() < 1e-12 && (g.walked_straight_ratio.unwrap() - 7.0).abs() < 1e-12);
        assert!(ev.distance.is_none());
        // The truth walked 7.5 m (checkpoints' walked_m 10 and 17.5): −6.67 % against it.
        cps[0].walked_m = Some(10.0);
        cps[1].walked_m = Some(17.5);
        let ev = evaluate(&tr, &cps).unwrap();
        let g = &ev.segments[0];
        assert_eq!((g.straight, g.distance_basis, g.truth_walked_m), (false, Some(DistanceBasis::Walked), Some(7.5)));
        assert!((g.distance_error_pct.unwrap() - (-0.5 / 7.5 * 100.0)).abs() < 1e-9);
        assert!((g.walked_straight_ratio.unwrap() - 7.5).abs() < 1e-12);
        // End error 0 m here; its % is of the walked length.
        assert!(g.end_error_pct.abs() < 1e-9);
        let d = ev.distance.unwrap();
        assert!((d.truth_m - 7.5).abs() < 1e-12 && d.segments == 1);
    }

    #[test]
    fn hand_computed_segments() {
        // Same track and truth as above, with heights: up 0 m, 0 m, 3 m on the track; the
        // truth's up_m 0, 0.5, 3.5.
        let mut tr = track(&[(0.0, 0.0, 0.0, 0), (4.0, 0.0, 4.0, 0), (7.0, 3.0, 4.0, 1)]);
        for (p, up) in tr.points.iter_mut().zip([0.0, 0.0, 3.0]) {
            p.up_m = Some(up);
        }
        let mut cps = [local(0.0, 0.0, 0.0, Some(0)), local(4.0, 0.0, 7.0, Some(0)), local(7.0, 3.0, 0.0, Some(0))];
        for (c, up) in cps.iter_mut().zip([0.0, 0.5, 3.5]) {
            c.up_m = Some(up);
        }
        let ev = evaluate(&tr, &cps).unwrap();
        let [a, b] = [&ev.segments[0], &ev.segments[1]];
        // Segment 0→1: one 1 m step, truth 7 m due north; the track moved 4 m north.
        assert_eq!((a.from, a.to, a.steps), (0, 1, 1));
        assert!((a.measured_m - 1.0).abs() < 1e-12 && (a.truth_m - 7.0).abs() < 1e-12);
        assert!((a.distance_error_pct.unwrap() - (-600.0 / 7.0)).abs() < 1e-9);
        assert_eq!((a.straight, a.distance_basis, a.truth_walked_m), (true, Some(DistanceBasis::Straight), None));
        assert!(a.measured_azimuth_deg.abs() < 1e-9 && a.truth_azimuth_deg.abs() < 1e-9);
        assert_eq!(a.measured_height_change_m, Some(0.0));
        assert_eq!(a.truth_height_change_m, Some(0.5));
        assert!((a.end_error_m - 3.0).abs() < 1e-12 && (a.end_error_pct - 300.0 / 7.0).abs() < 1e-9);
        assert_eq!(a.floor_correct, Some(true));
        // Segment 1→2: track (0,4)→(3,4) = due east (90°); truth (0,7)→(3,0): azimuth
        // atan2(3, −7) = 156.80°; error 90 − 156.80 = −66.80°.
        let truth_az = 3f64.atan2(-7.0).to_degrees();
        assert!((b.measured_azimuth_deg - 90.0).abs() < 1e-9);
        assert!((b.truth_azimuth_deg - truth_az).abs() < 1e-9);
        assert!((b.azimuth_error_deg - (90.0 - truth_az)).abs() < 1e-9);
        assert!((b.measured_height_change_m.unwrap() - 3.0).abs() < 1e-12);
        assert!((b.truth_height_change_m.unwrap() - 3.0).abs() < 1e-12);
        assert!((b.end_error_m - 4.0).abs() < 1e-12 && (b.end_error_pct - 400.0 / 58f64.sqrt()).abs() < 1e-9);
        assert_eq!(b.floor_correct, Some(false));
        // RMSE (ATE) over the checkpoints: sqrt((9 + 16) / 2).
        assert!((ev.errors.rmse - 12.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn step_count_over_the_truth_span() {
        // Truth every 0.5 s from 10 to 14.5 (10 steps); detections 0.1 s late, one missed,
        // plus two far outside the span (9.0 and 16.0) that are not counted.
        let truth: Vec<f64> = (0..10).map(|i| 10.0 + 0.5 * i as f64).collect();
        let mut det: Vec<f64> = truth.iter().map(|t| t + 0.1).filter(|t| (*t - 12.1).abs() > 1e-9).collect();
        det.extend([9.0, 16.0]);
        det.sort_by(f64::total_cmp);
        let c = step_count(&det, &truth).unwrap();
        assert_eq!((c.detected, c.truth, c.error), (9, 10, -1));
        assert!((c.error_pct + 10.0).abs() < 1e-12);
        assert!((c.from_t - 9.5).abs() < 1e-12 && (c.to_t - 15.0).abs() < 1e-12);
        assert_eq!(step_count(&det, &[]), None);
    }

    #[test]
    fn errors_for_unscorable_inputs() {
        let tr = track(&[(0.0, 0.0, 0.0, 0)]);
        assert_eq!(evaluate(&tr, &[local(0.0, 0.0, 0.0, None)]), Err(EvalError::TooFewCheckpoints(1)));
        let geo = Checkpoint { t: 1.0, pos: CheckpointPos::Geodetic { lat: 50.0, lon: 14.0 }, floor: None, label: None, up_m: None, walked_m: None };
        assert_eq!(evaluate(&tr, &[local(0.0, 0.0, 0.0, None), geo]), Err(EvalError::NoAnchor { index: 1 }));
    }
}
