//! One typed session: every stream a phone log can carry, time-sorted, on one clock.
//!
//! All times are seconds (`f64`) on the log's own clock (the clock its checkpoint lines use):
//! MSFT unix ms / 1000, IPIN AppTimestamp, native ns / 1e9, GnssLogger and Sensor Logger
//! Unix seconds. Vectors use Android device axes (X right, Y top edge, Z out of the screen).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The log formats Krok reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// The thesis's per-sensor CSV files (`YYYY-MM-DD--HH-MM-SS-SENSORNAME.csv`).
    Native,
    /// Microsoft Indoor Location Competition 2.0 path files.
    Msft,
    /// IPIN competition GetSensorData logs.
    Ipin,
    /// Google GnssLogger text logs.
    Gnsslogger,
    /// Sensor Logger (tszheichoi) zip or folder of CSV files.
    Sensorlogger,
    /// Oxford Step Counter recordings: headerless `accelerometer.csv` and the foot-contact
    /// truth `stepcounter.csv`.
    Oxford,
    /// HuMoLiRe (Ghaoui et al.): a folder or zip of Senslogs text files with keypoints.
    Humolire,
}

impl Format {
    pub const ALL: [Format; 7] = [Format::Native, Format::Msft, Format::Ipin, Format::Gnsslogger, Format::Sensorlogger, Format::Oxford, Format::Humolire];

    pub fn name(self) -> &'static str {
        match self {
            Format::Native => "native",
            Format::Msft => "msft",
            Format::Ipin => "ipin",
            Format::Gnsslogger => "gnsslogger",
            Format::Sensorlogger => "sensorlogger",
            Format::Oxford => "oxford",
            Format::Humolire => "humolire",
        }
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Format::ALL.into_iter().find(|f| f.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
            let names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
            format!("unknown format `{s}` (expected one of {})", names.join(", "))
        })
    }
}

/// A 3-axis sample (accelerometer m/s² with gravity, gyroscope rad/s, magnetometer µT).
///
/// `sensor_t` is the sensor's own timestamp where the format has one (IPIN SensorTimestamp,
/// GnssLogger elapsedRealtimeNanos), else equal to `t`. Its differences are the true sampling
/// intervals; `align` maps it onto the session clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vec3Sample {
    pub t: f64,
    pub sensor_t: f64,
    pub v: Vector3<f64>,
}

/// An uncalibrated 3-axis sample with the bias the phone estimated (calibrated = raw − bias).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UncalSample {
    pub t: f64,
    pub sensor_t: f64,
    pub raw: Vector3<f64>,
    pub bias: Vector3<f64>,
}

/// A scalar sample (pressure in hPa).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarSample {
    pub t: f64,
    pub sensor_t: f64,
    pub value: f64,
}

/// The phone's own orientation estimate: Android TYPE_ORIENTATION, rotation vector, IPIN
/// AHRS, GnssLogger OrientationDeg, Sensor Logger Orientation/Compass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationSample {
    pub t: f64,
    pub sensor_t: f64,
    /// Compass azimuth of device +Y, degrees clockwise from magnetic north, 0..360.
    pub azimuth_deg: f64,
    pub pitch_deg: Option<f64>,
    pub roll_deg: Option<f64>,
    /// Device-to-ENU rotation where the source gives a full attitude (rotation vector).
    pub quat: Option<UnitQuaternion<f64>>,
}

/// A GNSS (or network / fused provider) fix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GnssFix {
    /// When the log recorded it, on the session clock.
    pub t: f64,
    /// The fix's own UTC time (Unix seconds) where the log gives it; a stale provider shows
    /// here as a time older than the previous fix's.
    pub fix_time_unix: Option<f64>,
    pub provider: String,
    pub lat: f64,
    pub lon: f64,
    pub alt_m: Option<f64>,
    /// Android accuracy: radius of 68 % confidence, metres.
    pub accuracy_m: Option<f64>,
    pub speed_mps: Option<f64>,
    pub bearing_deg: Option<f64>,
    pub satellites_in_view: Option<u16>,
    pub satellites_used: Option<u16>,
}

