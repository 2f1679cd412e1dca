//! Placing external positions (WGS84 fixes, checkpoints, map points) in a track's frame.

use crate::geodesy::EnuFrame;
use crate::session::CheckpointPos;
use crate::track::{Frame, Track};

/// A track's metric frame, ready to convert into (built once: the ENU frame costs trig).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackFrame {
    enu: Option<EnuFrame>,
    height_m: f64,
    offset: (f64, f64),
    local: bool,
}

impl TrackFrame {
    pub fn of(track: &Track) -> Self {
        TrackFrame {
            enu: track.anchor.and_then(|a| a.frame().ok()),
            height_m: track.anchor.map_or(0.0, |a| a.height_m),
            offset: track.anchor_offset,
            local: track.frame == Frame::LogLocal,
        }
    }

    /// A frame for a set of positions of its own (a radio map's): the log's local metres if
    /// `pos` is local, else the ENU plane tangent at `pos`.
    pub fn around(pos: &CheckpointPos) -> Self {
        match *pos {
            CheckpointPos::Local { .. } => TrackFrame { enu: None, height_m: 0.0, offset: (0.0, 0.0), local: true },
            CheckpointPos::Geodetic { lat, lon } => TrackFrame { enu: EnuFrame::new(lat, lon, 0.0).ok(), height_m: 0.0, offset: (0.0, 0.0), local: false },
        }
    }

    /// Whether the track is in its log's own local metres (MSFT waypoint frame).
    pub fn is_local(&self) -> bool {
        self.local
    }

    /// Whether WGS84 positions can be placed (the track has a geodetic anchor).
    pub fn is_geodetic(&self) -> bool {
        self.enu.is_some()
    }

    /// WGS84 → track metres; `None` without an anchor.
    pub fn from_geodetic(&self, lat: f64, lon: f64) -> Option<(f64, f64)> {
        let f = self.enu.as_ref()?;
        let [e, n, _] = f.geodetic_to_enu(lat, lon, self.height_m);
        Some((e + self.offset.0, n + self.offset.1))
    }

    /// Track metres → WGS84; `None` without an anchor.
    pub fn to_geodetic(&self, east: f64, north: f64) -> Option<(f64, f64)> {
        let f = self.enu.as_ref()?;
        let (lat, lon, _) = f.enu_to_geodetic([east - self.offset.0, north - self.offset.1, 0.0]);
        Some((lat, lon))
    }

    /// A checkpoint-style position in track metres; `None` when the frames do not meet
    /// (local metres on a start-relative track, WGS84 without an anchor).
    pub fn place(&self, pos: &CheckpointPos) -> Option<(f64, f64)> {
        match *pos {
            CheckpointPos::Local { east_m, north_m } => self.local.then_some((east_m, north_m)),
            CheckpointPos::Geodetic { lat, lon } => self.from_geodetic(lat, lon),
        }
    }

    /// Track metres as the position kind a map can store and another track can place.
    pub fn export(&self, east: f64, north: f64) -> CheckpointPos {
        match self.to_geodetic(east, north) {
            Some((lat, lon)) if !self.local => CheckpointPos::Geodetic { lat, lon },
            _ => CheckpointPos::Local { east_m: east, north_m: north },
        }
    }
}
