//! Live batches: what a phone streams while walking (steps, azimuth, pressure, GNSS, WiFi,
//! checkpoints), and how a session's batches become one [`Session`].
//!
//! Pure and order-free: batches may arrive late, twice or out of order; the session is
//! rebuilt from all of them and [`Session::finish`] sorts and de-duplicates. Times are
//! snapped to whole nanoseconds exactly as the native CSV reader does, so a live session
//! and the same data uploaded as a native log give bit-identical tracks.

use crate::session::{Checkpoint, CheckpointPos, GnssFix, OrientationSample, ScalarSample, Session, WifiReading};
use serde::{Deserialize, Serialize};

/// One batch. Every array is optional; `seq` identifies the batch within its session.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Batch {
    pub seq: u64,
    /// Unix time (seconds, UTC) of `t = 0` when the batches' times are not Unix seconds (a
    /// clock from app start or boot): exports then carry UTC times. Every batch may repeat
    /// it; the first batch's (lowest seq) is used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_unix_offset_s: Option<f64>,
    #[serde(default)]
    pub steps: Vec<LiveStep>,
    #[serde(default)]
    pub azimuth: Vec<LiveAzimuth>,
    #[serde(default)]
    pub pressure: Vec<LivePressure>,
    #[serde(default)]
    pub gnss: Vec<LiveGnss>,
    #[serde(default)]
    pub wifi: Vec<LiveWifi>,
    #[serde(default)]
    pub checkpoints: Vec<LiveCheckpoint>,
}

/// An Android step-detector event. `length_m` is what the phone thought; the engine uses
/// the walker's step-length model instead, so it is kept but not used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LiveStep {
    /// Seconds on the session clock (Unix seconds recommended).
    pub t: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
}

/// The phone's compass azimuth (TYPE_ORIENTATION), degrees clockwise from magnetic north.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LiveAzimuth {
    pub t: f64,
    pub azimuth_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_deg: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LivePressure {
    pub t: f64,
    pub hpa: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LiveGnss {
    pub t: f64,
    pub lat: f64,
    pub lon: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bearing_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provider: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LiveWifi {
    pub t: f64,
    pub bssid: String,
    pub rssi_dbm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_mhz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ssid: Option<String>,
}

/// Ground truth: `lat`/`lon` (WGS84) or `east_m`/`north_m` (the session's local frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LiveCheckpoint {
    pub t: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub east_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub north_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<i32>,
    /// True height above the start, metres, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
}

/// A value of a batch that cannot be used, named by its JSON path (`steps[3].t`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct LiveError {
    pub field: String,
    pub reason: String,
}

/// Largest time accepted, seconds (year ~2286): beyond it nanoseconds overflow i64 soon.
const MAX_T_S: f64 = 9.0e9;

fn check_t(t: f64, field: impl FnOnce() -> String) -> Result<(), LiveError> {
    if t.is_finite() && (0.0..MAX_T_S).contains(&t) {
        Ok(())
    } else {
        Err(LiveError { field: field(), reason: format!("time {t} must be seconds between 0 and {MAX_T_S:e}") })
    }
}

fn check_range(v: f64, lo: f64, hi: f64, field: impl FnOnce() -> String) -> Result<(), LiveError> {
    if v.is_finite() && (lo..=hi).contains(&v) { Ok(()) } else { Err(LiveError { field: field(), reason: format!("{v} is outside {lo}..{hi}") }) }
}

fn check_opt(v: Option<f64>, lo: f64, hi: f64, field: impl FnOnce() -> String) -> Result<(), LiveError> {
    v.map_or(Ok(()), |v| check_range(v, lo, hi, field))
}

