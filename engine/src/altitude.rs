//! The absolute altitude at a track's start, when something knows it: a start altitude
//! given with the session, else the first good GNSS fixes' altitude. GPX `<ele>` is this
//! plus the barometric change since the start; without it exports carry relative height only.

use crate::correct::{GnssGates, TrackFrame, gnss_gate};
use crate::session::Session;
use crate::track::Track;
use serde::{Deserialize, Serialize};

/// Seconds after the start whose good fixes give the start altitude.
const GNSS_WINDOW_S: f64 = 60.0;
/// At most this many fixes (the median of them: one fix's altitude errs by metres).
const GNSS_FIXES: usize = 15;

/// Where a start altitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeSource {
    /// Given with the session (`--start-alt`, `start_alt_m`).
    Given,
    /// The median altitude of the good GNSS fixes in the first minute, as the phone reports
    /// it (Android: height above the WGS84 ellipsoid), less the barometric change to each.
    GnssAltitude,
}

impl AltitudeSource {
    pub fn name(self) -> &'static str {
        match self {
            AltitudeSource::Given => "given",
            AltitudeSource::GnssAltitude => "gnss_altitude",
        }
    }
}

/// Altitude of a track's start point, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartAltitude {
    pub m: f64,
    pub source: AltitudeSource,
}

/// The start altitude of `track` (made from `session`): `given`, else from GNSS altitudes.
pub fn start_altitude(session: &Session, track: &Track, given: Option<f64>) -> Option<StartAltitude> {
    if let Some(m) = given.filter(|m| m.is_finite()) {
        return Some(StartAltitude { m, source: AltitudeSource::Given });
    }
    let (first, last) = (track.points.first()?, track.points.last()?);
    track.anchor?;
    // Only the first minute's fixes are gated (a gate looks back, never ahead: their
    // verdicts are those the whole log would give them).
    let window = &session.gnss[..session.gnss.partition_point(|f| f.t <= first.t + GNSS_WINDOW_S)];
    let verdicts = gnss_gate::static_gates(window, &TrackFrame::of(track), (first.t, last.t), &GnssGates::default());
    let up0 = first.up_m;
    let mut alts: Vec<f64> = window
        .iter()
        .zip(&verdicts)
        .filter(|(_, v)| v.used)
        .filter_map(|(f, _)| {
            let alt = f.alt_m.filter(|a| a.is_finite() && *a != 0.0)?;
            // Back to the start's level by the barometer's change since it.
            let climb = match (up0, track.up_at(f.t)) {
                (Some(a), Some(b)) => b - a,
                _ => 0.0,
            };
            Some(alt - climb)
        })
        .take(GNSS_FIXES)
        .collect();
    if alts.is_empty() {
        return None;
    }
    alts.sort_by(f64::total_cmp);
    Some(StartAltitude { m: alts[alts.len() / 2], source: AltitudeSource::GnssAltitude })
}
