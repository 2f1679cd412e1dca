//! Scores that are not of a track: the raw GNSS fixes themselves at the checkpoints.

use super::frame::TrackFrame;
use crate::eval::IPIN_FLOOR_PENALTY_M;
use crate::session::Session;
use crate::track::Track;
use serde::Serialize;

/// The raw fixes scored like a track: at each checkpoint after the first, the fix nearest in
/// time (every fix, gated or not), its 2-D error; floors from `pdr` (fixes carry none).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RawFixScore {
    pub errors_m: Vec<f64>,
    /// Time from each checkpoint to its fix, seconds.
    pub gaps_s: Vec<f64>,
    pub ipin_score_m: Option<f64>,
}

pub fn raw_fix_score(session: &Session, pdr: &Track) -> Option<RawFixScore> {
    let frame = TrackFrame::of(pdr);
    let fixes: Vec<(f64, f64, f64)> = session.gnss.iter().filter_map(|f| frame.from_geodetic(f.lat, f.lon).map(|(e, n)| (f.t, e, n))).collect();
    if fixes.is_empty() {
        return None;
    }
    let (mut errors_m, mut gaps_s, mut ipin) = (Vec::new(), Vec::new(), Vec::new());
    for cp in session.checkpoints.iter().skip(1) {
        let (te, tn) = frame.place(&cp.pos)?;
        let f = fixes.iter().min_by(|a, b| (a.0 - cp.t).abs().total_cmp(&(b.0 - cp.t).abs()))?;
        let err = (f.1 - te).hypot(f.2 - tn);
        errors_m.push(err);
        gaps_s.push((f.0 - cp.t).abs());
        let fl = cp.floor.zip(pdr.floor_at(cp.t)).map_or(0, |(a, b)| (a - b).abs());
        ipin.push(err + IPIN_FLOOR_PENALTY_M * fl as f64);
    }
    Some(RawFixScore { errors_m, gaps_s, ipin_score_m: crate::stats::percentile(&ipin, 75.0) })
}
