//! The whole chain: a session in, a track out.
//!
//! align → attitude (up direction) → steps → step length → heading → height → dead reckoning.

use crate::align::{self, AlignError, ImuSeries};
use crate::attitude::{self, AttitudeMode};
use crate::dead_reckoning::{self, Step};
use crate::geodesy::Geodetic;
use crate::heading::{self, HeadingParams};
use crate::height::{self, HeightParams, HeightSeries};
use crate::orientation::RestSettings;
use crate::session::{CheckpointPos, Session};
use crate::step_length::{StepFeatures, StepLengthModel};
use crate::steps::{self, AdaptiveParams, DetectorParams, StepDetector, StepSignal};
use crate::track::{Frame, System, Track, TrackPoint};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Where the track starts.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Start {
    /// The log's first checkpoint, at its time; a log without checkpoints starts at its
    /// first GNSS fix that passes the static gates (`correct::gnss_gate`), at the fix's time.
    #[default]
    FirstCheckpoint,
    /// A WGS84 position at the start of the log.
    Geodetic { lat: f64, lon: f64 },
}

impl std::str::FromStr for Start {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("first-checkpoint") {
            return Ok(Start::FirstCheckpoint);
        }
        let bad = || format!("bad start `{s}`: expected first-checkpoint or LAT,LON in degrees");
        let (a, b) = s.split_once(',').ok_or_else(bad)?;
        let lat: f64 = a.trim().parse().map_err(|_| bad())?;
        let lon: f64 = b.trim().parse().map_err(|_| bad())?;
        if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
            return Err(format!("bad start `{s}`: latitude must be within ±90 and longitude within ±180"));
        }
        Ok(Start::Geodetic { lat, lon })
    }
}

/// Magnetic declination handling.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Declination {
    /// From the World Magnetic Model once the position on Earth is known; none otherwise.
    #[default]
    Auto,
    Fixed {
        deg: f64,
    },
    Off,
}

impl std::str::FromStr for Declination {
    type Err = String;
    /// `auto`, `off`, or degrees east of true north (west negative).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Declination::Auto),
            "off" => Ok(Declination::Off),
            d => match d.parse::<f64>() {
                Ok(deg) if deg.is_finite() && (-180.0..=180.0).contains(&deg) => Ok(Declination::Fixed { deg }),
                _ => Err(format!("bad declination `{s}`: expected auto, off, or degrees east (west negative), −180–180")),
            },
        }
    }
}

/// Everything the pipeline can be told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackOptions {
    pub system: System,
    pub start: Start,
    pub step_length: StepLengthModel,
    /// System B's step detector, and the parameters of each.
    pub step_detector: StepDetector,
    pub detector: DetectorParams,
    pub adaptive: AdaptiveParams,
    pub height: HeightParams,
    pub heading: HeadingParams,
    pub declination: Declination,
    /// Where the up direction (for vertical acceleration and the compass) comes from.
    pub attitude: AttitudeMode,
    /// The walker's height, metres: scales the step-length model
    /// ([`crate::step_length::height_scale`]); `None`: the log's own (`SessionMeta`), else a
    /// walker of the reference height.
    #[serde(default)]
    pub walker_height_m: Option<f64>,
    /// The rest detector and the gyro-bias estimate it feeds (`AttitudeMode::Auto`).
    #[serde(default)]
    pub rest: RestSettings,
    /// Altitude of the start, metres (`--start-alt`, `start_alt_m`): with the barometer's
    /// change it gives the exports' absolute elevation. `None`: from GNSS altitudes if any.
    #[serde(default)]
    pub start_alt_m: Option<f64>,
    /// Where on Earth the site is, roughly, for a log with no geodetic position of its own
    /// (one in a floor plan's local metres, MSFT): the declination there turns the compass's
    /// magnetic north into the plan's true north. Nothing else uses it. Set from the floor
    /// plan by [`TrackOptions::sited_by`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site_location: Option<Geodetic>,
}

