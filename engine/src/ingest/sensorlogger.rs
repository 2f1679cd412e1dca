//! Sensor Logger (tszheichoi) exports: a zip or folder of per-sensor CSV files, `time` =
//! Unix nanoseconds, axis columns written `z,y,x` (read by name).
//!
//! Where each conversion comes from (github.com/tszheichoi/awesome-sensor-logger):
//! - UNITS.md: gravity m/s² (g = 9.80665); gyroscope rad/s; magnetometer µT; barometer
//!   `pressure` in mbar (= hPa); orientation `yaw,pitch,roll` in radians; `magneticBearing`
//!   (Compass) in degrees; Location `bearing`, `horizontalAccuracy`, `speed` negative =
//!   invalid. Accelerometer.csv is acceleration _without_ gravity, TotalAcceleration.csv
//!   _with_ it. Uncalibrated acceleration "On iOS … is in standard gravity (g), when
//!   Standardise Units & Frames is off (default)".
//! - Real iOS exports (an iPhone 12 walk that gave 0 steps read as documented): iOS writes
//!   TotalAcceleration.csv too, and its acceleration files are in g like CoreMotion's
//!   (Accelerometer.csv the user acceleration in g), while Gravity.csv is in m/s². So units
//!   are read from the data where gravity is in it: a median magnitude near 1 is g, near
//!   9.8 is m/s² (TotalAcceleration.csv, Gravity.csv); iOS's Accelerometer.csv is taken as
//!   g unless it moves too much for that (RMS over 0.5, i.e. 5 m/s² of user acceleration).
//! - COORDINATES.md / CROSSPLATFORM.md: same axis directions on both platforms but "a
//!   negative sign difference for all three axes" of acceleration and gravity (iOS: gravity
//!   −z when flat; Android: +z); gyroscope "consistent definitions". Orientation uses the
//!   `x-north-z-vertical` frame: iOS yaw is 0 when the device x axis points to TRUE north and
//!   grows counter-clockwise; Android yaw grows clockwise from MAGNETIC north, "east is +π/2"
//!   (i.e. getOrientation's azimuth of device +Y). iOS pitch has the opposite sign.
//!   "Standardise Units & Frames" = on makes iOS follow the Android definitions (units,
//!   signs, yaw), except true vs magnetic north.
//! - README.md "Accessing Recording Metadata": Metadata.csv `platform` is iOS or Android; its
//!   `standardisation` column is the toggle above.
//!
//! Krok's reading of the iOS yaw: CoreMotion's x-north-z-vertical attitude has yaw = 0 with
//! device +X at north, so device +Y (90° counter-clockwise of +X) then points west; the
//! compass azimuth of +Y is therefore 270° − yaw (true), and the WMM declination at the first
//! Location fix turns it magnetic. The iOS attitude quaternion is not passed on (which way
//! CoreMotion's rotation maps is not settled by the documentation; nothing downstream needs
//! it). The magnetometer has no documented platform difference.

use super::lines::text;
use super::report::{IngestError, Sink};
use super::rotation::{quat_from_rotation_vector, wrap360};
use super::table::{Cells, Table};
use super::{LogFile, group_wifi};
use crate::session::{GnssFix, OrientationSample, ScalarSample, Session, UncalSample, Vec3Sample, WifiReading};
use nalgebra::Vector3;

/// Standard gravity, as Sensor Logger assumes it (UNITS.md).
const G: f64 = 9.80665;

#[derive(Clone, Copy, PartialEq, Debug)]
enum Platform {
    Android,
    Ios,
}

/// What the recording says about its conventions.
#[derive(Clone, Copy)]
struct Conv {
    platform: Platform,
    standardised: bool,
}

impl Conv {
    /// iOS without standardisation: acceleration and gravity point the other way.
    fn accel_sign(self) -> f64 {
        if self.platform == Platform::Ios && !self.standardised { -1.0 } else { 1.0 }
    }
}