impl Batch {
    /// Reject values the engine cannot use, naming the first bad field.
    pub fn validate(&self) -> Result<(), LiveError> {
        if let Some(o) = self.clock_unix_offset_s {
            check_t(o, || "clock_unix_offset_s".into())?;
        }
        for (i, s) in self.steps.iter().enumerate() {
            check_t(s.t, || format!("steps[{i}].t"))?;
            check_opt(s.length_m, 0.0, 10.0, || format!("steps[{i}].length_m"))?;
        }
        for (i, a) in self.azimuth.iter().enumerate() {
            check_t(a.t, || format!("azimuth[{i}].t"))?;
            check_range(a.azimuth_deg, -360.0, 360.0, || format!("azimuth[{i}].azimuth_deg"))?;
            check_opt(a.pitch_deg, -180.0, 180.0, || format!("azimuth[{i}].pitch_deg"))?;
            check_opt(a.roll_deg, -180.0, 180.0, || format!("azimuth[{i}].roll_deg"))?;
        }
        for (i, p) in self.pressure.iter().enumerate() {
            check_t(p.t, || format!("pressure[{i}].t"))?;
            check_range(p.hpa, 1.0, 2000.0, || format!("pressure[{i}].hpa"))?;
        }
        for (i, g) in self.gnss.iter().enumerate() {
            check_t(g.t, || format!("gnss[{i}].t"))?;
            check_range(g.lat, -90.0, 90.0, || format!("gnss[{i}].lat"))?;
            check_range(g.lon, -180.0, 180.0, || format!("gnss[{i}].lon"))?;
            check_opt(g.accuracy_m, 0.0, 1e7, || format!("gnss[{i}].accuracy_m"))?;
            check_opt(g.altitude_m, -1e5, 1e5, || format!("gnss[{i}].altitude_m"))?;
            check_opt(g.speed_mps, 0.0, 1e4, || format!("gnss[{i}].speed_mps"))?;
            check_opt(g.bearing_deg, -360.0, 360.0, || format!("gnss[{i}].bearing_deg"))?;
        }
        for (i, w) in self.wifi.iter().enumerate() {
            check_t(w.t, || format!("wifi[{i}].t"))?;
            if w.bssid.trim().is_empty() {
                return Err(LiveError { field: format!("wifi[{i}].bssid"), reason: "must not be empty".into() });
            }
            check_range(w.rssi_dbm, -200.0, 50.0, || format!("wifi[{i}].rssi_dbm"))?;
            check_opt(w.frequency_mhz, 0.0, 1e6, || format!("wifi[{i}].frequency_mhz"))?;
        }
        for (i, c) in self.checkpoints.iter().enumerate() {
            check_t(c.t, || format!("checkpoints[{i}].t"))?;
            checkpoint_pos(c).map_err(|reason| LiveError { field: format!("checkpoints[{i}]"), reason })?;
            check_opt(c.up_m, -1e4, 1e4, || format!("checkpoints[{i}].up_m"))?;
        }
        Ok(())
    }

    /// Records in the batch (all streams).
    pub fn records(&self) -> usize {
        self.steps.len() + self.azimuth.len() + self.pressure.len() + self.gnss.len() + self.wifi.len() + self.checkpoints.len()
    }
}

fn checkpoint_pos(c: &LiveCheckpoint) -> Result<CheckpointPos, String> {
    match (c.lat, c.lon, c.east_m, c.north_m) {
        (Some(lat), Some(lon), None, None) => {
            if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
                return Err(format!("lat {lat} is outside -90..90"));
            }
            if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
                return Err(format!("lon {lon} is outside -180..180"));
            }
            Ok(CheckpointPos::Geodetic { lat, lon })
        }
        (None, None, Some(e), Some(n)) if e.is_finite() && n.is_finite() => Ok(CheckpointPos::Local { east_m: e, north_m: n }),
        _ => Err("give either lat and lon, or east_m and north_m (finite)".into()),
    }
}

/// Snap seconds to whole nanoseconds and back, as the native reader turns `timestamp_ns`
/// into seconds, so JSON seconds and CSV nanoseconds of one instant give the same `f64`.
/// (Whole and fractional seconds apart: `t * 1e9` near 1.7e18 would lose 256 ns.)
pub fn snap_t(t: f64) -> f64 {
    let secs = t.floor();
    let frac_ns = ((t - secs) * 1e9).round() as i64;
    let ns = secs as i64 * 1_000_000_000 + frac_ns;
    ns.div_euclid(1_000_000_000) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9
}

