//! Microsoft Indoor Location Competition 2.0 path files:
//! `unix_ms<TAB>TYPE_…<TAB>values`, `#` header lines (startTime, SiteID/FloorName, Brand/Model).
//!
//! Kaggle's "Indoor Location & Navigation" copy has the same lines with the identifiers
//! hashed into hex strings (WiFi ssid/bssid; BEACON uuid, major, minor, mac), which are
//! still identifiers; its test traces count time from 0 ms instead of Unix ms, which is
//! said in a note (no date is made up).

use super::lines::{Cursor, Lines, TypeCounter, is_blank, is_type_name, parse_i64, show, text};
use super::report::{IngestError, Sink};
use super::rotation::{android_orientation, quat_from_rotation_vector};
use super::{LogFile, group_wifi};
use crate::session::{BleReading, Checkpoint, CheckpointPos, OrientationSample, Session, UncalSample, Vec3Sample, WifiReading};
use nalgebra::Vector3;

/// What a line turned into.
enum Rec {
    Kept,
    Unknown,
    /// An uncalibrated IMU record left for a second pass (if it is needed at all).
    Deferred,
    /// A record the caller does not need (`skip_radio`).
    NotParsed,
}

/// Which records a pass parses: all, all but the deferrable ones, or only those.
#[derive(Clone, Copy, PartialEq)]
enum Pass {
    All,
    SkipDeferrable,
    OnlyDeferrable,
}

/// Records the caller can do without while the calibrated IMU streams are all there.
#[derive(Clone, Copy)]
struct Defer {
    uncalibrated: bool,
    orientation: bool,
}

impl Defer {
    #[inline]
    fn covers(self, ty: &[u8]) -> bool {
        (self.uncalibrated && ty.ends_with(b"_UNCALIBRATED")) || (self.orientation && ty == b"TYPE_ROTATION_VECTOR")
    }
}

/// Where parsed records go while a file is read.
struct Out<'s, 'a> {
    s: &'s mut Session,
    wifi: Vec<(f64, WifiReading)>,
    unknown: TypeCounter<'a>,
    pass: Pass,
    defer: Defer,
    skip_radio: bool,
    /// Earliest record time, ms (tells a Unix clock from one that starts at 0).
    min_ms: i64,
}

/// Record times before this (2001-09-09 in Unix ms) are not Unix time.
const UNIX_MS_MIN: i64 = 1_000_000_000_000;

pub(crate) fn parse(
    file: &LogFile<'_>,
    s: &mut Session,
    sink: &mut Sink<'_>,
    skip_uncalibrated: bool,
    skip_orientation: bool,
    skip_radio: bool,
) -> Result<(), IngestError> {
    let data: &[u8] = &file.data;
    // The IMU streams are ~1/8 of the lines each at ~70 bytes a line: reserving once saves
    // the copies of repeated growth on the hot path.
    let guess = data.len() / 600;
    for v in [&mut s.accel, &mut s.gyro, &mut s.mag] {
        v.reserve(guess);
    }
    if !skip_uncalibrated {
        for v in [&mut s.accel_uncal, &mut s.gyro_uncal, &mut s.mag_uncal] {
            v.reserve(guess);
        }
    }
    s.orientation.reserve(guess);
    let defer = Defer { uncalibrated: skip_uncalibrated, orientation: skip_orientation };
    let pass = if skip_uncalibrated || skip_orientation { Pass::SkipDeferrable } else { Pass::All };
    let (deferred, min_ms) = scan(file, s, sink, pass, defer, skip_radio)?;
    if min_ms < UNIX_MS_MIN {
        sink.note(format!(
            "{}: the clock starts at {min_ms} ms, not Unix time (as in Kaggle's test traces): times are seconds on the log's own clock and the log gives no date",
            file.name
        ));
    }
    // A calibrated stream missing: its uncalibrated copy (and, without a magnetometer, the
    // rotation vector's heading) is needed after all.
    if deferred > 0 && (s.accel.is_empty() || s.gyro.is_empty() || s.mag.is_empty()) {
        scan(file, s, sink, Pass::OnlyDeferrable, defer, skip_radio)?;
    } else {
        sink.report.not_parsed += deferred;
    }
    Ok(())
}

