//! Krok's native format (docs/native-format.md): a folder of per-sensor CSV files named
//! `YYYY-MM-DD--HH-MM-SS-SENSORNAME.csv`, header row, columns by name.

use super::detect::native_name;
use super::lines::text;
use super::report::{IngestError, ParseReport, Sink};
use super::table::{Cells, Table};
use super::{LogFile, group_wifi};
use crate::session::{BleReading, Checkpoint, CheckpointPos, GnssFix, OrientationSample, ScalarSample, Session, UncalSample, Vec3Sample, WifiReading};
use nalgebra::Vector3;

const SENSORS: [&str; 11] =
    ["accelerometer", "gyroscope", "magnetometer", "pressure", "orientation", "stepdetector", "wifi", "ble", "gnss", "checkpoints", "truth"];

pub(crate) fn parse(files: &[&LogFile<'_>], s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    // All files of one folder must share the session-start prefix (the spec's rule): two
    // sessions mixed would interleave two walks.
    let mut prefix: Option<(&str, &str)> = None;
    let mut tables: Vec<(String, Table<'_>)> = Vec::new();
    for f in files {
        let Some((p, sensor)) = native_name(&f.name) else {
            sink.ignore(format!("file:{}", f.name), 1);
            continue;
        };
        match prefix {
            None => prefix = Some((p, &f.name)),
            Some((p0, first)) if p0 != p => {
                return Err(IngestError::Invalid {
                    file: f.name.clone(),
                    reason: format!("session start {p} differs from {p0} of {first}; a native folder holds one session"),
                });
            }
            _ => {}
        }
        let sensor = sensor.to_ascii_lowercase();
        if !SENSORS.contains(&sensor.as_str()) {
            sink.ignore(format!("file:{}", f.name), 1);
            continue;
        }
        sink.report.files.push(f.name.clone());
        if let Some(table) = Table::open(&f.name, &f.data) {
            tables.push((sensor, table));
        }
    }
    let mut truth: Vec<TrueStep> = Vec::new();
    // Each file is parsed on its own (the large IMU files side by side on all cores), then
    // the parts are joined in file order: the report and a strict run's first error are
    // those of parsing them one after another.
    for part in parse_all(&tables, sink.strict) {
        let (part, report, steps) = part?;
        s.absorb(part);
        sink.report.absorb(report);
        truth.extend(steps);
    }
    walked_from_truth(&mut s.checkpoints, &mut truth);
    Ok(())
}

type Part = Result<(Session, ParseReport, Vec<TrueStep>), IngestError>;

/// Below this much text a folder is parsed on one thread (a thread costs more than it saves).
const PARALLEL_BYTES: usize = 4 << 20;

fn parse_one(sensor: &str, table: &Table<'_>, strict: bool) -> Part {
    let (mut part, mut report, mut truth) = (Session::default(), ParseReport::default(), Vec::new());
    let mut sink = Sink { report: &mut report, strict };
    let (read, kept) = parse_table(sensor, table, &mut part, &mut truth, &mut sink)?;
    report.lines_read += read;
    report.records += kept;
    Ok((part, report, truth))
}

/// Every table parsed, in the tables' order, on up to all cores, largest first.
fn parse_all(tables: &[(String, Table<'_>)], strict: bool) -> Vec<Part> {
    let bytes: usize = tables.iter().map(|(_, t)| t.len()).sum();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(tables.len());
    if threads <= 1 || bytes < PARALLEL_BYTES {
        return tables.iter().map(|(sensor, t)| parse_one(sensor, t, strict)).collect();
    }
    let mut order: Vec<usize> = (0..tables.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(tables[i].1.len()));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut done: Vec<(usize, Part)> = std::thread::scope(|sc| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                sc.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&i) = order.get(k) else { break };
                        let (sensor, t) = &tables[i];
                        mine.push((i, parse_one(sensor, t, strict)));
                    }
                    mine
                })
            })
            .collect();
        // A panic in a worker is a bug; it goes on as it would have on one thread.
        workers.into_iter().flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, p)| p).collect()
}

/// One row of the per-step truth: when the step ended, how long it took, how far it went.
#[derive(Debug, Clone, Copy)]
struct TrueStep {
    t: f64,
    period_s: Option<f64>,
    length_m: f64,
}

