//! Corrections of a dead-reckoned track (issue #4): checkpoints, GNSS, WiFi fingerprints,
//! and their fusion in an EKF with RTS smoothing.
//!
//! [`correct`] takes the session (for its external streams) and the PDR track the pipeline
//! made from it. Only the checkpoint strategies see the checkpoints after the first: every
//! other strategy is handed a slice holding the first checkpoint alone (see [`Sources`]).

pub mod beacons;
pub mod calibrate;
pub mod checkpoints;
pub mod drift_fit;
pub mod ekf;
pub mod floor_plan;
pub mod floors;
pub mod frame;
pub mod gnss_gate;
pub mod note;
pub mod particles;
pub mod radiomap;
mod receiver_jump;
pub mod score;
pub mod wknn;

pub use calibrate::{StepCalibration, calibrate};
pub use drift_fit::DriftFit;
pub use ekf::{EkfParams, Estimate, Smoothing};
pub use floor_plan::{FloorPlan, FloorPlanError, Walls, floor_info_size};
pub use floors::FloorParams;
pub use frame::TrackFrame;
pub use gnss_gate::{FixVerdict, GnssGates, RejectReason};
pub use note::{CorrectionNote, FixNote, FixSource};
pub use particles::{ParticleParams, WallStats};
pub use radiomap::{BuildOptions, Fingerprint, Placement, RadioMap, RadioMapError, ScanFilter};
pub use wknn::{Ranking, WifiFix, WknnParams};

use crate::session::{BleReading, Checkpoint, GnssFix, Session, WifiScan};
use crate::track::{Track, TrackPoint};
use checkpoints::Anchor;
use serde::{Deserialize, Serialize};

/// What to correct the PDR track with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Strategy {
    /// No correction.
    #[default]
    #[serde(rename = "pdr")]
    Pdr,
    /// Every checkpoint; each segment's error spread over it (rotate + scale).
    #[serde(rename = "checkpoints")]
    Checkpoints,
    /// Every checkpoint; the thesis's reset (jump onto each checkpoint).
    #[serde(rename = "checkpoints-reset")]
    CheckpointsReset,
    /// GNSS fixes through the gates and the EKF.
    #[serde(rename = "gnss")]
    Gnss,
    /// WiFi fingerprint fixes (needs a radio map) through the EKF.
    #[serde(rename = "wifi")]
    Wifi,
    /// The floor plan alone: map matching (walls) with a particle filter.
    #[serde(rename = "plan")]
    Plan,
    /// Every external source except checkpoints: GNSS, WiFi (when a radio map is given) and
    /// the floor plan's walls (when a plan is given).
    #[serde(rename = "fused")]
    Fused,
    /// Fused plus every checkpoint as a precise fix (EKF; the floor plan is not used).
    // A `+` in a URL query decodes to a space.
    #[serde(rename = "fused+checkpoints", alias = "fused checkpoints")]
    FusedCheckpoints,
}

