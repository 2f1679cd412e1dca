//! A dead-reckoned track: one point for the start and one per step.

use crate::altitude::StartAltitude;
use crate::clock::Clock;
use crate::correct::CorrectionNote;
use crate::geodesy::Geodetic;
use serde::{Deserialize, Serialize};

/// Which of the thesis's two systems produced the track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum System {
    /// Compass + gyro complementary filter; Android step detector when the log has it.
    A,
    /// Madgwick-style MARG attitude, Krok's own step detector.
    #[default]
    B,
}

impl std::str::FromStr for System {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "a" => Ok(System::A),
            "b" => Ok(System::B),
            _ => Err(format!("unknown system `{s}` (expected a or b)")),
        }
    }
}

impl std::fmt::Display for System {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            System::A => "a",
            System::B => "b",
        })
    }
}

/// One point of a track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    /// Seconds on the log's own clock.
    pub t: f64,
    /// Metres in the track's frame (see [`Track::frame`]).
    pub east_m: f64,
    pub north_m: f64,
    /// Height relative to the start (barometer); `None` without a barometer.
    pub up_m: Option<f64>,
    pub floor: Option<i32>,
    /// Walking direction, degrees clockwise from true north (magnetic north when the
    /// declination is unknown), 0–360.
    pub heading_deg: f64,
    /// Length of the step that ended here; `None` for the start point.
    pub step_length_m: Option<f64>,
}

/// The metric frame a track's east/north are in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Frame {
    /// The log's own local frame (MSFT waypoint metres).
    LogLocal,
    /// East/north metres relative to the start point.
    StartRelative,
}

/// A track and how to place it on the Earth (deserializable so the server can store it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub system: System,
    pub frame: Frame,
    /// The WGS84 point whose local ENU frame `east_m/north_m` are in (ellipsoid tangent plane),
    /// shifted by `anchor_offset` (the frame coordinates of the anchor). `None`: no geodetic
    /// position is known, so `lat/lon` are unknown.
    pub anchor: Option<Geodetic>,
    /// Frame coordinates (east, north) of `anchor`.
    pub anchor_offset: (f64, f64),
    /// Declination applied to the headings (degrees, east positive); `None`: magnetic headings.
    pub declination_deg: Option<f64>,
    pub points: Vec<TrackPoint>,
    /// How `TrackPoint::t` maps to UTC (exports write times only when it does).
    pub clock: Clock,
    /// Altitude of the start point when known: GPX `<ele>` is it plus the barometric change.
    pub start_altitude: Option<StartAltitude>,
    /// A corrected track's strategy and fix verdicts (the report lists them for JSON).
    #[serde(skip)]
    pub correction: Option<CorrectionNote>,
}

impl Track {
    /// A track of `system` with no points (a log whose steps were counted but not walked).
    pub fn empty(system: System) -> Track {
        Track {
            system,
            frame: Frame::StartRelative,
            anchor: None,
            anchor_offset: (0.0, 0.0),
            declination_deg: None,
            points: Vec::new(),
            clock: Clock::Relative,
            start_altitude: None,
            correction: None,
        }
    }

    /// Unix seconds (UTC) of a point, when the log's clock maps to UTC.
    pub fn unix_time(&self, p: &TrackPoint) -> Option<f64> {
        self.clock.unix(p.t)
    }

    /// Altitude of a point, metres: the start altitude plus the barometer's change since the
    /// start. `None` unless both are known (relative height alone is not an elevation).
    pub fn elevation(&self, p: &TrackPoint) -> Option<f64> {
        let start = self.start_altitude?;
        let up0 = self.points.first()?.up_m?;
        Some(start.m + p.up_m? - up0)
    }

    /// Number of steps (every point but the start).
    pub fn steps(&self) -> usize {
        self.points.len().saturating_sub(1)
    }

    /// Sum of step lengths, metres.
    pub fn distance_m(&self) -> f64 {
        self.points.iter().filter_map(|p| p.step_length_m).sum()
    }

    /// WGS84 latitude/longitude of a point, when the track has an anchor.
    pub fn lat_lon(&self, p: &TrackPoint) -> Option<(f64, f64)> {
        let f = self.anchor?.frame().ok()?;
        let (lat, lon, _) = f.enu_to_geodetic([p.east_m - self.anchor_offset.0, p.north_m - self.anchor_offset.1, 0.0]);
        Some((lat, lon))
    }

    /// Position at time `t`, linear between points; clamped to the ends.
    pub fn position_at(&self, t: f64) -> Option<(f64, f64)> {
        let pts = &self.points;
        let first = pts.first()?;
        let last = pts.last()?;
        if t <= first.t {
            return Some((first.east_m, first.north_m));
        }
        if t >= last.t {
            return Some((last.east_m, last.north_m));
        }
        let i = pts.partition_point(|p| p.t <= t);
        let (a, b) = (&pts[i - 1], &pts[i]);
        let w = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 1.0 };
        Some((a.east_m + w * (b.east_m - a.east_m), a.north_m + w * (b.north_m - a.north_m)))
    }

    /// Height at time `t`, linear between points that have one; `None` without a barometer.
    pub fn up_at(&self, t: f64) -> Option<f64> {
        let pts = &self.points;
        let i = pts.partition_point(|p| p.t <= t);
        let before = pts[..i].iter().rev().find_map(|p| p.up_m.map(|u| (p.t, u)));
        let after = pts[i..].iter().find_map(|p| p.up_m.map(|u| (p.t, u)));
        match (before, after) {
            (Some((ta, a)), Some((tb, b))) if tb > ta => Some(a + (b - a) * (t - ta) / (tb - ta)),
            (Some((_, a)), _) => Some(a),
            (None, Some((_, b))) => Some(b),
            (None, None) => None,
        }
    }

    /// The floor at time `t` (of the last point at or before it).
    pub fn floor_at(&self, t: f64) -> Option<i32> {
        let i = self.points.partition_point(|p| p.t <= t);
        self.points.get(i.saturating_sub(1)).and_then(|p| p.floor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, e: f64, n: f64) -> TrackPoint {
        TrackPoint { t, east_m: e, north_m: n, up_m: None, floor: Some(t as i32), heading_deg: 0.0, step_length_m: Some(1.0) }
    }

    #[test]
    fn position_is_interpolated_and_clamped() {
        let tr = Track { points: vec![pt(0.0, 0.0, 0.0), pt(1.0, 2.0, 0.0), pt(3.0, 2.0, 4.0)], ..Track::empty(System::B) };
        assert_eq!(tr.position_at(-1.0), Some((0.0, 0.0)));
        assert_eq!(tr.position_at(0.5), Some((1.0, 0.0)));
        assert_eq!(tr.position_at(2.0), Some((2.0, 2.0)));
        assert_eq!(tr.position_at(9.0), Some((2.0, 4.0)));
        assert_eq!(tr.floor_at(2.5), Some(1));
        assert_eq!(tr.steps(), 2);
        assert_eq!(tr.lat_lon(&tr.points[0]), None);
    }
}
