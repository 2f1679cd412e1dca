//! GNSS fix gating before (static gates) and inside (innovation gate, see `ekf`) the filter.
//!
//! Every raw fix keeps a [`FixVerdict`] so a caller can show what was used and why not.

use super::frame::TrackFrame;
use crate::session::GnssFix;
use serde::{Deserialize, Serialize};

/// Android's `accuracy` is the radius holding 68 % of a circular 2-D Gaussian:
/// r68 = σ·√(−2 ln 0.32) = 1.5096 σ, so σ per axis = accuracy / 1.51.
pub const R68_PER_SIGMA: f64 = 1.509_592;

/// The gates and their defaults (docs/corrections.md explains each).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GnssGates {
    /// Reject fixes reporting a worse accuracy (68 % radius) than this, metres. Default 30:
    /// indoor fixes past it were 20–90 m off on the IPIN logs.
    pub max_accuracy_m: f64,
    /// A fix without an accuracy gets this one, metres.
    pub default_accuracy_m: f64,
    /// Reject a fix implying a walk faster than this from the last accepted fix, after
    /// allowing both fixes' accuracies, m/s. Default 3 (a brisk walk is 1.5–2).
    pub max_speed_mps: f64,
    /// Reject a fix whose own UTC time is not newer than the previous fix's (stale cached
    /// provider fixes, duplicates with a new log time).
    pub reject_stale_clock: bool,
    /// Reject a fix at exactly the coordinates of the previous one but a newer time: the
    /// receiver holding its last position (a third of the IPIN fixes indoors), which would
    /// otherwise count as fresh, independent evidence.
    pub reject_frozen: bool,
    /// Innovation gate: squared Mahalanobis distance of the fix from the filter's prediction,
    /// 2 degrees of freedom. Default 13.8 (χ² 99.9 %): a correct fix fails 1 in 1000.
    pub innovation_chi2: f64,
    /// After this long with every fix rejected by the innovation or speed gate, the next fix
    /// is accepted (the filter, not the receiver, is probably lost), seconds.
    pub reopen_after_s: f64,
    /// Multiply the reported accuracy by this before use (phones report optimistic indoor
    /// accuracies). Default 1: 2 scored a little better on the IPIN indoor trials but let
    /// simulated outdoor multipath jumps through the innovation gate.
    pub accuracy_inflation: f64,
}

impl Default for GnssGates {
    fn default() -> Self {
        GnssGates {
            max_accuracy_m: 30.0,
            default_accuracy_m: 20.0,
            max_speed_mps: 3.0,
            reject_stale_clock: true,
            reject_frozen: true,
            innovation_chi2: 13.8,
            reopen_after_s: 30.0,
            accuracy_inflation: 1.0,
        }
    }
}

/// Why a fix was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// Zero, non-finite or out-of-range coordinates.
    InvalidCoordinates,
    /// Its claimed accuracy is worse than `max_accuracy_m`.
    AccuracyOverLimit,
    /// Same position and fix time as an earlier fix.
    Duplicate,
    /// Its UTC time is older than (or equal to) the previous fix's.
    StaleClock,
    /// The same coordinates as the previous fix, at a newer time (a held position).
    Frozen,
    /// Implies walking faster than `max_speed_mps` from the last accepted fix.
    ImpliedSpeed,
    /// Too far from the filter's prediction (Mahalanobis).
    Innovation,
    /// Before the track starts or after it ends.
    OutsideTrack,
    /// The track has no geodetic anchor, so WGS84 fixes cannot be placed.
    NoAnchor,
    /// The strategy does not use GNSS.
    NotUsed,
}

/// A raw fix and what the gates made of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FixVerdict {
    /// When the log recorded it, seconds on the session clock.
    pub t: f64,
    /// WGS84, degrees, as the receiver gave them.
    pub lat: f64,
    pub lon: f64,
    /// The receiver's claim: radius of 68 % confidence, metres.
    pub accuracy_m: Option<f64>,
    /// Position in the track's frame (metres east and north of its origin), when it could
    /// be placed.
    pub east_m: Option<f64>,
    pub north_m: Option<f64>,
    /// Whether the track used it.
    pub used: bool,
    /// Why it was not used (absent or null when used).
    pub reason: Option<RejectReason>,
    /// Used fixes: the standard deviation per axis the filter gave it, metres (its claim,
    /// or more where the source's fixes scattered more than they claimed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_sd_m: Option<f64>,
    /// The receiver had jumped to a new offset and held it for 20 s (indoors, a reflection):
    /// from this fix on the filter takes that offset as the receiver's bias, not as the
    /// walker's move. The fixes of the jump before it were refused (`innovation`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub receiver_jump: bool,
}

impl FixVerdict {
    pub(crate) fn reject(&mut self, r: RejectReason) {
        self.used = false;
        self.reason = Some(r);
    }
}