/// Fill the checkpoints' `walked_m` from the per-step truth, unless the checkpoints file
/// gave it: the true steps' lengths summed up to each checkpoint's time, a step in progress
/// counted by the share of its period already walked.
fn walked_from_truth(cps: &mut [Checkpoint], steps: &mut [TrueStep]) {
    if steps.is_empty() || cps.iter().any(|c| c.walked_m.is_some()) {
        return;
    }
    steps.sort_by(|a, b| a.t.total_cmp(&b.t));
    for c in cps.iter_mut() {
        let mut walked = 0.0;
        let mut prev_t = f64::NEG_INFINITY;
        for st in steps.iter() {
            if st.t <= c.t {
                walked += st.length_m;
            } else {
                // Without a period the step began at the previous heel strike.
                let start = st.t - st.period_s.unwrap_or(st.t - prev_t);
                if start.is_finite() && st.t > start && c.t > start {
                    walked += st.length_m * (c.t - start) / (st.t - start);
                }
                break;
            }
            prev_t = st.t;
        }
        c.walked_m = Some(walked);
    }
}

fn known_columns(sensor: &str) -> &'static [&'static str] {
    match sensor {
        "accelerometer" => &["timestamp_ns", "x", "y", "z"],
        "gyroscope" | "magnetometer" => &["timestamp_ns", "x", "y", "z", "bias_x", "bias_y", "bias_z"],
        "pressure" => &["timestamp_ns", "pressure_hpa"],
        "orientation" => &["timestamp_ns", "azimuth_deg", "pitch_deg", "roll_deg"],
        "stepdetector" => &["timestamp_ns", "value"],
        // The simulator's per-step truth: the step times, lengths and periods are read.
        "truth" => &["timestamp_ns", "step", "east_m", "north_m", "up_m", "floor", "heading_deg", "step_length_m", "period_s", "terrain"],
        "wifi" => &["timestamp_ns", "bssid", "rssi_dbm", "ssid", "frequency_mhz", "age_ms"],
        "ble" => &["timestamp_ns", "mac", "rssi_dbm", "uuid", "major", "minor", "tx_power_dbm"],
        "gnss" => &[
            "timestamp_ns",
            "latitude",
            "longitude",
            "provider",
            "altitude_m",
            "accuracy_m",
            "speed_mps",
            "bearing_deg",
            "satellites_in_view",
            "satellites_used",
            "fix_time_ns",
        ],
        _ => &["timestamp_ns", "latitude", "longitude", "east_m", "north_m", "floor", "label", "up_m", "walked_m"],
    }
}

fn u16_of(v: Option<i64>, what: &str) -> Result<Option<u16>, String> {
    v.map(|n| u16::try_from(n).map_err(|_| format!("{what} {n} is out of range"))).transpose()
}

fn u32_of(v: Option<i64>, what: &str) -> Result<Option<u32>, String> {
    v.map(|n| u32::try_from(n).map_err(|_| format!("{what} {n} is out of range"))).transpose()
}

