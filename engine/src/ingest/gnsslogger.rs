//! Google GnssLogger text logs: `# Type,col,col…` header lines declare each record's
//! columns; records are `Type,values…`. Sensor records: t = utcTimeMillis / 1000,
//! sensor_t = elapsedRealtimeNanos / 1e9. Fix: t = UnixTimeMillis / 1000.

use super::LogFile;
use super::detect::GNSSLOGGER_TYPES;
use super::lines::{Lines, TypeCounter, bad_number, is_blank, is_type_name, parse_f64, show, split_csv, text, trim};
use super::report::{IngestError, Sink};
use super::rotation::wrap360;
use crate::session::{GnssFix, OrientationSample, Session, UncalSample, Vec3Sample};
use nalgebra::Vector3;

/// The record types Krok reads.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Accel,
    Gyro,
    Mag,
    UncalAccel,
    UncalGyro,
    UncalMag,
    Orientation,
    Fix,
}

impl Kind {
    fn of(ty: &[u8]) -> Option<Kind> {
        Some(match ty {
            b"Accel" => Kind::Accel,
            b"Gyro" => Kind::Gyro,
            b"Mag" => Kind::Mag,
            b"UncalAccel" => Kind::UncalAccel,
            b"UncalGyro" => Kind::UncalGyro,
            b"UncalMag" => Kind::UncalMag,
            b"OrientationDeg" => Kind::Orientation,
            b"Fix" => Kind::Fix,
            _ => return None,
        })
    }

    fn index(self) -> usize {
        self as usize
    }

    /// The columns as GnssLogger v3 documents them, for logs whose header lacks the type.
    fn default_columns(self) -> &'static str {
        match self {
            Kind::Accel => "Accel,utcTimeMillis,elapsedRealtimeNanos,AccelXMps2,AccelYMps2,AccelZMps2",
            Kind::Gyro => "Gyro,utcTimeMillis,elapsedRealtimeNanos,GyroXRadPerSec,GyroYRadPerSec,GyroZRadPerSec",
            Kind::Mag => "Mag,utcTimeMillis,elapsedRealtimeNanos,MagXMicroT,MagYMicroT,MagZMicroT",
            Kind::UncalAccel => "UncalAccel,utcTimeMillis,elapsedRealtimeNanos,UncalAccelXMps2,UncalAccelYMps2,UncalAccelZMps2,BiasXMps2,BiasYMps2,BiasZMps2",
            Kind::UncalGyro => {
                "UncalGyro,utcTimeMillis,elapsedRealtimeNanos,UncalGyroXRadPerSec,UncalGyroYRadPerSec,UncalGyroZRadPerSec,DriftXRadPerSec,DriftYRadPerSec,DriftZRadPerSec"
            }
            Kind::UncalMag => "UncalMag,utcTimeMillis,elapsedRealtimeNanos,UncalMagXMicroT,UncalMagYMicroT,UncalMagZMicroT,BiasXMicroT,BiasYMicroT,BiasZMicroT",
            Kind::Orientation => "OrientationDeg,utcTimeMillis,elapsedRealtimeNanos,yawDeg,rollDeg,pitchDeg",
            Kind::Fix => {
                "Fix,Provider,LatitudeDegrees,LongitudeDegrees,AltitudeMeters,SpeedMps,AccuracyMeters,BearingDegrees,UnixTimeMillis,SpeedAccuracyMps,BearingAccuracyDegrees"
            }
        }
    }
}

/// Column positions of one record type (0 = the type itself).
struct Layout {
    names: Vec<String>,
    /// Sensors: utc, elapsed, x, y, z, [bias x, y, z]. Orientation: utc, elapsed, yaw, roll,
    /// pitch. Fix: provider, lat, lon, alt, speed, accuracy, bearing, unix ms, elapsed.
    cols: Vec<Option<usize>>,
}