impl TrackOptions {
    /// These options with the site's location taken from its floor plan, unless given.
    pub fn sited_by(mut self, plan: Option<&crate::correct::FloorPlan>) -> Self {
        self.site_location = self.site_location.or_else(|| plan.and_then(crate::correct::FloorPlan::site));
        self
    }
}

impl Default for TrackOptions {
    fn default() -> Self {
        TrackOptions {
            system: System::B,
            start: Start::FirstCheckpoint,
            step_length: StepLengthModel::default(),
            step_detector: StepDetector::default(),
            detector: DetectorParams::default(),
            adaptive: AdaptiveParams::default(),
            height: HeightParams::default(),
            heading: HeadingParams::default(),
            declination: Declination::Auto,
            attitude: AttitudeMode::default(),
            walker_height_m: None,
            rest: RestSettings::default(),
            start_alt_m: None,
            site_location: None,
        }
    }
}

/// Why no track could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    #[error("no usable motion data: {0}")]
    NoMotion(String),
    #[error(transparent)]
    Align(#[from] AlignError),
    /// Each caller phrases how to give a start (the CLI's flag, the API's fields).
    #[error("the log has no checkpoint and no usable GNSS fix to start from, and no start position was given")]
    NoStart,
    #[error("the filters could not run: {0}")]
    Filter(String),
}

/// How the track was made (for reports and debugging).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnostics {
    pub grid_hz: f64,
    pub repeated_gyro_dropped: usize,
    pub steps_detected: usize,
    pub steps_before_start: usize,
    pub step_source: &'static str,
    /// Which attitude, gyro bias and compass made the heading, and why (`--attitude auto`
    /// chooses per log).
    pub heading_source: String,
    pub declination_deg: Option<f64>,
    pub has_barometer: bool,
    /// Where the track starts: `first checkpoint`, `first good GNSS fix` or `given position`.
    pub start_source: &'static str,
    /// Signs that the track is not what the log holds (motion but no steps, a heading with
    /// no reference), for the caller to show.
    pub warnings: Vec<String>,
    /// Every detected step's time, before the start too (for step-count evaluation).
    #[serde(skip)]
    pub step_times: Vec<f64>,
}

/// A track and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackOutput {
    pub track: Track,
    pub diagnostics: Diagnostics,
}

impl TrackOutput {
    /// Roughly how much memory the track and its diagnostics hold (for byte-bounded caches).
    pub fn approx_bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + std::mem::size_of_val(&self.track.points[..])
            + std::mem::size_of_val(&self.diagnostics.step_times[..])
            + self.diagnostics.warnings.iter().map(String::len).sum::<usize>()
    }
}

pub(crate) struct Origin {
    pub t: f64,
    pub east: f64,
    pub north: f64,
    pub frame: Frame,
    pub anchor: Option<Geodetic>,
    pub floor: Option<i32>,
    pub source: &'static str,
}

/// `span`: the IMU grid's first and last time (a start fix must fall inside it).
pub(crate) fn origin(session: &Session, start: &Start, span: (f64, f64)) -> Result<Origin, PipelineError> {
    match *start {
        Start::Geodetic { lat, lon } => Ok(Origin {
            t: span.0,
            east: 0.0,
            north: 0.0,
            frame: Frame::StartRelative,
            anchor: Some(Geodetic { lat_deg: lat, lon_deg: lon, height_m: 0.0 }),
            floor: None,
            source: "given position",
        }),
        Start::FirstCheckpoint => {
            let Some(cp) = session.checkpoints.first() else {
                let gates = crate::correct::GnssGates::default();
                let fix = crate::correct::gnss_gate::first_good_fix(&session.gnss, span, &gates).ok_or(PipelineError::NoStart)?;
                return Ok(Origin {
                    t: fix.t,
                    east: 0.0,
                    north: 0.0,
                    frame: Frame::StartRelative,
                    anchor: Some(Geodetic { lat_deg: fix.lat, lon_deg: fix.lon, height_m: 0.0 }),
                    floor: None,
                    source: "first good GNSS fix",
                });
            };
            Ok(match cp.pos {
                CheckpointPos::Local { east_m, north_m } => {
                    Origin { t: cp.t, east: east_m, north: north_m, frame: Frame::LogLocal, anchor: None, floor: cp.floor, source: "first checkpoint" }
                }
                CheckpointPos::Geodetic { lat, lon } => Origin {
                    t: cp.t,
                    east: 0.0,
                    north: 0.0,
                    frame: Frame::StartRelative,
                    anchor: Some(Geodetic { lat_deg: lat, lon_deg: lon, height_m: 0.0 }),
                    floor: cp.floor,
                    source: "first checkpoint",
                },
            })
        }
    }
}

