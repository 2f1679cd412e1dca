//! Weighted k-nearest-neighbour WiFi positioning against a [`RadioMap`].
//!
//! Signal distance between a scan and a fingerprint: RMS RSSI difference over the access
//! points either heard, a missing one counting as `missing_rssi_dbm`, over at least
//! `min_shared` shared APs. The k nearest are averaged with weights 1/distance²; the
//! position uncertainty is their weighted spread (plus a floor), the floor their weighted vote.

use super::beacons::BEACON_PREFIX;
use super::frame::TrackFrame;
use super::gnss_gate::RejectReason;
use super::radiomap::{RadioMap, scan_vector};
use crate::session::WifiScan;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WknnParams {
    pub k: usize,
    /// RSSI given to an access point one side did not hear, dBm.
    pub missing_rssi_dbm: f64,
    /// Fingerprints sharing fewer APs with the scan are not candidates.
    pub min_shared: usize,
    /// Added (in quadrature) to the neighbours' spread, metres: reference points are
    /// themselves placed by a corrected track, and a scan where the map has no point
    /// lands on the nearest mapped area. Default 6 (leave-one-out on MSFT and IPIN: 2 m
    /// made wifi worse than PDR, 6–10 m about even; see docs/corrections.md).
    pub base_sd_m: f64,
    /// Remove the mean RSSI difference over the shared APs before comparing (phones differ
    /// by several dB in what they report for the same signal).
    pub offset_invariant: bool,
    /// How the k nearest fingerprints are chosen and weighed ([`Ranking`]). The RMS
    /// distance in dB still gates a fix (`max_distance_db`) and looks up its error model.
    pub ranking: Ranking,
    /// Scans whose best signal distance is worse than this give no fix, dB. Default 14
    /// (the MSFT leave-one-out fixes past it were mostly > 10 m off).
    pub max_distance_db: f64,
    /// Fixes whose expected error (the map's [`ErrorModel`] at their signal distance) is
    /// over this give no fix, metres RMS.
    pub max_error_m: f64,
    /// Learn the session's phone's RSSI offset against the map from its own scans (the
    /// median difference to the nearest fingerprints over shared APs) and remove it before
    /// comparing: the IPIN 2023 phones differ by 5–8 dB on the same route.
    pub learn_device_offset: bool,
    /// Take a fix's σ from the map's error model (its cross-validated RMS at the fix's
    /// signal distance) instead of the neighbours' spread and `base_sd_m`. Off by default:
    /// a map's own cross-validation (its fingerprints located with its other surveys) is
    /// too sure for a new walk, whose phone, pace and body differ; with the σ from the
    /// neighbours, IPIN walks on maps of their trial's other repetitions scored 2.26 m
    /// (mean) instead of 2.61 m. The model still refuses fixes over `max_error_m`.
    pub sd_from_model: bool,
}

impl Default for WknnParams {
    fn default() -> Self {
        WknnParams {
            k: 4,
            missing_rssi_dbm: -100.0,
            min_shared: 3,
            base_sd_m: 6.0,
            offset_invariant: false,
            ranking: Ranking::default(),
            max_distance_db: 14.0,
            max_error_m: 20.0,
            learn_device_offset: true,
            sd_from_model: false,
        }
    }
}

/// Which signal distance ranks a scan's neighbours (their weights are 1 / distance²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Ranking {
    /// RMS RSSI difference in dB over the APs either side heard.
    Rms,
    /// Sørensen (Bray–Curtis) distance over the "powed" readings ((RSSI − missing) /
    /// −missing)^beta, 0 for an AP not heard (Torres-Sospedra et al. 2015, "Comprehensive
    /// analysis of distance and similarity measures for Wi-Fi fingerprinting indoor
    /// positioning systems"). A strong AP, heard only near its spot, then weighs more than
    /// one at the noise floor, which dBm differences treat alike. Default, beta 2: chosen
    /// leave one IPIN trial out from RMS and beta 1, 2, e, 3.5 (docs/corrections.md).
    PowedSorensen { beta: f64 },
}

impl Default for Ranking {
    fn default() -> Self {
        Ranking::PowedSorensen { beta: 2.0 }
    }
}

/// A WiFi position estimate, and what the filter made of it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WifiFix {
    /// The scan's time, seconds on the session clock.
    pub t: f64,
    /// Position in the track's frame, metres east and north of its origin.
    pub east_m: f64,
    pub north_m: f64,
    /// The same in WGS84 degrees, where the track's frame is on Earth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon: Option<f64>,
    /// Standard deviation per axis the radio map claims for it, metres.
    pub sd_m: f64,
    /// The floor its neighbours vote for, where the map has floors.
    pub floor: Option<i32>,
    /// Share of the neighbours' weight voting for `floor`.
    pub floor_confidence: f64,
    /// RMS signal distance of the nearest fingerprint (by `WknnParams::ranking`), dB.
    pub best_distance_db: f64,
    /// Used by the filter.
    pub used: bool,
    /// Why it was not used: `innovation` (too far from the filter's prediction).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<RejectReason>,
    /// Used fixes: the standard deviation per axis the filter gave it, metres (the claim,
    /// or more where the source's fixes scattered more than they claimed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_sd_m: Option<f64>,
}