impl Layout {
    fn new(kind: Kind, header: &[&[u8]]) -> Layout {
        let names: Vec<String> = header.iter().map(|h| text(h)).collect();
        let find = |pred: &dyn Fn(&str) -> bool| names.iter().position(|n| pred(&n.to_ascii_lowercase()));
        let eq = |want: &'static str| find(&move |n: &str| n == want.to_ascii_lowercase());
        let cols = match kind {
            Kind::Fix => vec![
                eq("Provider"),
                eq("LatitudeDegrees"),
                eq("LongitudeDegrees"),
                eq("AltitudeMeters"),
                eq("SpeedMps"),
                eq("AccuracyMeters"),
                eq("BearingDegrees"),
                eq("UnixTimeMillis"),
                eq("elapsedRealtimeNanos"),
            ],
            Kind::Orientation => {
                vec![eq("utcTimeMillis"), eq("elapsedRealtimeNanos"), eq("yawDeg"), eq("rollDeg"), eq("pitchDeg")]
            }
            _ => {
                // Value columns are named <Type><Axis><unit> (AccelXMps2, MagXmicroT,
                // UncalGyroXRadPerSec); bias columns Bias<Axis>… or Drift<Axis>….
                let ty = names.first().map(|t| t.to_ascii_lowercase()).unwrap_or_default();
                let axis = |a: char| {
                    let p = format!("{ty}{a}");
                    find(&move |n: &str| n.starts_with(&p))
                };
                let bias = |a: char| {
                    let (b, d) = (format!("bias{a}"), format!("drift{a}"));
                    find(&move |n: &str| n.starts_with(&b) || n.starts_with(&d))
                };
                vec![eq("utcTimeMillis"), eq("elapsedRealtimeNanos"), axis('x'), axis('y'), axis('z'), bias('x'), bias('y'), bias('z')]
            }
        };
        Layout { names, cols }
    }

    fn name(&self, i: usize) -> &str {
        self.names.get(i).map_or("?", String::as_str)
    }

    /// Column `k` of the layout as a required number.
    fn num(&self, f: &[&[u8]], k: usize) -> Result<f64, String> {
        let i = self.col(k)?;
        let r = f.get(i).ok_or_else(|| format!("missing field {} ({})", i + 1, self.name(i)))?;
        parse_f64(r).ok_or_else(|| bad_number(i + 1, self.name(i), r))
    }

    /// Column `k` as an optional number: absent column or empty cell is `None`.
    fn opt(&self, f: &[&[u8]], k: usize) -> Result<Option<f64>, String> {
        let Some(i) = self.cols.get(k).copied().flatten() else { return Ok(None) };
        match f.get(i) {
            None => Ok(None),
            Some(r) if trim(r).is_empty() => Ok(None),
            Some(r) => parse_f64(r).map(Some).ok_or_else(|| bad_number(i + 1, self.name(i), r)),
        }
    }

    fn col(&self, k: usize) -> Result<usize, String> {
        self.cols
            .get(k)
            .copied()
            .flatten()
            .ok_or_else(|| format!("the `# {}` header lacks a column Krok needs", self.names.first().map_or("?", String::as_str)))
    }
}

pub(crate) fn parse(file: &LogFile<'_>, s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    let mut layouts: [Option<Layout>; 8] = Default::default();
    let mut fields: Vec<&[u8]> = Vec::with_capacity(40);
    let mut unknown = TypeCounter::default();
    let (mut read, mut kept) = (0u64, 0u64);
    for (ln, line) in Lines::new(&file.data) {
        if let Some(rest) = line.strip_prefix(b"#") {
            header(rest, &mut layouts, s);
            continue;
        }
        if is_blank(line, b',') {
            continue;
        }
        read += 1;
        split_csv(line, b',', &mut fields);
        let ty = trim(fields.first().copied().unwrap_or_default());
        let Some(kind) = Kind::of(ty) else {
            if is_type_name(ty) {
                unknown.add(ty);
            } else {
                sink.malformed(&file.name, ln, format!("field 1 (record type) \"{}\" is not a record type", show(ty)))?;
            }
            continue;
        };
        let slot = &mut layouts[kind.index()];
        let layout = slot.get_or_insert_with(|| {
            let mut d = Vec::new();
            split_csv(kind.default_columns().as_bytes(), b',', &mut d);
            Layout::new(kind, &d)
        });
        if fields.len() > layout.names.len() {
            sink.ignore(format!("column:{}.extra", show(ty)), 1);
        }
        match record(kind, layout, &fields, s) {
            Ok(()) => kept += 1,
            Err(reason) => sink.malformed(&file.name, ln, reason)?,
        }
    }
    unknown.merge_into(&mut sink.report.unknown_types, "");
    sink.report.lines_read += read;
    sink.report.records += kept;
    Ok(())
}

