//! `krok simulate`: synthetic phone logs in Krok's native format with exact ground truth.
//!
//! A scenario (route + walker + phone + surroundings) is turned into timed steps and a
//! continuous true trajectory ([`walker`]); every sensor stream samples that trajectory on its
//! own jittered clock with the thesis's Galaxy S4 noise, biases and quirks. Pure: the result
//! is a list of `(file name, contents)`; the caller writes them.
//!
//! Files (prefix `YYYY-MM-DD--HH-MM-SS-`, the session start in UTC; see docs/native-format.md):
//! `accelerometer`, `gyroscope`, `magnetometer`, `pressure`, `orientation`, `stepdetector`,
//! `checkpoints`, `gnss` (outdoor scenarios), and the ground truth `truth` (per step) and
//! `truthpose` (10 Hz pose, attitude and gyro bias). Ingest reads the step times of `truth`
//! (`Session::true_steps`) and skips `truthpose`.

mod baro;
mod csv;
mod environment;
mod gnss;
mod gnsslogger;
mod imu;
mod noise;
mod phone;
mod route;
mod scenarios;
mod stepdetector;
mod truth;
mod walker;
mod world;

#[cfg(test)]
mod tests;

pub use environment::{Atmosphere, EarthField, MagPatch, Site};
pub use gnss::{GnssOptions, IndoorFixes, Multipath};
pub use gnsslogger::{ACCEL_BIAS, GnssLoggerLayout, MAG_BIAS, to_gnsslogger_uncal};
pub use phone::PhoneModel;
pub use route::{Item, Route, Segment, Shape, Staircase, Terrain};
pub use scenarios::{SCENARIOS, Scenario, ScenarioInfo, scenario};
pub use truth::{TruthCheckpoint, TruthStep};
pub use walker::{HandParams, WalkerParams};

use rand::Rng;
use thiserror::Error;

/// Why a simulation could not be made.
#[derive(Debug, Error, PartialEq)]
pub enum SimError {
    #[error("unknown scenario `{0}` (try --list)")]
    UnknownScenario(String),
    #[error("{0}")]
    Duration(String),
    #[error("route: {0}")]
    Route(String),
    #[error("magnetic field model: {0}")]
    Field(String),
    #[error("start time out of range: {0}")]
    Start(String),
    /// A phone or still-phase override out of range.
    #[error("{0}")]
    Phone(String),
}

/// What to simulate beyond the scenario itself.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    pub seed: u64,
    /// Target session length, seconds (see [`ScenarioInfo::duration`]).
    pub duration_s: Option<f64>,
    /// Session start, Unix ns; default 2017-05-04 10:21:07 UTC (the native-format example).
    pub start_unix_ns: Option<i64>,
    /// Override the scenario's GNSS: `Some(None)` switches it off, `Some(Some(o))` on.
    pub gnss: Option<Option<GnssOptions>>,
    /// Override the Earth field (e.g. [`EarthField::from_wmm`]).
    pub field: Option<EarthField>,
    /// Fraction of sensor rows swapped with their successor (real logs' out-of-order lines).
    pub out_of_order_fraction: f64,
    /// Override the gyro's constant bias about device Z, degrees per second (the thesis's
    /// phone: 0.5 °/s).
    pub gyro_bias_z_dps: Option<f64>,
    /// Override the gyro's scale factor on every axis (1.01: 1 % too much rotation).
    pub gyro_scale: Option<f64>,
    /// Override the still phase before the first step, seconds (scenarios draw 1–5 s).
    pub still_s: Option<f64>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            seed: 1,
            duration_s: None,
            start_unix_ns: None,
            gnss: None,
            field: None,
            out_of_order_fraction: 0.0,
            gyro_bias_z_dps: None,
            gyro_scale: None,
            still_s: None,
        }
    }
}

/// Default session start: 2017-05-04 10:21:07 UTC.
pub const DEFAULT_START_UNIX_NS: i64 = 1_493_893_267_000_000_000;

/// Everything known about the simulated session.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub scenario: &'static str,
    pub seed: u64,
    pub start_unix_ns: i64,
    /// Session length, seconds.
    pub duration_s: f64,
    /// Horizontal path length walked, metres.
    pub path_length_m: f64,
    pub steps: Vec<TruthStep>,
    pub checkpoints: Vec<TruthCheckpoint>,
    pub walker: WalkerParams,
    pub phone: PhoneModel,
    pub site: Site,
    pub field: EarthField,
    pub patches: Vec<MagPatch>,
    pub atmosphere: Atmosphere,
    pub floor_height_m: f64,
    pub gnss: Option<GnssOptions>,
}