/// One access point heard in a WiFi scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WifiReading {
    /// Lower-case `aa:bb:cc:dd:ee:ff` (or the log's anonymised id, lower-cased).
    pub bssid: String,
    pub ssid: String,
    pub rssi_dbm: f64,
    pub frequency_mhz: Option<f64>,
    /// How old the reading was when the scan was logged (MSFT `lastseen`), seconds.
    pub age_s: Option<f64>,
}

/// The readings of one scan, logged at one time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WifiScan {
    pub t: f64,
    pub readings: Vec<WifiReading>,
}

/// A Bluetooth LE beacon sighting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BleReading {
    pub t: f64,
    pub mac: String,
    pub uuid: Option<String>,
    pub major: Option<u32>,
    pub minor: Option<u32>,
    pub rssi_dbm: f64,
    pub tx_power_dbm: Option<f64>,
    /// `major_minor` as logged when they are not numbers: Kaggle's copy of the MSFT data
    /// hashes them into hex strings, which still identify the beacon.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beacon_id: Option<String>,
}

/// Where a checkpoint is: in the log's local metric frame, or on the Earth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum CheckpointPos {
    /// Metres in the log's own frame (MSFT waypoints: x east, y north).
    Local { east_m: f64, north_m: f64 },
    /// WGS84 degrees.
    Geodetic { lat: f64, lon: f64 },
}

/// A ground-truth point: where the walker was at time `t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub t: f64,
    pub pos: CheckpointPos,
    pub floor: Option<i32>,
    pub label: Option<String>,
    /// Height above the session's start level, metres, where the truth knows it (survey,
    /// simulator); per-segment reports compare the barometer's height change with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up_m: Option<f64>,
    /// True distance walked (horizontal, along the path) from the log's start to here,
    /// metres, where the truth knows it (the simulator's per-step truth, a checkpoints
    /// file's `walked_m`): a segment's true length is the difference of its two ends', where
    /// the straight line between them is only a lower bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walked_m: Option<f64>,
}

/// What the log says about itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    pub format: Option<Format>,
    pub device: Option<String>,
    pub site: Option<String>,
    pub floor_name: Option<String>,
    /// Unix time (s) of `t = 0` when the log clock is not Unix time itself (IPIN), if known.
    pub clock_unix_offset_s: Option<f64>,
    /// Where `clock_unix_offset_s` comes from (GNSS UTC, a header start time, the client).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_source: Option<crate::clock::ClockSource>,
    /// Walking direction at the first checkpoint, degrees clockwise from the checkpoints'
    /// north (HuMoLiRe's `starting_heading`): anchors the heading of a log without compass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_heading_deg: Option<f64>,
    /// Who walked, as the log names them (HuMoLiRe: the participant number).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walker: Option<String>,
    /// The walker's body height, metres, where the log says (for step-length models).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walker_height_m: Option<f64>,
}

/// Every stream of one recording. Each `Vec` is sorted by `t` with exact duplicates removed
/// (see [`Session::finish`]).
#[derive(Debug, Clone, Default)]
pub struct Session {
    pub meta: SessionMeta,
    pub accel: Vec<Vec3Sample>,
    pub accel_uncal: Vec<UncalSample>,
    pub gyro: Vec<Vec3Sample>,
    pub gyro_uncal: Vec<UncalSample>,
    pub mag: Vec<Vec3Sample>,
    pub mag_uncal: Vec<UncalSample>,
    pub pressure: Vec<ScalarSample>,
    pub orientation: Vec<OrientationSample>,
    /// Android step-detector events (times).
    pub step_events: Vec<f64>,
    pub gnss: Vec<GnssFix>,
    pub wifi: Vec<WifiScan>,
    pub ble: Vec<BleReading>,
    pub checkpoints: Vec<Checkpoint>,
    /// Ground-truth step times (a foot-contact device, the simulator's per-step truth), on
    /// the session clock; empty when the log has none.
    pub true_steps: Vec<f64>,
}

/// Anything with a session-clock time.
pub trait Timed {
    fn t(&self) -> f64;
}

