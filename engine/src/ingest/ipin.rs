//! IPIN GetSensorData logs: `TAG;AppTimestamp;…` lines, `%` header lines.
//!
//! t = AppTimestamp (seconds since the app started), sensor_t = SensorTimestamp (seconds
//! since boot). Field layouts are the `% … data format` lines of the logs themselves; the
//! MAGN doc line's `;;` is a typo there only (data lines have 7 fields like ACCE).

use super::lines::{Cursor, Lines, TypeCounter, is_blank, is_type_name, show, text};
use super::report::{IngestError, Sink};
use super::rotation::{android_orientation, quat_from_rotation_vector, wrap360};
use super::{LogFile, group_wifi};
use crate::session::{BleReading, Checkpoint, CheckpointPos, GnssFix, OrientationSample, ScalarSample, Session, Vec3Sample, WifiReading};
use nalgebra::Vector3;
use std::collections::HashSet;

struct Out<'s, 'a> {
    s: &'s mut Session,
    wifi: Vec<(f64, WifiReading)>,
    unknown: TypeCounter<'a>,
    /// UTC − AppTs of each GNSS line, for the clock offset.
    offsets: Vec<f64>,
}

pub(crate) fn parse(file: &LogFile<'_>, s: &mut Session, sink: &mut Sink<'_>, skip_radio: bool) -> Result<(), IngestError> {
    let mut out = Out { s, wifi: Vec::new(), unknown: TypeCounter::default(), offsets: Vec::new() };
    let (mut read, mut kept) = (0u64, 0u64);
    let (mut maker, mut model) = (None, None);
    for (ln, line) in Lines::new(&file.data) {
        if line.first() == Some(&b'%') {
            // `% Manufacturer:  \tsamsung`, `% Model:  \tSM-A520F`
            let body = line[1..].trim_ascii();
            if let Some(v) = body.strip_prefix(b"Manufacturer:") {
                maker = Some(text(v)).filter(|v| !v.is_empty());
            } else if let Some(v) = body.strip_prefix(b"Model:") {
                model = Some(text(v)).filter(|v| !v.is_empty());
            }
            continue;
        }
        if is_blank(line, b';') {
            continue;
        }
        read += 1;
        if skip_radio && (line.starts_with(b"WIFI;") || line.starts_with(b"BLE4;")) {
            sink.report.not_parsed += 1;
            continue;
        }
        match record(line, &mut out) {
            Ok(true) => kept += 1,
            Ok(false) => {}
            Err(reason) => sink.malformed(&file.name, ln, reason)?,
        }
    }
    let Out { s, wifi, unknown, mut offsets } = out;
    s.meta.device = match (maker, model) {
        (Some(a), Some(b)) => Some(format!("{a} {b}")),
        (a, b) => b.or(a).or(s.meta.device.take()),
    };
    // AppTs starts at 0 when the app does: the GNSS lines' UTC − AppTs is that start in Unix
    // time plus the fix latency. The median skips the cached fixes (~19 s stale) some phones
    // log; the file's `Date of creation` header is ~20 s off, so it is not used.
    if !offsets.is_empty() {
        offsets.sort_by(f64::total_cmp);
        s.meta.clock_unix_offset_s = offsets.get(offsets.len() / 2).copied();
        s.meta.clock_source = Some(crate::clock::ClockSource::GnssUtc);
    }
    s.wifi.extend(group_wifi(wifi));
    unknown.merge_into(&mut sink.report.unknown_types, "");
    sink.report.lines_read += read;
    sink.report.records += kept;
    Ok(())
}

fn vec3(c: &mut Cursor<'_>, s: &mut Vec<Vec3Sample>, t: f64) -> Result<(), String> {
    let sensor_t = c.num("SensorTimestamp")?;
    let v = Vector3::new(c.num("x")?, c.num("y")?, c.num("z")?);
    s.push(Vec3Sample { t, sensor_t, v });
    Ok(())
}

