//! Weighted k-nearest-neighbour WiFi positioning against a [`RadioMap`].
//!
//! Signal distance between a scan and a fingerprint: RMS RSSI difference over the access
//! points either heard, a missing one counting as `missing_rssi_dbm`, over at least
//! `min_shared` shared APs. The k nearest are averaged with weights 1/distance²; the
//! position uncertainty is their weighted spread (plus a floor), the floor their weighted vote.

use super::frame::TrackFrame;
use super::radiomap::{RadioMap, scan_vector};
use crate::session::WifiScan;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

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
    /// Scans whose best signal distance is worse than this give no fix, dB. Default 14
    /// (the MSFT leave-one-out fixes past it were mostly > 10 m off).
    pub max_distance_db: f64,
    /// Fixes whose expected error (the map's [`ErrorModel`] at their signal distance) is
    /// over this give no fix, metres RMS.
    pub max_error_m: f64,
}

impl Default for WknnParams {
    fn default() -> Self {
        WknnParams { k: 4, missing_rssi_dbm: -100.0, min_shared: 3, base_sd_m: 6.0, offset_invariant: false, max_distance_db: 14.0, max_error_m: 20.0 }
    }
}

/// A WiFi position estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WifiFix {
    pub t: f64,
    pub east_m: f64,
    pub north_m: f64,
    /// Standard deviation per axis, metres.
    pub sd_m: f64,
    pub floor: Option<i32>,
    /// Share of the neighbours' weight voting for `floor`.
    pub floor_confidence: f64,
    /// Signal distance of the nearest fingerprint, dB.
    pub best_distance_db: f64,
    /// Used by the filter (false: gated out, or the strategy ignores WiFi positions).
    pub used: bool,
}

/// A map placed in one track's frame, ready for lookups.
pub struct Locator<'a> {
    map: &'a RadioMap,
    /// Fingerprint index → (east, north) in the track frame (`None`: not placeable).
    pos: Vec<Option<(f64, f64)>>,
    /// BSSID → fingerprints hearing it.
    heard_by: HashMap<&'a str, Vec<usize>>,
    /// Fingerprint index → the survey it came from (its `source`; each unnamed point is
    /// its own): cross-validation leaves a whole survey out.
    group: Vec<usize>,
    params: WknnParams,
    floors: Vec<i32>,
    errors: Option<ErrorModel>,
}