/// One pass over the file's lines; returns how many records it deferred and the earliest
/// record time (ms; `i64::MAX` without records).
fn scan(file: &LogFile<'_>, s: &mut Session, sink: &mut Sink<'_>, pass: Pass, defer: Defer, skip_radio: bool) -> Result<(u64, i64), IngestError> {
    let data: &[u8] = &file.data;
    let mut out = Out { s, wifi: Vec::new(), unknown: TypeCounter::default(), pass, defer, skip_radio, min_ms: i64::MAX };
    let (mut read, mut kept, mut deferred) = (0u64, 0u64, 0u64);
    for (ln, line) in Lines::new(data) {
        match line.first() {
            None => continue,
            Some(b'#') => {
                if pass != Pass::OnlyDeferrable {
                    header(line, out.s);
                }
                continue;
            }
            _ => {}
        }
        if is_blank(line, b'\t') {
            continue;
        }
        if pass == Pass::OnlyDeferrable {
            // Every other line was read (and any error in it reported) by the first pass.
            let maybe = memchr::memmem::find(line, b"_UNCALIBRATED\t").is_some() || memchr::memmem::find(line, b"TYPE_ROTATION_VECTOR\t").is_some();
            if !maybe {
                continue;
            }
        } else {
            read += 1;
        }
        match record(line, &mut out) {
            Ok(Rec::Kept) => kept += 1,
            Ok(Rec::Unknown) => {}
            Ok(Rec::Deferred) => deferred += 1,
            Ok(Rec::NotParsed) => sink.report.not_parsed += 1,
            Err(reason) => sink.malformed(&file.name, ln, reason)?,
        }
    }
    let Out { s, wifi, unknown, min_ms, .. } = out;
    s.wifi.extend(group_wifi(wifi));
    unknown.merge_into(&mut sink.report.unknown_types, "");
    sink.report.lines_read += read;
    sink.report.records += kept;
    Ok((deferred, min_ms))
}

/// `#\tKey:value\tKey:value…` lines: site, floor and phone.
fn header(line: &[u8], s: &mut Session) {
    let mut c = Cursor::new(line, b'\t');
    let (mut brand, mut model) = (None, None);
    while let Some(f) = c.next_raw() {
        let Some(i) = memchr::memchr(b':', f) else { continue };
        let (k, v) = (&f[..i], text(&f[i + 1..]));
        if v.is_empty() {
            continue;
        }
        match k {
            b"SiteID" => s.meta.site = Some(v),
            b"FloorName" => s.meta.floor_name = Some(v),
            b"Brand" => brand = Some(v),
            b"Model" => model = Some(v),
            _ => {}
        }
    }
    match (brand, model) {
        (Some(b), Some(m)) => s.meta.device = Some(format!("{b} {m}")),
        (Some(one), None) | (None, Some(one)) => s.meta.device = Some(one),
        _ => {}
    }
}

#[inline]
fn vec3(c: &mut Cursor<'_>) -> Result<Vector3<f64>, String> {
    Ok(Vector3::new(c.num("x")?, c.num("y")?, c.num("z")?))
}

#[inline]
fn uncal(c: &mut Cursor<'_>, t: f64) -> Result<UncalSample, String> {
    let raw = vec3(c)?;
    let bias = Vector3::new(c.num("bias_x")?, c.num("bias_y")?, c.num("bias_z")?);
    Ok(UncalSample { t, sensor_t: t, raw, bias })
}

/// A beacon's major or minor: a number, or (Kaggle) a hashed hex string.
enum BeaconId<'a> {
    Number(i64),
    Hashed(&'a [u8]),
}

impl BeaconId<'_> {
    fn number(&self) -> Option<u32> {
        match self {
            BeaconId::Number(n) => u32::try_from(*n).ok(),
            BeaconId::Hashed(_) => None,
        }
    }
    fn is_hashed(&self) -> bool {
        matches!(self, BeaconId::Hashed(_))
    }
    fn text(&self) -> String {
        match self {
            BeaconId::Number(n) => n.to_string(),
            BeaconId::Hashed(h) => text(h),
        }
    }
}

fn beacon_id<'a>(c: &mut Cursor<'a>, name: &str) -> Result<BeaconId<'a>, String> {
    let n = c.n + 1;
    let f = c.field(name)?;
    if let Some(v) = parse_i64(f) {
        return Ok(BeaconId::Number(v));
    }
    let t = f.trim_ascii();
    if !t.is_empty() && t.iter().all(u8::is_ascii_hexdigit) {
        return Ok(BeaconId::Hashed(t));
    }
    Err(format!("field {n} ({name}) \"{}\" is neither an integer nor a hashed (hex) id", show(f)))
}