impl Strategy {
    pub const ALL: [Strategy; 8] = [
        Strategy::Pdr,
        Strategy::Checkpoints,
        Strategy::CheckpointsReset,
        Strategy::Gnss,
        Strategy::Wifi,
        Strategy::Plan,
        Strategy::Fused,
        Strategy::FusedCheckpoints,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Pdr => "pdr",
            Strategy::Checkpoints => "checkpoints",
            Strategy::CheckpointsReset => "checkpoints-reset",
            Strategy::Gnss => "gnss",
            Strategy::Wifi => "wifi",
            Strategy::Plan => "plan",
            Strategy::Fused => "fused",
            Strategy::FusedCheckpoints => "fused+checkpoints",
        }
    }

    /// May read the checkpoints after the first.
    pub fn reads_checkpoints(self) -> bool {
        matches!(self, Strategy::Checkpoints | Strategy::CheckpointsReset | Strategy::FusedCheckpoints)
    }

    pub fn uses_gnss(self) -> bool {
        matches!(self, Strategy::Gnss | Strategy::Fused | Strategy::FusedCheckpoints)
    }

    pub fn uses_wifi(self) -> bool {
        matches!(self, Strategy::Wifi | Strategy::Fused | Strategy::FusedCheckpoints)
    }

    /// Map-matches to a floor plan when one is given. Not `fused+checkpoints`: its
    /// checkpoints pin the track to 0.3 m, finer than a particle cloud resolves (on the
    /// MSFT paths the particle filter's error at the checkpoints was 0.8 m against the
    /// EKF's 0.5 m, median), and the walls add little between checkpoints a few metres apart.
    pub fn uses_plan(self) -> bool {
        matches!(self, Strategy::Plan | Strategy::Fused)
    }

    /// Why this strategy cannot run with `aids`: `wifi` needs a radio map, `plan` a floor
    /// plan (`fused` uses each when given, and runs without).
    pub fn missing_aid(self, aids: &Aids<'_>) -> Option<CorrectError> {
        match self {
            Strategy::Wifi if aids.radio_map.is_none() => Some(CorrectError::NoRadioMap(self)),
            Strategy::Plan if aids.floor_plan.is_none() => Some(CorrectError::NoFloorPlan(self)),
            _ => None,
        }
    }
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Strategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|x| x.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| format!("unknown strategy `{s}` (expected pdr, checkpoints, checkpoints-reset, gnss, wifi, plan, fused or fused+checkpoints)"))
    }
}

/// Everything [`correct`] can be told.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CorrectOptions {
    pub strategy: Strategy,
    pub gates: GnssGates,
    pub ekf: EkfParams,
    pub wknn: WknnParams,
    /// Map matching (strategies on a floor plan).
    pub particles: ParticleParams,
    pub floors: FloorParams,
    /// `Rts` for uploaded sessions, `ForwardOnly` for live ones.
    pub smoothing: Smoothing,
    /// Standard deviation of a checkpoint as a fix (`fused+checkpoints`), metres.
    pub checkpoint_sd_m: Option<f64>,
}

/// Why a correction could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrectError {
    #[error("the PDR track has no points")]
    EmptyTrack,
    #[error("strategy `{0}` needs a radio map (--radio-map)")]
    NoRadioMap(Strategy),
    #[error("strategy `{0}` needs a floor plan (--floor-plan)")]
    NoFloorPlan(Strategy),
    #[error(
        "the floor plan cannot be placed in the track's frame (a plan in local metres needs a log in local metres, a WGS84 plan a track with a geodetic start)"
    )]
    PlanUnplaceable,
    #[error("checkpoint {0} cannot be placed in the track's frame")]
    Unplaceable(usize),
}

/// A corrected track and what went into it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Corrected {
    pub strategy: Strategy,
    pub track: Track,
    /// Checkpoint strategies: the other checkpoint correction (reset for `checkpoints`,
    /// distributed for `checkpoints-reset`), for comparison.
    pub alternative: Option<Track>,
    /// Every raw GNSS fix with its verdict.
    pub gnss: Vec<FixVerdict>,
    /// Every WiFi fix the radio map gave (scans without a fix are not listed).
    pub wifi: Vec<WifiFix>,
    /// Filter states per track point (filter strategies).
    pub estimates: Vec<Estimate>,
    /// WiFi floor votes that overruled the barometer (stretches changed).
    pub floor_stretches_changed: usize,
    /// What the floor plan's walls did (map-matched strategies).
    pub walls: Option<WallStats>,
    /// The session phone's RSSI offset against the radio map that was removed from its
    /// scans, dB (`WknnParams::learn_device_offset`; `None`: not learned).
    pub wifi_device_offset_db: Option<f64>,
    /// Filter strategies: what each aid gave (fixes offered, used, the σ they got).
    pub aids: Vec<AidUse>,
    /// Filter strategies on uploaded sessions with GNSS and WiFi fixes: the heading drift
    /// fitted to the walk.
    pub drift: Option<DriftFit>,
}

/// What a correction may use besides the session: a site's radio map, the floor's plan.
#[derive(Debug, Clone, Copy, Default)]
pub struct Aids<'a> {
    pub radio_map: Option<&'a RadioMap>,
    pub floor_plan: Option<&'a FloorPlan>,
}