/// A map placed in one track's frame, ready for lookups.
pub struct Locator<'a> {
    map: &'a RadioMap,
    /// Fingerprint index → (east, north) in the track frame (`None`: not placeable).
    pos: Vec<Option<(f64, f64)>>,
    /// BSSID → its index among the map's BSSIDs, numbered in their sorted order (so a
    /// fingerprint's readings in index order are in BSSID order, as its map iterates them).
    ids: HashMap<&'a str, u32>,
    /// Per BSSID index: whether it is a beacon's.
    is_beacon: Vec<bool>,
    /// Per fingerprint: its readings as (BSSID index, dBm), in index order.
    fps: Vec<Vec<(u32, f64)>>,
    /// Per BSSID index: the fingerprints hearing it.
    heard_by: Vec<Vec<usize>>,
    /// Fingerprint index → the survey it came from (its `source`; each unnamed point is
    /// its own): cross-validation leaves a whole survey out.
    group: Vec<usize>,
    params: WknnParams,
    floors: Vec<i32>,
    errors: Option<ErrorModel>,
    /// What the session's phone reads above the map's, dB (subtracted from its scans).
    device_offset_db: f64,
    /// Fingerprint index → what its survey's phone reads above the map's average phone,
    /// dB (subtracted from its RSSI; see [`survey_offsets`]).
    fp_offset_db: Vec<f64>,
    /// Per fingerprint: whether its survey logged beacon sightings (some fingerprint of
    /// the survey hears one).
    survey_listened: Vec<bool>,
    /// Whether the session's phone logs beacon sightings ([`Locator::listens_to_beacons`]).
    session_beacons: bool,
}

/// A scan's readings as the map's BSSID indices ([`Locator::query`]).
struct Query {
    /// (BSSID index, dBm) of the APs the map knows, in index order.
    known: Vec<(u32, f64)>,
    /// How many APs the scan heard, known or not.
    len: usize,
}

/// `readings`' dBm of BSSID index `b`, walking `at` forward: the readings are in index order,
/// and so must the calls be.
fn reading_of(readings: &[(u32, f64)], at: &mut usize, b: u32) -> Option<f64> {
    while *at < readings.len() && readings[*at].0 < b {
        *at += 1;
    }
    readings.get(*at).filter(|x| x.0 == b).map(|x| x.1)
}

/// A scan's signal distance to one fingerprint ([`Locator::distance`]).
struct Distance {
    rms_db: f64,
    /// What ranks the neighbours ([`Ranking`]).
    rank: f64,
    /// APs both heard.
    shared: usize,
}

/// The k nearest fingerprints of one scan, combined.
struct Knn {
    east_m: f64,
    north_m: f64,
    /// Weighted spread of the neighbours, m² per axis.
    var: f64,
    floor: Option<i32>,
    floor_confidence: f64,
    /// RMS signal distance of the nearest fingerprint (by the ranking), dB.
    best_distance_db: f64,
    /// Index of the nearest fingerprint (by the ranking).
    nearest: usize,
}

/// How far the map's own fixes fall from where their fingerprints were taken, by signal
/// distance: each sampled fingerprint is located with its whole survey left out. A map's
/// fixes are only as good as its coverage, and no signal distance alone tells a scan
/// taken where the map has no point (its fix lands on the nearest mapped area, tens of
/// metres off) from one taken between two mapped points; measured on the map itself, the
/// uncertainty follows the coverage the map has.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorModel {
    /// (upper signal distance of the bin, dB; RMS 2-D error of its fixes, m), by distance;
    /// the errors never decrease with distance.
    pub bins: Vec<(f64, f64)>,
    pub samples: usize,
}

/// Fingerprints located to build the [`ErrorModel`] (a deterministic sample past this).
const MODEL_QUERIES: usize = 400;
/// Fixes per bin of the model, and the fewest fixes a model is made from.
const MODEL_BIN: usize = 15;
const MODEL_MIN: usize = 30;

impl ErrorModel {
    fn fit(mut v: Vec<(f64, f64)>) -> Option<Self> {
        if v.len() < MODEL_MIN {
            return None;
        }
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let nb = (v.len() / MODEL_BIN).max(1);
        let mut bins: Vec<(f64, f64)> = Vec::with_capacity(nb);
        let mut worst: f64 = 0.0;
        for b in 0..nb {
            let (lo, hi) = (b * v.len() / nb, (b + 1) * v.len() / nb);
            let chunk = &v[lo..hi];
            let rms = (chunk.iter().map(|x| x.1 * x.1).sum::<f64>() / chunk.len() as f64).sqrt();
            worst = worst.max(rms);
            bins.push((chunk[chunk.len() - 1].0, worst));
        }
        Some(ErrorModel { bins, samples: v.len() })
    }

    /// RMS 2-D error expected at a signal distance (the last bin's past the measured range).
    pub fn rms_m(&self, distance_db: f64) -> f64 {
        let i = self.bins.partition_point(|b| b.0 < distance_db).min(self.bins.len() - 1);
        self.bins[i].1
    }
}

impl<'a> Locator<'a> {
    /// Place `map` in `frame`; its error model comes from [`RadioMap::error_model`].
    pub fn new(map: &'a RadioMap, frame: &TrackFrame, params: WknnParams) -> Self {
        let mut loc = Self::without_model(map, frame, params);
        loc.errors = map.error_model(&params, false);
        loc
    }