/// Vertical (earth-frame) acceleration with gravity removed: a·up − |g|, where |g| is the
/// session's mean specific force along up (absorbs accelerometer scale error).
fn vertical_accel(imu: &ImuSeries, up: &[Vector3<f64>]) -> Vec<f64> {
    let a_up: Vec<f64> = imu.acc.iter().zip(up).map(|(a, u)| a.dot(u)).collect();
    let g = a_up.iter().sum::<f64>() / a_up.len().max(1) as f64;
    a_up.into_iter().map(|x| x - g).collect()
}

/// Circular mean of headings (degrees) over samples `lo..hi` (at least one sample).
pub(crate) fn mean_heading(h: &[f64], lo: usize, hi: usize) -> f64 {
    mean_heading_by(h.len(), |i| h[i], lo, hi)
}

/// [`mean_heading`] of a series read through `get` (`len` samples long), summed in the same
/// order, so the same bits.
pub(crate) fn mean_heading_by(len: usize, get: impl Fn(usize) -> f64, lo: usize, hi: usize) -> f64 {
    let hi = hi.clamp(lo + 1, len);
    let lo = lo.min(hi - 1);
    let (s, c) = (lo..hi).fold((0.0, 0.0), |a, i| {
        let r = get(i).to_radians();
        (a.0 + r.sin(), a.1 + r.cos())
    });
    crate::orientation::quat::wrap_360(s.atan2(c).to_degrees())
}

/// Declination at the anchor (else at the site), if asked for and possible.
pub(crate) fn declination(opts: &Declination, anchor: Option<&Geodetic>, site: Option<&Geodetic>, session: &Session) -> Option<f64> {
    match *opts {
        Declination::Off => None,
        Declination::Fixed { deg } => Some(deg),
        Declination::Auto => {
            let a = anchor.or(site)?;
            let year = session_year(session).unwrap_or(2025.0);
            crate::geodesy::declination_deg(a.lat_deg, a.lon_deg, a.height_m, crate::geodesy::wmm_date(year)).ok()
        }
    }
}

/// Decimal year of the session, from whatever Unix time the log carries.
fn session_year(session: &Session) -> Option<f64> {
    let unix = session
        .gnss
        .iter()
        .find_map(|f| f.fix_time_unix)
        .or(session.meta.clock_unix_offset_s)
        .or_else(|| session.accel.first().map(|s| s.t).filter(|t| *t > 946_684_800.0))?;
    Some(1970.0 + unix / (365.2425 * 86400.0))
}