/// What a strategy may see. Only [`Sources::for_strategy`] builds one (the fields are
/// private), so the checkpoints after the first reach only the checkpoint strategies.
#[derive(Debug, Clone, Copy)]
pub struct Sources<'a> {
    checkpoints: &'a [Checkpoint],
    gnss: &'a [GnssFix],
    wifi: &'a [WifiScan],
    /// Beacon sightings, heard with the WiFi scans ([`beacons`]).
    ble: &'a [BleReading],
}

impl<'a> Sources<'a> {
    /// How many checkpoints the strategy sees.
    pub fn checkpoint_count(&self) -> usize {
        self.checkpoints.len()
    }

    pub fn for_strategy(session: &'a Session, s: Strategy) -> Self {
        let cps = &session.checkpoints;
        Sources {
            checkpoints: if s.reads_checkpoints() { cps } else { &cps[..cps.len().min(1)] },
            gnss: if s.uses_gnss() { &session.gnss } else { &session.gnss[..0] },
            wifi: if s.uses_wifi() { &session.wifi } else { &session.wifi[..0] },
            ble: if s.uses_wifi() { &session.ble } else { &session.ble[..0] },
        }
    }
}

/// Correct `pdr` (the pipeline's track of `session`) with the chosen strategy and a radio
/// map; [`correct_with`] takes a floor plan as well.
pub fn correct(session: &Session, pdr: &Track, map: Option<&RadioMap>, opts: &CorrectOptions) -> Result<Corrected, CorrectError> {
    correct_with(session, pdr, Aids { radio_map: map, floor_plan: None }, opts)
}

/// Correct `pdr` (the pipeline's track of `session`) with the chosen strategy.
pub fn correct_with(session: &Session, pdr: &Track, aids: Aids<'_>, opts: &CorrectOptions) -> Result<Corrected, CorrectError> {
    let src = Sources::for_strategy(session, opts.strategy);
    let mut out = correct_sources(&src, pdr, aids, opts)?;
    // Fixes the strategy does not use are still listed (the API shows them), as unused.
    if !opts.strategy.uses_gnss() {
        let frame = TrackFrame::of(pdr);
        let span = span(pdr)?;
        out.gnss = gnss_gate::static_gates(&session.gnss, &frame, span, &opts.gates);
        for v in out.gnss.iter_mut().filter(|v| v.used) {
            v.reject(RejectReason::NotUsed);
        }
    }
    // A corrected track says how (its exports list the strategy and the fixes' verdicts).
    if opts.strategy != Strategy::Pdr {
        out.track.correction = Some(CorrectionNote::of(opts.strategy, &out.gnss, &out.wifi));
    }
    Ok(out)
}

fn span(pdr: &Track) -> Result<(f64, f64), CorrectError> {
    match (pdr.points.first(), pdr.points.last()) {
        (Some(a), Some(b)) => Ok((a.t, b.t)),
        _ => Err(CorrectError::EmptyTrack),
    }
}