#[inline]
fn record<'a>(line: &'a [u8], out: &mut Out<'_, 'a>) -> Result<Rec, String> {
    let mut c = Cursor::new(line, b'\t');
    let ts = c.field("unix_ms")?;
    let ty = c.field("type")?;
    // Records left for later (or not needed) are not checked further: a second pass checks
    // what it reads.
    let deferrable = out.defer.covers(ty);
    match out.pass {
        Pass::SkipDeferrable if deferrable => return Ok(Rec::Deferred),
        Pass::OnlyDeferrable if !deferrable => return Ok(Rec::Deferred),
        _ => {}
    }
    if out.skip_radio && matches!(ty, b"TYPE_WIFI" | b"TYPE_BEACON") {
        return Ok(Rec::NotParsed);
    }
    let ms = parse_i64(ts).ok_or_else(|| format!("field 1 (unix_ms) \"{}\" is not an integer", show(ts)))?;
    if !is_type_name(ty) {
        return Err(format!("field 2 (type) \"{}\" is not a record type", show(ty)));
    }
    out.min_ms = out.min_ms.min(ms);
    let t = ms as f64 / 1000.0;
    let s = &mut *out.s;
    match ty {
        b"TYPE_ACCELEROMETER" => s.accel.push(Vec3Sample { t, sensor_t: t, v: vec3(&mut c)? }),
        b"TYPE_GYROSCOPE" => s.gyro.push(Vec3Sample { t, sensor_t: t, v: vec3(&mut c)? }),
        b"TYPE_MAGNETIC_FIELD" => s.mag.push(Vec3Sample { t, sensor_t: t, v: vec3(&mut c)? }),
        b"TYPE_ACCELEROMETER_UNCALIBRATED" => s.accel_uncal.push(uncal(&mut c, t)?),
        b"TYPE_GYROSCOPE_UNCALIBRATED" => s.gyro_uncal.push(uncal(&mut c, t)?),
        b"TYPE_MAGNETIC_FIELD_UNCALIBRATED" => s.mag_uncal.push(uncal(&mut c, t)?),
        b"TYPE_ROTATION_VECTOR" => {
            let v = vec3(&mut c)?;
            let q = quat_from_rotation_vector(v.x, v.y, v.z, None).ok_or_else(|| "rotation vector has no direction".to_string())?;
            let (azimuth_deg, pitch, roll) = android_orientation(&q);
            s.orientation.push(OrientationSample { t, sensor_t: t, azimuth_deg, pitch_deg: Some(pitch), roll_deg: Some(roll), quat: Some(q) });
        }
        b"TYPE_WIFI" => {
            let ssid = c.field("ssid")?;
            let bssid = c.field("bssid")?;
            if bssid.trim_ascii().is_empty() {
                return Err("field 4 (bssid) is empty".into());
            }
            let rssi = c.num("rssi")?;
            let freq = c.opt_num("frequency")?;
            let lastseen = c.opt_num("lastseen")?;
            out.wifi.push((
                t,
                WifiReading {
                    bssid: text(bssid).to_ascii_lowercase(),
                    ssid: text(ssid),
                    rssi_dbm: rssi,
                    frequency_mhz: freq,
                    age_s: lastseen.map(|ls| (ms as f64 - ls) / 1000.0),
                },
            ));
        }
        b"TYPE_BEACON" => {
            let uuid = c.field("uuid")?;
            let major = beacon_id(&mut c, "major")?;
            let minor = beacon_id(&mut c, "minor")?;
            let tx = c.num("tx_power")?;
            let rssi = c.num("rssi")?;
            let _distance = c.field("distance")?;
            let mac = c.field("mac")?;
            let (major_n, minor_n) = (major.number(), minor.number());
            s.ble.push(BleReading {
                t,
                mac: text(mac),
                uuid: Some(text(uuid)).filter(|u| !u.is_empty()),
                major: major_n,
                minor: minor_n,
                rssi_dbm: rssi,
                tx_power_dbm: Some(tx),
                beacon_id: (major.is_hashed() || minor.is_hashed()).then(|| format!("{}_{}", major.text(), minor.text())),
            });
        }
        b"TYPE_WAYPOINT" => {
            let east_m = c.num("x")?;
            let north_m = c.num("y")?;
            s.checkpoints.push(Checkpoint { t, pos: CheckpointPos::Local { east_m, north_m }, floor: None, label: None, up_m: None, walked_m: None });
        }
        _ => {
            out.unknown.add(ty);
            return Ok(Rec::Unknown);
        }
    }
    Ok(Rec::Kept)
}

#[cfg(test)]
mod tests {
    use crate::ingest::{IngestError, IngestOptions, LogInput, ingest};