    pub(super) fn without_model(map: &'a RadioMap, frame: &TrackFrame, params: WknnParams) -> Self {
        let pos: Vec<Option<(f64, f64)>> = map.fingerprints.iter().map(|f| frame.place(&f.pos)).collect();
        // Signal distances compare numbers, not strings: every BSSID gets an index once.
        let names: std::collections::BTreeSet<&str> = map.fingerprints.iter().flat_map(|f| f.rssi.keys().map(String::as_str)).collect();
        let is_beacon: Vec<bool> = names.iter().map(|b| b.starts_with(BEACON_PREFIX)).collect();
        let ids: HashMap<&str, u32> = names.into_iter().zip(0u32..).collect();
        let fps: Vec<Vec<(u32, f64)>> = map.fingerprints.iter().map(|f| f.rssi.iter().map(|(b, &r)| (ids[b.as_str()], r)).collect()).collect();
        let mut heard_by: Vec<Vec<usize>> = vec![Vec::new(); ids.len()];
        for (i, f) in fps.iter().enumerate() {
            for &(b, _) in f {
                heard_by[b as usize].push(i);
            }
        }
        let mut names: HashMap<&str, usize> = HashMap::new();
        let n = map.fingerprints.len();
        let group: Vec<usize> = map
            .fingerprints
            .iter()
            .enumerate()
            .map(|(i, f)| match f.source.as_deref() {
                Some(s) => {
                    let next = n + names.len();
                    *names.entry(s).or_insert(next)
                }
                None => i,
            })
            .collect();
        let fp_offset_db = if params.learn_device_offset { survey_offsets(map, &fps, &is_beacon, &pos, &group) } else { vec![0.0; n] };
        let listening: HashSet<usize> = fps.iter().zip(&group).filter(|(f, _)| f.iter().any(|&(b, _)| is_beacon[b as usize])).map(|(_, &g)| g).collect();
        let survey_listened = group.iter().map(|g| listening.contains(g)).collect();
        Locator {
            map,
            pos,
            ids,
            is_beacon,
            fps,
            heard_by,
            group,
            params,
            floors: map.floors(),
            errors: None,
            device_offset_db: 0.0,
            fp_offset_db,
            survey_listened,
            session_beacons: false,
        }
    }

    /// Say whether the session's phone logs beacon sightings (off until said). Beacons count
    /// in the signal distance only between a scan and a fingerprint whose phones both
    /// listened: a phone that did not says nothing of them, and its silence would push its
    /// fixes away from every beacon.
    pub fn listens_to_beacons(&mut self, yes: bool) {
        if yes != self.session_beacons && self.survey_listened.contains(&true) {
            self.errors = self.map.error_model(&self.params, yes);
        }
        self.session_beacons = yes;
    }

    /// How many fingerprints could be placed in the frame.
    pub fn placed(&self) -> usize {
        self.pos.iter().filter(|p| p.is_some()).count()
    }

    /// The map's cross-validated fix errors (`None`: too few fixes to measure).
    pub fn error_model(&self) -> Option<&ErrorModel> {
        self.errors.as_ref()
    }

    /// `beacons`: the queries' phones listen to beacons (each fingerprint's survey's own say).
    pub(super) fn fit_errors(&self, beacons: bool) -> Option<ErrorModel> {
        let placed: Vec<usize> = (0..self.map.fingerprints.len()).filter(|&i| self.pos[i].is_some()).collect();
        let stride = placed.len().div_ceil(MODEL_QUERIES).max(1);
        let mut v = Vec::new();
        for &i in placed.iter().step_by(stride) {
            let f = &self.map.fingerprints[i];
            let beacons = beacons && self.survey_listened[i];
            let (Some((e, n)), Some(knn)) = (self.pos[i], self.knn(&self.fps[i], f.rssi.len(), f.floor, Some(self.group[i]), beacons)) else { continue };
            v.push((knn.best_distance_db, (knn.east_m - e).hypot(knn.north_m - n)));
        }
        ErrorModel::fit(v)
    }

    /// A scan's RSSI vector with its BSSIDs as the map's indices; the APs the whole map never
    /// heard are left out (they say nothing about position), but count in `len`.
    fn query(&self, q: &BTreeMap<String, f64>) -> Query {
        Query { known: q.iter().filter_map(|(b, &r)| self.ids.get(b.as_str()).map(|&id| (id, r))).collect(), len: q.len() }
    }

    /// Whether BSSID index `b` counts in a comparison: a WiFi AP always, a beacon only with
    /// `beacons` (both phones listened to beacons).
    fn counts(&self, b: u32, beacons: bool) -> bool {
        beacons || !self.is_beacon[b as usize]
    }

    /// Signal distance between a scan and fingerprint `i`: the RMS difference in dB, the
    /// ranking distance of `params.ranking` (the RMS again for [`Ranking::Rms`]), and how
    /// many APs they share; beacons count only with `beacons` (both phones listened to
    /// them). Both lists are in index order, so each side finds the other's readings by
    /// walking along it.
    fn distance(&self, q: &[(u32, f64)], i: usize, beacons: bool) -> Distance {
        let fp = &self.fps[i];
        let miss = self.params.missing_rssi_dbm;
        let counts = |b: u32| self.counts(b, beacons);
        // The scan's phone and the fingerprint's both brought to the map's average phone.
        let dev = self.device_offset_db - self.fp_offset_db[i];
        let offset = if self.params.offset_invariant {
            let (mut s, mut c, mut at) = (0.0, 0usize, 0usize);
            for &(b, r) in q {
                if let Some(f) = reading_of(fp, &mut at, b).filter(|_| counts(b)) {
                    s += r - dev - f;
                    c += 1;
                }
            }
            if c > 0 { s / c as f64 } else { 0.0 }
        } else {
            0.0
        };
        // Sørensen over powed readings: Σ|p − p'| / Σ(p + p'), 0 for an AP not heard.
        let beta = match self.params.ranking {
            Ranking::PowedSorensen { beta } => Some(beta),
            Ranking::Rms => None,
        };
        let powed = |level: f64| beta.map_or(0.0, |b| ((level - miss).max(0.0) / -miss).powf(b));
        let (mut num, mut den) = (0.0, 0.0);
        let (mut sum, mut n, mut shared, mut at) = (0.0, 0usize, 0usize, 0usize);
        for &(b, r) in q.iter().filter(|x| counts(x.0)) {
            // The scan's reading brought to the map's average phone.
            let level = r - self.device_offset_db;
            let (d, p) = match reading_of(fp, &mut at, b) {
                Some(f) => {
                    shared += 1;
                    (r - dev - f - offset, powed(f - self.fp_offset_db[i] + offset))
                }
                // Heard by the scan only: the fingerprint's phone heard nothing to level.
                None => (level - miss, 0.0),
            };
            sum += d * d;
            n += 1;
            let pq = powed(level);
            num += (pq - p).abs();
            den += pq + p;
        }
        let mut at = 0usize;
        for &(b, f) in fp.iter().filter(|x| counts(x.0)) {
            if reading_of(q, &mut at, b).is_none() {
                let f = f - self.fp_offset_db[i];
                sum += (f - miss) * (f - miss);
                n += 1;
                let p = powed(f);
                num += p;
                den += p;
            }
        }
        let rms_db = if n > 0 { (sum / n as f64).sqrt() } else { f64::INFINITY };
        let rank = match beta {
            Some(_) if den > 0.0 => num / den,
            Some(_) => f64::INFINITY,
            None => rms_db,
        };
        Distance { rms_db, rank, shared }
    }