macro_rules! timed {
    ($($ty:ty),*) => { $(impl Timed for $ty { fn t(&self) -> f64 { self.t } })* };
}
timed!(Vec3Sample, UncalSample, ScalarSample, OrientationSample, GnssFix, WifiScan, BleReading, Checkpoint);
impl Timed for f64 {
    fn t(&self) -> f64 {
        *self
    }
}

/// Counts of what sorting and de-duplication changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CleanupCounts {
    /// Records that arrived out of time order (before the previous record of their stream).
    pub out_of_order: u64,
    /// Exact duplicates dropped (same time and value as the record before).
    pub duplicates: u64,
}

/// Stable sort by `t`, then drop records equal to their predecessor.
fn sort_dedup<T: Timed + PartialEq>(v: &mut Vec<T>, counts: &mut CleanupCounts) {
    let late = v.windows(2).filter(|w| w[1].t() < w[0].t()).count() as u64;
    counts.out_of_order += late;
    if late > 0 {
        v.sort_by(|a, b| a.t().total_cmp(&b.t()));
    }
    let before = v.len();
    v.dedup();
    counts.duplicates += (before - v.len()) as u64;
}

impl Session {
    /// Roughly how much memory the session holds (its records and strings), for caches that
    /// are bounded by bytes.
    pub fn approx_bytes(&self) -> usize {
        fn v<T>(x: &[T]) -> usize {
            std::mem::size_of_val(x)
        }
        let wifi: usize = self
            .wifi
            .iter()
            .map(|s| {
                std::mem::size_of::<WifiScan>() + s.readings.iter().map(|r| std::mem::size_of::<WifiReading>() + r.bssid.len() + r.ssid.len()).sum::<usize>()
            })
            .sum();
        std::mem::size_of::<Session>()
            + v(&self.accel)
            + v(&self.accel_uncal)
            + v(&self.gyro)
            + v(&self.gyro_uncal)
            + v(&self.mag)
            + v(&self.mag_uncal)
            + v(&self.pressure)
            + v(&self.orientation)
            + v(&self.step_events)
            + v(&self.gnss)
            + wifi
            + self.ble.iter().map(|b| std::mem::size_of_val(b) + b.mac.len() + b.uuid.as_ref().map_or(0, String::len)).sum::<usize>()
            + v(&self.checkpoints)
            + v(&self.true_steps)
    }

    /// Append every stream of `part` (parsed from another file of the same log) to this
    /// one; `meta` stays this session's. Call [`Session::finish`] after the last part.
    pub fn absorb(&mut self, part: Session) {
        // Destructured in full: a new stream cannot be forgotten here.
        let Session {
            meta: _,
            accel,
            accel_uncal,
            gyro,
            gyro_uncal,
            mag,
            mag_uncal,
            pressure,
            orientation,
            step_events,
            gnss,
            wifi,
            ble,
            checkpoints,
            true_steps,
        } = part;
        fn app<T>(to: &mut Vec<T>, mut from: Vec<T>) {
            if to.is_empty() {
                *to = from;
            } else {
                to.append(&mut from);
            }
        }
        app(&mut self.accel, accel);
        app(&mut self.accel_uncal, accel_uncal);
        app(&mut self.gyro, gyro);
        app(&mut self.gyro_uncal, gyro_uncal);
        app(&mut self.mag, mag);
        app(&mut self.mag_uncal, mag_uncal);
        app(&mut self.pressure, pressure);
        app(&mut self.orientation, orientation);
        app(&mut self.step_events, step_events);
        app(&mut self.gnss, gnss);
        app(&mut self.wifi, wifi);
        app(&mut self.ble, ble);
        app(&mut self.checkpoints, checkpoints);
        app(&mut self.true_steps, true_steps);
    }

