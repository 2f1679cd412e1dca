//! WiFi radio maps: fingerprints (position, floor, RSSI per access point) per site, as JSON.
//!
//! Built from sessions with checkpoints (each scan placed where the checkpoint-corrected
//! track was at the scan's time), from survey points, or crowdsourced: from sessions
//! without checkpoints, each scan placed on the session's fused track where that track is
//! sure of itself ([`RadioMap::add_corrected`]). Positions are stored as WGS84 when the
//! building track has a geodetic anchor (so tracks of other sessions can place them), else
//! in the log's local metres (MSFT waypoint frame). Fingerprints carry their UTC time when
//! the log's clock has one, so an access point that places which heard it no longer hear
//! stops voting ([`RadioMap::retire_vanished_aps`]).

use super::Corrected;
use super::beacons::{BEACON_PREFIX, radio_scans};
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
    /// Bluetooth LE beacon sightings of this long before a scan join it as more readings
    /// ([`super::beacons`]), seconds; 0: beacons are not used. Default 3 (IPIN phones scan
    /// WiFi every 2–4 s; 2 and 5 s gave the same IPIN figures, docs/corrections.md).
    pub beacon_window_s: f64,
    /// Beacon readings weaker than this are dropped, dBm. Default −95, chosen leave one
    /// IPIN trial out of −100 / −95 / −90 / −85 (8 of the 13 folds).
    pub beacon_min_rssi_dbm: f64,
}

impl Default for ScanFilter {
    fn default() -> Self {
        ScanFilter { max_age_s: 5.0, min_rssi_dbm: -85.0, beacon_window_s: 3.0, beacon_min_rssi_dbm: -95.0 }
    }
}

/// RSSI per BSSID of one scan: stale and weak readings dropped, a BSSID listed twice keeps
/// its strongest reading.
pub fn scan_vector(scan: &WifiScan, f: &ScanFilter) -> BTreeMap<String, f64> {
    let mut v: BTreeMap<String, f64> = BTreeMap::new();
    for r in &scan.readings {
        let floor = if r.bssid.starts_with(BEACON_PREFIX) { f.beacon_min_rssi_dbm } else { f.min_rssi_dbm };
        if r.age_s.is_some_and(|a| a > f.max_age_s) || !r.rssi_dbm.is_finite() || r.rssi_dbm < floor {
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
    /// When the scan was taken, Unix seconds (UTC), where the log's clock maps to UTC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_unix: Option<f64>,
}

/// How a map is built from sessions (`krok radiomap build` and `POST
/// /v1/sites/{site}/radiomap/build` take the same options).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BuildOptions {
    /// Sessions with fewer than two checkpoints are placed on their fused track (GNSS, the
    /// map built so far, the floor plan) instead of being refused: the map grows from
    /// walks nobody surveyed.
    pub from_fused: bool,
    /// A fused track's scan is kept only where the track's position σ is at most this,
    /// metres.
    pub max_pos_sd_m: f64,
    /// An access point is retired (dropped from every fingerprint) when fingerprints taken
    /// this many days after it was last heard, near where it was heard, no longer hear it
    /// (it was switched off or moved). `None`: never.
    pub retire_after_days: Option<f64>,
    /// "Near", metres (same floor).
    pub retire_radius_m: f64,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions { from_fused: false, max_pos_sd_m: 2.0, retire_after_days: Some(30.0), retire_radius_m: 10.0 }
    }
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

/// The first [`ErrorModel`] made for a map, without and with beacons, with the parameters
/// and the fingerprint count it was made with (`fingerprints` is public: a count that
/// changed means a stale model).
#[derive(Debug, Clone, Default)]
struct ErrorCache([std::sync::OnceLock<(WknnParams, usize, Option<ErrorModel>)>; 2]);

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
    #[error("no fused track to place the scans on: {0}")]
    Fused(#[from] super::CorrectError),
}

/// How a session's scans were placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// On its checkpoint-corrected track.
    Checkpoints,
    /// On its fused track, where sure of itself ([`BuildOptions::from_fused`]).
    Fused,
}

impl RadioMap {
    pub fn new(site: Option<String>) -> Self {
        RadioMap { site, filter: ScanFilter::default(), fingerprints: Vec::new(), errors: ErrorCache::default() }
    }