const FILES: [&str; 15] = [
    "metadata",
    "accelerometer",
    "totalacceleration",
    "gravity",
    "accelerometeruncalibrated",
    "gyroscope",
    "gyroscopeuncalibrated",
    "magnetometer",
    "magnetometeruncalibrated",
    "barometer",
    "orientation",
    "compass",
    "location",
    "pedometer",
    "wifi",
];

fn stem(path: &str) -> Option<String> {
    let base = path.rsplit(['/', '\\']).next().unwrap_or(path);
    let n = base.len().checked_sub(4)?;
    (base.is_char_boundary(n) && base[n..].eq_ignore_ascii_case(".csv")).then(|| base[..n].to_ascii_lowercase())
}

pub(crate) fn parse(files: &[&LogFile<'_>], s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    let mut tables: Vec<(String, Table<'_>)> = Vec::new();
    for f in files {
        match stem(&f.name) {
            Some(st) if FILES.contains(&st.as_str()) => {
                if let Some(t) = Table::open(&f.name, &f.data) {
                    sink.report.files.push(f.name.clone());
                    tables.push((st, t));
                }
            }
            _ => sink.ignore(format!("file:{}", f.name), 1),
        }
    }
    let get = |name: &str| tables.iter().find(|(n, _)| n == name).map(|(_, t)| t);
    // WiFi.csv is Android's alone (iOS writes TotalAcceleration.csv too).
    let conv = conventions(get("metadata"), get("wifi").is_some(), s, sink)?;

    let mut total: Vec<Vec3Sample> = Vec::new();
    let mut lin: Vec<Vec3Sample> = Vec::new();
    let mut grav: Vec<Vec3Sample> = Vec::new();
    for (name, tb) in &tables {
        let sign = conv.accel_sign();
        let (read, kept) = match name.as_str() {
            "metadata" => continue,
            "totalacceleration" => xyz(tb, sink, sign, &mut total)?,
            "accelerometer" => xyz(tb, sink, sign, &mut lin)?,
            "gravity" => xyz(tb, sink, sign, &mut grav)?,
            "gyroscope" => xyz(tb, sink, 1.0, &mut s.gyro)?,
            "magnetometer" => xyz(tb, sink, 1.0, &mut s.mag)?,
            "accelerometeruncalibrated" => {
                // iOS raw acceleration: g with the iOS sign, unless standardised.
                let k = if conv.platform == Platform::Ios && !conv.standardised { -G } else { 1.0 };
                uncal(tb, sink, k, &mut s.accel_uncal)?
            }
            "gyroscopeuncalibrated" => uncal(tb, sink, 1.0, &mut s.gyro_uncal)?,
            "magnetometeruncalibrated" => uncal(tb, sink, 1.0, &mut s.mag_uncal)?,
            "barometer" => barometer(tb, sink, s)?,
            "orientation" => orientation(tb, sink, conv, s)?,
            "compass" => {
                if get("orientation").is_some() {
                    // One orientation stream: the full attitude wins over the bearing alone.
                    sink.ignore(format!("file:{} (Orientation.csv used)", tb.file), 1);
                    continue;
                }
                compass(tb, sink, s)?
            }
            "location" => location(tb, sink, s)?,
            "pedometer" => pedometer(tb, sink, s)?,
            _ => wifi(tb, sink, s)?,
        };
        sink.report.lines_read += read;
        sink.report.records += kept;
    }
    assemble_accel(s, total, lin, grav, conv, sink);
    if conv.platform == Platform::Ios && get("orientation").is_some() {
        true_to_magnetic(s, sink);
    }
    Ok(())
}