fn record<'a>(line: &'a [u8], out: &mut Out<'_, 'a>) -> Result<bool, String> {
    let mut c = Cursor::new(line, b';');
    let tag = c.field("tag")?;
    let known = matches!(tag, b"ACCE" | b"GYRO" | b"MAGN" | b"AHRS" | b"PRES" | b"GNSS" | b"WIFI" | b"BLE4" | b"POSI");
    if !known {
        if !is_type_name(tag) {
            return Err(format!("field 1 (tag) \"{}\" is not a record tag", show(tag)));
        }
        out.unknown.add(tag);
        return Ok(false);
    }
    let t = c.num("AppTimestamp")?;
    let s = &mut *out.s;
    match tag {
        b"ACCE" => vec3(&mut c, &mut s.accel, t)?,
        b"GYRO" => vec3(&mut c, &mut s.gyro, t)?,
        b"MAGN" => vec3(&mut c, &mut s.mag, t)?,
        b"AHRS" => {
            let sensor_t = c.num("SensorTimestamp")?;
            let _pitch_x = c.num("PitchX")?;
            let _roll_y = c.num("RollY")?;
            let yaw_z = c.num("YawZ")?;
            let (x, y, z) = (c.num("rv_x")?, c.num("rv_y")?, c.num("rv_z")?);
            // The rotation vector without w (Quat(2..4)) gives the attitude; pitch and roll
            // are taken from it so every format reports them in Android's getOrientation
            // convention. The azimuth is the log's own: YawZ = −azimuth.
            let q = quat_from_rotation_vector(x, y, z, None).ok_or("rotation vector has no direction")?;
            let (_, pitch, roll) = android_orientation(&q);
            s.orientation.push(OrientationSample { t, sensor_t, azimuth_deg: wrap360(-yaw_z), pitch_deg: Some(pitch), roll_deg: Some(roll), quat: Some(q) });
        }
        b"PRES" => {
            let sensor_t = c.num("SensorTimestamp")?;
            s.pressure.push(ScalarSample { t, sensor_t, value: c.num("pressure_mbar")? });
        }
        b"GNSS" => {
            let utc = c.num("UTC_s")?;
            let lat = c.num("latitude")?;
            let lon = c.num("longitude")?;
            let alt = c.opt_num("altitude")?;
            let bearing = c.opt_num("bearing")?;
            let acc = c.opt_num("accuracy")?;
            let speed = c.opt_num("speed")?;
            let siv = c.opt_num("sats_in_view")?;
            let siu = c.opt_num("sats_in_use")?;
            out.offsets.push(utc - t);
            s.gnss.push(GnssFix {
                t,
                fix_time_unix: Some(utc),
                provider: "gnss".into(),
                lat,
                lon,
                alt_m: alt,
                accuracy_m: acc,
                speed_mps: speed,
                bearing_deg: bearing,
                satellites_in_view: siv.and_then(count),
                satellites_used: siu.and_then(count),
            });
        }
        b"WIFI" => {
            let _sensor_t = c.num("SensorTimestamp")?;
            let ssid = c.field("ssid")?;
            let bssid = c.field("bssid")?;
            if bssid.trim_ascii().is_empty() {
                return Err("field 5 (bssid) is empty".into());
            }
            let freq = c.opt_num("frequency")?;
            let rss = c.num("rss")?;
            out.wifi.push((t, WifiReading { bssid: text(bssid).to_ascii_lowercase(), ssid: text(ssid), rssi_dbm: rss, frequency_mhz: freq, age_s: None }));
        }
        b"BLE4" => {
            let kind = c.field("kind")?;
            let mac = c.field("mac")?;
            let rssi = c.num("rssi")?;
            if kind == b"iBeacon" {
                let power = c.opt_num("power")?;
                let major = c.opt_num("major")?;
                let minor = c.opt_num("minor")?;
                let uuid = c.next_raw().map(text).filter(|u| !u.is_empty());
                s.ble.push(BleReading {
                    t,
                    mac: text(mac),
                    uuid,
                    major: major.and_then(id),
                    minor: minor.and_then(id),
                    rssi_dbm: rssi,
                    tx_power_dbm: power,
                    beacon_id: None,
                });
            } else {
                // Eddystone (instance id + optional telemetry) and anything else: the
                // sighting is kept, its payload is not iBeacon-shaped.
                s.ble.push(BleReading { t, mac: text(mac), uuid: None, major: None, minor: None, rssi_dbm: rssi, tx_power_dbm: None, beacon_id: None });
            }
        }
        _ => {
            // POSI;AppTs;counter;lat;lon;floor;building
            let counter = c.field("counter")?;
            let lat = c.num("latitude")?;
            let lon = c.num("longitude")?;
            let floor = c.int("floor")?;
            let floor = i32::try_from(floor).map_err(|_| format!("field {} (floor) {floor} is out of range", c.n))?;
            s.checkpoints.push(Checkpoint {
                t,
                pos: CheckpointPos::Geodetic { lat, lon },
                floor: Some(floor),
                label: Some(text(counter)).filter(|l| !l.is_empty()),
                up_m: None,
                walked_m: None,
            });
        }
    }
    Ok(true)
}