/// [`correct`] on sources already cut for `opts.strategy`.
fn correct_sources(src: &Sources<'_>, pdr: &Track, aids: Aids<'_>, opts: &CorrectOptions) -> Result<Corrected, CorrectError> {
    let s = opts.strategy;
    let map = aids.radio_map;
    let span = span(pdr)?;
    let frame = TrackFrame::of(pdr);
    // Only the checkpoint strategies place checkpoints (the others start where the PDR does).
    let placed: &[Checkpoint] = if s.reads_checkpoints() { src.checkpoints } else { &[] };
    let anchors = placed
        .iter()
        .enumerate()
        .map(|(i, c)| frame.place(&c.pos).map(|(e, n)| Anchor { t: c.t, east_m: e, north_m: n }).ok_or(CorrectError::Unplaceable(i)))
        .collect::<Result<Vec<_>, _>>()?;
    let cp_floors: Vec<(f64, i32)> = placed.iter().filter_map(|c| c.floor.map(|f| (c.t, f))).collect();

    let mut gnss = gnss_gate::static_gates(src.gnss, &frame, span, &opts.gates);
    if let Some(e) = s.missing_aid(&aids) {
        return Err(e);
    }
    let walls = match aids.floor_plan.filter(|_| s.uses_plan()) {
        Some(plan) => match plan.place(&frame) {
            Some(w) => Some(w),
            None if s == Strategy::Plan => return Err(CorrectError::PlanUnplaceable),
            None => {
                tracing::warn!("the floor plan cannot be placed in this track's frame; correcting without it");
                None
            }
        },
        None => None,
    };
    let mut wall_stats = None;
    let mut wifi: Vec<WifiFix> = Vec::new();
    let mut device_offset_db = None;
    if let Some(m) = map.filter(|_| s.uses_wifi()) {
        let mut loc = wknn::Locator::new(m, &frame, opts.wknn);
        loc.listens_to_beacons(!src.ble.is_empty());
        if loc.placed() == 0 {
            tracing::warn!("no radio-map fingerprint can be placed in this track's frame");
        }
        let merged = beacons::radio_scans(src.wifi, src.ble, &m.filter);
        let scans: Vec<&WifiScan> = merged.iter().filter(|w| w.t >= span.0 && w.t <= span.1).collect();
        if opts.wknn.learn_device_offset {
            device_offset_db = loc.learn_device_offset(&scans, |t| pdr.floor_at(t));
        }
        wifi = scans.iter().filter_map(|w| loc.locate(w, pdr.floor_at(w.t))).collect();
        for w in &mut wifi {
            (w.lat, w.lon) = frame.to_geodetic(w.east_m, w.north_m).unzip();
        }
    }

    let mut alternative = None;
    let mut estimates = Vec::new();
    // Later checkpoints fused as fixes (`fused+checkpoints`): (used, offered).
    let mut checkpoint_use = (0usize, 0usize);
    let mut drift = None;
    let mut points: Vec<TrackPoint> = match s {
        Strategy::Pdr => pdr.points.clone(),
        Strategy::Checkpoints | Strategy::CheckpointsReset => {
            let dist = checkpoints::distribute(&pdr.points, &anchors);
            let mut reset = checkpoints::reset(&pdr.points, &anchors);
            checkpoints::refresh_headings(&mut reset);
            let (main, mut other) = if s == Strategy::Checkpoints { (dist, reset) } else { (reset, dist) };
            floors::rebase_at_checkpoints(&mut other, &cp_floors);
            alternative = Some(Track { points: other, ..pdr.clone() });
            main
        }
        Strategy::Gnss | Strategy::Wifi | Strategy::Plan | Strategy::Fused | Strategy::FusedCheckpoints => {
            let mut meas = Vec::new();
            let mut back: Vec<(u8, usize)> = Vec::new();
            for (i, v) in gnss.iter().enumerate().filter(|(_, v)| v.used) {
                let (Some(e), Some(n)) = (v.east_m, v.north_m) else { continue };
                meas.push(ekf::Measurement { t: v.t, east_m: e, north_m: n, sd_m: gnss_gate::sigma_m(v.accuracy_m, &opts.gates), gate: true, source: 0 });
                back.push((0, i));
            }
            for (i, w) in wifi.iter().enumerate() {
                meas.push(ekf::Measurement { t: w.t, east_m: w.east_m, north_m: w.north_m, sd_m: w.sd_m, gate: true, source: 1 });
                back.push((1, i));
            }
            if s == Strategy::FusedCheckpoints {
                let sd = opts.checkpoint_sd_m.unwrap_or(0.3);
                for a in anchors.iter().skip(1) {
                    meas.push(ekf::Measurement { t: a.t, east_m: a.east_m, north_m: a.north_m, sd_m: sd, gate: false, source: 2 });
                    back.push((2, 0));
                }
            }
            let gate = ekf::Gate { chi2: opts.gates.innovation_chi2, reopen_after_s: opts.gates.reopen_after_s };
            // Uploads with two aids: the heading drift fitted to the walk (live tracks keep
            // the default: the fit reads every fix).
            drift = if opts.ekf.fit_drift && opts.smoothing == Smoothing::Rts { drift_fit::fit(&pdr.points, &meas, &opts.ekf, gate) } else { None };
            let ekf_p = &drift.map_or(opts.ekf, |f| f.apply(&opts.ekf));
            let fusion = match &walls {
                Some(w) => {
                    // The walker's step scale, calibrated from the fixes as the EKF does it
                    // (the particles share it: walls must not choose it, see `particles`).
                    let without = (!meas.is_empty()).then(|| ekf::fuse(&pdr.points, &meas, ekf_p, gate, opts.smoothing));
                    let scale: Vec<f64> = without.as_ref().map(|f| f.estimates.iter().map(|e| e.scale).collect()).unwrap_or_default();
                    let (mut f, stats) = particles::match_plan(&pdr.points, &meas, &scale, w, &opts.particles, gate, opts.smoothing);
                    // The posterior check: a walk that contradicts its plan keeps only part of
                    // the match (`plan_trust`), the rest from the track without the plan.
                    let tau = stats.plan_trust;
                    if tau < 1.0 {
                        // Without fixes the track without the plan is the dead-reckoned one.
                        let reference: Vec<(f64, f64)> = match &without {
                            Some(g) => g.estimates.iter().map(|g| (g.east_m, g.north_m)).collect(),
                            None => pdr.points.iter().map(|p| (p.east_m, p.north_m)).collect(),
                        };
                        for (e, (re, rn)) in f.estimates.iter_mut().zip(reference) {
                            e.east_m = re + tau * (e.east_m - re);
                            e.north_m = rn + tau * (e.north_m - rn);
                        }
                    }
                    // The fixes' verdicts and weights are those of the filter the track mostly
                    // follows.
                    if let Some(g) = without.filter(|_| tau < 0.5) {
                        (f.accepted, f.gated, f.effective_sd_m, f.jumps) = (g.accepted, g.gated, g.effective_sd_m, g.jumps);
                    }
                    wall_stats = Some(stats);
                    f
                }
                None => ekf::fuse(&pdr.points, &meas, ekf_p, gate, opts.smoothing),
            };
            for (j, &(src_kind, i)) in back.iter().enumerate() {
                match src_kind {
                    0 => {
                        gnss[i].receiver_jump = fusion.jumps[j];
                        if fusion.accepted[j] {
                            gnss[i].effective_sd_m = fusion.effective_sd_m[j];
                        } else {
                            gnss[i].reject(RejectReason::Innovation);
                        }
                    }
                    1 => {
                        wifi[i].used = fusion.accepted[j];
                        wifi[i].effective_sd_m = fusion.effective_sd_m[j];
                        wifi[i].reason = (!fusion.accepted[j]).then_some(RejectReason::Innovation);
                    }
                    _ => {
                        checkpoint_use.1 += 1;
                        checkpoint_use.0 += usize::from(fusion.accepted[j]);
                    }
                }
            }
            let mut pts = pdr.points.clone();
            for (p, e) in pts.iter_mut().zip(&fusion.estimates) {
                p.east_m = e.east_m;
                p.north_m = e.north_m;
            }
            checkpoints::refresh_headings(&mut pts);
            estimates = fusion.estimates;
            pts
        }
    };
    if s.reads_checkpoints() {
        floors::rebase_at_checkpoints(&mut points, &cp_floors);
    }
    let votes: Vec<(f64, i32, f64)> = wifi.iter().filter_map(|w| w.floor.map(|f| (w.t, f, w.floor_confidence))).collect();
    let floor_stretches_changed = if s.uses_wifi() && !s.reads_checkpoints() { floors::apply_wifi_votes(&mut points, &votes, &opts.floors) } else { 0 };
    tracing::debug!(strategy = %s, gnss_used = gnss.iter().filter(|v| v.used).count(), wifi_fixes = wifi.len(), wifi_device_offset_db = ?device_offset_db, "corrected");
    let mut aids = Vec::new();
    if s.uses_gnss() {
        aids.push(AidUse::of("gnss", gnss.len(), gnss.iter().filter(|v| v.used).filter_map(|v| v.effective_sd_m)));
    }
    if s.uses_wifi() {
        aids.push(AidUse::of("wifi", wifi.len(), wifi.iter().filter(|w| w.used).filter_map(|w| w.effective_sd_m)));
    }
    if checkpoint_use.1 > 0 {
        aids.push(AidUse { aid: "checkpoints", offered: checkpoint_use.1, used: checkpoint_use.0, median_sd_m: opts.checkpoint_sd_m.or(Some(0.3)) });
    }
    Ok(Corrected {
        strategy: s,
        track: Track { points, ..pdr.clone() },
        alternative,
        gnss,
        wifi,
        estimates,
        floor_stretches_changed,
        walls: wall_stats,
        wifi_device_offset_db: device_offset_db,
        aids,
        drift,
    })
}