/// Platform and standardisation from Metadata.csv, else inferred (iOS writes neither
/// TotalAcceleration.csv nor WiFi.csv), else assumed Android.
fn conventions(meta: Option<&Table<'_>>, android_only_files: bool, s: &mut Session, sink: &mut Sink<'_>) -> Result<Conv, IngestError> {
    let mut platform = None;
    let mut standardised = false;
    if let Some(tb) = meta {
        let (pl, st, dev) = (tb.col("platform"), tb.col("standardisation"), tb.col("device name"));
        tb.ignore_unknown_columns(
            &[
                "version",
                "device name",
                "recording epoch time",
                "recording time",
                "recording timezone",
                "platform",
                "appversion",
                "device id",
                "sensors",
                "samplerates",
                "sampleratems",
                "standardisation",
                "platform version",
            ],
            "column:Metadata.",
            sink,
        );
        let mut first = true;
        tb.rows(sink, |f| {
            if !first {
                return Ok(false);
            }
            first = false;
            let cell = |i: Option<usize>| i.and_then(|i| f.get(i)).map(|v| text(v)).unwrap_or_default();
            match cell(pl).to_ascii_lowercase().as_str() {
                "ios" => platform = Some(Platform::Ios),
                "android" => platform = Some(Platform::Android),
                _ => {}
            }
            standardised = cell(st).eq_ignore_ascii_case("true");
            let d = cell(dev);
            if !d.is_empty() {
                s.meta.device = Some(d);
            }
            Ok(true)
        })?;
    }
    let platform = match platform {
        Some(p) => p,
        None if android_only_files => {
            sink.note("platform not stated (no usable Metadata.csv); Android inferred from the WiFi file");
            Platform::Android
        }
        None => {
            sink.note("platform not stated (no usable Metadata.csv); Android conventions assumed");
            Platform::Android
        }
    };
    if platform == Platform::Ios {
        sink.note(if standardised {
            "iOS recording with Standardise Units & Frames on: Android conventions as logged"
        } else {
            "iOS recording: acceleration and gravity negated to Android's sign, acceleration in g → m/s², yaw converted"
        });
    }
    Ok(Conv { platform, standardised })
}

fn time_col(tb: &Table<'_>) -> Result<usize, IngestError> {
    tb.require("time")
}

fn xyz(tb: &Table<'_>, sink: &mut Sink<'_>, k: f64, out: &mut Vec<Vec3Sample>) -> Result<(u64, u64), IngestError> {
    let ts = time_col(tb)?;
    let (x, y, z) = (tb.require("x")?, tb.require("y")?, tb.require("z")?);
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "x", "y", "z"], &format!("column:{}.", tb.file), sink);
    let c = Cells { header: &tb.header };
    tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        out.push(Vec3Sample { t, sensor_t: t, v: Vector3::new(c.num(f, x)?, c.num(f, y)?, c.num(f, z)?) * k });
        Ok(true)
    })
}

/// Uncalibrated streams: Sensor Logger logs no bias estimate, so bias = 0.
fn uncal(tb: &Table<'_>, sink: &mut Sink<'_>, k: f64, out: &mut Vec<UncalSample>) -> Result<(u64, u64), IngestError> {
    let mut v = Vec::new();
    let r = xyz(tb, sink, k, &mut v)?;
    out.extend(v.into_iter().map(|s| UncalSample { t: s.t, sensor_t: s.sensor_t, raw: s.v, bias: Vector3::zeros() }));
    Ok(r)
}

fn barometer(tb: &Table<'_>, sink: &mut Sink<'_>, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, p) = (time_col(tb)?, tb.require("pressure")?);
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "pressure", "relativealtitude"], "column:Barometer.", sink);
    let c = Cells { header: &tb.header };
    tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        s.pressure.push(ScalarSample { t, sensor_t: t, value: c.num(f, p)? });
        Ok(true)
    })
}