/// Standard deviation per axis (m) the filter uses for a fix.
pub fn sigma_m(accuracy_m: Option<f64>, g: &GnssGates) -> f64 {
    accuracy_m.filter(|a| a.is_finite() && *a > 0.0).unwrap_or(g.default_accuracy_m) * g.accuracy_inflation / R68_PER_SIGMA
}

/// The gates that need no filter: coordinates, accuracy, duplicates, stale clocks and implied
/// speed. `span` is the track's time span; fixes outside it are marked `OutsideTrack`.
pub fn static_gates(fixes: &[GnssFix], frame: &TrackFrame, span: (f64, f64), g: &GnssGates) -> Vec<FixVerdict> {
    let mut out = Vec::with_capacity(fixes.len());
    let mut last_fix_time: Option<f64> = None;
    let mut last_pos: Option<(u64, u64)> = None;
    let mut seen = std::collections::HashSet::new();
    // (t, east, north, sigma) of the last fixes that passed. A fix may be consistent with
    // any of them: one bad fix that slipped through must not lock out the good ones after.
    let mut last_ok: std::collections::VecDeque<(f64, f64, f64, f64)> = Default::default();
    let mut first_reject_since_ok: Option<f64> = None;
    for f in fixes {
        let placed = frame.from_geodetic(f.lat, f.lon);
        let mut v = FixVerdict {
            t: f.t,
            lat: f.lat,
            lon: f.lon,
            accuracy_m: f.accuracy_m,
            east_m: placed.map(|p| p.0),
            north_m: placed.map(|p| p.1),
            used: true,
            reason: None,
            effective_sd_m: None,
            receiver_jump: false,
        };
        let valid =
            f.lat.is_finite() && f.lon.is_finite() && (-90.0..=90.0).contains(&f.lat) && (-180.0..=180.0).contains(&f.lon) && !(f.lat == 0.0 && f.lon == 0.0);
        let key = (f.fix_time_unix.map(f64::to_bits), f.lat.to_bits(), f.lon.to_bits());
        if !valid {
            v.reject(RejectReason::InvalidCoordinates);
        } else if !seen.insert(key) {
            v.reject(RejectReason::Duplicate);
        } else if g.reject_stale_clock && matches!((f.fix_time_unix, last_fix_time), (Some(a), Some(b)) if a <= b) {
            v.reject(RejectReason::StaleClock);
        } else if g.reject_frozen && last_pos == Some((f.lat.to_bits(), f.lon.to_bits())) {
            v.reject(RejectReason::Frozen);
        } else if f.accuracy_m.is_some_and(|a| a.is_nan() || a > g.max_accuracy_m) {
            v.reject(RejectReason::AccuracyOverLimit);
        } else if placed.is_none() {
            v.reject(RejectReason::NoAnchor);
        } else if f.t < span.0 || f.t > span.1 {
            v.reject(RejectReason::OutsideTrack);
        }
        if let (true, Some(ft)) = (valid, f.fix_time_unix) {
            last_fix_time = Some(last_fix_time.map_or(ft, |l: f64| l.max(ft)));
        }
        // Cached-provider and duplicate lines do not end a frozen run.
        if valid && !matches!(v.reason, Some(RejectReason::Duplicate | RejectReason::StaleClock)) {
            last_pos = Some((f.lat.to_bits(), f.lon.to_bits()));
        }
        if v.used {
            let (e, n) = placed.unwrap_or_default();
            let s = sigma_m(f.accuracy_m, g);
            let plausible = |&(t0, e0, n0, s0): &(f64, f64, f64, f64)| {
                let dt = (f.t - t0).max(1e-3);
                let excess = ((e - e0).hypot(n - n0) - 2.0 * (s + s0)).max(0.0);
                excess / dt <= g.max_speed_mps
            };
            let reopen = first_reject_since_ok.is_some_and(|t| f.t - t > g.reopen_after_s);
            if !last_ok.is_empty() && !last_ok.iter().any(plausible) && !reopen {
                v.reject(RejectReason::ImpliedSpeed);
                first_reject_since_ok.get_or_insert(f.t);
            }
            if v.used {
                if last_ok.len() == 3 {
                    last_ok.pop_front();
                }
                last_ok.push_back((f.t, e, n, s));
                first_reject_since_ok = None;
            }
        }
        out.push(v);
    }
    out
}