    /// The map's cross-validated fix errors under `params` (see [`ErrorModel`]), measured
    /// in the map's own frame once and reused by every track it is placed in; `beacons`:
    /// for a phone that listens to beacons (the map's own beacon readings count), or one
    /// that does not (its fixes are WiFi's alone, and so are the model's).
    pub fn error_model(&self, params: &WknnParams, beacons: bool) -> Option<ErrorModel> {
        let fit = || {
            let frame = self
                .fingerprints
                .first()
                .map_or_else(|| TrackFrame::around(&CheckpointPos::Local { east_m: 0.0, north_m: 0.0 }), |f| TrackFrame::around(&f.pos));
            Locator::without_model(self, &frame, *params).fit_errors(beacons)
        };
        let (p, n, m) = self.errors.0[usize::from(beacons)].get_or_init(|| (*params, self.fingerprints.len(), fit()));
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
            self.fingerprints.push(Fingerprint { pos, floor, rssi, source, t_unix: None });
        }
    }

    fn add_scan(&mut self, pos: CheckpointPos, floor: Option<i32>, scan: &WifiScan, source: Option<String>, t_unix: Option<f64>) -> bool {
        let before = self.fingerprints.len();
        self.add_survey_point(pos, floor, scan, source);
        if let Some(f) = self.fingerprints.get_mut(before) {
            f.t_unix = t_unix;
        }
        self.fingerprints.len() > before
    }

    /// Add a session as `opts` say: with two or more checkpoints on its checkpoint-corrected
    /// track ([`Self::add_session`]), else (with `from_fused`) on its fused track, corrected
    /// with this map as it is so far and `plan` ([`Self::add_corrected`]). Returns the
    /// fingerprints added and how they were placed. A session already in the map (the same
    /// `source`) is replaced, not added twice.
    pub fn add_session_with(
        &mut self,
        session: &Session,
        pdr: &Track,
        plan: Option<&super::FloorPlan>,
        opts: &BuildOptions,
        source: Option<String>,
    ) -> Result<(usize, Placement), RadioMapError> {
        if session.checkpoints.len() >= 2 || !opts.from_fused {
            let mut one = RadioMap { filter: self.filter, ..RadioMap::new(None) };
            let n = one.add_session(session, pdr, source.clone())?;
            self.replace_source(source.as_deref(), one.fingerprints);
            return Ok((n, Placement::Checkpoints));
        }
        // Placed by the map without its own earlier fingerprints (a rebuilt session must not
        // place itself).
        let mine = |f: &Fingerprint| source.is_some() && f.source == source;
        let others = self.fingerprints.iter().any(mine).then(|| RadioMap {
            fingerprints: self.fingerprints.iter().filter(|f| !mine(f)).cloned().collect(),
            filter: self.filter,
            ..RadioMap::new(self.site.clone())
        });
        let map = others.as_ref().unwrap_or(self);
        let aids = super::Aids { radio_map: (!map.fingerprints.is_empty()).then_some(map), floor_plan: plan };
        let copts = super::CorrectOptions { strategy: super::Strategy::Fused, ..Default::default() };
        let c = super::correct_with(session, pdr, aids, &copts)?;
        let mut one = RadioMap { filter: self.filter, ..RadioMap::new(None) };
        let n = one.add_corrected(session, &c, opts.max_pos_sd_m, source.clone());
        self.replace_source(source.as_deref(), one.fingerprints);
        Ok((n, Placement::Fused))
    }

    /// Drop the fingerprints of `source` (when named) and add `new`.
    fn replace_source(&mut self, source: Option<&str>, new: Vec<Fingerprint>) {
        if let Some(src) = source {
            self.fingerprints.retain(|f| f.source.as_deref() != Some(src));
        }
        self.fingerprints.extend(new);
        self.errors = ErrorCache::default();
    }

    /// After a build: retire the APs that vanished (`opts.retire_after_days`); returns how
    /// many.
    pub fn finish_build(&mut self, opts: &BuildOptions) -> usize {
        opts.retire_after_days.map_or(0, |d| self.retire_vanished_aps(d, opts.retire_radius_m))
    }

    /// Crowdsourcing: add the scans of a session without checkpoints, each placed on
    /// `corrected` (the session's fused track, with its filter estimates) at its time,
    /// where the track's position σ is at most `max_pos_sd_m` and the track has a floor or
    /// the map none. Returns how many fingerprints were added.
    pub fn add_corrected(&mut self, session: &Session, corrected: &Corrected, max_pos_sd_m: f64, source: Option<String>) -> usize {
        let track = &corrected.track;
        let frame = TrackFrame::of(track);
        let (Some(first), Some(last)) = (track.points.first(), track.points.last()) else { return 0 };
        let mut added = 0;
        for scan in radio_scans(&session.wifi, &session.ble, &self.filter).iter().filter(|s| s.t >= first.t && s.t <= last.t) {
            let i = track.points.partition_point(|p| p.t <= scan.t).min(track.points.len() - 1);
            let sd = corrected.estimates.get(i).map_or(f64::INFINITY, |e| e.pos_sd_m);
            if sd > max_pos_sd_m {
                continue;
            }
            let Some((e, n)) = track.position_at(scan.t) else { continue };
            added += usize::from(self.add_scan(frame.export(e, n), track.floor_at(scan.t), scan, source.clone(), track.clock.unix(scan.t)));
        }
        added
    }

    /// Drop every access point that places where it was heard strongly no longer hear: at
    /// least two fingerprints within about `radius_m` (same floor) of one that heard it at
    /// 10 dB or more above the map's floor (`ScanFilter::min_rssi_dbm`, so its absence is
    /// not a weak AP missed by a scan), taken more than `after_days` after its last sighting,
    /// do not hear it. Only fingerprints with a time count. Fingerprints left with no reading
    /// are removed. Returns the APs retired.
    pub fn retire_vanished_aps(&mut self, after_days: f64, radius_m: f64) -> usize {
        let Some(origin) = self.fingerprints.first().map(|f| f.pos) else { return 0 };
        let frame = TrackFrame::around(&origin);
        let r = radius_m.max(0.1);
        let strong = self.filter.min_rssi_dbm + 10.0;
        type Cell = (Option<i32>, i64, i64);
        // Per floor and cell (`radius_m` wide, so "near" is the 3 × 3 cells around): the
        // fingerprints' times.
        let cell = |f: &Fingerprint| frame.place(&f.pos).map(|(e, n)| (f.floor, (e / r).floor() as i64, (n / r).floor() as i64));
        let mut times: BTreeMap<Cell, Vec<f64>> = BTreeMap::new();
        let mut heard: BTreeMap<&str, (f64, Vec<Cell>)> = BTreeMap::new();
        for f in &self.fingerprints {
            let (Some(t), Some(c)) = (f.t_unix, cell(f)) else { continue };
            times.entry(c).or_default().push(t);
            for (ap, &rssi) in &f.rssi {
                let h = heard.entry(ap.as_str()).or_insert((t, Vec::new()));
                h.0 = h.0.max(t);
                if rssi >= strong {
                    h.1.push(c);
                }
            }
        }
        let after_s = after_days * 86_400.0;
        let later_near = |&(fl, cx, cy): &Cell, since: f64| -> usize {
            (-1..=1)
                .flat_map(|dx| (-1..=1).map(move |dy| (fl, cx + dx, cy + dy)))
                .filter_map(|c| times.get(&c))
                .map(|v| v.iter().filter(|&&t| t > since).count())
                .sum()
        };
        let gone: Vec<String> = heard
            .iter()
            .filter(|(_, (last, cells))| {
                let mut cells = cells.clone();
                cells.sort_unstable();
                cells.dedup();
                cells.iter().any(|c| later_near(c, last + after_s) >= 2)
            })
            .map(|(ap, _)| ap.to_string())
            .collect();
        if !gone.is_empty() {
            for f in &mut self.fingerprints {
                for ap in &gone {
                    f.rssi.remove(ap);
                }
            }
            self.fingerprints.retain(|f| !f.rssi.is_empty());
            self.errors = ErrorCache::default();
        }
        gone.len()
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
        for scan in radio_scans(&session.wifi, &session.ble, &self.filter).iter().filter(|s| s.t >= t0 && s.t <= t1) {
            let Some((e, n)) = corrected.position_at(scan.t) else { continue };
            let i = cps.partition_point(|c| c.t <= scan.t).saturating_sub(1);
            let floor = cps[i].floor;
            self.add_scan(frame.export(e, n), floor, scan, source.clone(), pdr.clock.unix(scan.t));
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

    fn fp(e: f64, t_days: f64, aps: &[(&str, f64)]) -> Fingerprint {
        Fingerprint {
            pos: CheckpointPos::Local { east_m: e, north_m: 0.0 },
            floor: Some(0),
            rssi: aps.iter().map(|(a, v)| (a.to_string(), *v)).collect(),
            source: None,
            t_unix: Some(1.7e9 + t_days * 86_400.0),
        }
    }

    #[test]
    fn an_access_point_no_longer_heard_where_it_was_is_retired() {
        let mut m = RadioMap::new(None);
        // Day 0: "old" and "keep" heard at x = 0..4; day 40: the same places hear only "keep".
        for x in 0..5 {
            m.fingerprints.push(fp(x as f64, 0.0, &[("old", -60.0), ("keep", -65.0)]));
        }
        for x in 0..3 {
            m.fingerprints.push(fp(x as f64, 40.0, &[("keep", -64.0)]));
        }
        // Far away (100 m) "far" was heard on day 0 and nobody went back: it stays.
        m.fingerprints.push(fp(100.0, 0.0, &[("far", -60.0)]));
        // A weak AP (-80 dBm: near the -85 floor, a scan may miss it) is not retired.
        m.fingerprints.push(fp(1.0, 0.0, &[("weak", -80.0)]));
        let mut early = m.clone();
        assert_eq!(m.retire_vanished_aps(30.0, 10.0), 1);
        assert!(m.fingerprints.iter().all(|f| !f.rssi.contains_key("old")));
        assert!(m.fingerprints.iter().any(|f| f.rssi.contains_key("far")) && m.fingerprints.iter().any(|f| f.rssi.contains_key("weak")));
        assert_eq!(m.fingerprints.len(), 10, "no fingerprint was left empty");
        // Forty days is not more than 60: nothing retired.
        assert_eq!(early.retire_vanished_aps(60.0, 10.0), 0);
        // One later fingerprint is not enough evidence (a scan can miss an AP).
        let mut one = RadioMap::new(None);
        one.fingerprints = vec![fp(0.0, 0.0, &[("old", -60.0), ("keep", -60.0)]), fp(0.0, 40.0, &[("keep", -60.0)])];
        assert_eq!(one.retire_vanished_aps(30.0, 10.0), 0);
        // Times survive the JSON round trip.
        assert_eq!(RadioMap::from_json(&m.to_json().unwrap()).unwrap(), m);
    }
}