fn parse_table(sensor: &str, tb: &Table<'_>, s: &mut Session, truth: &mut Vec<TrueStep>, sink: &mut Sink<'_>) -> Result<(u64, u64), IngestError> {
    tb.ignore_unknown_columns(known_columns(sensor), &format!("column:{sensor}."), sink);
    let c = Cells { header: &tb.header };
    let ts = tb.require("timestamp_ns")?;
    match sensor {
        "accelerometer" | "gyroscope" | "magnetometer" => {
            let (x, y, z) = (tb.require("x")?, tb.require("y")?, tb.require("z")?);
            let bias = [tb.col("bias_x"), tb.col("bias_y"), tb.col("bias_z")];
            let (cal, uncal) = match sensor {
                "accelerometer" => (&mut s.accel, None),
                "gyroscope" => (&mut s.gyro, Some(&mut s.gyro_uncal)),
                _ => (&mut s.mag, Some(&mut s.mag_uncal)),
            };
            let mut uncal = uncal;
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                let v = Vector3::new(c.num(f, x)?, c.num(f, y)?, c.num(f, z)?);
                let b = [c.opt(f, bias[0])?, c.opt(f, bias[1])?, c.opt(f, bias[2])?];
                match (b, uncal.as_deref_mut()) {
                    ([Some(bx), Some(by), Some(bz)], Some(u)) => {
                        // Uncalibrated with the phone's bias: keep both, calibrated = value − bias.
                        let bias = Vector3::new(bx, by, bz);
                        u.push(UncalSample { t, sensor_t: t, raw: v, bias });
                        cal.push(Vec3Sample { t, sensor_t: t, v: v - bias });
                    }
                    ([None, None, None], _) => cal.push(Vec3Sample { t, sensor_t: t, v }),
                    _ => return Err("bias_x, bias_y, bias_z must be all given or all empty".into()),
                }
                Ok(true)
            })
        }
        "pressure" => {
            let p = tb.require("pressure_hpa")?;
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                s.pressure.push(ScalarSample { t, sensor_t: t, value: c.num(f, p)? });
                Ok(true)
            })
        }
        "orientation" => {
            let az = tb.require("azimuth_deg")?;
            let (pitch, roll) = (tb.col("pitch_deg"), tb.col("roll_deg"));
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                s.orientation.push(OrientationSample {
                    t,
                    sensor_t: t,
                    azimuth_deg: super::rotation::wrap360(c.num(f, az)?),
                    pitch_deg: c.opt(f, pitch)?,
                    roll_deg: c.opt(f, roll)?,
                    quat: None,
                });
                Ok(true)
            })
        }
        "stepdetector" => tb.rows(sink, |f| {
            s.step_events.push(c.ns_to_s(f, ts)?);
            Ok(true)
        }),
        "truth" => {
            let (len, period) = (tb.col("step_length_m"), tb.col("period_s"));
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                s.true_steps.push(t);
                // Step lengths make the checkpoints' true walked distance.
                if let Some(length_m) = c.opt(f, len)? {
                    truth.push(TrueStep { t, period_s: c.opt(f, period)?, length_m });
                }
                Ok(true)
            })
        }
        "wifi" => {
            let (bssid, rssi) = (tb.require("bssid")?, tb.require("rssi_dbm")?);
            let (ssid, freq, age) = (tb.col("ssid"), tb.col("frequency_mhz"), tb.col("age_ms"));
            let mut rows: Vec<(f64, WifiReading)> = Vec::new();
            let out = tb.rows(sink, |f| {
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
                        rssi_dbm: c.num(f, rssi)?,
                        frequency_mhz: c.opt(f, freq)?,
                        age_s: c.opt(f, age)?.map(|ms| ms / 1000.0),
                    },
                ));
                Ok(true)
            })?;
            s.wifi.extend(group_wifi(rows));
            Ok(out)
        }
        "ble" => {
            let (mac, rssi) = (tb.require("mac")?, tb.require("rssi_dbm")?);
            let (uuid, major, minor, tx) = (tb.col("uuid"), tb.col("major"), tb.col("minor"), tb.col("tx_power_dbm"));
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                let m = c.raw(f, mac)?;
                if m.trim_ascii().is_empty() {
                    return Err(format!("field {} (mac) is empty", mac + 1));
                }
                s.ble.push(BleReading {
                    t,
                    mac: text(m),
                    uuid: uuid.and_then(|i| f.get(i)).map(|v| text(v)).filter(|u| !u.is_empty()),
                    major: u32_of(c.opt_int(f, major)?, "major")?,
                    minor: u32_of(c.opt_int(f, minor)?, "minor")?,
                    rssi_dbm: c.num(f, rssi)?,
                    tx_power_dbm: c.opt(f, tx)?,
                    beacon_id: None,
                });
                Ok(true)
            })
        }
        "gnss" => {
            let (lat, lon) = (tb.require("latitude")?, tb.require("longitude")?);
            let [prov, alt, acc, spd, brg, siv, sus, fix] =
                ["provider", "altitude_m", "accuracy_m", "speed_mps", "bearing_deg", "satellites_in_view", "satellites_used", "fix_time_ns"].map(|n| tb.col(n));
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                let fix_time_unix = match fix {
                    Some(i) if f.get(i).is_some_and(|v| !v.trim_ascii().is_empty()) => Some(c.ns_to_s(f, i)?),
                    _ => None,
                };
                s.gnss.push(GnssFix {
                    t,
                    fix_time_unix,
                    provider: prov.and_then(|i| f.get(i)).map(|v| text(v)).filter(|p| !p.is_empty()).unwrap_or_else(|| "gnss".into()),
                    lat: c.num(f, lat)?,
                    lon: c.num(f, lon)?,
                    alt_m: c.opt(f, alt)?,
                    accuracy_m: c.opt(f, acc)?,
                    speed_mps: c.opt(f, spd)?,
                    bearing_deg: c.opt(f, brg)?,
                    satellites_in_view: u16_of(c.opt_int(f, siv)?, "satellites_in_view")?,
                    satellites_used: u16_of(c.opt_int(f, sus)?, "satellites_used")?,
                });
                Ok(true)
            })
        }
        _ => {
            // checkpoints: geodetic or local, whichever pair the header has.
            let geo = (tb.col("latitude"), tb.col("longitude"));
            let local = (tb.col("east_m"), tb.col("north_m"));
            let (floor, label, up, walked) = (tb.col("floor"), tb.col("label"), tb.col("up_m"), tb.col("walked_m"));
            let pos_cols = match (geo, local) {
                ((Some(a), Some(b)), _) => (a, b, true),
                (_, (Some(a), Some(b))) => (a, b, false),
                _ => return Err(tb.header_error("missing required columns `latitude,longitude` or `east_m,north_m`")),
            };
            tb.rows(sink, |f| {
                let t = c.ns_to_s(f, ts)?;
                let (a, b) = (c.num(f, pos_cols.0)?, c.num(f, pos_cols.1)?);
                let pos = if pos_cols.2 { CheckpointPos::Geodetic { lat: a, lon: b } } else { CheckpointPos::Local { east_m: a, north_m: b } };
                let floor = c.opt_int(f, floor)?.map(|n| i32::try_from(n).map_err(|_| format!("floor {n} is out of range"))).transpose()?;
                let label = label.and_then(|i| f.get(i)).map(|v| text(v)).filter(|l| !l.is_empty());
                let up_m = match up {
                    Some(i) if f.get(i).is_some_and(|v| !v.is_empty()) => Some(c.num(f, i)?),
                    _ => None,
                };
                let walked_m = match walked {
                    Some(i) if f.get(i).is_some_and(|v| !v.is_empty()) => Some(c.num(f, i)?),
                    _ => None,
                };
                s.checkpoints.push(Checkpoint { t, pos, floor, label, up_m, walked_m });
                Ok(true)
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cp(t: f64) -> Checkpoint {
        Checkpoint { t, pos: CheckpointPos::Local { east_m: 0.0, north_m: 0.0 }, floor: None, label: None, up_m: None, walked_m: None }
    }

    /// A native folder: accelerometer (large enough to be parsed in parallel) and gyroscope
    /// files, each with a malformed line, and an extra column.
    fn big_folder() -> Vec<LogFile<'static>> {
        let imu = |bad_at: usize, rows: usize, extra: bool| {
            let mut t = String::from(if extra { "timestamp_ns,x,y,z,spare\n" } else { "timestamp_ns,x,y,z\n" });
            for i in 0..rows {
                if i == bad_at {
                    t.push_str("12,oops,0,0\n");
                } else {
                    t.push_str(&format!("{},0.{i:06},0.25,9.81{}\n", 1_000_000_000 + i as u64 * 10_000_000, if extra { ",7" } else { "" }));
                }
            }
            t.into_bytes()
        };
        vec![
            LogFile { name: "2024-01-01--00-00-00-accelerometer.csv".into(), data: imu(3, 150_000, true).into() },
            LogFile { name: "2024-01-01--00-00-00-gyroscope.csv".into(), data: imu(1, 1_000, false).into() },
        ]
    }

    #[test]
    fn files_parsed_side_by_side_report_as_if_one_after_another() {
        let files = big_folder();
        assert!(files.iter().map(|f| f.data.len()).sum::<usize>() > PARALLEL_BYTES);
        let refs: Vec<&LogFile<'_>> = files.iter().collect();
        let (mut s, mut report) = (Session::default(), ParseReport::default());
        parse(&refs, &mut s, &mut Sink { report: &mut report, strict: false }).unwrap();
        assert_eq!((s.accel.len(), s.gyro.len()), (149_999, 999));
        assert_eq!((report.lines_read, report.records, report.malformed), (151_000, 150_998, 2));
        // Issues in file order although the gyroscope (smaller) may finish first.
        let at: Vec<(&str, u64)> = report.issues.iter().map(|i| (&i.file[21..], i.line)).collect();
        assert_eq!(at, [("accelerometer.csv", 5), ("gyroscope.csv", 3)]);
        assert_eq!(report.ignored.values().sum::<u64>(), 1, "{:?}", report.ignored);
        // Strict: the first file's first bad line, as one after another would stop there.
        let mut r2 = ParseReport::default();
        let err = parse(&refs, &mut Session::default(), &mut Sink { report: &mut r2, strict: true }).unwrap_err();
        assert!(matches!(&err, IngestError::Malformed(i) if i.file.ends_with("accelerometer.csv") && i.line == 5), "{err}");
    }

    #[test]
    fn checkpoints_walked_length_from_the_per_step_truth() {
        // Steps of 0.7 m ending at 1.5, 2.0, 2.5 s (0.5 s each); a checkpoint before them,
        // one half-way through the second step, one after the last.
        let mut steps: Vec<TrueStep> = [2.5, 1.5, 2.0].iter().map(|&t| TrueStep { t, period_s: Some(0.5), length_m: 0.7 }).collect();
        let mut cps = [cp(0.5), cp(1.75), cp(9.0)];
        walked_from_truth(&mut cps, &mut steps);
        let w: Vec<f64> = cps.iter().map(|c| c.walked_m.unwrap()).collect();
        assert!(w[0].abs() < 1e-12 && (w[1] - 1.05).abs() < 1e-12 && (w[2] - 2.1).abs() < 1e-12, "{w:?}");
        // A checkpoints file's own walked_m wins.
        let mut given = [cp(0.5), Checkpoint { walked_m: Some(3.0), ..cp(9.0) }];
        walked_from_truth(&mut given, &mut steps);
        assert_eq!((given[0].walked_m, given[1].walked_m), (None, Some(3.0)));
    }
}