/// Make a track from a session.
pub fn track(session: &Session, opts: &TrackOptions) -> Result<TrackOutput, PipelineError> {
    if !session.has_motion() {
        return Err(PipelineError::NoMotion("the log needs an accelerometer (or step events) and a gyroscope, magnetometer or orientation sensor".into()));
    }
    // Live sessions carry step events and azimuth but no raw IMU: System A walks on those.
    let (imu, astats) = if opts.system == System::A && align::events_only(session) {
        (align::event_grid(session)?, align::AlignStats::default())
    } else {
        align::align(session).map_err(|e| match e {
            AlignError::TooSparse(_) | AlignError::Gappy { .. } => PipelineError::NoMotion(e.to_string()),
            e => e.into(),
        })?
    };
    let t_first = imu.t.first().copied().unwrap_or(0.0);
    let t_last = imu.t.last().copied().unwrap_or(t_first);
    let org = origin(session, &opts.start, (t_first, t_last))?;
    // A compass-less log told its starting direction (HuMoLiRe) heads in the checkpoints'
    // frame, where magnetic declination has no meaning.
    let compassless = imu.mag.is_empty() && session.orientation.is_empty();
    let start_heading = session.meta.start_heading_deg.filter(|h| compassless && h.is_finite());
    let decl = if start_heading.is_some() { None } else { declination(&opts.declination, org.anchor.as_ref(), opts.site_location.as_ref(), session) };
    let mut warnings = Vec::new();
    if decl.is_none() && opts.declination == Declination::Auto && start_heading.is_none() && !compassless {
        // A local frame (MSFT) is usually true-north up; magnetic north may be degrees off it.
        warnings.push("headings are magnetic: nothing says where on Earth the log is, so no declination was applied (a floor plan in WGS84, a start LAT,LON or --declination DEG gives it)".to_string());
    }

    let att = attitude::estimate_with(&imu, opts.attitude, &opts.rest).map_err(|e| PipelineError::Filter(e.to_string()))?;

    // Steps.
    let (step_times, ranges, step_source): (Vec<f64>, Vec<f64>, &'static str) = if opts.system == System::A && !session.step_events.is_empty() {
        (session.step_events.clone(), vec![f64::NAN; session.step_events.len()], "android step detector")
    } else {
        detect_steps(&imu, &att, opts)?
    };

    // Heading per sample.
    let (mut head, mut heading_source) = match opts.system {
        System::B => {
            let (h, note) = heading::walking_heading(&imu, &att, session, &opts.heading);
            (h, format!("{}; {note}", att.source))
        }
        System::A => (heading::system_a_heading(&imu, &att, session, &opts.heading), format!("complementary filter (compass + gyro); {}", att.source)),
    };
    if let Some(h0) = start_heading {
        let at = session.checkpoints.first().map_or(org.t, |c| c.t);
        anchor_heading(&mut head, &imu.t, &step_times, at, h0);
        heading_source = format!("{}; gyro, anchored to the log's starting heading", att.source);
    } else if compassless {
        warnings.push(
            "the log has no magnetometer or orientation sensor and no starting heading: headings are relative to the phone's direction at the start"
                .to_string(),
        );
    }

    let idx_at = |t: f64| imu.t.partition_point(|&x| x < t).min(imu.t.len().saturating_sub(1));
    let step_warns = step_warnings(&imu, &step_times, step_source);
    let heading = Headings { idx_at: &idx_at, mean: &|_, lo, hi| mean_heading(&head, lo, hi), at: &|i| head[i] };
    walk(
        session,
        opts,
        &org,
        decl,
        Walked {
            step_times,
            ranges,
            step_source,
            heading_source,
            warnings,
            step_warnings: step_warns,
            grid_hz: imu.fs,
            repeated_gyro: astats.repeated_gyro,
            t_first,
        },
        &heading,
    )
}

/// The heading series however it was made (the whole pipeline's, or a live track's, which
/// holds only what the steps still need): sample index of a time, mean over a range (for step `i`), one sample.
pub(crate) struct Headings<'a> {
    pub idx_at: &'a dyn Fn(f64) -> usize,
    pub mean: &'a dyn Fn(usize, usize, usize) -> f64,
    pub at: &'a dyn Fn(usize) -> f64,
}

/// What [`walk`] takes besides the session and the heading.
pub(crate) struct Walked {
    pub step_times: Vec<f64>,
    pub ranges: Vec<f64>,
    pub step_source: &'static str,
    pub heading_source: String,
    pub warnings: Vec<String>,
    pub step_warnings: Vec<String>,
    pub grid_hz: f64,
    pub repeated_gyro: usize,
    pub t_first: f64,
}