    /// The session phone's RSSI offset against the map, learned from its scans (`floor_of`:
    /// the barometer's floor at a time) and kept for [`Locator::locate`]: the median of
    /// scan − nearest fingerprint over their shared APs, twice (the second pass compares
    /// with the first's offset removed, so the nearest fingerprints are the right ones
    /// more often). `None`, and no offset, with fewer than [`OFFSET_MIN_SCANS`] located scans.
    pub fn learn_device_offset(&mut self, scans: &[&WifiScan], floor_of: impl Fn(f64) -> Option<i32>) -> Option<f64> {
        self.device_offset_db = 0.0;
        let mut found = None;
        for _ in 0..2 {
            let (mut diffs, mut located) = (Vec::new(), 0usize);
            for scan in scans {
                let q = scan_vector(scan, &self.map.filter);
                let qi = self.query(&q);
                let Some(k) = self.knn(&qi.known, qi.len, floor_of(scan.t), None, self.session_beacons) else { continue };
                located += 1;
                // The WiFi APs both heard (beacons' RSSI is not the WiFi radio's), walking
                // the two index-ordered lists side by side.
                let (fp, off, mut at) = (&self.fps[k.nearest], self.fp_offset_db[k.nearest], 0);
                for &(b, r) in qi.known.iter().filter(|(b, _)| self.counts(*b, false)) {
                    if let Some(f) = reading_of(fp, &mut at, b) {
                        diffs.push(r - (f - off));
                    }
                }
            }
            if located < OFFSET_MIN_SCANS || diffs.is_empty() {
                self.device_offset_db = 0.0;
                return None;
            }
            let mid = diffs.len() / 2;
            let m = *diffs.select_nth_unstable_by(mid, f64::total_cmp).1;
            self.device_offset_db = m;
            found = Some(m);
        }
        found
    }

    /// Position (and floor) of one scan; `None` when too few APs match. With a floor hint
    /// (the barometer's floor) that the map covers, only that floor's fingerprints count:
    /// APs are heard through floors, and a fix on the wrong floor is metres off as well.
    /// The uncertainty is the map's measured error at the fix's signal distance (see
    /// [`ErrorModel`]), or, for a map too small to measure, the neighbours' spread plus
    /// `base_sd_m`.
    pub fn locate(&self, scan: &WifiScan, floor_hint: Option<i32>) -> Option<WifiFix> {
        let q = scan_vector(scan, &self.map.filter);
        let qi = self.query(&q);
        let k = self.knn(&qi.known, qi.len, floor_hint, None, self.session_beacons)?;
        if k.best_distance_db > self.params.max_distance_db {
            return None;
        }
        let spread = (k.var + self.params.base_sd_m.powi(2)).sqrt();
        let sd_m = match &self.errors {
            Some(m) => {
                let rms = m.rms_m(k.best_distance_db);
                if rms > self.params.max_error_m {
                    return None;
                }
                // RMS 2-D error → per axis.
                if self.params.sd_from_model { (rms / std::f64::consts::SQRT_2).max(MIN_SD_M) } else { spread }
            }
            None => spread,
        };
        Some(WifiFix {
            t: scan.t,
            east_m: k.east_m,
            north_m: k.north_m,
            sd_m,
            floor: k.floor,
            floor_confidence: k.floor_confidence,
            best_distance_db: k.best_distance_db,
            lat: None,
            lon: None,
            used: false,
            reason: None,
            effective_sd_m: None,
        })
    }

