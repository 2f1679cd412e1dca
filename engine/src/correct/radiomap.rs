//! WiFi radio maps: fingerprints (position, floor, RSSI per access point) per site, as JSON.
//!
//! Built from sessions with checkpoints (each scan placed where the checkpoint-corrected
//! track was at the scan's time) or from survey points. Positions are stored as WGS84 when
//! the building track has a geodetic anchor (so tracks of other sessions can place them),
//! else in the log's local metres (MSFT waypoint frame).

use super::checkpoints::{self, Anchor};
use super::frame::TrackFrame;
use super::wknn::{ErrorModel, Locator, WknnParams};
use crate::session::{CheckpointPos, Session, WifiScan};
use crate::track::Track;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How scans become RSSI vectors (shared by map building and lookup).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScanFilter {
    /// Readings older than this when logged (MSFT `lastseen`) are dropped, seconds.
    pub max_age_s: f64,
    /// Readings weaker than this are dropped, dBm: near the noise floor an AP comes and
    /// goes between scans and only adds to the signal distance. Default −85 (−75…−95 tried
    /// leave-one-out: −85 gave the best fused IPIN scores, MSFT about even).
    pub min_rssi_dbm: f64,
}

impl Default for ScanFilter {
    fn default() -> Self {
        ScanFilter { max_age_s: 5.0, min_rssi_dbm: -85.0 }
    }
}

/// RSSI per BSSID of one scan: stale and weak readings dropped, a BSSID listed twice keeps
/// its strongest reading.
pub fn scan_vector(scan: &WifiScan, f: &ScanFilter) -> BTreeMap<String, f64> {
    let mut v: BTreeMap<String, f64> = BTreeMap::new();
    for r in &scan.readings {
        if r.age_s.is_some_and(|a| a > f.max_age_s) || !r.rssi_dbm.is_finite() || r.rssi_dbm < f.min_rssi_dbm {
            continue;
        }
        let e = v.entry(r.bssid.clone()).or_insert(r.rssi_dbm);
        *e = e.max(r.rssi_dbm);
    }
    v
}

/// One reference point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fingerprint {
    pub pos: CheckpointPos,
    pub floor: Option<i32>,
    /// RSSI per BSSID, dBm.
    pub rssi: BTreeMap<String, f64>,
    /// Where it came from (log name, survey id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

/// A site's radio map (all floors; each fingerprint has its floor).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RadioMap {
    pub site: Option<String>,
    pub filter: ScanFilter,
    pub fingerprints: Vec<Fingerprint>,
    /// The map's measured fix errors, made on first use (not stored: it follows the
    /// fingerprints and the lookup parameters).
    #[serde(skip)]
    errors: ErrorCache,
}

/// The first [`ErrorModel`] made for a map, with the parameters and the fingerprint count it
/// was made with (`fingerprints` is public: a count that changed means a stale model).
#[derive(Debug, Clone, Default)]
struct ErrorCache(std::sync::OnceLock<(WknnParams, usize, Option<ErrorModel>)>);

impl PartialEq for ErrorCache {
    /// A cache says nothing about the map it caches for.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Why a map could not be built or read.
#[derive(Debug, thiserror::Error)]
pub enum RadioMapError {
    #[error("the session has {0} checkpoint(s); placing scans needs at least two")]
    TooFewCheckpoints(usize),
    #[error("checkpoint {0} cannot be placed in the track's frame")]
    Unplaceable(usize),
    #[error("radio map JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl RadioMap {
    pub fn new(site: Option<String>) -> Self {
        RadioMap { site, filter: ScanFilter::default(), fingerprints: Vec::new(), errors: ErrorCache::default() }
    }

    /// The map's cross-validated fix errors under `params` (see [`ErrorModel`]), measured
    /// in the map's own frame once and reused by every track it is placed in.
    pub fn error_model(&self, params: &WknnParams) -> Option<ErrorModel> {
        let fit = || {
            let frame = self.fingerprints.first().map_or_else(|| TrackFrame::around(&CheckpointPos::Local { east_m: 0.0, north_m: 0.0 }), |f| TrackFrame::around(&f.pos));
            Locator::without_model(self, &frame, *params).fit_errors()
        };
        let (p, n, m) = self.errors.0.get_or_init(|| (*params, self.fingerprints.len(), fit()));
        if p == params && *n == self.fingerprints.len() { m.clone() } else { fit() }
    }