/// Height, floors, step lengths and headings, dead reckoning: the track from the steps and
/// the heading (shared with [`crate::live_track`], so both make the same track).
pub(crate) fn walk(
    session: &Session,
    opts: &TrackOptions,
    org: &Origin,
    decl: Option<f64>,
    w: Walked,
    heading: &Headings<'_>,
) -> Result<TrackOutput, PipelineError> {
    let Walked { step_times, ranges, step_source, heading_source, mut warnings, step_warnings, grid_hz, repeated_gyro, t_first } = w;
    let idx_at = heading.idx_at;
    // Height.
    let has_baro = session.pressure.len() >= 2;
    let hs: HeightSeries = if has_baro {
        let smoothed = height::smooth_pressure(&session.pressure).map_err(|e| PipelineError::Filter(e.to_string()))?;
        height::relative_height(&smoothed, &opts.height)
    } else {
        HeightSeries::default()
    };
    // Floors: the start floor plus whole-storey height steps since the start (hysteresis).
    let floor_base = org.floor.or(has_baro.then_some(0));
    let rel = HeightSeries { t: hs.t.clone(), up_m: hs.up_m.iter().map(|h| h - hs.at(org.t).unwrap_or(0.0)).collect() };
    let floor_steps = height::floors(&rel, &opts.height);
    let floors_at = |t: f64| -> Option<i32> {
        let base = floor_base?;
        if floor_steps.is_empty() {
            return Some(base);
        }
        let i = rel.t.partition_point(|&x| x <= t).saturating_sub(1);
        Some(base + floor_steps[i])
    };

    // Step lengths and headings; drop steps before the start.
    let typical = typical_period(&step_times);
    // The walker's height: as told, else as the log says (HuMoLiRe's participants).
    let stature = crate::step_length::height_scale(opts.walker_height_m.or(session.meta.walker_height_m));
    let mut out_steps = Vec::with_capacity(step_times.len());
    let mut before = 0;
    for (i, &t) in step_times.iter().enumerate() {
        let prev = if i > 0 { Some(step_times[i - 1]) } else { None };
        let period = match prev {
            Some(p) if t - p <= 1.0 => t - p,
            _ => typical,
        };
        if t <= org.t {
            before += 1;
            continue;
        }
        let len = (stature * opts.step_length.length(&StepFeatures { period_s: period, accel_range: ranges[i] }))
            .clamp(crate::step_length::LENGTH_RANGE_M.0, crate::step_length::LENGTH_RANGE_M.1);
        let lo = idx_at(prev.map_or(t - period, |p| p.max(t - 1.0)));
        let hi = idx_at(t) + 1;
        out_steps.push(Step {
            t,
            length_m: len,
            heading_deg: crate::orientation::quat::wrap_360((heading.mean)(i, lo, hi) + decl.unwrap_or(0.0)),
            up_m: hs.at(t),
            floor: floors_at(t),
        });
    }
    let start_point = TrackPoint {
        t: org.t,
        east_m: org.east,
        north_m: org.north,
        up_m: hs.at(org.t),
        floor: floors_at(org.t),
        heading_deg: crate::orientation::quat::wrap_360((heading.at)(idx_at(org.t)) + decl.unwrap_or(0.0)),
        step_length_m: None,
    };
    let points = dead_reckoning::integrate(start_point, &out_steps);
    warnings.extend(step_warnings);
    if !step_times.is_empty() && before == step_times.len() {
        warnings.push(format!("all {} detected steps are before the start (t = {:.2}): the track stays at its start", before, org.t));
    }
    let mut track = Track {
        system: opts.system,
        frame: org.frame,
        anchor: org.anchor,
        anchor_offset: (org.east, org.north),
        declination_deg: decl,
        points,
        clock: crate::clock::Clock::of_session(session, t_first),
        start_altitude: None,
        correction: None,
    };
    track.start_altitude = crate::altitude::start_altitude(session, &track, opts.start_alt_m);
    Ok(TrackOutput {
        diagnostics: Diagnostics {
            grid_hz,
            repeated_gyro_dropped: repeated_gyro,
            steps_detected: step_times.len(),
            steps_before_start: before,
            step_source,
            heading_source,
            declination_deg: decl,
            has_barometer: has_baro,
            start_source: org.source,
            warnings,
            step_times,
        },
        track,
    })
}