    const LOG: &str = "#\tstartTime:1574559495255\n\
#\tSiteID:site-a\tSiteName:x\tFloorId:f\tFloorName:B1\n\
#\tBrand:OPPO\tModel:PBCM10\tAndroidName:8.1.0\tAPILevel:27\t\n\
1574559495401\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
1574559495401\tTYPE_GYROSCOPE\t-0.39\tnan\t0.09\t3\n\
1574559495402\tTYPE_MAGNETIC_FIELD\t29.7\t6.4\n\
15745594954x1\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
1574559495421\tTYPE_ROTATION_VECTOR\t0.06\t0.08\t0.57\t3\n\
1574559495430\tTYPE_WIFI\t\tAA:BB:CC:00:00:01\t-60\t2412\t1574559494430\n\
1574559495430\tTYPE_SOMETHING_NEW\t1\n\
\n\
1574559495441\tTYPE_ACCELEROMETER\t-0.68\t1.91\t10.36\t2\n\
1574559495263\tTYPE_WAYPOINT\t81.3\t93.3\n";

    #[test]
    fn header_meta_malformed_lines_and_unknown_types() {
        let r = ingest(LogInput::single("p.txt", LOG.as_bytes()), &IngestOptions::default()).unwrap();
        let s = &r.session;
        assert_eq!((s.meta.site.as_deref(), s.meta.floor_name.as_deref()), (Some("site-a"), Some("B1")));
        assert_eq!(s.meta.device.as_deref(), Some("OPPO PBCM10"));
        assert_eq!(s.accel.len(), 2);
        assert!(s.gyro.is_empty() && s.mag.is_empty());
        let issues: Vec<(u64, &str)> = r.report.issues.iter().map(|i| (i.line, i.reason.as_str())).collect();
        assert_eq!(
            issues,
            vec![(5, "field 4 (y) \"nan\" is not a finite number"), (6, "missing field 5 (z)"), (7, "field 1 (unix_ms) \"15745594954x1\" is not an integer"),]
        );
        assert_eq!(r.report.unknown_types.get("TYPE_SOMETHING_NEW"), Some(&1));
        let w = &s.wifi[0].readings[0];
        assert_eq!((w.bssid.as_str(), w.ssid.as_str(), w.age_s), ("aa:bb:cc:00:00:01", "", Some(1.0)));
        // The rotation vector: w rebuilt, azimuth in 0..360.
        let o = &s.orientation[0];
        assert!((o.quat.unwrap().into_inner().norm() - 1.0).abs() < 1e-12);
        assert!((0.0..360.0).contains(&o.azimuth_deg));
        // The waypoint keeps its own time even though it was written last.
        assert_eq!(s.checkpoints[0].t, 1574559495.263);
        let e = ingest(LogInput::single("p.txt", LOG.as_bytes()), &IngestOptions { format: None, strict: true, ..IngestOptions::default() }).unwrap_err();
        assert!(matches!(e, IngestError::Malformed(ref i) if i.line == 5 && i.file == "p.txt"), "{e:?}");
    }

    #[test]
    fn hashed_ids_are_ids_and_a_clock_from_zero_is_said() {
        // Kaggle's layout: identifiers hashed into hex, test-trace time from 0 ms.
        let log = "0\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
20\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
35\tTYPE_BEACON\t2a7e8b0ad0f3a3b7c5b1b0f4e3a4d2c1\t6ca9e5a1\t9f0b11d2\t-60\t-77\t3.2\te1c3f9b0a7d8c6e5f4a3b2c1d0e9f8a7b6c5d4e3\t35\n\
36\tTYPE_BEACON\tFDA50693-A4E2-4FB1-AFCF-C6EB07647825\t10073\t61418\t-65\t-82\t4.96\tD1:2C:3B:4A:59:68\t36\n\
37\tTYPE_BEACON\tu\tnot hex!\t1\t-65\t-82\t4.96\tm\t37\n\
40\tTYPE_WIFI\t7c1c0fb2b7a9d1e2f3a4b5c6d7e8f9a0b1c2d3e4\tda39a3ee5e6b4b0d3255bfef95601890afd80709\t-54\t5805\t0\n";
        let r = ingest(LogInput::single("test.txt", log.as_bytes()), &IngestOptions::default()).unwrap();
        let s = &r.session;
        assert_eq!(r.report.malformed, 1, "{:?}", r.report.issues);
        assert!(r.report.issues[0].reason.contains("field 4 (major) \"not hex!\""), "{:?}", r.report.issues);
        assert_eq!(s.ble.len(), 2);
        let hashed = &s.ble[0];
        assert_eq!((hashed.major, hashed.minor), (None, None));
        assert_eq!(hashed.beacon_id.as_deref(), Some("6ca9e5a1_9f0b11d2"));
        assert_eq!(hashed.uuid.as_deref(), Some("2a7e8b0ad0f3a3b7c5b1b0f4e3a4d2c1"));
        assert_eq!((s.ble[1].major, s.ble[1].minor, s.ble[1].beacon_id.as_ref()), (Some(10073), Some(61418), None));
        assert_eq!(s.wifi[0].readings[0].bssid, "da39a3ee5e6b4b0d3255bfef95601890afd80709");
        assert_eq!(s.accel[0].t, 0.0);
        assert!(r.report.notes.iter().any(|n| n.contains("not Unix time") && n.contains("no date")), "{:?}", r.report.notes);
        assert!(s.meta.clock_unix_offset_s.is_none());
        // Unix-time logs get no such note.
        let r = ingest(LogInput::single("p.txt", LOG.as_bytes()), &IngestOptions::default()).unwrap();
        assert!(r.report.notes.is_empty(), "{:?}", r.report.notes);
    }