/// `# Type,col,…` declares a layout; `# Version: v3.0.6.4 Platform: 14 Manufacturer: Google
/// Model: Pixel 7` names the phone.
fn header(rest: &[u8], layouts: &mut [Option<Layout>; 8], s: &mut Session) {
    let rest = trim(rest);
    if let Some(i) = memchr::memmem::find(rest, b"Manufacturer:") {
        let tail = String::from_utf8_lossy(&rest[i + "Manufacturer:".len()..]).into_owned();
        let (maker, model) = match tail.split_once("Model:") {
            Some((a, b)) => (a.trim().to_string(), b.trim().to_string()),
            None => (tail.trim().to_string(), String::new()),
        };
        let dev = format!("{maker} {model}").trim().to_string();
        if !dev.is_empty() {
            s.meta.device = Some(dev);
        }
        return;
    }
    let mut cols = Vec::new();
    split_csv(rest, b',', &mut cols);
    let ty = trim(cols.first().copied().unwrap_or_default());
    if cols.len() > 1
        && GNSSLOGGER_TYPES.contains(&ty)
        && let Some(kind) = Kind::of(ty)
    {
        layouts[kind.index()] = Some(Layout::new(kind, &cols));
    }
}

fn record(kind: Kind, l: &Layout, f: &[&[u8]], s: &mut Session) -> Result<(), String> {
    if kind == Kind::Fix {
        let provider = l.col(0).ok().and_then(|i| f.get(i)).map(|p| text(p)).unwrap_or_default();
        let lat = l.num(f, 1)?;
        let lon = l.num(f, 2)?;
        let alt_m = l.opt(f, 3)?;
        let speed_mps = l.opt(f, 4)?;
        let accuracy_m = l.opt(f, 5)?;
        let bearing_deg = l.opt(f, 6)?;
        let t = l.num(f, 7)? / 1000.0;
        let _elapsed = l.opt(f, 8)?;
        s.gnss.push(GnssFix {
            t,
            fix_time_unix: Some(t),
            provider: if provider.is_empty() { "unknown".into() } else { provider },
            lat,
            lon,
            alt_m,
            accuracy_m,
            speed_mps,
            bearing_deg,
            satellites_in_view: None,
            satellites_used: None,
        });
        return Ok(());
    }
    let t = l.num(f, 0)? / 1000.0;
    let sensor_t = l.opt(f, 1)?.map_or(t, |ns| ns * 1e-9);
    if kind == Kind::Orientation {
        // GnssLogger's yawDeg is getOrientation's azimuth (device +Y from magnetic north).
        let yaw = l.num(f, 2)?;
        let roll = l.opt(f, 3)?;
        let pitch = l.opt(f, 4)?;
        s.orientation.push(OrientationSample { t, sensor_t, azimuth_deg: wrap360(yaw), pitch_deg: pitch, roll_deg: roll, quat: None });
        return Ok(());
    }
    let v = Vector3::new(l.num(f, 2)?, l.num(f, 3)?, l.num(f, 4)?);
    let cal = |s: &mut Vec<Vec3Sample>| s.push(Vec3Sample { t, sensor_t, v });
    match kind {
        Kind::Accel => cal(&mut s.accel),
        Kind::Gyro => cal(&mut s.gyro),
        Kind::Mag => cal(&mut s.mag),
        _ => {
            let bias = Vector3::new(l.num(f, 5)?, l.num(f, 6)?, l.num(f, 7)?);
            let u = UncalSample { t, sensor_t, raw: v, bias };
            match kind {
                Kind::UncalAccel => s.accel_uncal.push(u),
                Kind::UncalGyro => s.gyro_uncal.push(u),
                _ => s.mag_uncal.push(u),
            }
        }
    }
    Ok(())
}