    /// Sort every stream by time and drop exact duplicates. Parsers call this last.
    pub fn finish(&mut self) -> CleanupCounts {
        let mut c = CleanupCounts::default();
        sort_dedup(&mut self.accel, &mut c);
        sort_dedup(&mut self.accel_uncal, &mut c);
        sort_dedup(&mut self.gyro, &mut c);
        sort_dedup(&mut self.gyro_uncal, &mut c);
        sort_dedup(&mut self.mag, &mut c);
        sort_dedup(&mut self.mag_uncal, &mut c);
        sort_dedup(&mut self.pressure, &mut c);
        sort_dedup(&mut self.orientation, &mut c);
        sort_dedup(&mut self.step_events, &mut c);
        sort_dedup(&mut self.gnss, &mut c);
        sort_dedup(&mut self.wifi, &mut c);
        sort_dedup(&mut self.ble, &mut c);
        sort_dedup(&mut self.checkpoints, &mut c);
        // Two feet can touch down in one foot-contact line: equal true step times are two
        // steps, so they are sorted but never de-duplicated.
        self.true_steps.sort_by(f64::total_cmp);
        c
    }

    /// Whether the session has enough to walk on: an accelerometer (for steps) or step
    /// events, and a heading source (gyroscope, magnetometer or orientation).
    /// Uncalibrated streams count: alignment falls back to them (raw − bias).
    pub fn has_motion(&self) -> bool {
        let steps = self.accel.len() >= 2 || self.accel_uncal.len() >= 2 || !self.step_events.is_empty();
        let heading = self.gyro.len() >= 2 || self.gyro_uncal.len() >= 2 || self.mag.len() >= 2 || self.mag_uncal.len() >= 2 || !self.orientation.is_empty();
        steps && heading
    }

    /// First and last time of any motion stream.
    pub fn motion_span(&self) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut see = |a: Option<f64>, b: Option<f64>| {
            if let (Some(a), Some(b)) = (a, b) {
                lo = lo.min(a);
                hi = hi.max(b);
            }
        };
        see(self.accel.first().map(|s| s.t), self.accel.last().map(|s| s.t));
        see(self.gyro.first().map(|s| s.t), self.gyro.last().map(|s| s.t));
        see(self.mag.first().map(|s| s.t), self.mag.last().map(|s| s.t));
        see(self.accel_uncal.first().map(|s| s.t), self.accel_uncal.last().map(|s| s.t));
        see(self.gyro_uncal.first().map(|s| s.t), self.gyro_uncal.last().map(|s| s.t));
        see(self.mag_uncal.first().map(|s| s.t), self.mag_uncal.last().map(|s| s.t));
        (lo <= hi).then_some((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: f64, x: f64) -> Vec3Sample {
        Vec3Sample { t, sensor_t: t, v: Vector3::new(x, 0.0, 0.0) }
    }

    #[test]
    fn finish_sorts_and_drops_exact_duplicates_only() {
        let mut ses = Session { accel: vec![s(2.0, 1.0), s(1.0, 1.0), s(2.0, 1.0), s(2.0, 5.0)], ..Default::default() };
        let c = ses.finish();
        assert_eq!(c.out_of_order, 1);
        assert_eq!(c.duplicates, 1);
        let ts: Vec<_> = ses.accel.iter().map(|a| (a.t, a.v.x)).collect();
        assert_eq!(ts, vec![(1.0, 1.0), (2.0, 1.0), (2.0, 5.0)]);
    }

    #[test]
    fn uncalibrated_streams_alone_are_motion() {
        let u = |t| UncalSample { t, sensor_t: t, raw: Vector3::new(0.0, 0.0, 9.8), bias: Vector3::zeros() };
        let mut ses = Session { accel_uncal: vec![u(0.0), u(1.0)], ..Default::default() };
        assert!(!ses.has_motion(), "no heading source yet");
        ses.gyro_uncal = vec![u(0.0), u(1.0)];
        assert!(ses.has_motion());
        assert_eq!(ses.motion_span(), Some((0.0, 1.0)));
    }

    #[test]
    fn format_parses_case_insensitively_and_rejects_unknown() {
        assert_eq!("MSFT".parse::<Format>().unwrap(), Format::Msft);
        assert!("tcx".parse::<Format>().unwrap_err().contains("tcx"));
    }
}