/// Steps detected by System B's detector: times, peak-to-valley ranges, the source's name.
fn detect_steps(imu: &ImuSeries, att: &attitude::AttitudeSeries, opts: &TrackOptions) -> Result<(Vec<f64>, Vec<f64>, &'static str), PipelineError> {
    let filt = |e: crate::dsp::FilterError| PipelineError::Filter(e.to_string());
    let vert = vertical_accel(imu, &att.up);
    let sos = crate::dsp::step_bandpass(imu.fs).map_err(filt)?;
    let filtered = crate::dsp::sosfiltfilt(&sos, &vert).map_err(filt)?;
    let det = match opts.step_detector {
        StepDetector::Thesis => steps::detect(&imu.t, &filtered, &opts.detector),
        StepDetector::Adaptive => {
            let x = match opts.adaptive.signal {
                StepSignal::Vertical => vert,
                StepSignal::Magnitude => {
                    let m: Vec<f64> = imu.acc.iter().map(|a| a.norm()).collect();
                    let g = m.iter().sum::<f64>() / m.len().max(1) as f64;
                    m.into_iter().map(|v| v - g).collect()
                }
            };
            steps::adaptive::detect(&imu.t, imu.fs, &x, &filtered, &opts.adaptive).map_err(filt)?
        }
    };
    let source = match opts.step_detector {
        StepDetector::Thesis => "krok peak/valley detector",
        StepDetector::Adaptive => "krok adaptive detector",
    };
    Ok((det.iter().map(|s| s.t).collect(), det.iter().map(|s| s.range).collect(), source))
}

/// RMS of the acceleration magnitude's deviation from its mean above which a phone with no
/// steps is said to have moved, m/s²: well above a still phone's noise (~0.02–0.05), below
/// the gentlest walk's swing.
const MOVED_RMS: f64 = 0.2;

/// Warnings about the steps: none detected although the accelerometer moved, or none at all.
fn step_warnings(imu: &ImuSeries, step_times: &[f64], source: &str) -> Vec<String> {
    if !step_times.is_empty() {
        return Vec::new();
    }
    let m: Vec<f64> = imu.acc.iter().map(|a| a.norm()).collect();
    let mean = m.iter().sum::<f64>() / m.len().max(1) as f64;
    let rms = (m.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / m.len().max(1) as f64).sqrt();
    let secs = imu.t.last().zip(imu.t.first()).map_or(0.0, |(b, a)| b - a);
    // Gravity alone reads 9.81 m/s²: far from it, the units (or the stream) are wrong.
    let median = crate::stats::percentile(&m, 50.0).unwrap_or(f64::NAN);
    if !(7.0..=12.5).contains(&median) {
        return vec![format!(
            "no steps detected ({source}), and the accelerometer's median |a| is {median:.2} m/s² where gravity alone reads 9.81: are its units g, or is it acceleration without gravity?"
        )];
    }
    if rms >= MOVED_RMS {
        vec![format!("no steps detected ({source}) although the accelerometer moved (RMS {rms:.2} m/s² over {secs:.0} s): the track stays at its start")]
    } else {
        vec![format!("no steps detected ({source}): the phone barely moved (RMS {rms:.2} m/s² over {secs:.0} s)")]
    }
}

/// Steps alone, from the accelerometer (no heading source or start needed): for step
/// counting on accelerometer-only logs such as the Oxford recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct StepsOutput {
    pub times: Vec<f64>,
    pub source: &'static str,
    pub warnings: Vec<String>,
}