/// The session that all of `batches` make together (any order, duplicates allowed).
/// Batches are assumed valid ([`Batch::validate`]); an unusable checkpoint is skipped.
pub fn to_session(batches: &[Batch]) -> Session {
    let mut s = Session::default();
    let mut wifi_rows = Vec::new();
    for b in batches {
        s.step_events.extend(b.steps.iter().map(|x| snap_t(x.t)));
        s.orientation.extend(b.azimuth.iter().map(|a| {
            let t = snap_t(a.t);
            OrientationSample { t, sensor_t: t, azimuth_deg: crate::ingest::wrap360(a.azimuth_deg), pitch_deg: a.pitch_deg, roll_deg: a.roll_deg, quat: None }
        }));
        s.pressure.extend(b.pressure.iter().map(|p| {
            let t = snap_t(p.t);
            ScalarSample { t, sensor_t: t, value: p.hpa }
        }));
        s.gnss.extend(b.gnss.iter().map(|g| GnssFix {
            t: snap_t(g.t),
            fix_time_unix: None,
            provider: g.provider.clone().filter(|p| !p.is_empty()).unwrap_or_else(|| "gnss".into()),
            lat: g.lat,
            lon: g.lon,
            alt_m: g.altitude_m,
            accuracy_m: g.accuracy_m,
            speed_mps: g.speed_mps,
            bearing_deg: g.bearing_deg,
            satellites_in_view: None,
            satellites_used: None,
        }));
        wifi_rows.extend(b.wifi.iter().map(|w| {
            (
                snap_t(w.t),
                WifiReading {
                    bssid: w.bssid.trim().to_ascii_lowercase(),
                    ssid: w.ssid.clone().unwrap_or_default(),
                    rssi_dbm: w.rssi_dbm,
                    frequency_mhz: w.frequency_mhz,
                    age_s: None,
                },
            )
        }));
        s.checkpoints.extend(b.checkpoints.iter().filter_map(|c| {
            Some(Checkpoint { t: snap_t(c.t), pos: checkpoint_pos(c).ok()?, floor: c.floor, up_m: c.up_m, label: c.label.clone(), walked_m: None })
        }));
    }
    s.wifi = crate::ingest::group_wifi(wifi_rows);
    // Order-free like the rest: the offset of the lowest seq that gives one.
    if let Some(o) = batches.iter().filter(|b| b.clock_unix_offset_s.is_some()).min_by_key(|b| b.seq).and_then(|b| b.clock_unix_offset_s) {
        s.meta.clock_unix_offset_s = Some(o);
        s.meta.clock_source = Some(crate::clock::ClockSource::Client);
    }
    s.finish();
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(seq: u64, steps: &[f64]) -> Batch {
        Batch {
            seq,
            steps: steps.iter().map(|&t| LiveStep { t, length_m: None }).collect(),
            azimuth: steps.iter().map(|&t| LiveAzimuth { t, azimuth_deg: -10.0, pitch_deg: None, roll_deg: None }).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn order_and_replays_do_not_matter() {
        let a = to_session(&[batch(1, &[1.0, 1.5]), batch(2, &[2.0, 2.5])]);
        let b = to_session(&[batch(2, &[2.0, 2.5]), batch(1, &[1.0, 1.5]), batch(2, &[2.0, 2.5])]);
        assert_eq!(a.step_events, vec![1.0, 1.5, 2.0, 2.5]);
        assert_eq!(a.step_events, b.step_events);
        assert_eq!(a.orientation, b.orientation);
        assert_eq!(a.orientation[0].azimuth_deg, 350.0);
    }

    #[test]
    fn a_client_clock_offset_maps_relative_times_to_utc() {
        let mut late = batch(2, &[2.0]);
        late.clock_unix_offset_s = Some(1_686_729_000.0);
        let mut first = batch(1, &[1.0]);
        first.clock_unix_offset_s = Some(1_686_729_677.0);
        let s = to_session(&[late.clone(), first]);
        assert_eq!(s.meta.clock_unix_offset_s, Some(1_686_729_677.0));
        assert_eq!(s.meta.clock_source, Some(crate::clock::ClockSource::Client));
        assert_eq!(crate::clock::Clock::of_session(&s, 1.0).unix(1.0), Some(1_686_729_678.0));
        late.clock_unix_offset_s = Some(f64::NAN);
        assert_eq!(late.validate().unwrap_err().field, "clock_unix_offset_s");
    }

    #[test]
    fn snapping_matches_the_native_reader() {
        let ns: i64 = 1_700_000_000_123_456_789;
        let native = ns.div_euclid(1_000_000_000) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9;
        assert_eq!(snap_t(native), native);
        // Written to the nanosecond as a client would; the f64 holds less.
        #[allow(clippy::excessive_precision)]
        let written = 1_700_000_000.123_456_789;
        assert_eq!(snap_t(written), native);
        for ns in [1_700_000_000_000_000_000i64, 1_700_000_000_120_000_000, 1_574_559_495_263_000_000, 999_999_999, 5] {
            let native = ns.div_euclid(1_000_000_000) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9;
            assert_eq!(snap_t(native), native, "{ns}");
        }
    }

    #[test]
    fn validation_names_the_field() {
        let mut b = batch(1, &[1.0]);
        b.gnss.push(LiveGnss { t: 1.0, lat: 95.0, lon: 0.0, accuracy_m: None, altitude_m: None, speed_mps: None, bearing_deg: None, provider: None });
        assert_eq!(b.validate().unwrap_err().field, "gnss[0].lat");
        let mut b = batch(1, &[f64::NAN]);
        assert_eq!(b.validate().unwrap_err().field, "steps[0].t");
        b.steps.clear();
        b.azimuth.clear();
        b.checkpoints.push(LiveCheckpoint { t: 1.0, lat: Some(1.0), lon: None, east_m: None, north_m: None, floor: None, up_m: None, label: None });
        assert_eq!(b.validate().unwrap_err().field, "checkpoints[0]");
    }
}