fn orientation(tb: &Table<'_>, sink: &mut Sink<'_>, conv: Conv, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, yaw) = (time_col(tb)?, tb.require("yaw")?);
    let (pitch, roll) = (tb.col("pitch"), tb.col("roll"));
    let q = [tb.col("qx"), tb.col("qy"), tb.col("qz"), tb.col("qw")];
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "yaw", "pitch", "roll", "qx", "qy", "qz", "qw"], "column:Orientation.", sink);
    let c = Cells { header: &tb.header };
    let ios_raw = conv.platform == Platform::Ios && !conv.standardised;
    tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        let yaw_deg = c.num(f, yaw)?.to_degrees();
        let pitch_deg = c.opt(f, pitch)?.map(f64::to_degrees);
        let roll_deg = c.opt(f, roll)?.map(f64::to_degrees);
        let (azimuth_deg, pitch_deg) = if ios_raw { (wrap360(270.0 - yaw_deg), pitch_deg.map(|p| -p)) } else { (wrap360(yaw_deg), pitch_deg) };
        // Android's quaternion is its rotation vector (device → ENU). iOS's is CoreMotion's
        // attitude in a north-west-up frame; rather than guess, it is not passed on.
        let quat = if conv.platform == Platform::Android {
            match (c.opt(f, q[0])?, c.opt(f, q[1])?, c.opt(f, q[2])?, c.opt(f, q[3])?) {
                (Some(x), Some(y), Some(z), Some(w)) => quat_from_rotation_vector(x, y, z, Some(w)),
                _ => None,
            }
        } else {
            None
        };
        s.orientation.push(OrientationSample { t, sensor_t: t, azimuth_deg, pitch_deg, roll_deg, quat });
        Ok(true)
    })
}

fn compass(tb: &Table<'_>, sink: &mut Sink<'_>, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, b) = (time_col(tb)?, tb.require("magneticbearing")?);
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "magneticbearing"], "column:Compass.", sink);
    let c = Cells { header: &tb.header };
    tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        // A bearing: degrees clockwise from magnetic north, like Session's azimuth.
        let azimuth_deg = wrap360(c.num(f, b)?);
        s.orientation.push(OrientationSample { t, sensor_t: t, azimuth_deg, pitch_deg: None, roll_deg: None, quat: None });
        Ok(true)
    })
}

fn location(tb: &Table<'_>, sink: &mut Sink<'_>, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, lat, lon) = (time_col(tb)?, tb.require("latitude")?, tb.require("longitude")?);
    let [alt, acc, spd, brg, prov] = ["altitude", "horizontalaccuracy", "speed", "bearing", "provider"].map(|n| tb.col(n));
    tb.ignore_unknown_columns(
        &[
            "time",
            "seconds_elapsed",
            "latitude",
            "longitude",
            "altitude",
            "horizontalaccuracy",
            "speed",
            "bearing",
            "provider",
            "verticalaccuracy",
            "speedaccuracy",
            "bearingaccuracy",
            "altitudeabovemeansealevel",
            "mslaltitudeaccuracy",
        ],
        "column:Location.",
        sink,
    );
    let c = Cells { header: &tb.header };
    // UNITS.md: negative accuracy, speed or bearing marks the value invalid.
    let valid = |v: Option<f64>| v.filter(|x| *x >= 0.0);
    tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        s.gnss.push(GnssFix {
            t,
            fix_time_unix: None,
            provider: prov.and_then(|i| f.get(i)).map(|v| text(v)).filter(|p| !p.is_empty()).unwrap_or_else(|| "location".into()),
            lat: c.num(f, lat)?,
            lon: c.num(f, lon)?,
            alt_m: c.opt(f, alt)?,
            accuracy_m: valid(c.opt(f, acc)?),
            speed_mps: valid(c.opt(f, spd)?),
            bearing_deg: valid(c.opt(f, brg)?),
            satellites_in_view: None,
            satellites_used: None,
        });
        Ok(true)
    })
}

