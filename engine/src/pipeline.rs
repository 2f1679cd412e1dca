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
use crate::steps::{self, DetectorParams};
use crate::track::{Frame, System, Track, TrackPoint};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Where the track starts.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Start {
    /// The log's first checkpoint, at its time.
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
    Fixed { deg: f64 },
    Off,
}

/// Everything the pipeline can be told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackOptions {
    pub system: System,
    pub start: Start,
    pub step_length: StepLengthModel,
    pub detector: DetectorParams,
    pub height: HeightParams,
    pub heading: HeadingParams,
    pub declination: Declination,
    /// Where the up direction (for vertical acceleration and the compass) comes from.
    pub attitude: AttitudeMode,
    /// The rest detector and the gyro-bias estimate it feeds (`AttitudeMode::Auto`).
    #[serde(default)]
    pub rest: RestSettings,
}

impl Default for TrackOptions {
    fn default() -> Self {
        TrackOptions {
            system: System::B,
            start: Start::FirstCheckpoint,
            step_length: StepLengthModel::default(),
            detector: DetectorParams::default(),
            height: HeightParams::default(),
            heading: HeadingParams::default(),
            declination: Declination::Auto,
            attitude: AttitudeMode::default(),
            rest: RestSettings::default(),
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
    #[error("the log has no checkpoints to start from; give a start position (--start LAT,LON)")]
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
}

/// A track and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackOutput {
    pub track: Track,
    pub diagnostics: Diagnostics,
}

struct Origin {
    t: f64,
    east: f64,
    north: f64,
    frame: Frame,
    anchor: Option<Geodetic>,
    floor: Option<i32>,
}

fn origin(session: &Session, start: &Start, t_first: f64) -> Result<Origin, PipelineError> {
    match *start {
        Start::Geodetic { lat, lon } => Ok(Origin {
            t: t_first,
            east: 0.0,
            north: 0.0,
            frame: Frame::StartRelative,
            anchor: Some(Geodetic { lat_deg: lat, lon_deg: lon, height_m: 0.0 }),
            floor: None,
        }),
        Start::FirstCheckpoint => {
            let cp = session.checkpoints.first().ok_or(PipelineError::NoStart)?;
            Ok(match cp.pos {
                CheckpointPos::Local { east_m, north_m } => Origin {
                    t: cp.t,
                    east: east_m,
                    north: north_m,
                    frame: Frame::LogLocal,
                    anchor: None,
                    floor: cp.floor,
                },
                CheckpointPos::Geodetic { lat, lon } => Origin {
                    t: cp.t,
                    east: 0.0,
                    north: 0.0,
                    frame: Frame::StartRelative,
                    anchor: Some(Geodetic { lat_deg: lat, lon_deg: lon, height_m: 0.0 }),
                    floor: cp.floor,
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
fn mean_heading(h: &[f64], lo: usize, hi: usize) -> f64 {
    let hi = hi.clamp(lo + 1, h.len());
    let lo = lo.min(hi - 1);
    let (s, c) = h[lo..hi].iter().fold((0.0, 0.0), |a, x| {
        let r = x.to_radians();
        (a.0 + r.sin(), a.1 + r.cos())
    });
    crate::orientation::quat::wrap_360(s.atan2(c).to_degrees())
}

/// Declination at the anchor, if asked for and possible.
fn declination(opts: &Declination, anchor: Option<&Geodetic>, session: &Session) -> Option<f64> {
    match *opts {
        Declination::Off => None,
        Declination::Fixed { deg } => Some(deg),
        Declination::Auto => {
            let a = anchor?;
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
        .or_else(|| session.meta.clock_unix_offset_s)
        .or_else(|| session.accel.first().map(|s| s.t).filter(|t| *t > 946_684_800.0))?;
    Some(1970.0 + unix / (365.2425 * 86400.0))
}

/// Make a track from a session.
pub fn track(session: &Session, opts: &TrackOptions) -> Result<TrackOutput, PipelineError> {
    if !session.has_motion() {
        return Err(PipelineError::NoMotion(
            "the log needs an accelerometer (or step events) and a gyroscope, magnetometer or orientation sensor".into(),
        ));
    }
    // Live sessions carry step events and azimuth but no raw IMU: System A walks on those.
    let (imu, astats) = if opts.system == System::A && align::events_only(session) {
        (align::event_grid(session)?, align::AlignStats::default())
    } else {
        align::align(session)?
    };
    let t_first = imu.t.first().copied().unwrap_or(0.0);
    let org = origin(session, &opts.start, t_first)?;
    let decl = declination(&opts.declination, org.anchor.as_ref(), session);

    let att = attitude::estimate_with(&imu, opts.attitude, &opts.rest).map_err(|e| PipelineError::Filter(e.to_string()))?;

    // Steps.
    let (step_times, ranges, step_source): (Vec<f64>, Vec<f64>, &'static str) =
        if opts.system == System::A && !session.step_events.is_empty() {
            (session.step_events.clone(), vec![f64::NAN; session.step_events.len()], "android step detector")
        } else {
            let vert = vertical_accel(&imu, &att.up);
            let sos = crate::dsp::step_bandpass(imu.fs).map_err(|e| PipelineError::Filter(e.to_string()))?;
            let filtered = crate::dsp::sosfiltfilt(&sos, &vert).map_err(|e| PipelineError::Filter(e.to_string()))?;
            let det = steps::detect(&imu.t, &filtered, &opts.detector);
            (det.iter().map(|s| s.t).collect(), det.iter().map(|s| s.range).collect(), "krok peak/valley detector")
        };

    // Heading per sample.
    let (head, heading_source) = match opts.system {
        System::B => {
            let (h, note) = heading::walking_heading(&imu, &att, session, &opts.heading);
            (h, format!("{}; {note}", att.source))
        }
        System::A => (heading::system_a_heading(&imu, &att, session, &opts.heading), format!("complementary filter (compass + gyro); {}", att.source)),
    };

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
    let rel = HeightSeries {
        t: hs.t.clone(),
        up_m: hs.up_m.iter().map(|h| h - hs.at(org.t).unwrap_or(0.0)).collect(),
    };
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
    let mut out_steps = Vec::with_capacity(step_times.len());
    let mut before = 0;
    let idx_at = |t: f64| imu.t.partition_point(|&x| x < t).min(imu.t.len().saturating_sub(1));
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
        let len = opts.step_length.length(&StepFeatures { period_s: period, accel_range: ranges[i] });
        let lo = idx_at(prev.map_or(t - period, |p| p.max(t - 1.0)));
        let hi = idx_at(t) + 1;
        out_steps.push(Step {
            t,
            length_m: len,
            heading_deg: crate::orientation::quat::wrap_360(mean_heading(&head, lo, hi) + decl.unwrap_or(0.0)),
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
        heading_deg: crate::orientation::quat::wrap_360(head[idx_at(org.t)] + decl.unwrap_or(0.0)),
        step_length_m: None,
    };
    let points = dead_reckoning::integrate(start_point, &out_steps);
    let track = Track {
        system: opts.system,
        frame: org.frame,
        anchor: org.anchor,
        anchor_offset: (org.east, org.north),
        declination_deg: decl,
        points,
    };
    Ok(TrackOutput {
        diagnostics: Diagnostics {
            grid_hz: imu.fs,
            repeated_gyro_dropped: astats.repeated_gyro,
            steps_detected: step_times.len(),
            steps_before_start: before,
            step_source,
            heading_source,
            declination_deg: decl,
            has_barometer: has_baro,
        },
        track,
    })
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