fn count(v: f64) -> Option<u16> {
    (v >= 0.0 && v <= f64::from(u16::MAX) && v.fract() == 0.0).then_some(v as u16)
}

fn id(v: f64) -> Option<u32> {
    (v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0).then_some(v as u32)
}

/// GetSensorData logs every GNSS fix twice, the copies a few ms apart in AppTs (so not
/// exact duplicates) and at times with other satellite counts: the same fix is the same
/// (UTC time, lat, lon). Keeps the first copy; returns how many were dropped.
pub(crate) fn dedupe_fixes(gnss: &mut Vec<GnssFix>) -> u64 {
    let mut seen = HashSet::with_capacity(gnss.len());
    let before = gnss.len();
    gnss.retain(|f| seen.insert((f.fix_time_unix.map(f64::to_bits), f.lat.to_bits(), f.lon.to_bits())));
    (before - gnss.len()) as u64
}

#[cfg(test)]
mod tests {
    use crate::ingest::{IngestOptions, LogInput, ingest};

    const LOG: &str = "% LogFile created by the 'GetSensorData' App for Android.\n\
% Manufacturer:            \tsamsung\n\
% Model:                   \tSM-G930F\n\
ACCE;0.05;100.01;0.1;9.7;0.3;3\n\
GYRO;0.05;100.01;0.01;0.02;0.03;3\n\
BLE4;0.30;Eddystone;C4:7C:8D:00:00:01;-77;0x0123456789ab;3.1;22.5;1200;17\n\
BLE4;0.31;iBeacon;BE:AC:20:23:00:01;-90;-59;1;2;11111111-1111-BEAC-2023-111111111111\n\
MAGN;0.06;100.02;1.0;;2.0;3\n\
LIGH;0.07;100.03;349.0;3\n\
POSI;1.00;1;49.46;11.11;x;100\n\
\n\
ACCE;0.10;100.06;0.1;9.8;0.3;3\n";

    #[test]
    fn eddystone_is_a_sighting_and_bad_lines_are_reported() {
        let r = ingest(LogInput::single("t.txt", LOG.as_bytes()), &IngestOptions::default()).unwrap();
        let s = &r.session;
        assert_eq!(s.meta.device.as_deref(), Some("samsung SM-G930F"));
        assert_eq!(s.ble.len(), 2);
        let ed = &s.ble[0];
        assert_eq!((ed.mac.as_str(), ed.rssi_dbm, ed.uuid.as_ref(), ed.major), ("C4:7C:8D:00:00:01", -77.0, None, None));
        assert_eq!((s.ble[1].tx_power_dbm, s.ble[1].major, s.ble[1].minor), (Some(-59.0), Some(1), Some(2)));
        assert_eq!(s.accel.len(), 2);
        let issues: Vec<(u64, &str)> = r.report.issues.iter().map(|i| (i.line, i.reason.as_str())).collect();
        assert_eq!(issues, vec![(8, "field 5 (y) \"\" is not a number"), (10, "field 6 (floor) \"x\" is not an integer")]);
        assert_eq!(r.report.unknown_types.get("LIGH"), Some(&1));
        assert_eq!(r.report.lines_read, 8, "the blank line is not a line read");
    }
}