    const BOTH: &str = "1574559495401\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
1574559495401\tTYPE_ACCELEROMETER_UNCALIBRATED\t-0.80\t1.80\t9.80\t0.05\t0.02\t0.02\t2\n\
1574559495402\tTYPE_GYROSCOPE_UNCALIBRATED\t0.11\t0.02\t0.03\t0.01\t0.02\t0.03\t3\n\
1574559495403\tTYPE_GYROSCOPE_UNCALIBRATED\t0.11\tbad\t0.03\t0.01\t0.02\t0.03\t3\n\
1574559495404\tTYPE_MAGNETIC_FIELD\t29.7\t6.4\t-40.1\t3\n";

    #[test]
    fn skip_uncalibrated_leaves_redundant_copies_unparsed_but_reads_a_missing_stream() {
        let opts = IngestOptions { skip_uncalibrated: true, ..IngestOptions::default() };
        let r = ingest(LogInput::single("p.txt", BOTH.as_bytes()), &opts).unwrap();
        let s = &r.session;
        // The calibrated gyro is missing, so the second pass read the uncalibrated records
        // (the accelerometer's too), and reported the bad one once.
        assert_eq!((s.accel.len(), s.accel_uncal.len(), s.gyro_uncal.len(), s.mag.len()), (1, 1, 1, 1));
        assert_eq!(r.report.malformed, 1);
        assert_eq!(r.report.issues[0].line, 4);
        assert_eq!(r.report.not_parsed, 0);
        // With every calibrated stream present, nothing uncalibrated is parsed.
        let full = format!("{BOTH}1574559495405\tTYPE_GYROSCOPE\t0.1\t0.0\t0.0\t3\n");
        let r = ingest(LogInput::single("p.txt", full.as_bytes()), &opts).unwrap();
        assert!(r.session.accel_uncal.is_empty() && r.session.gyro_uncal.is_empty());
        assert_eq!((r.report.not_parsed, r.report.malformed), (3, 0));
        assert_eq!(r.report.lines_read, 6);
    }

    #[test]
    fn skip_radio_counts_wifi_and_beacons_without_parsing_them() {
        let opts = IngestOptions { skip_radio: true, ..IngestOptions::default() };
        let r = ingest(LogInput::single("p.txt", LOG.as_bytes()), &opts).unwrap();
        assert!(r.session.wifi.is_empty());
        assert_eq!(r.report.not_parsed, 1);
        assert_eq!(r.session.accel.len(), 2, "the rest is read as before");
    }

    #[test]
    fn skip_orientation_defers_the_rotation_vector_until_the_magnetometer_is_missing() {
        let opts = IngestOptions { skip_orientation: true, ..IngestOptions::default() };
        let imu = "1574559495401\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n\
1574559495402\tTYPE_GYROSCOPE\t0.1\t0.0\t0.0\t3\n\
1574559495421\tTYPE_ROTATION_VECTOR\t0.06\t0.08\t0.57\t3\n";
        let with_mag = format!("{imu}1574559495404\tTYPE_MAGNETIC_FIELD\t29.7\t6.4\t-40.1\t3\n");
        let r = ingest(LogInput::single("p.txt", with_mag.as_bytes()), &opts).unwrap();
        assert!(r.session.orientation.is_empty());
        assert_eq!(r.report.not_parsed, 1);
        // No magnetometer: the heading needs the rotation vector, so it is read.
        let r = ingest(LogInput::single("p.txt", imu.as_bytes()), &opts).unwrap();
        assert_eq!(r.session.orientation.len(), 1);
        assert_eq!(r.report.not_parsed, 0);
    }
}