/// Pedometer rows carry the cumulative step count; each increase becomes that many step
/// events spread evenly over the interval since the previous row (the phone reports steps
/// in batches). The first row is the baseline: steps before it have no known times.
fn pedometer(tb: &Table<'_>, sink: &mut Sink<'_>, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, steps) = (time_col(tb)?, tb.require("steps")?);
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "steps"], "column:Pedometer.", sink);
    let c = Cells { header: &tb.header };
    let mut rows: Vec<(f64, f64)> = Vec::new();
    let r = tb.rows(sink, |f| {
        let n = c.num(f, steps)?;
        if n < 0.0 {
            return Err(format!("field {} (steps) {n} is negative", steps + 1));
        }
        rows.push((c.ns_to_s(f, ts)?, n));
        Ok(true)
    })?;
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut implausible = 0u64;
    for w in rows.windows(2) {
        let ((t0, n0), (t1, n1)) = (w[0], w[1]);
        let d = (n1 - n0).round();
        if d < 1.0 {
            continue; // no step, or a counter reset
        }
        // Nobody takes more than ~6 steps a second: a bigger jump is a glitch (and would
        // let a tiny file claim billions of events).
        if d > 6.0 * (t1 - t0) + 3.0 {
            implausible += 1;
            continue;
        }
        let k = d as usize;
        for i in 1..=k {
            s.step_events.push(t0 + (t1 - t0) * i as f64 / k as f64);
        }
    }
    if implausible > 0 {
        sink.note(format!("{implausible} Pedometer increments faster than 6 steps/s skipped"));
    }
    Ok(r)
}

fn wifi(tb: &Table<'_>, sink: &mut Sink<'_>, s: &mut Session) -> Result<(u64, u64), IngestError> {
    let (ts, bssid, level) = (time_col(tb)?, tb.require("bssid")?, tb.require("level")?);
    let (ssid, freq) = (tb.col("ssid"), tb.col("frequency"));
    tb.ignore_unknown_columns(&["time", "seconds_elapsed", "ssid", "bssid", "frequency", "level"], "column:WiFi.", sink);
    let c = Cells { header: &tb.header };
    let mut rows = Vec::new();
    let r = tb.rows(sink, |f| {
        let t = c.ns_to_s(f, ts)?;
        let b = c.raw(f, bssid)?;
        if b.trim_ascii().is_empty() {
            return Err(format!("field {} (bssid) is empty", bssid + 1));
        }
        rows.push((
            t,
            WifiReading {
                bssid: text(b).to_ascii_lowercase(),
                ssid: ssid.and_then(|i| f.get(i)).map(|v| text(v)).unwrap_or_default(),
                rssi_dbm: c.num(f, level)?,
                frequency_mhz: c.opt(f, freq)?,
                age_s: None,
            },
        ));
        Ok(true)
    })?;
    s.wifi.extend(group_wifi(rows));
    Ok(r)
}

/// The factor to m/s² of acceleration that includes gravity, from its median magnitude:
/// ~1 is g (iOS), ~9.8 is m/s²; anything else is kept as m/s² and a note says so.
fn gravity_unit(v: &[Vec3Sample], file: &str, sink: &mut Sink<'_>) -> f64 {
    let mut m: Vec<f64> = v.iter().map(|s| s.v.norm()).collect();
    if m.is_empty() {
        return 1.0;
    }
    let mid = m.len() / 2;
    m.select_nth_unstable_by(mid, f64::total_cmp);
    let med = m[mid];
    if (0.5..=2.0).contains(&med) {
        sink.note(format!("{file} reads {med:.2} in the median: in g, converted to m/s²"));
        G
    } else if (5.0..=20.0).contains(&med) {
        1.0
    } else {
        sink.note(format!("{file} reads {med:.2} in the median, neither 1 g nor 9.81 m/s² as acceleration with gravity should: taken as m/s²"));
        1.0
    }
}

fn scaled(v: Vec<Vec3Sample>, k: f64) -> impl Iterator<Item = Vec3Sample> {
    v.into_iter().map(move |s| Vec3Sample { v: s.v * k, ..s })
}