/// The k nearest fingerprints of one scan, combined.
struct Knn {
    east_m: f64,
    north_m: f64,
    /// Weighted spread of the neighbours, m² per axis.
    var: f64,
    floor: Option<i32>,
    floor_confidence: f64,
    best_distance_db: f64,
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
        loc.errors = map.error_model(&params);
        loc
    }

    pub(super) fn without_model(map: &'a RadioMap, frame: &TrackFrame, params: WknnParams) -> Self {
        let pos = map.fingerprints.iter().map(|f| frame.place(&f.pos)).collect();
        let mut heard_by: HashMap<&str, Vec<usize>> = HashMap::new();
        for (i, f) in map.fingerprints.iter().enumerate() {
            for b in f.rssi.keys() {
                heard_by.entry(b.as_str()).or_default().push(i);
            }
        }
        let mut names: HashMap<&str, usize> = HashMap::new();
        let n = map.fingerprints.len();
        let group = map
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
        Locator { map, pos, heard_by, group, params, floors: map.floors(), errors: None }
    }

    /// How many fingerprints could be placed in the frame.
    pub fn placed(&self) -> usize {
        self.pos.iter().filter(|p| p.is_some()).count()
    }

    /// The map's cross-validated fix errors (`None`: too few fixes to measure).
    pub fn error_model(&self) -> Option<&ErrorModel> {
        self.errors.as_ref()
    }

    pub(super) fn fit_errors(&self) -> Option<ErrorModel> {
        let placed: Vec<usize> = (0..self.map.fingerprints.len()).filter(|&i| self.pos[i].is_some()).collect();
        let stride = placed.len().div_ceil(MODEL_QUERIES).max(1);
        let mut v = Vec::new();
        for &i in placed.iter().step_by(stride) {
            let f = &self.map.fingerprints[i];
            let (Some((e, n)), Some(knn)) = (self.pos[i], self.knn(&f.rssi, f.floor, Some(self.group[i]))) else { continue };
            v.push((knn.best_distance_db, (knn.east_m - e).hypot(knn.north_m - n)));
        }
        ErrorModel::fit(v)
    }

    fn distance(&self, q: &BTreeMap<String, f64>, fp: &BTreeMap<String, f64>) -> (f64, usize) {
        let miss = self.params.missing_rssi_dbm;
        let offset = if self.params.offset_invariant {
            let (mut s, mut c) = (0.0, 0usize);
            for (b, &r) in q {
                if let Some(&f) = fp.get(b) {
                    s += r - f;
                    c += 1;
                }
            }
            if c > 0 { s / c as f64 } else { 0.0 }
        } else {
            0.0
        };
        let (mut sum, mut n, mut shared) = (0.0, 0usize, 0usize);
        for (b, &r) in q {
            // APs the whole map never heard say nothing about position.
            if !self.heard_by.contains_key(b.as_str()) {
                continue;
            }
            let d = match fp.get(b) {
                Some(&f) => {
                    shared += 1;
                    r - f - offset
                }
                None => r - miss,
            };
            sum += d * d;
            n += 1;
        }
        for (b, &f) in fp {
            if !q.contains_key(b) {
                sum += (f - miss) * (f - miss);
                n += 1;
            }
        }
        (if n > 0 { (sum / n as f64).sqrt() } else { f64::INFINITY }, shared)
    }

    /// Position (and floor) of one scan; `None` when too few APs match. With a floor hint
    /// (the barometer's floor) that the map covers, only that floor's fingerprints count:
    /// APs are heard through floors, and a fix on the wrong floor is metres off as well.
    /// The uncertainty is the map's measured error at the fix's signal distance (see
    /// [`ErrorModel`]), or, for a map too small to measure, the neighbours' spread plus
    /// `base_sd_m`.
    pub fn locate(&self, scan: &WifiScan, floor_hint: Option<i32>) -> Option<WifiFix> {
        let q = scan_vector(scan, &self.map.filter);
        let k = self.knn(&q, floor_hint, None)?;
        if k.best_distance_db > self.params.max_distance_db {
            return None;
        }
        let sd_m = match &self.errors {
            Some(m) => {
                let rms = m.rms_m(k.best_distance_db);
                if rms > self.params.max_error_m {
                    return None;
                }
                // RMS 2-D error → per axis.
                (rms / std::f64::consts::SQRT_2).max(MIN_SD_M)
            }
            None => (k.var + self.params.base_sd_m.powi(2)).sqrt(),
        };
        Some(WifiFix {
            t: scan.t,
            east_m: k.east_m,
            north_m: k.north_m,
            sd_m,
            floor: k.floor,
            floor_confidence: k.floor_confidence,
            best_distance_db: k.best_distance_db,
            used: false,
        })
    }

    /// The k nearest fingerprints of an RSSI vector, leaving out one survey group.
    fn knn(&self, q: &BTreeMap<String, f64>, floor_hint: Option<i32>, leave_out: Option<usize>) -> Option<Knn> {
        let hint = floor_hint.filter(|f| self.floors.contains(f));
        if q.len() < self.params.min_shared {
            return None;
        }
        let mut cand: Vec<usize> = q.keys().filter_map(|b| self.heard_by.get(b.as_str())).flatten().copied().collect();
        cand.sort_unstable();
        cand.dedup();
        let mut scored: Vec<(f64, usize)> = cand
            .into_iter()
            .filter(|&i| self.pos[i].is_some() && Some(self.group[i]) != leave_out)
            .filter(|&i| hint.is_none() || self.map.fingerprints[i].floor == hint)
            .filter_map(|i| {
                let (d, shared) = self.distance(q, &self.map.fingerprints[i].rssi);
                (shared >= self.params.min_shared).then_some((d, i))
            })
            .collect();
        if scored.is_empty() {
            return None;
        }
        let k = self.params.k.max(1).min(scored.len());
        scored.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
        let mut nn = scored[..k].to_vec();
        nn.sort_by(|a, b| a.0.total_cmp(&b.0));
        let w: Vec<f64> = nn.iter().map(|(d, _)| 1.0 / (d * d).max(1e-6)).collect();
        let wsum: f64 = w.iter().sum();
        let (mut e, mut n) = (0.0, 0.0);
        for ((_, i), wi) in nn.iter().zip(&w) {
            let (pe, pn) = self.pos[*i].unwrap_or_default();
            e += wi * pe / wsum;
            n += wi * pn / wsum;
        }
        let mut var = 0.0;
        let mut votes: BTreeMap<i32, f64> = BTreeMap::new();
        for ((_, i), wi) in nn.iter().zip(&w) {
            let (pe, pn) = self.pos[*i].unwrap_or_default();
            var += wi / wsum * ((pe - e).powi(2) + (pn - n).powi(2)) / 2.0;
            if let Some(f) = self.map.fingerprints[*i].floor {
                *votes.entry(f).or_default() += wi / wsum;
            }
        }
        let (floor, floor_confidence) = votes.into_iter().max_by(|a, b| a.1.total_cmp(&b.1)).map_or((None, 0.0), |(f, c)| (Some(f), c));
        Some(Knn { east_m: e, north_m: n, var, floor, floor_confidence, best_distance_db: nn[0].0 })
    }
}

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
            readings: rs.iter().map(|(b, r)| WifiReading { bssid: b.to_string(), ssid: String::new(), rssi_dbm: *r, frequency_mhz: None, age_s: None }).collect(),
        }
    }

    #[test]
    fn finds_the_nearest_fingerprint_on_a_log_distance_grid() {
        // Four APs at the corners of a 30 m square; RSSI = −40 − 25·log10(d).
        let aps = [("a", 0.0, 0.0), ("b", 30.0, 0.0), ("c", 0.0, 30.0), ("d", 30.0, 30.0)];
        let rss = |x: f64, y: f64| -> Vec<(&str, f64)> {
            aps.iter().map(|(b, ax, ay)| (*b, -40.0 - 25.0 * ((x - ax).hypot(y - ay).max(1.0)).log10())).collect()
        };
        let mut map = RadioMap::new(None);
        for i in 0..=6 {
            for j in 0..=6 {
                let (x, y) = (5.0 * i as f64, 5.0 * j as f64);
                map.add_survey_point(CheckpointPos::Local { east_m: x, north_m: y }, Some(if x < 15.0 { 0 } else { 1 }), &scan(&rss(x, y)), None);
            }
        }
        let tr = Track { system: System::B, frame: Frame::LogLocal, anchor: None, anchor_offset: (0.0, 0.0), declination_deg: None, points: vec![], ..Track::empty(System::B) };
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
    fn error_model_follows_the_coverage_of_the_map() {
        // Same log-distance world as above; two surveys of the 30 m square.
        let aps = [("a", 0.0, 0.0), ("b", 30.0, 0.0), ("c", 0.0, 30.0), ("d", 30.0, 30.0)];
        let rss = |x: f64, y: f64| -> Vec<(&str, f64)> {
            aps.iter().map(|(b, ax, ay)| (*b, -40.0 - 25.0 * ((x - ax).hypot(y - ay).max(1.0)).log10())).collect()
        };
        let tr = Track { system: System::B, frame: Frame::LogLocal, anchor: None, anchor_offset: (0.0, 0.0), declination_deg: None, points: vec![], ..Track::empty(System::B) };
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
        let loc = Locator::new(&both, &TrackFrame::of(&tr), WknnParams::default());
        let m = loc.error_model().expect("169 points give a model");
        assert!(m.bins.iter().all(|b| b.1 < 5.0), "{m:?}");
        let f = loc.locate(&scan(&rss(12.0, 21.0)), None).unwrap();
        assert!(f.sd_m < 4.0 && (f.east_m - 12.0).hypot(f.north_m - 21.0) < 3.0, "{f:?}");
        // Each survey covers one half: left out, its far side's scans land on the other
        // half, 10+ m away, at a large signal distance. A scan from outside the map (40 m
        // east of it) is as far in signal from every point: refused by the model alone.
        let halves = build(&|i, _| if i < 6 { "west" } else { "east" });
        // (A 10 m limit for this 30 m world; the signal-distance cut is off.)
        let p = WknnParams { max_distance_db: f64::INFINITY, max_error_m: 10.0, ..WknnParams::default() };
        let loc = Locator::new(&halves, &TrackFrame::of(&tr), p);
        let m = loc.error_model().unwrap();
        assert!(m.bins.iter().any(|b| b.1 > 10.0), "{m:?}");
        assert!(loc.locate(&scan(&rss(12.0, 21.0)), None).is_some_and(|f| f.sd_m < 4.0));
        let outside = scan(&rss(70.0, 15.0));
        assert!(loc.locate(&outside, None).is_none(), "{:?} {m:?}", loc.knn(&scan_vector(&outside, &halves.filter), None, None).map(|k| k.best_distance_db));
        // The bins never get better with signal distance.
        assert!(m.bins.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
    }
}