/// The first fix inside `span` that the static gates accept, judged in a frame anchored at
/// the first valid fix: where a log without checkpoints starts. A fix the ones after it
/// contradict is not good: gated from it, the next fixes fail the speed gate before any
/// passes (within the gate's re-open time), and the next candidate is tried.
pub fn first_good_fix<'f>(fixes: &'f [GnssFix], span: (f64, f64), g: &GnssGates) -> Option<&'f GnssFix> {
    let valid = |f: &GnssFix| f.lat.is_finite() && f.lon.is_finite() && f.lat.abs() <= 90.0 && f.lon.abs() <= 180.0 && !(f.lat == 0.0 && f.lon == 0.0);
    let first = fixes.iter().find(|f| valid(f))?;
    let frame = TrackFrame::around(&crate::session::CheckpointPos::Geodetic { lat: first.lat, lon: first.lon });
    let all = static_gates(fixes, &frame, span, g);
    // Each try gates the rest of the log again: bound the work on a log of bad fixes.
    let candidates = (0..fixes.len()).filter(|&c| all[c].used || all[c].reason == Some(RejectReason::ImpliedSpeed));
    for c in candidates.take(MAX_START_TRIES) {
        let rest = &fixes[c..];
        let v = static_gates(rest, &frame, span, g);
        if !v[0].used {
            continue;
        }
        let refuted = v
            .iter()
            .zip(rest)
            .skip(1)
            .take_while(|(_, f)| f.t - rest[0].t <= g.reopen_after_s)
            .find(|(v, _)| v.used || v.reason == Some(RejectReason::ImpliedSpeed))
            .is_some_and(|(v, _)| !v.used);
        if !refuted {
            return Some(&fixes[c]);
        }
    }
    None
}

/// Candidate start fixes tried before giving up.
const MAX_START_TRIES: usize = 100;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{System, Track};

    fn frame() -> TrackFrame {
        TrackFrame::of(&Track { anchor: Some(crate::geodesy::Geodetic { lat_deg: 50.0, lon_deg: 14.0, height_m: 0.0 }), ..Track::empty(System::B) })
    }

    fn fix(t: f64, north_m: f64, fix_time: f64, acc: f64) -> GnssFix {
        GnssFix {
            t,
            fix_time_unix: Some(fix_time),
            provider: "gps".into(),
            lat: 50.0 + north_m / 111_229.0,
            lon: 14.0,
            alt_m: None,
            accuracy_m: Some(acc),
            speed_mps: None,
            bearing_deg: None,
            satellites_in_view: None,
            satellites_used: None,
        }
    }

    #[test]
    fn each_static_gate_gives_its_reason() {
        let mut zero = fix(5.0, 0.0, 105.0, 5.0);
        zero.lat = 0.0;
        zero.lon = 0.0;
        let fixes = vec![
            fix(1.0, 0.0, 101.0, 5.0),
            fix(1.01, 0.0, 101.0, 5.0), // the same fix logged twice
            fix(2.0, 1.0, 102.0, 5.0),
            fix(3.0, 2.0, 83.0, 5.0),   // cached: UTC 19 s older
            fix(4.0, 3.0, 104.0, 80.0), // accuracy
            zero,
            fix(6.0, 200.0, 106.0, 5.0), // 200 m in 4 s
            fix(7.0, 4.0, 107.0, 5.0),
            fix(8.0, 4.0, 108.0, 5.0),  // held: the same position a second later
            fix(99.0, 5.0, 199.0, 5.0), // after the track
        ];
        let v = static_gates(&fixes, &frame(), (0.0, 50.0), &GnssGates::default());
        let reasons: Vec<_> = v.iter().map(|v| v.reason).collect();
        use RejectReason::*;
        assert_eq!(
            reasons,
            vec![
                None,
                Some(Duplicate),
                None,
                Some(StaleClock),
                Some(AccuracyOverLimit),
                Some(InvalidCoordinates),
                Some(ImpliedSpeed),
                None,
                Some(Frozen),
                Some(OutsideTrack)
            ]
        );
        assert!(v[0].used && !v[1].used);
    }

    #[test]
    fn first_good_fix_skips_bad_and_refuted_fixes() {
        let span = (0.0, 100.0);
        let g = GnssGates::default();
        // Too coarse, then one 500 m off that the next two contradict, then good ones.
        let coarse = fix(1.0, 0.0, 101.0, 60.0);
        let fixes = vec![coarse, fix(2.0, 500.0, 102.0, 5.0), fix(3.0, 1.0, 103.0, 5.0), fix(4.0, 2.0, 104.0, 5.0)];
        let f = first_good_fix(&fixes, span, &g).unwrap();
        assert_eq!(f.t, 3.0);
        // Before the track: not a start.
        let early = vec![fix(-5.0, 0.0, 95.0, 5.0), fix(1.0, 1.0, 101.0, 5.0)];
        assert_eq!(first_good_fix(&early, span, &g).unwrap().t, 1.0);
        assert!(first_good_fix(&[], span, &g).is_none());
        let mut zero = fix(1.0, 0.0, 101.0, 5.0);
        zero.lat = 0.0;
        zero.lon = 0.0;
        assert!(first_good_fix(&[zero], span, &g).is_none());
    }

    #[test]
    fn sigma_from_the_68_percent_radius() {
        let g = GnssGates { accuracy_inflation: 1.0, ..GnssGates::default() };
        assert!((sigma_m(Some(R68_PER_SIGMA), &g) - 1.0).abs() < 1e-12);
        // Check the constant: a 2-D Gaussian holds 1 − exp(−r²/2σ²) within r.
        assert!((1.0 - (-(R68_PER_SIGMA * R68_PER_SIGMA) / 2.0f64).exp() - 0.68).abs() < 1e-5);
    }
}
