//! Turning a parsed log into the batches a live phone would send, one per time window.
//!
//! Pure: no I/O, no clock. `replay` paces and sends what [`plan`] returns. The wire types here
//! are the `POST /v1/sessions/{id}/batches` body of the server contract, field for field.

use krok_engine::session::{CheckpointPos, Session};
use serde::{Deserialize, Serialize};

/// One step: when it ended and (if known) how long it was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepRec {
    pub t: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
}

/// One compass azimuth sample, degrees clockwise from magnetic north.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AzimuthRec {
    pub t: f64,
    pub azimuth_deg: f64,
}

/// One barometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PressureRec {
    pub t: f64,
    pub hpa: f64,
}

/// One GNSS / network fix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GnssRec {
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

/// One access point heard in a scan. RSSI and frequency go out as integers: the contract shows
/// integers, and an integer parses whether the server reads it as an integer or a float.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WifiRec {
    pub t: f64,
    pub bssid: String,
    pub rssi_dbm: i32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_mhz: Option<i32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ssid: Option<String>,
}

/// A ground-truth point: either `lat`/`lon` or `east_m`/`north_m` (the log's local frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointRec {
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
}

/// The body of `POST /v1/sessions/{id}/batches`. Empty arrays are left out (the contract makes
/// every array optional), which keeps idle batches small.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Batch {
    pub seq: u64,
    /// Unix time of `t = 0` when the times are not Unix seconds (see [`clock_offset`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_unix_offset_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub steps: Vec<StepRec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub azimuth: Vec<AzimuthRec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pressure: Vec<PressureRec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gnss: Vec<GnssRec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub wifi: Vec<WifiRec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub checkpoints: Vec<CheckpointRec>,
}

impl Batch {
    /// Records of every stream together.
    pub fn len(&self) -> usize {
        self.steps.len() + self.azimuth.len() + self.pressure.len() + self.gnss.len() + self.wifi.len() + self.checkpoints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A batch and the session-time window `[start, end)` it covers; `end` is when a live phone
/// would have sent it.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub batch: Batch,
    pub start: f64,
    pub end: f64,
}

/// Everything one replay sends, stream by stream, before it is cut into windows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Streams {
    pub steps: Vec<StepRec>,
    pub azimuth: Vec<AzimuthRec>,
    pub pressure: Vec<PressureRec>,
    pub gnss: Vec<GnssRec>,
    pub wifi: Vec<WifiRec>,
    pub checkpoints: Vec<CheckpointRec>,
}

/// Target rates: a live phone client throttles the high-rate sensors before sending.
pub const AZIMUTH_PERIOD_S: f64 = 0.1;
pub const PRESSURE_PERIOD_S: f64 = 1.0;

/// Keep a sample only once `period` has passed since the last kept one. The 5 % slack keeps
/// a sensor that runs a hair fast (e.g. 10.2 Hz) from losing every other sample.
pub fn decimate<T>(items: Vec<T>, period: f64, t: impl Fn(&T) -> f64) -> Vec<T> {
    let min_gap = period * 0.95;
    let mut last = f64::NEG_INFINITY;
    items
        .into_iter()
        .filter(|x| {
            let tx = t(x);
            if tx - last >= min_gap {
                last = tx;
                true
            } else {
                false
            }
        })
        .collect()
}

/// An optional value kept only when finite and within `lo..=hi`: an impossible accuracy or
/// speed is dropped alone, the fix itself is still worth sending.
fn within(x: Option<f64>, lo: f64, hi: f64) -> Option<f64> {
    x.filter(|v| v.is_finite() && (lo..=hi).contains(v))
}

/// Session times a server accepts: finite and not before the epoch of the log's clock.
fn good_t(t: f64) -> bool {
    t.is_finite() && t >= 0.0
}

fn lat_ok(lat: f64) -> bool {
    lat.is_finite() && (-90.0..=90.0).contains(&lat)
}

fn lon_ok(lon: f64) -> bool {
    lon.is_finite() && (-180.0..=180.0).contains(&lon)
}

impl Streams {
    /// The streams of a session (see [`Streams::from_session_counted`]).
    pub fn from_session(session: &Session, steps: Vec<StepRec>) -> Streams {
        Streams::from_session_counted(session, steps).0
    }

