//! Which steps a replay sends: the phone's own step-detector events when the log has them
//! (that is what a live Android client would forward), else the steps Krok's pipeline detects
//! from the accelerometer. Lengths come from the pipeline's step-length model either way.

use crate::batches::StepRec;
use krok_engine::System;
use krok_engine::pipeline::{self, Declination, Start, TrackOptions};
use krok_engine::session::Session;

/// Where the steps came from (for the log and the progress line).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepSource {
    AndroidEvents,
    Detected,
    None,
}

/// Steps of a session with their lengths where the pipeline could give them.
pub fn steps(session: &Session) -> (Vec<StepRec>, StepSource) {
    let has_events = !session.step_events.is_empty();
    // System A uses the Android events when present; B runs Krok's own detector. The start
    // position only places the track on the Earth, so any valid one will do, and declination
    // is turned off for the same reason: neither changes step times or lengths.
    let opts = TrackOptions {
        system: if has_events { System::A } else { System::B },
        start: Start::Geodetic { lat: 0.0, lon: 0.0 },
        declination: Declination::Off,
        ..TrackOptions::default()
    };
    let track = match pipeline::track(session, &opts) {
        Ok(out) => Some(out.track),
        Err(e) => {
            tracing::warn!("the pipeline could not run on this log ({e}); steps go out without lengths");
            None
        }
    };
    // (t, length) of every detected step; the first track point is the start, not a step.
    let detected: Vec<(f64, f64)> = track.map(|t| t.points.iter().filter_map(|p| p.step_length_m.map(|l| (p.t, l))).collect()).unwrap_or_default();
    if has_events {
        let recs = session.step_events.iter().map(|&t| StepRec { t, length_m: length_at(&detected, t) }).collect();
        (recs, StepSource::AndroidEvents)
    } else if detected.is_empty() {
        (Vec::new(), StepSource::None)
    } else {
        let recs = detected.into_iter().map(|(t, l)| StepRec { t, length_m: Some(l) }).collect();
        (recs, StepSource::Detected)
    }
}

/// The pipeline's length for the step at exactly `t` (it keeps the event times it was given);
/// `None` for events it dropped (before the IMU started).
fn length_at(detected: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = detected.partition_point(|(dt, _)| *dt < t - 1e-9);
    detected.get(i).filter(|(dt, _)| (dt - t).abs() <= 1e-9).map(|(_, l)| *l)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_lookup_matches_exact_times_only() {
        let d = [(1.0, 0.6), (2.0, 0.7), (3.0, 0.8)];
        assert_eq!(length_at(&d, 2.0), Some(0.7));
        assert_eq!(length_at(&d, 0.5), None);
        assert_eq!(length_at(&d, 2.5), None);
        assert_eq!(length_at(&[], 1.0), None);
    }

    #[test]
    fn a_session_without_motion_has_no_steps() {
        let (s, src) = steps(&Session::default());
        assert!(s.is_empty());
        assert_eq!(src, StepSource::None);
    }
}