/// What one aid gave a filter strategy's track.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AidUse {
    /// `gnss`, `wifi` or `checkpoints`.
    pub aid: &'static str,
    /// Fixes it offered (GNSS: every raw fix; WiFi: every scan the map located).
    pub offered: usize,
    /// Fixes the filter used.
    pub used: usize,
    /// Median standard deviation per axis the filter gave the used ones, metres: their
    /// claim, or more where the source's fixes scattered more than they claimed.
    pub median_sd_m: Option<f64>,
}

impl AidUse {
    fn of(aid: &'static str, offered: usize, used_sd: impl Iterator<Item = f64>) -> Self {
        let mut sd: Vec<f64> = used_sd.collect();
        sd.sort_by(f64::total_cmp);
        AidUse { aid, offered, used: sd.len(), median_sd_m: sd.get(sd.len() / 2).copied() }
    }
}

/// Step-length calibration from a session's checkpoints (for the walker profile): runs of
/// straight checkpoint-to-checkpoint walks pooled to ≥ 15 m. `None` without one.
pub fn calibrate_from_checkpoints(session: &Session, pdr: &Track) -> Option<StepCalibration> {
    let frame = TrackFrame::of(pdr);
    let anchors: Vec<(f64, f64, f64)> = session.checkpoints.iter().filter_map(|c| frame.place(&c.pos).map(|(e, n)| (c.t, e, n))).collect();
    calibrate(&pdr.points, &anchors, 0.0)
}