    /// The streams of a session and how many records were dropped as unusable. `steps` come
    /// from the caller (Android step events or the engine's detected steps, see
    /// `steps_source`). A record that no server could use (a NaN or negative time, a
    /// pressure outside 1–2000 hPa, a fix off the globe, a scan entry without a BSSID) is
    /// dropped here: sent, it would be refused, and a refused batch stops a replay for good.
    pub fn from_session_counted(session: &Session, steps: Vec<StepRec>) -> (Streams, usize) {
        let mut dropped = 0usize;
        let mut keep = |ok: bool| {
            if !ok {
                dropped += 1;
            }
            ok
        };
        let steps: Vec<StepRec> =
            steps.into_iter().filter(|s| keep(good_t(s.t))).map(|s| StepRec { t: s.t, length_m: within(s.length_m, 0.0, 10.0) }).collect();
        let azimuth: Vec<AzimuthRec> = session
            .orientation
            .iter()
            .filter(|o| keep(good_t(o.t) && o.azimuth_deg.is_finite()))
            .map(|o| AzimuthRec { t: o.t, azimuth_deg: o.azimuth_deg.rem_euclid(360.0) })
            .collect();
        let pressure: Vec<PressureRec> = session
            .pressure
            .iter()
            .filter(|p| keep(good_t(p.t) && p.value.is_finite() && (1.0..=2000.0).contains(&p.value)))
            .map(|p| PressureRec { t: p.t, hpa: p.value })
            .collect();
        let gnss: Vec<GnssRec> = session
            .gnss
            .iter()
            .filter(|f| keep(good_t(f.t) && lat_ok(f.lat) && lon_ok(f.lon)))
            .map(|f| GnssRec {
                t: f.t,
                lat: f.lat,
                lon: f.lon,
                accuracy_m: within(f.accuracy_m, 0.0, 1e7),
                altitude_m: within(f.alt_m, -1e5, 1e5),
                speed_mps: within(f.speed_mps, 0.0, 1e4),
                bearing_deg: f.bearing_deg.filter(|b| b.is_finite()).map(|b| b.rem_euclid(360.0)),
                provider: (!f.provider.is_empty()).then(|| f.provider.clone()),
            })
            .collect();
        let mut wifi = Vec::new();
        for scan in &session.wifi {
            for r in &scan.readings {
                let ok = good_t(scan.t) && !r.bssid.trim().is_empty() && r.rssi_dbm.is_finite() && (-200.0..=50.0).contains(&r.rssi_dbm);
                if keep(ok) {
                    wifi.push(WifiRec {
                        t: scan.t,
                        bssid: r.bssid.clone(),
                        rssi_dbm: r.rssi_dbm.round() as i32,
                        frequency_mhz: within(r.frequency_mhz, 0.0, 1e6).map(|f| f.round() as i32),
                        ssid: (!r.ssid.is_empty()).then(|| r.ssid.clone()),
                    });
                }
            }
        }
        let mut checkpoints = Vec::new();
        for c in &session.checkpoints {
            let mut rec = CheckpointRec { t: c.t, lat: None, lon: None, east_m: None, north_m: None, floor: c.floor };
            let ok = good_t(c.t)
                && match c.pos {
                    CheckpointPos::Geodetic { lat, lon } => {
                        (rec.lat, rec.lon) = (Some(lat), Some(lon));
                        lat_ok(lat) && lon_ok(lon)
                    }
                    CheckpointPos::Local { east_m, north_m } => {
                        (rec.east_m, rec.north_m) = (Some(east_m), Some(north_m));
                        east_m.is_finite() && north_m.is_finite()
                    }
                };
            if keep(ok) {
                checkpoints.push(rec);
            }
        }
        (Streams { steps, azimuth, pressure, gnss, wifi, checkpoints }.decimated(), dropped)
    }

    /// Throttle azimuth to ~10 Hz and pressure to ~1 Hz (after sorting by time).
    pub fn decimated(mut self) -> Streams {
        self.sort();
        self.azimuth = decimate(self.azimuth, AZIMUTH_PERIOD_S, |a| a.t);
        self.pressure = decimate(self.pressure, PRESSURE_PERIOD_S, |p| p.t);
        self
    }

    fn sort(&mut self) {
        self.steps.sort_by(|a, b| a.t.total_cmp(&b.t));
        self.azimuth.sort_by(|a, b| a.t.total_cmp(&b.t));
        self.pressure.sort_by(|a, b| a.t.total_cmp(&b.t));
        self.gnss.sort_by(|a, b| a.t.total_cmp(&b.t));
        self.wifi.sort_by(|a, b| a.t.total_cmp(&b.t));
        self.checkpoints.sort_by(|a, b| a.t.total_cmp(&b.t));
    }