    /// The k nearest fingerprints of a scan (`known`: its readings the map knows, as in
    /// [`Query`]; `len`: how many APs it heard), leaving out one survey group.
    /// `beacons`: whether the scan's phone listened to beacons.
    fn knn(&self, known: &[(u32, f64)], len: usize, floor_hint: Option<i32>, leave_out: Option<usize>, beacons: bool) -> Option<Knn> {
        let hint = floor_hint.filter(|f| self.floors.contains(f));
        if len < self.params.min_shared {
            return None;
        }
        // Every fingerprint that shares an AP, once (a mark per fingerprint: the lists are long,
        // a common AP is heard by most of a map, and sorting them cost more than the distances).
        let mut marked = vec![false; self.map.fingerprints.len()];
        let mut cand: Vec<usize> = Vec::new();
        // A beacon that does not count brings no fingerprint (one sharing nothing else
        // could not reach `min_shared`).
        let counted = known.iter().filter(|&&(b, _)| self.counts(b, beacons));
        for &i in counted.flat_map(|&(b, _)| &self.heard_by[b as usize]) {
            if !std::mem::replace(&mut marked[i], true) {
                cand.push(i);
            }
        }
        // (ranking distance, fingerprint, RMS dB).
        let mut scored: Vec<(f64, usize, f64)> = cand
            .into_iter()
            .filter(|&i| self.pos[i].is_some() && Some(self.group[i]) != leave_out)
            .filter(|&i| hint.is_none() || self.map.fingerprints[i].floor == hint)
            .filter_map(|i| {
                let d = self.distance(known, i, beacons && self.survey_listened[i]);
                (d.shared >= self.params.min_shared).then_some((d.rank, i, d.rms_db))
            })
            .collect();
        if scored.is_empty() {
            return None;
        }
        let k = self.params.k.max(1).min(scored.len());
        // Ties go to the earlier fingerprint, whatever order the candidates came in.
        let nearer = |a: &(f64, usize, f64), b: &(f64, usize, f64)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        scored.select_nth_unstable_by(k - 1, nearer);
        let mut nn = scored[..k].to_vec();
        nn.sort_by(nearer);
        // The floor keeps an exact match finite; Sørensen distances are fractions, dB ones not.
        let floor = if matches!(self.params.ranking, Ranking::Rms) { 1e-6 } else { 1e-12 };
        let w: Vec<f64> = nn.iter().map(|(d, _, _)| 1.0 / (d * d).max(floor)).collect();
        let wsum: f64 = w.iter().sum();
        let (mut e, mut n) = (0.0, 0.0);
        for ((_, i, _), wi) in nn.iter().zip(&w) {
            let (pe, pn) = self.pos[*i].unwrap_or_default();
            e += wi * pe / wsum;
            n += wi * pn / wsum;
        }
        let mut var = 0.0;
        let mut votes: BTreeMap<i32, f64> = BTreeMap::new();
        for ((_, i, _), wi) in nn.iter().zip(&w) {
            let (pe, pn) = self.pos[*i].unwrap_or_default();
            var += wi / wsum * ((pe - e).powi(2) + (pn - n).powi(2)) / 2.0;
            if let Some(f) = self.map.fingerprints[*i].floor {
                *votes.entry(f).or_default() += wi / wsum;
            }
        }
        let (floor, floor_confidence) = votes.into_iter().max_by(|a, b| a.1.total_cmp(&b.1)).map_or((None, 0.0), |(f, c)| (Some(f), c));
        Some(Knn { east_m: e, north_m: n, var, floor, floor_confidence, best_distance_db: nn[0].2, nearest: nn[0].1 })
    }
}

/// Fingerprints of two surveys this close (same floor) were taken at one spot, metres.
const COLOCATED_M: f64 = 2.0;
/// Shared-AP differences two surveys need before their offset is trusted.
const MIN_PAIR_DIFFS: usize = 30;

/// Per fingerprint, its survey's RSSI offset against the map's average survey, dB: for
/// every two surveys with fingerprints taken at one spot (same floor, within
/// [`COLOCATED_M`]), the median RSSI difference over their shared APs; the surveys'
/// offsets are the least-squares fit of those pairwise medians (weighted by how many
/// differences each has), mean zero. Surveys with no co-located partner get 0. `fps` are
/// the fingerprints' index-ordered readings and `is_beacon` marks the beacons' indices, as
/// the [`Locator`] keeps them.
fn survey_offsets(map: &RadioMap, fps: &[Vec<(u32, f64)>], is_beacon: &[bool], pos: &[Option<(f64, f64)>], group: &[usize]) -> Vec<f64> {
    let n = map.fingerprints.len();
    let mut order: Vec<usize> = (0..n).filter(|&i| pos[i].is_some()).collect();
    order.sort_by(|&a, &b| pos[a].map_or(0.0, |p| p.0).total_cmp(&pos[b].map_or(0.0, |p| p.0)));
    // (group a, group b) with a < b → differences a − b.
    let mut diffs: BTreeMap<(usize, usize), Vec<f64>> = BTreeMap::new();
    for (k, &i) in order.iter().enumerate() {
        let Some((ei, ni)) = pos[i] else { continue };
        for &j in &order[k + 1..] {
            let Some((ej, nj)) = pos[j] else { continue };
            if ej - ei > COLOCATED_M {
                break;
            }
            let (fi, fj) = (&map.fingerprints[i], &map.fingerprints[j]);
            if group[i] == group[j] || fi.floor != fj.floor || (ei - ej).hypot(ni - nj) > COLOCATED_M {
                continue;
            }
            let (a, b, fa, fb) = if group[i] < group[j] { (group[i], group[j], &fps[i], &fps[j]) } else { (group[j], group[i], &fps[j], &fps[i]) };
            let d = diffs.entry((a, b)).or_default();
            // The WiFi APs both heard (a phone's Bluetooth reads apart from its WiFi).
            let mut at = 0;
            for &(bssid, ra) in fa.iter().filter(|(b, _)| !is_beacon[*b as usize]) {
                if let Some(rb) = reading_of(fb, &mut at, bssid) {
                    d.push(ra - rb);
                }
            }
        }
    }
    let pairs: Vec<(usize, usize, f64, f64)> = diffs
        .into_iter()
        .filter(|(_, d)| d.len() >= MIN_PAIR_DIFFS)
        .map(|((a, b), mut d)| {
            let mid = d.len() / 2;
            let m = *d.select_nth_unstable_by(mid, f64::total_cmp).1;
            (a, b, m, d.len() as f64)
        })
        .collect();
    let mut off: BTreeMap<usize, f64> = pairs.iter().flat_map(|p| [(p.0, 0.0), (p.1, 0.0)]).collect();
    // Gauss–Seidel on o_a − o_b ≈ m_ab (the surveys' graph is small; it converges in a few).
    for _ in 0..50 {
        for g in off.keys().copied().collect::<Vec<_>>() {
            let (mut num, mut den) = (0.0, 0.0);
            for &(a, b, m, w) in &pairs {
                if a == g {
                    num += w * (m + off[&b]);
                    den += w;
                } else if b == g {
                    num += w * (off[&a] - m);
                    den += w;
                }
            }
            if den > 0.0 {
                off.insert(g, num / den);
            }
        }
    }
    // Mean zero over the fingerprints that have an offset (the map's average phone).
    let with: Vec<f64> = (0..n).filter_map(|i| off.get(&group[i]).copied()).collect();
    let mean = if with.is_empty() { 0.0 } else { with.iter().sum::<f64>() / with.len() as f64 };
    (0..n).map(|i| off.get(&group[i]).map_or(0.0, |o| o - mean)).collect()
}