/// Step-length calibration from the GNSS fixes a correction used, keeping those reporting
/// an accuracy of `max_accuracy_m` or better (10 m is a phone outdoors with a clear sky).
pub fn calibrate_from_gnss(pdr: &Track, corrected: &Corrected, max_accuracy_m: f64) -> Option<StepCalibration> {
    let anchors: Vec<(f64, f64, f64)> = corrected
        .gnss
        .iter()
        .filter(|v| v.used && v.accuracy_m.is_some_and(|a| a <= max_accuracy_m))
        .filter_map(|v| Some((v.t, v.east_m?, v.north_m?)))
        .collect();
    calibrate(&pdr.points, &anchors, calibrate::MIN_SEGMENT_M)
}

/// Step-length calibration against a corrected track (a fused track that WiFi fixes or a
/// floor plan's walls moved): its positions every [`calibrate::MIN_SEGMENT_M`] of its own
/// path are the anchors. Only as good as the correction; the caller decides whether to trust
/// it (the server uses it when the session has no checkpoint and no good GNSS stretch).
pub fn calibrate_from_corrected(pdr: &Track, corrected: &Track) -> Option<StepCalibration> {
    let mut anchors: Vec<(f64, f64, f64)> = Vec::new();
    let mut since = 0.0;
    let mut prev: Option<&crate::track::TrackPoint> = None;
    for p in &corrected.points {
        if let Some(q) = prev {
            since += (p.east_m - q.east_m).hypot(p.north_m - q.north_m);
        }
        if anchors.is_empty() || since >= calibrate::MIN_SEGMENT_M {
            anchors.push((p.t, p.east_m, p.north_m));
            since = 0.0;
        }
        prev = Some(p);
    }
    calibrate(&pdr.points, &anchors, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_against_a_corrected_track_finds_its_scale() {
        // PDR: 120 steps of 0.6 m due east at 2 Hz; the corrected track walked the same
        // line with 0.75 m steps (say the walls and WiFi said so).
        let line = |l: f64| crate::track::Track {
            points: (0..=120)
                .map(|i| crate::track::TrackPoint {
                    t: i as f64 * 0.5,
                    east_m: l * i as f64,
                    north_m: 0.0,
                    up_m: None,
                    floor: None,
                    heading_deg: 90.0,
                    step_length_m: (i > 0).then_some(l),
                })
                .collect(),
            ..crate::track::Track::empty(crate::track::System::B)
        };
        let c = calibrate_from_corrected(&line(0.6), &line(0.75)).unwrap();
        assert!((c.scale - 1.25).abs() < 1e-9, "{c:?}");
        assert!(c.true_distance_m >= 75.0, "{c:?}");
    }

    #[test]
    fn a_plan_the_walk_contradicts_leaves_the_dead_reckoned_track() {
        // North–south walls 1 m apart without a door across a walk due east (see
        // `particles::tests::rooms`), as a local plan whose metres are its coordinates
        // (points at the corners fix the extent).
        let lines: Vec<String> = (1..=30).map(|i| format!("[[{i},0],[{i},40]]")).collect();
        let gj = format!(
            r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","properties":{{}},"geometry":{{"type":"MultiLineString","coordinates":[{}]}}}},{{"type":"Feature","properties":{{}},"geometry":{{"type":"MultiPoint","coordinates":[[0,0],[40,40]]}}}}]}}"#,
            lines.join(",")
        );
        let plan = FloorPlan::from_geojson(&gj, Some((40.0, 40.0))).unwrap();
        let pdr = crate::track::Track {
            frame: crate::track::Frame::LogLocal,
            points: (0..=40)
                .map(|i| TrackPoint {
                    t: i as f64 * 0.5,
                    east_m: 0.3 + 0.7 * i as f64,
                    north_m: 20.0,
                    up_m: None,
                    floor: None,
                    heading_deg: 90.0,
                    step_length_m: (i > 0).then_some(0.7),
                })
                .collect(),
            ..crate::track::Track::empty(crate::track::System::B)
        };
        let opts = CorrectOptions { strategy: Strategy::Plan, ..Default::default() };
        let c = correct_with(&Session::default(), &pdr, Aids { radio_map: None, floor_plan: Some(&plan) }, &opts).unwrap();
        let w = c.walls.unwrap();
        // 32 of 40 steps contradicted (`particles`' test of the same walls).
        assert!(w.contradicted_share() >= 0.75 && w.plan_trust == 0.0, "{w:?}");
        for (a, b) in c.track.points.iter().zip(&pdr.points) {
            assert!((a.east_m - b.east_m).abs() < 1e-9 && (a.north_m - b.north_m).abs() < 1e-9, "{a:?} {b:?}");
        }
    }

    #[test]
    fn strategy_names_round_trip_through_fromstr_display_and_serde() {
        for s in Strategy::ALL {
            assert_eq!(s.to_string().parse::<Strategy>().unwrap(), s);
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{s}\""));
            assert_eq!(serde_json::from_str::<Strategy>(&json).unwrap(), s);
        }
        assert_eq!("Fused+Checkpoints".parse::<Strategy>().unwrap(), Strategy::FusedCheckpoints);
        assert!("kalman".parse::<Strategy>().unwrap_err().contains("kalman"));
    }

    #[test]
    fn only_checkpoint_strategies_see_later_checkpoints() {
        let cp =
            |t| Checkpoint { t, pos: crate::session::CheckpointPos::Local { east_m: t, north_m: 0.0 }, floor: None, label: None, up_m: None, walked_m: None };
        let s = Session { checkpoints: vec![cp(0.0), cp(1.0), cp(2.0)], ..Session::default() };
        for st in Strategy::ALL {
            let n = Sources::for_strategy(&s, st).checkpoint_count();
            assert_eq!(n, if st.reads_checkpoints() { 3 } else { 1 }, "{st}");
        }
    }
}