/// A simulated session: native-format files and the truth behind them.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// `(file name, contents)`, e.g. `("2017-05-04--10-21-07-accelerometer.csv", "timestamp_ns,x,y,z\n…")`.
    pub files: Vec<(String, String)>,
    pub truth: Truth,
}

impl Simulation {
    /// The contents of the file for `sensor` (e.g. `"accelerometer"`), if written.
    pub fn file(&self, sensor: &str) -> Option<&str> {
        let suffix = format!("-{sensor}.csv");
        self.files.iter().find(|(n, _)| n.ends_with(&suffix)).map(|(_, c)| c.as_str())
    }
}

/// Simulate the named scenario (see [`SCENARIOS`]).
pub fn simulate(name: &str, opts: &SimOptions) -> Result<Simulation, SimError> {
    run(&scenario(name, opts)?, opts)
}

/// `YYYY-MM-DD--HH-MM-SS` of a Unix ns time (UTC).
pub fn file_prefix(unix_ns: i64) -> Result<String, SimError> {
    let bad = |e: String| SimError::Start(format!("{unix_ns}: {e}"));
    let t = time::OffsetDateTime::from_unix_timestamp_nanos(i128::from(unix_ns)).map_err(|e| bad(e.to_string()))?;
    t.format(time::macros::format_description!("[year]-[month]-[day]--[hour]-[minute]-[second]")).map_err(|e| bad(e.to_string()))
}

/// Simulate a (possibly hand-built) scenario.
pub fn run(sc: &Scenario, opts: &SimOptions) -> Result<Simulation, SimError> {
    let mut rng = noise::stream(opts.seed, "walker");
    let plan = walker::Plan::new(&sc.route, &sc.walker, sc.still_s, sc.end_still_s, &mut rng)?;
    let start_ns = opts.start_unix_ns.unwrap_or(DEFAULT_START_UNIX_NS);
    let w = world::World {
        plan: &plan,
        earth: sc.field.enu(),
        patches: &sc.patches,
        site: &sc.site,
        atmosphere: &sc.atmosphere,
        phone: &sc.phone,
        start_ns,
        seed: opts.seed,
    };
    // The big streams are independent (own random streams): make them side by side.
    let (accel, gyro, mag, orient) = std::thread::scope(|s| {
        let a = s.spawn(|| imu::accelerometer(&w));
        let g = s.spawn(|| imu::gyroscope(&w));
        let m = s.spawn(|| imu::magnetometer(&w));
        let o = imu::orientation(&w);
        (a.join(), g.join(), m.join(), o)
    });
    let lost = |_| SimError::Route("a sensor thread panicked".into());
    let mut streams: Vec<(&str, String)> = vec![
        ("accelerometer", accel.map_err(lost)?),
        ("gyroscope", gyro.map_err(lost)?),
        ("magnetometer", mag.map_err(lost)?),
        ("orientation", orient),
        ("pressure", baro::pressure(&w)),
        ("stepdetector", stepdetector::stepdetector(&w)),
    ];
    if let Some(g) = &sc.gnss {
        streams.push(("gnss", gnss::gnss(&w, g)));
    }
    if opts.out_of_order_fraction > 0.0 {
        let mut q = noise::stream(opts.seed, "quirks");
        for (_, text) in streams.iter_mut() {
            *text = swap_some_lines(text, opts.out_of_order_fraction, &mut q);
        }
    }
    let steps = truth::steps(&w);
    let checkpoints = truth::checkpoints(&w);
    streams.push(("checkpoints", truth::checkpoints_csv(&checkpoints)));
    streams.push(("truth", truth::steps_csv(&steps)));
    streams.push(("truthpose", truth::pose_csv(&w)));
    let prefix = file_prefix(start_ns)?;
    let files = streams.into_iter().map(|(n, c)| (format!("{prefix}-{n}.csv"), c)).collect();
    Ok(Simulation {
        files,
        truth: Truth {
            scenario: sc.name,
            seed: opts.seed,
            start_unix_ns: start_ns,
            duration_s: plan.t_end,
            path_length_m: plan.length_m(),
            steps,
            checkpoints,
            walker: sc.walker.clone(),
            phone: sc.phone.clone(),
            site: sc.site,
            field: sc.field,
            patches: sc.patches.clone(),
            atmosphere: sc.atmosphere,
            floor_height_m: sc.route.floor_height_m,
            gnss: sc.gnss.clone(),
        },
    })
}

/// Swap a fraction of data rows with the row after them (the header stays first).
fn swap_some_lines(text: &str, fraction: f64, rng: &mut rand::rngs::StdRng) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    let mut i = 1;
    while i + 1 < lines.len() {
        if rng.random_bool(fraction.clamp(0.0, 1.0)) {
            lines.swap(i, i + 1);
            i += 2;
        } else {
            i += 1;
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}