/// Acceleration with gravity: TotalAcceleration.csv, else Accelerometer + Gravity with
/// gravity interpolated to each accelerometer time (Android's two sensors tick apart; iOS's
/// share timestamps, where the interpolation is exact). Signs are already Android's.
fn assemble_accel(s: &mut Session, total: Vec<Vec3Sample>, lin: Vec<Vec3Sample>, grav: Vec<Vec3Sample>, conv: Conv, sink: &mut Sink<'_>) {
    if !total.is_empty() {
        let k = gravity_unit(&total, "TotalAcceleration.csv", sink);
        s.accel.extend(scaled(total, k));
        return;
    }
    if lin.is_empty() {
        return;
    }
    if grav.is_empty() {
        sink.note("Accelerometer.csv holds acceleration without gravity and there is no Gravity.csv: accelerometer not used");
        return;
    }
    let kg = gravity_unit(&grav, "Gravity.csv", sink);
    let mut grav: Vec<Vec3Sample> = scaled(grav, kg).collect();
    // iOS's user acceleration is in g; a walk moves it by a few tenths of that.
    let kl = if conv.platform == Platform::Ios && !conv.standardised {
        let rms = (lin.iter().map(|s| s.v.norm_squared()).sum::<f64>() / lin.len() as f64).sqrt();
        if rms > 0.5 {
            sink.note(format!("Accelerometer.csv moves by {rms:.2} RMS, too much for g: taken as m/s²"));
            1.0
        } else {
            sink.note("Accelerometer.csv (iOS user acceleration) taken as g, converted to m/s²");
            G
        }
    } else {
        1.0
    };
    let mut lin: Vec<Vec3Sample> = scaled(lin, kl).collect();
    lin.sort_by(|a, b| a.t.total_cmp(&b.t));
    grav.sort_by(|a, b| a.t.total_cmp(&b.t));
    // Gravity changes slowly; past 0.2 s from any gravity sample it is not known.
    const REACH: f64 = 0.2;
    let mut j = 0;
    let mut dropped = 0u64;
    for a in &lin {
        while j + 1 < grav.len() && grav[j + 1].t <= a.t {
            j += 1;
        }
        let g0 = grav[j];
        let g = match grav.get(j + 1) {
            Some(g1) if g0.t <= a.t && g1.t > g0.t && g1.t - g0.t <= 2.0 * REACH => {
                let w = (a.t - g0.t) / (g1.t - g0.t);
                g0.v + (g1.v - g0.v) * w
            }
            _ if (a.t - g0.t).abs() <= REACH => g0.v,
            Some(g1) if (g1.t - a.t).abs() <= REACH => g1.v,
            _ => {
                dropped += 1;
                continue;
            }
        };
        s.accel.push(Vec3Sample { t: a.t, sensor_t: a.sensor_t, v: a.v + g });
    }
    sink.note("acceleration with gravity built from Accelerometer.csv + Gravity.csv");
    if dropped > 0 {
        sink.note(format!("{dropped} accelerometer samples without a gravity sample within {REACH} s dropped"));
    }
}

/// iOS yaw is from true north: subtract the WMM declination at the first fix. Without a fix
/// (or outside the model's years) the azimuth stays true and a note says so.
fn true_to_magnetic(s: &mut Session, sink: &mut Sink<'_>) {
    use world_magnetic_model::GeomagneticField;
    use world_magnetic_model::time::OffsetDateTime;
    use world_magnetic_model::uom::si::angle::degree;
    use world_magnetic_model::uom::si::f32::{Angle, Length};
    use world_magnetic_model::uom::si::length::meter;

    let fix = s.gnss.iter().find(|f| f.lat.abs() <= 90.0 && f.lon.abs() <= 180.0);
    let decl = fix.and_then(|f| {
        let date = OffsetDateTime::from_unix_timestamp(f.t as i64).ok()?.date();
        let h = f.alt_m.unwrap_or(0.0).clamp(-900.0, 10_000.0);
        let field = GeomagneticField::new(Length::new::<meter>(h as f32), Angle::new::<degree>(f.lat as f32), Angle::new::<degree>(f.lon as f32), date).ok()?;
        Some(f64::from(field.declination().get::<degree>()))
    });
    match decl {
        Some(d) => {
            for o in &mut s.orientation {
                o.azimuth_deg = wrap360(o.azimuth_deg - d);
            }
            sink.note(format!("iOS yaw is from true north: declination {d:.2}° (WMM at the first fix) removed"));
        }
        None => sink.note("iOS yaw is from true north and no usable fix gives the declination: azimuth left true"),
    }
}