    /// Earliest and latest time of any record.
    pub fn span(&self) -> Option<(f64, f64)> {
        let ts = self
            .steps
            .iter()
            .map(|x| x.t)
            .chain(self.azimuth.iter().map(|x| x.t))
            .chain(self.pressure.iter().map(|x| x.t))
            .chain(self.gnss.iter().map(|x| x.t))
            .chain(self.wifi.iter().map(|x| x.t))
            .chain(self.checkpoints.iter().map(|x| x.t));
        ts.fold(None, |acc, t| match acc {
            None => Some((t, t)),
            Some((lo, hi)) => Some((f64::min(lo, t), f64::max(hi, t))),
        })
    }
}

/// The offset from the streams' clock to Unix time when that clock is not Unix time itself
/// and the log knows it (IPIN's GNSS UTC, HuMoLiRe's start time); `None` otherwise.
pub fn clock_offset(session: &Session, streams: &Streams) -> Option<f64> {
    let t0 = streams.span()?.0;
    match krok_engine::clock::Clock::of_session(session, t0) {
        krok_engine::clock::Clock::Offset { offset_s, .. } => Some(offset_s),
        _ => None,
    }
}

/// Why no plan could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("batch window must be a positive number of seconds, got {0}")]
    BadWindow(f64),
    #[error("the log has nothing to send (no steps, azimuth, pressure, GNSS, WiFi or checkpoints)")]
    Empty,
}

/// Cut the streams into windows `[t0 + k·w, t0 + (k+1)·w)` from the first record's time `t0`
/// and number the non-empty ones 1, 2, 3, … Windows with no records are skipped (a phone with
/// nothing new sends nothing), so `seq` stays dense: the server and the resume state can treat
/// "every seq up to N" as "everything up to window N".
pub fn plan(streams: &Streams, window_s: f64) -> Result<Vec<Planned>, PlanError> {
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(PlanError::BadWindow(window_s));
    }
    let mut s = streams.clone();
    s.sort();
    let (t0, _) = s.span().ok_or(PlanError::Empty)?;
    // The window index of each record; records are sorted, so each stream is consumed by
    // a cursor and every record lands in exactly one window.
    let idx = |t: f64| ((t - t0) / window_s).floor().max(0.0) as u64;
    let mut out: Vec<Planned> = Vec::new();
    let mut cur = Cursors::default();
    loop {
        let next = [
            s.steps.get(cur.steps).map(|x| x.t),
            s.azimuth.get(cur.azimuth).map(|x| x.t),
            s.pressure.get(cur.pressure).map(|x| x.t),
            s.gnss.get(cur.gnss).map(|x| x.t),
            s.wifi.get(cur.wifi).map(|x| x.t),
            s.checkpoints.get(cur.checkpoints).map(|x| x.t),
        ]
        .into_iter()
        .flatten()
        .fold(f64::INFINITY, f64::min);
        if !next.is_finite() {
            break;
        }
        let k = idx(next);
        let take = |v: usize, len: usize, t_of: &dyn Fn(usize) -> f64| {
            let mut e = v;
            while e < len && idx(t_of(e)) == k {
                e += 1;
            }
            e
        };
        let mut b = Batch { seq: out.len() as u64 + 1, ..Batch::default() };
        let e = take(cur.steps, s.steps.len(), &|i| s.steps[i].t);
        b.steps = s.steps[cur.steps..e].to_vec();
        cur.steps = e;
        let e = take(cur.azimuth, s.azimuth.len(), &|i| s.azimuth[i].t);
        b.azimuth = s.azimuth[cur.azimuth..e].to_vec();
        cur.azimuth = e;
        let e = take(cur.pressure, s.pressure.len(), &|i| s.pressure[i].t);
        b.pressure = s.pressure[cur.pressure..e].to_vec();
        cur.pressure = e;
        let e = take(cur.gnss, s.gnss.len(), &|i| s.gnss[i].t);
        b.gnss = s.gnss[cur.gnss..e].to_vec();
        cur.gnss = e;
        let e = take(cur.wifi, s.wifi.len(), &|i| s.wifi[i].t);
        b.wifi = s.wifi[cur.wifi..e].to_vec();
        cur.wifi = e;
        let e = take(cur.checkpoints, s.checkpoints.len(), &|i| s.checkpoints[i].t);
        b.checkpoints = s.checkpoints[cur.checkpoints..e].to_vec();
        cur.checkpoints = e;
        let start = t0 + k as f64 * window_s;
        out.push(Planned { batch: b, start, end: start + window_s });
    }
    Ok(out)
}

#[derive(Default)]
struct Cursors {
    steps: usize,
    azimuth: usize,
    pressure: usize,
    gnss: usize,
    wifi: usize,
    checkpoints: usize,
}

#[cfg(test)]
#[path = "batches_tests.rs"]
mod tests;