/// Detect System B's steps of a session (options: `step_detector`, `detector`, `adaptive`,
/// `attitude`).
pub fn steps(session: &Session, opts: &TrackOptions) -> Result<StepsOutput, PipelineError> {
    let (imu, _) = align::align(session)?;
    let att = attitude::estimate(&imu, opts.attitude).map_err(|e| PipelineError::Filter(e.to_string()))?;
    let (times, _, source) = detect_steps(&imu, &att, opts)?;
    let warnings = step_warnings(&imu, &times, source);
    Ok(StepsOutput { times, source, warnings })
}

/// Steps whose mean heading is set to a log's starting heading: the direction the walk
/// leaves the start in (the phone's yaw while standing there can differ), as HuMoLiRe's own
/// PDR anchors its first step.
const START_HEADING_STEPS: usize = 4;

/// Rotate `head` so that the first steps after `at` head `h0` (degrees; the instant `at`
/// itself when no step follows).
fn anchor_heading(head: &mut [f64], t: &[f64], steps: &[f64], at: f64, h0: f64) {
    if head.is_empty() {
        return;
    }
    let idx = |x: f64| t.partition_point(|&g| g < x).min(t.len() - 1);
    let after: Vec<f64> = steps.iter().copied().filter(|&s| s > at).take(START_HEADING_STEPS).collect();
    let now = match (after.first(), after.last()) {
        (Some(&a), Some(&b)) => {
            let period = if after.len() > 1 { (b - a) / (after.len() - 1) as f64 } else { 0.5 };
            mean_heading(head, idx(a - period), idx(b) + 1)
        }
        _ => head[idx(at)],
    };
    let shift = h0 - now;
    for h in head.iter_mut() {
        *h = crate::orientation::quat::wrap_360(*h + shift);
    }
}

/// Median step period of a walk (for steps without a previous one), 0.5 s by default.
fn typical_period(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.2 && *d <= 1.0).collect();
    if d.is_empty() {
        return 0.5;
    }
    let m = d.len() / 2;
    d.select_nth_unstable_by(m, f64::total_cmp);
    d[m]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declination_comes_from_the_anchor_else_the_site_else_none() {
        let ses = Session::default();
        let at = |lat_deg: f64, lon_deg: f64| Geodetic { lat_deg, lon_deg, height_m: 0.0 };
        let (prague, hangzhou) = (at(50.08, 14.42), at(30.30, 120.13));
        let auto = |anchor: Option<&Geodetic>, site: Option<&Geodetic>| declination(&Declination::Auto, anchor, site, &ses);
        // Prague is east of magnetic north (+4…+5°), Hangzhou west (−5…−6°; WMM2025 here).
        assert!(auto(Some(&prague), Some(&hangzhou)).is_some_and(|d| (3.0..7.0).contains(&d)), "the anchor wins");
        assert!(auto(None, Some(&hangzhou)).is_some_and(|d| (-7.0..-4.0).contains(&d)), "{:?}", auto(None, Some(&hangzhou)));
        assert_eq!(auto(None, None), None);
        assert_eq!(declination(&Declination::Off, None, Some(&hangzhou), &ses), None);
        assert_eq!(declination(&Declination::Fixed { deg: 2.5 }, None, None, &ses), Some(2.5));
    }

    #[test]
    fn declination_parses_auto_off_and_degrees() {
        assert_eq!("auto".parse::<Declination>(), Ok(Declination::Auto));
        assert_eq!("OFF".parse::<Declination>(), Ok(Declination::Off));
        assert_eq!("-5.7".parse::<Declination>(), Ok(Declination::Fixed { deg: -5.7 }));
        for bad in ["east", "200", "NaN", ""] {
            assert!(bad.parse::<Declination>().unwrap_err().contains("bad declination"), "{bad}");
        }
    }
}