    pub fn from_json(s: &str) -> Result<Self, RadioMapError> {
        Ok(serde_json::from_str(s)?)
    }

    pub fn to_json(&self) -> Result<String, RadioMapError> {
        Ok(serde_json::to_string(self)?)
    }

    /// The floors the map covers.
    pub fn floors(&self) -> Vec<i32> {
        let mut f: Vec<i32> = self.fingerprints.iter().filter_map(|p| p.floor).collect();
        f.sort_unstable();
        f.dedup();
        f
    }

    /// Add a surveyed point.
    pub fn add_survey_point(&mut self, pos: CheckpointPos, floor: Option<i32>, scan: &WifiScan, source: Option<String>) {
        let rssi = scan_vector(scan, &self.filter);
        if !rssi.is_empty() {
            self.errors = ErrorCache::default();
            self.fingerprints.push(Fingerprint { pos, floor, rssi, source });
        }
    }

    /// Add the scans of a session with checkpoints: `pdr` is its dead-reckoned track; each
    /// scan between the first and last checkpoint is placed on the checkpoint-corrected
    /// (error-distributed) track at its time, with the floor of the checkpoint before it.
    /// Returns how many fingerprints were added.
    pub fn add_session(&mut self, session: &Session, pdr: &Track, source: Option<String>) -> Result<usize, RadioMapError> {
        let cps = &session.checkpoints;
        if cps.len() < 2 {
            return Err(RadioMapError::TooFewCheckpoints(cps.len()));
        }
        let frame = TrackFrame::of(pdr);
        let anchors = cps
            .iter()
            .enumerate()
            .map(|(i, c)| frame.place(&c.pos).map(|(e, n)| Anchor { t: c.t, east_m: e, north_m: n }).ok_or(RadioMapError::Unplaceable(i)))
            .collect::<Result<Vec<_>, _>>()?;
        let pts = checkpoints::distribute(&pdr.points, &anchors);
        let corrected = Track { points: pts, ..pdr.clone() };
        let (t0, t1) = (cps[0].t, cps[cps.len() - 1].t);
        let before = self.fingerprints.len();
        for scan in session.wifi.iter().filter(|s| s.t >= t0 && s.t <= t1) {
            let Some((e, n)) = corrected.position_at(scan.t) else { continue };
            let i = cps.partition_point(|c| c.t <= scan.t).saturating_sub(1);
            let floor = cps[i].floor;
            self.add_survey_point(frame.export(e, n), floor, scan, source.clone());
        }
        Ok(self.fingerprints.len() - before)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::WifiReading;

    fn r(b: &str, rssi: f64, age: Option<f64>) -> WifiReading {
        WifiReading { bssid: b.into(), ssid: String::new(), rssi_dbm: rssi, frequency_mhz: None, age_s: age }
    }

    #[test]
    fn scan_vector_keeps_the_strongest_duplicate_and_drops_stale() {
        let scan = WifiScan { t: 0.0, readings: vec![r("a", -70.0, None), r("a", -60.0, None), r("b", -50.0, Some(30.0)), r("c", -90.0, None)] };
        let v = scan_vector(&scan, &ScanFilter::default());
        assert_eq!(v.len(), 1);
        assert_eq!(v["a"], -60.0);
    }

    #[test]
    fn json_round_trip() {
        let mut m = RadioMap::new(Some("site".into()));
        let scan = WifiScan { t: 0.0, readings: vec![r("a", -70.0, None)] };
        m.add_survey_point(CheckpointPos::Local { east_m: 1.0, north_m: 2.0 }, Some(3), &scan, None);
        let back = RadioMap::from_json(&m.to_json().unwrap()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.floors(), vec![3]);
    }
}