/// Scans a session needs before its phone's offset is learned (fewer say little).
pub const OFFSET_MIN_SCANS: usize = 10;

/// No WiFi fix is taken as better than this per axis, metres.
const MIN_SD_M: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::{CheckpointPos, WifiReading};
    use crate::track::{Frame, System, Track};

    fn scan(rs: &[(&str, f64)]) -> WifiScan {
        WifiScan {
            t: 0.0,
            readings: rs
                .iter()
                .map(|(b, r)| WifiReading { bssid: b.to_string(), ssid: String::new(), rssi_dbm: *r, frequency_mhz: None, age_s: None })
                .collect(),
        }
    }

    #[test]
    fn phones_reading_apart_are_brought_to_one_level() {
        // Eight APs around a 30 m square; RSSI = −40 − 25·log10(d) + the phone's offset.
        let aps = [(0.0, 0.0), (30.0, 0.0), (0.0, 30.0), (30.0, 30.0), (15.0, -5.0), (-5.0, 15.0), (35.0, 15.0), (15.0, 35.0)];
        let rss = |x: f64, y: f64, dev: f64| -> Vec<(String, f64)> {
            aps.iter().enumerate().map(|(i, (ax, ay))| (format!("ap{i}"), dev - 40.0 - 25.0 * ((x - ax).hypot(y - ay).max(1.0)).log10())).collect()
        };
        let scan_of = |v: Vec<(String, f64)>, t: f64| WifiScan {
            t,
            readings: v.into_iter().map(|(b, r)| WifiReading { bssid: b, ssid: String::new(), rssi_dbm: r, frequency_mhz: None, age_s: None }).collect(),
        };
        // Two surveys of the floor, phone B reading 6 dB above phone A, a metre apart.
        let mut map = RadioMap::new(None);
        for i in 0..=6 {
            for j in 0..=6 {
                let (x, y) = (5.0 * i as f64, 5.0 * j as f64);
                map.add_survey_point(CheckpointPos::Local { east_m: x, north_m: y }, Some(0), &scan_of(rss(x, y, 0.0), 0.0), Some("a".into()));
                map.add_survey_point(CheckpointPos::Local { east_m: x + 1.0, north_m: y }, Some(0), &scan_of(rss(x + 1.0, y, 6.0), 0.0), Some("b".into()));
            }
        }
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let frame = TrackFrame::of(&tr);
        let loc = Locator::without_model(&map, &frame, WknnParams::default());
        // Survey offsets against their average: A −3 dB, B +3 dB.
        for (f, o) in map.fingerprints.iter().zip(&loc.fp_offset_db) {
            let want = if f.source.as_deref() == Some("a") { -3.0 } else { 3.0 };
            assert!((o - want).abs() < 0.3, "{:?}: {o}", f.source);
        }
        // A third phone reading 5 dB below A walks the floor: 8 dB below the map's average.
        let walk: Vec<(f64, f64)> = (0..30).map(|k| (2.0 + 0.9 * k as f64, 3.0 + 0.8 * k as f64)).collect();
        let scans: Vec<WifiScan> = walk.iter().enumerate().map(|(k, &(x, y))| scan_of(rss(x, y, -5.0), k as f64)).collect();
        let refs: Vec<&WifiScan> = scans.iter().collect();
        let mut learned = Locator::without_model(&map, &frame, WknnParams::default());
        let off = learned.learn_device_offset(&refs, |_| None).expect("30 scans");
        assert!((off + 8.0).abs() < 0.5, "learned {off} dB");
        let plain = Locator::without_model(&map, &frame, WknnParams { learn_device_offset: false, ..WknnParams::default() });
        let err = |l: &Locator<'_>| {
            let e: Vec<f64> = scans.iter().zip(&walk).filter_map(|(s, (x, y))| l.locate(s, None).map(|f| (f.east_m - x).hypot(f.north_m - y))).collect();
            e.iter().sum::<f64>() / e.len() as f64
        };
        let (with, without) = (err(&learned), err(&plain));
        // Measured 0.79 m against 0.99 m.
        assert!(with < 0.9 * without, "mean error {with:.2} m learned, {without:.2} m not");
        // Too few scans: nothing learned, no offset applied.
        let mut few = Locator::without_model(&map, &frame, WknnParams::default());
        assert_eq!(few.learn_device_offset(&refs[..OFFSET_MIN_SCANS - 1], |_| None), None);
        assert_eq!(few.device_offset_db, 0.0);
    }

    #[test]
    fn finds_the_nearest_fingerprint_on_a_log_distance_grid() {
        // Four APs at the corners of a 30 m square; RSSI = −40 − 25·log10(d).
        let aps = [("a", 0.0, 0.0), ("b", 30.0, 0.0), ("c", 0.0, 30.0), ("d", 30.0, 30.0)];
        let rss =
            |x: f64, y: f64| -> Vec<(&str, f64)> { aps.iter().map(|(b, ax, ay)| (*b, -40.0 - 25.0 * ((x - ax).hypot(y - ay).max(1.0)).log10())).collect() };
        let mut map = RadioMap::new(None);
        for i in 0..=6 {
            for j in 0..=6 {
                let (x, y) = (5.0 * i as f64, 5.0 * j as f64);
                map.add_survey_point(CheckpointPos::Local { east_m: x, north_m: y }, Some(if x < 15.0 { 0 } else { 1 }), &scan(&rss(x, y)), None);
            }
        }
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let loc = Locator::new(&map, &TrackFrame::of(&tr), WknnParams::default());
        assert_eq!(loc.placed(), 49);
        let f = loc.locate(&scan(&rss(12.0, 21.0)), None).unwrap();
        // On a floor hint, only that floor's points: the nearest floor-1 points are at x = 15.
        let f1 = loc.locate(&scan(&rss(12.0, 21.0)), Some(1)).unwrap();
        assert!(f1.east_m >= 15.0 && f1.floor == Some(1), "{f1:?}");
        assert!((f.east_m - 12.0).hypot(f.north_m - 21.0) < 3.0, "{f:?}");
        assert_eq!(f.floor, Some(0));
        // A duplicate BSSID (weaker copy) changes nothing.
        let mut s = rss(12.0, 21.0);
        s.push(("a", -99.0));
        assert_eq!(loc.locate(&scan(&s), None).unwrap().east_m, f.east_m);
        // Too few APs: no fix.
        assert!(loc.locate(&scan(&rss(12.0, 21.0)[..2]), None).is_none());
    }

    #[test]
    fn the_powed_sorensen_distance_by_hand() {
        // Scan {a −50, b −70}, fingerprint 0 {a −60, c −80}; missing −100, beta 2: powed
        // a 0.25 / 0.16, b 0.09 / 0, c 0 / 0.04, so (0.09 + 0.09 + 0.04) / (0.41 + 0.09 + 0.04);
        // RMS √((10² + 30² + 20²) / 3) dB. (Fingerprint 1 only makes the map know b.)
        let mut map = RadioMap::new(None);
        let at = |e: f64| CheckpointPos::Local { east_m: e, north_m: 0.0 };
        map.add_survey_point(at(0.0), None, &scan(&[("a", -60.0), ("c", -80.0)]), None);
        map.add_survey_point(at(50.0), None, &scan(&[("b", -75.0), ("d", -60.0)]), None);
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let p = WknnParams { learn_device_offset: false, ..WknnParams::default() };
        assert_eq!(p.ranking, Ranking::PowedSorensen { beta: 2.0 });
        let loc = Locator::without_model(&map, &TrackFrame::of(&tr), p);
        let q = loc.query(&scan_vector(&scan(&[("a", -50.0), ("b", -70.0)]), &map.filter));
        let d = loc.distance(&q.known, 0, false);
        assert!((d.rank - 0.22 / 0.54).abs() < 1e-12, "{}", d.rank);
        assert!((d.rms_db - (1400.0f64 / 3.0).sqrt()).abs() < 1e-12, "{}", d.rms_db);
        assert_eq!(d.shared, 1);
        let rms = Locator::without_model(&map, &TrackFrame::of(&tr), WknnParams { ranking: Ranking::Rms, ..p });
        let d = rms.distance(&q.known, 0, false);
        assert_eq!(d.rank, d.rms_db);
    }

    #[test]
    fn a_strong_ap_that_agrees_outweighs_weak_ones_under_the_powed_ranking() {
        // The scan: a strong AP and three at −80 dBm. X agrees on the strong one and is
        // 10 dB off on each weak one (RMS 8.7 dB); Y is 15 dB off on the strong one and
        // agrees on the weak ones (RMS 7.5 dB). Near a strong AP its reading changes
        // fastest with distance, so X is the likelier spot; dB differences rank Y first.
        let mut map = RadioMap::new(None);
        let at = |e: f64| CheckpointPos::Local { east_m: e, north_m: 0.0 };
        map.add_survey_point(at(0.0), None, &scan(&[("a", -40.0), ("b", -70.0), ("c", -70.0), ("d", -70.0)]), None);
        map.add_survey_point(at(20.0), None, &scan(&[("a", -55.0), ("b", -80.0), ("c", -80.0), ("d", -80.0)]), None);
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let p = WknnParams { k: 1, learn_device_offset: false, ..WknnParams::default() };
        let here = scan(&[("a", -40.0), ("b", -80.0), ("c", -80.0), ("d", -80.0)]);
        let powed = Locator::without_model(&map, &TrackFrame::of(&tr), p).locate(&here, None).unwrap();
        let rms = Locator::without_model(&map, &TrackFrame::of(&tr), WknnParams { ranking: Ranking::Rms, ..p }).locate(&here, None).unwrap();
        assert_eq!((powed.east_m, rms.east_m), (0.0, 20.0));
        // The gate and the error model still read the dB distance, of the one chosen.
        assert!((powed.best_distance_db - 75.0f64.sqrt()).abs() < 1e-9, "{powed:?}");
    }

    #[test]
    fn a_beacon_tells_apart_what_wifi_cannot_and_a_phone_that_does_not_listen_is_not_pushed_off() {
        // A corridor along x where the WiFi is the same everywhere (four far APs), with a
        // beacon at x = 0 (−60 dBm there, 3 dB weaker per metre). Two surveys (one spot
        // each 2 m, interleaved) listened to it.
        let wifi = [("a", -60.0), ("b", -65.0), ("c", -70.0), ("d", -75.0)];
        let beacon = |x: f64| -60.0 - 3.0 * x;
        let reading = |x: f64, listens: bool| -> Vec<(String, f64)> {
            let mut r: Vec<(String, f64)> = wifi.iter().map(|(b, v)| (b.to_string(), *v)).collect();
            if listens && beacon(x) >= -95.0 {
                r.push((format!("{BEACON_PREFIX}u:1:1"), beacon(x)));
            }
            r
        };
        let scan_at = |x: f64, listens: bool| WifiScan {
            t: 0.0,
            readings: reading(x, listens)
                .into_iter()
                .map(|(bssid, rssi_dbm)| WifiReading { bssid, ssid: String::new(), rssi_dbm, frequency_mhz: None, age_s: None })
                .collect(),
        };
        let mut map = RadioMap::new(None);
        for i in 0..=20 {
            let x = 2.0 * i as f64;
            map.add_survey_point(CheckpointPos::Local { east_m: x, north_m: 0.0 }, None, &scan_at(x, true), Some(if i % 2 == 0 { "s1" } else { "s2" }.into()));
        }
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let mut loc = Locator::new(&map, &TrackFrame::of(&tr), WknnParams::default());
        loc.listens_to_beacons(true);
        // Near the beacon the phone that listens is placed by it.
        let near = loc.locate(&scan_at(3.0, true), None).unwrap();
        assert!((near.east_m - 3.0).abs() < 1.5, "{near:?}");
        // Far from it, hearing nothing of it is news too: not near it.
        let far = loc.locate(&scan_at(30.0, true), None).unwrap();
        assert!(far.east_m > 12.0, "{far:?}");
        // A phone that logs no beacons at all: WiFi alone, as if the map had none (the
        // corridor's middle, not pushed away from the beacon's end).
        let mut deaf = Locator::new(&map, &TrackFrame::of(&tr), WknnParams::default());
        deaf.listens_to_beacons(false);
        let mut plain = RadioMap::new(None);
        for i in 0..=20 {
            let x = 2.0 * i as f64;
            plain.add_survey_point(
                CheckpointPos::Local { east_m: x, north_m: 0.0 },
                None,
                &scan_at(x, false),
                Some(if i % 2 == 0 { "s1" } else { "s2" }.into()),
            );
        }
        let without = Locator::new(&plain, &TrackFrame::of(&tr), WknnParams::default()).locate(&scan_at(3.0, false), None).unwrap();
        let got = deaf.locate(&scan_at(3.0, false), None).unwrap();
        assert_eq!((got.east_m, got.sd_m), (without.east_m, without.sd_m));
    }

    #[test]
    fn error_model_follows_the_coverage_of_the_map() {
        // Same log-distance world as above; two surveys of the 30 m square.
        let aps = [("a", 0.0, 0.0), ("b", 30.0, 0.0), ("c", 0.0, 30.0), ("d", 30.0, 30.0)];
        let rss =
            |x: f64, y: f64| -> Vec<(&str, f64)> { aps.iter().map(|(b, ax, ay)| (*b, -40.0 - 25.0 * ((x - ax).hypot(y - ay).max(1.0)).log10())).collect() };
        let tr = Track { frame: Frame::LogLocal, ..Track::empty(System::B) };
        let build = |survey_of: &dyn Fn(usize, usize) -> &'static str| {
            let mut map = RadioMap::new(None);
            for i in 0..=12 {
                for j in 0..=12 {
                    let (x, y) = (2.5 * i as f64, 2.5 * j as f64);
                    map.add_survey_point(CheckpointPos::Local { east_m: x, north_m: y }, None, &scan(&rss(x, y)), Some(survey_of(i, j).into()));
                }
            }
            map
        };
        // Interleaved surveys: each one covers the whole square, so leaving one out still
        // finds neighbours a few metres away.
        let both = build(&|i, j| if (i + j) % 2 == 0 { "s1" } else { "s2" });
        let model_sd = WknnParams { sd_from_model: true, ..WknnParams::default() };
        let loc = Locator::new(&both, &TrackFrame::of(&tr), model_sd);
        let m = loc.error_model().expect("169 points give a model");
        assert!(m.bins.iter().all(|b| b.1 < 5.0), "{m:?}");
        let f = loc.locate(&scan(&rss(12.0, 21.0)), None).unwrap();
        assert!(f.sd_m < 4.0 && (f.east_m - 12.0).hypot(f.north_m - 21.0) < 3.0, "{f:?}");
        // By default the σ is the neighbours' spread and the 6 m base, the model only gates.
        let f = Locator::new(&both, &TrackFrame::of(&tr), WknnParams::default()).locate(&scan(&rss(12.0, 21.0)), None).unwrap();
        assert!(f.sd_m >= 6.0, "{f:?}");
        // Each survey covers one half: left out, its far side's scans land on the other
        // half, 10+ m away, at a large signal distance. A scan from outside the map (40 m
        // east of it) is as far in signal from every point: refused by the model alone.
        let halves = build(&|i, _| if i < 6 { "west" } else { "east" });
        // (A 10 m limit for this 30 m world; the signal-distance cut is off.)
        let p = WknnParams { max_distance_db: f64::INFINITY, max_error_m: 10.0, ..model_sd };
        let loc = Locator::new(&halves, &TrackFrame::of(&tr), p);
        let m = loc.error_model().unwrap();
        assert!(m.bins.iter().any(|b| b.1 > 10.0), "{m:?}");
        assert!(loc.locate(&scan(&rss(12.0, 21.0)), None).is_some_and(|f| f.sd_m < 4.0));
        let outside = scan(&rss(70.0, 15.0));
        assert!(loc.locate(&outside, None).is_none(), "{:?} {m:?}", {
            let q = loc.query(&scan_vector(&outside, &halves.filter));
            loc.knn(&q.known, q.len, None, None, false).map(|k| k.best_distance_db)
        });
        // The bins never get better with signal distance.
        assert!(m.bins.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
    }
}
