//! Seeds: small slices of the real logs (read at runtime from `KROK_DATA_DIR`, never
//! copied into the repository), the simulator's walks written in every format, the
//! project's own Sensor Logger fixtures, and live batches and push bodies made from a
//! simulated walk.

use crate::{Input, NOW, Seed};
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::live::{Batch, LiveAzimuth, LiveCheckpoint, LiveGnss, LivePressure, LiveStep, LiveWifi};
use krok_engine::session::{CheckpointPos, Session};
use krok_engine::simulate::{self, GnssLoggerLayout, SimOptions};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Every seed, and the pools the mutations splice from.
#[derive(Debug, Default)]
pub struct Seeds {
    pub logs: Vec<Seed>,
    pub batches: Vec<Seed>,
    pub sensorlogger: Vec<Seed>,
    pub osmand: Vec<Seed>,
    /// Lines of every log seed (for splicing lines across formats).
    pub lines: Vec<Vec<u8>>,
    /// Record-type tokens seen in the seeds (`TYPE_WIFI`, `ACCE`, `Fix`, …).
    pub tokens: Vec<Vec<u8>>,
    /// Whether the real logs were found.
    pub real: bool,
}

/// The first `n` lines.
fn head(b: &[u8], n: usize) -> Vec<u8> {
    b.split_inclusive(|&c| c == b'\n').take(n).flatten().copied().collect()
}

/// About `n` lines spread over the whole file (its first 20, then every k-th): every record
/// type and the whole time span, in few lines.
fn stride(b: &[u8], n: usize) -> Vec<u8> {
    let lines: Vec<&[u8]> = b.split_inclusive(|&c| c == b'\n').collect();
    let k = (lines.len() / n.max(1)).max(1);
    lines.iter().enumerate().filter(|(i, _)| *i < 20 || i % k == 0).flat_map(|(_, l)| l.iter().copied()).collect()
}

fn log(name: impl Into<String>, files: Vec<(String, Vec<u8>)>) -> Seed {
    Seed { name: name.into(), input: Input::Log(files) }
}

/// Where this workspace's committed fixtures are.
fn workspace() -> PathBuf {
    krok_testdata::workspace_root()
}

impl Seeds {
    /// All seeds; the real-log ones only when `data` is given.
    pub fn load(data: Option<&Path>) -> Seeds {
        let mut s = Seeds { real: data.is_some(), ..Default::default() };
        if let Some(d) = data {
            s.real_logs(d);
        }
        s.fixtures();
        s.simulated();
        s.pools();
        s
    }

    fn real_logs(&mut self, d: &Path) {
        let plain = |p: &Path| krok_testdata::read_plain(p);
        let name_of = |p: &Path| krok_testdata::stem(p) + ".txt";
        // One path of each MSFT floor, two IPIN trials, every GnssLogger excerpt.
        let msft = krok_testdata::logs_under(d, "msft-indoor");
        for p in [msft.first(), msft.get(msft.len() / 2), msft.last()].into_iter().flatten() {
            let b = plain(p);
            self.logs.push(log(format!("msft head {}", name_of(p)), vec![(name_of(p), head(&b, 1500))]));
            self.logs.push(log(format!("msft stride {}", name_of(p)), vec![(name_of(p), stride(&b, 300))]));
        }
        let ipin = krok_testdata::logs_under(d, "ipin2023/logs");
        for p in ipin.iter().take(2) {
            let b = plain(p);
            self.logs.push(log(format!("ipin head {}", name_of(p)), vec![(name_of(p), head(&b, 1500))]));
            self.logs.push(log(format!("ipin stride {}", name_of(p)), vec![(name_of(p), stride(&b, 300))]));
        }
        for p in krok_testdata::logs_under(d, "gnsslogger") {
            let b = plain(&p);
            self.logs.push(log(format!("gnsslogger head {}", name_of(&p)), vec![(name_of(&p), head(&b, 300))]));
            self.logs.push(log(format!("gnsslogger stride {}", name_of(&p)), vec![(name_of(&p), stride(&b, 300))]));
        }
        // Two Oxford recordings: the accelerometer's first seconds, the foot sensor's rows.
        let ox_root = d.join("Oxford-step-counter-DataSet/optimisation/data");
        let mut ox: Vec<PathBuf> = std::fs::read_dir(&ox_root).into_iter().flatten().flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
        ox.sort();
        for dir in ox.iter().take(2) {
            let mut files = Vec::new();
            for (f, n) in [("accelerometer.csv", 1500), ("stepcounter.csv", 300), ("metadata.txt", 20)] {
                let p = [dir.join(f), dir.join(format!("{f}.gz"))].into_iter().find(|p| p.is_file());
                if let Some(p) = p {
                    files.push((f.to_string(), head(&plain(&p), n)));
                }
            }
            self.logs.push(log(format!("oxford {}", dir.display()), files));
        }
        // One HuMoLiRe walk: a few seconds of each sensor, the truth files whole.
        let hm = d.join("humolire/data");
        let walk = hm.join("imus/1/forward");
        let mut files = Vec::new();
        for f in ["accelerometer-calibrated.txt", "gyroscope-calibrated.txt", "keypoints.json", "references.txt", "record.properties"] {
            let p = [walk.join(f), walk.join(format!("{f}.gz"))].into_iter().find(|p| p.is_file());
            if let Some(p) = p {
                files.push((format!("imus/1/forward/{f}"), head(&plain(&p), 2500)));
            }
        }
        if let Ok(b) = std::fs::read(hm.join("participant.txt")) {
            files.push(("participant.txt".into(), b));
        }
        self.logs.push(log("humolire 1/forward", files));
    }

    /// The project's own generated Sensor Logger exports.
    fn fixtures(&mut self) {
        for plat in ["android", "ios"] {
            let dir = workspace().join("engine/tests/fixtures/sensorlogger").join(plat);
            let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
                .into_iter()
                .flatten()
                .flatten()
                .filter_map(|e| Some((e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).ok()?)))
                .collect();
            files.sort();
            if !files.is_empty() {
                self.logs.push(log(format!("sensorlogger fixture {plat}"), files));
            }
        }
    }

    /// Two simulated walks in every format the engine reads, and the live and push bodies
    /// made from one of them.
    fn simulated(&mut self) {
        for (scenario, seed) in [("straight", 1), ("stairs", 2)] {
            let opts = SimOptions { seed, duration_s: (scenario == "straight").then_some(25.0), ..SimOptions::default() };
            let Ok(sim) = simulate::simulate(scenario, &opts) else { continue };
            // A few thousand rows per stream: a walk of some steps, fast to parse and track.
            let native: Vec<(String, Vec<u8>)> = sim.files.iter().map(|(n, c)| (n.clone(), head(c.as_bytes(), 2500))).collect();
            let conv = Converted::of(&native);
            self.logs.push(log(format!("sim {scenario} native"), native.clone()));
            if let Ok(g) = simulate::to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1) {
                self.logs.push(log(format!("sim {scenario} gnsslogger"), vec![("gnss_log.txt".into(), head(g.as_bytes(), 5000))]));
            }
            self.logs.push(log(format!("sim {scenario} msft"), vec![("path.txt".into(), conv.msft())]));
            self.logs.push(log(format!("sim {scenario} ipin"), vec![("ipin.txt".into(), conv.ipin())]));
            self.logs.push(log(format!("sim {scenario} oxford"), vec![("accelerometer.csv".into(), conv.oxford())]));
            self.logs.push(log(format!("sim {scenario} humolire"), conv.humolire()));
            // The simulated session itself, for the live and push seeds.
            let files: Vec<LogFile<'_>> = native.iter().map(|(n, d)| LogFile { name: n.clone(), data: d.as_slice().into() }).collect();
            if let Ok(ing) = ingest(LogInput { files }, &IngestOptions::default()) {
                self.live(scenario, &ing.session);
            }
        }
        self.osmand_seeds();
    }

    fn live(&mut self, name: &str, s: &Session) {
        let batches = batches_of(s);
        let relative = relative_batches(&batches);
        for (what, bs) in [("unix", batches), ("relative", relative)] {
            let bodies = bs.iter().filter_map(|b| serde_json::to_vec(b).ok()).collect();
            self.batches.push(Seed { name: format!("sim {name} batches {what}"), input: Input::Batches(bodies) });
        }
        self.sensorlogger.push(Seed { name: format!("sim {name} sensorlogger push"), input: Input::SensorLogger(sensorlogger_body(s)) });
    }

    fn osmand_seeds(&mut self) {
        let full = "id=phone1&lat=50.0875&lon=14.4213&timestamp=1799999900&accuracy=4.5&altitude=235.2&speed=1.2&bearing=87.5";
        let seeds = [
            (full, ""),
            ("id=phone1&lat=50.0875&lon=14.4213&timestamp=1799999900123", ""),
            ("id=phone1&lat=50.0875&lon=14.4213", ""),
            ("", full),
            ("id=phone1", "lat=50.0875&lon=14.4213&timestamp=1799999900&speed=0.5"),
            ("id=ph%20one&lat=-33.86&lon=151.2&accuracy=12", "bearing=359.9&altitude=-5"),
        ];
        for (i, (q, b)) in seeds.into_iter().enumerate() {
            self.osmand.push(Seed { name: format!("osmand {i}"), input: Input::Osmand { query: q.into(), body: b.into() } });
        }
    }

    /// Lines and type tokens of every log seed.
    fn pools(&mut self) {
        let mut tokens = std::collections::BTreeSet::new();
        for s in &self.logs {
            let Input::Log(files) = &s.input else { continue };
            for (_, d) in files {
                for (i, l) in d.split(|&c| c == b'\n').enumerate() {
                    if i % 7 == 0 && l.len() < 400 {
                        self.lines.push(l.to_vec());
                    }
                    // A leading word of letters, digits and `_` (`TYPE_GYROSCOPE`, `ACCE`, `Fix`).
                    let w: Vec<u8> = l.iter().copied().take_while(|c| c.is_ascii_alphanumeric() || *c == b'_').collect();
                    if w.len() >= 3 && w.iter().any(u8::is_ascii_alphabetic) {
                        tokens.insert(w);
                    }
                    for f in l.split(|c| b"\t;,".contains(c)).skip(1).take(2) {
                        if f.starts_with(b"TYPE_") {
                            tokens.insert(f.to_vec());
                        }
                    }
                }
            }
        }
        self.tokens = tokens.into_iter().collect();
    }
}

/// The rows of the simulator's native streams, for writing them in other formats.
struct Converted {
    start_ns: i64,
    /// (ns, values) per stream.
    accel: Vec<(i64, Vec<f64>)>,
    gyro: Vec<(i64, Vec<f64>)>,
    mag: Vec<(i64, Vec<f64>)>,
    pressure: Vec<(i64, Vec<f64>)>,
}

impl Converted {
    fn of(native: &[(String, Vec<u8>)]) -> Converted {
        let rows = |sensor: &str| -> Vec<(i64, Vec<f64>)> {
            let suffix = format!("-{sensor}.csv");
            let Some((_, d)) = native.iter().find(|(n, _)| n.ends_with(&suffix)) else { return Vec::new() };
            String::from_utf8_lossy(d)
                .lines()
                .skip(1)
                .filter_map(|l| {
                    let mut it = l.split(',');
                    let ns = it.next()?.parse().ok()?;
                    Some((ns, it.filter_map(|v| v.parse().ok()).collect()))
                })
                .collect()
        };
        let accel = rows("accelerometer");
        let start_ns = accel.first().map_or(0, |r| r.0);
        Converted { start_ns, accel, gyro: rows("gyroscope"), mag: rows("magnetometer"), pressure: rows("pressure") }
    }

    /// Every stream's rows merged in time order, with the stream's tag.
    fn merged<'a>(&'a self, tags: [&'a str; 4]) -> Vec<(i64, &'a str, &'a [f64])> {
        let mut all: Vec<(i64, &str, &[f64])> = Vec::new();
        for (rows, tag) in [&self.accel, &self.gyro, &self.mag, &self.pressure].into_iter().zip(tags) {
            all.extend(rows.iter().map(|(t, v)| (*t, tag, v.as_slice())));
        }
        all.sort_by_key(|r| r.0);
        all
    }

    fn msft(&self) -> Vec<u8> {
        let ms0 = self.start_ns / 1_000_000;
        let mut out = format!("#\tstartTime:{ms0}\n#\tSiteID:sim\tSiteName:sim\tFloorId:F1\tFloorName:F1\n");
        for (t, tag, v) in self.merged(["TYPE_ACCELEROMETER", "TYPE_GYROSCOPE", "TYPE_MAGNETIC_FIELD", "TYPE_PRESSURE"]) {
            let _ = write!(out, "{}\t{tag}", t / 1_000_000);
            for x in v.iter().take(3) {
                let _ = write!(out, "\t{x}");
            }
            out.push_str("\t3\n");
        }
        let _ = writeln!(out, "{}\tTYPE_WAYPOINT\t10.0\t20.0", ms0 + 500);
        out.into_bytes()
    }

    fn ipin(&self) -> Vec<u8> {
        let mut out = String::from("% GetSensorData 2.21\n% simulated walk\n");
        for (t, tag, v) in self.merged(["ACCE", "GYRO", "MAGN", "PRES"]) {
            let app = (t - self.start_ns) as f64 / 1e9;
            let _ = write!(out, "{tag};{app:.3};{:.6}", app + 1000.0);
            for x in v.iter().take(3) {
                let _ = write!(out, ";{x}");
            }
            out.push_str(";3\n");
        }
        out.push_str("POSI;0.500;1;49.4526;11.0772;0;0\n");
        out.into_bytes()
    }

    fn oxford(&self) -> Vec<u8> {
        let mut out = String::new();
        for (t, v) in &self.accel {
            let _ = write!(out, "{t},3");
            for x in v.iter().take(3) {
                let _ = write!(out, ",{x}");
            }
            out.push('\n');
        }
        out.into_bytes()
    }

    fn humolire(&self) -> Vec<(String, Vec<u8>)> {
        let file = |name: &str, rows: &[(i64, Vec<f64>)]| {
            let mut out = format!("{name}\n\nAll values are in SI units.\nsimulated\n\nelapsed-time-system elapsed-time-sensor x y z\n");
            for (t, v) in rows {
                let s = (t - self.start_ns) as f64 / 1e9;
                let _ = write!(out, "{s:.3} {s:.3}");
                for x in v.iter().take(3) {
                    let _ = write!(out, " {x}");
                }
                out.push('\n');
            }
            (format!("imus/1/sim/{name}"), out.into_bytes())
        };
        let props = format!("[Device]=\nManufacturer=Sim\nModel=sim\n[Time]=\nStartTime={:.3}\n", self.start_ns as f64 / 1e9);
        vec![
            file("accelerometer-calibrated.txt", &self.accel),
            file("gyroscope-calibrated.txt", &self.gyro),
            ("imus/1/sim/record.properties".into(), props.into_bytes()),
            (
                "imus/1/sim/keypoints.json".into(),
                br#"{"starting_position": {"x": 1, "y": 2}, "starting_heading": 0, "count": 1, "0": {"x": 5, "y": 2}}"#.to_vec(),
            ),
            ("imus/1/sim/references.txt".into(), b"references.txt\n\ntimestamp Reference timestamp when clicked.\n1.0\n3.0\n".to_vec()),
        ]
    }
}

/// A session's live streams as three batches (Unix times), a few WiFi readings added.
fn batches_of(s: &Session) -> Vec<Batch> {
    let mut b = vec![Batch::default(), Batch::default(), Batch::default()];
    for (i, x) in b.iter_mut().enumerate() {
        x.seq = i as u64 + 1;
    }
    let part = |t: f64| -> usize {
        let (a, z) = (s.step_events.first().copied().unwrap_or(0.0), s.step_events.last().copied().unwrap_or(1.0));
        (((t - a) / (z - a).max(1e-9) * 3.0).floor().clamp(0.0, 2.0)) as usize
    };
    for &t in &s.step_events {
        b[part(t)].steps.push(LiveStep { t, length_m: Some(0.7) });
    }
    for o in s.orientation.iter().step_by(10) {
        b[part(o.t)].azimuth.push(LiveAzimuth { t: o.t, azimuth_deg: o.azimuth_deg, pitch_deg: o.pitch_deg, roll_deg: o.roll_deg });
    }
    for p in s.pressure.iter().step_by(5) {
        b[part(p.t)].pressure.push(LivePressure { t: p.t, hpa: p.value });
    }
    for g in &s.gnss {
        b[part(g.t)].gnss.push(LiveGnss {
            t: g.t,
            lat: g.lat,
            lon: g.lon,
            accuracy_m: g.accuracy_m,
            altitude_m: g.alt_m,
            speed_mps: g.speed_mps,
            bearing_deg: g.bearing_deg,
            provider: Some(g.provider.clone()),
        });
    }
    for c in &s.checkpoints {
        let (lat, lon, east_m, north_m) = match c.pos {
            CheckpointPos::Geodetic { lat, lon } => (Some(lat), Some(lon), None, None),
            CheckpointPos::Local { east_m, north_m } => (None, None, Some(east_m), Some(north_m)),
        };
        b[part(c.t)].checkpoints.push(LiveCheckpoint { t: c.t, lat, lon, east_m, north_m, floor: c.floor, up_m: c.up_m, label: c.label.clone() });
    }
    let t0 = s.step_events.first().copied().unwrap_or(0.0);
    for (k, bssid) in ["aa:bb:cc:00:00:01", "aa:bb:cc:00:00:02", "AA:BB:CC:00:00:03"].into_iter().enumerate() {
        b[k].wifi.push(LiveWifi { t: t0 + k as f64, bssid: bssid.into(), rssi_dbm: -60.0 - k as f64, frequency_mhz: Some(2412.0), ssid: Some("x,y".into()) });
    }
    b
}

/// The same batches on a clock from the first step, `clock_unix_offset_s` telling its start.
fn relative_batches(b: &[Batch]) -> Vec<Batch> {
    let t0 = b.iter().flat_map(|x| x.steps.iter().map(|s| s.t)).fold(f64::INFINITY, f64::min);
    let t0 = if t0.is_finite() { t0.floor() } else { 0.0 };
    let mut out = b.to_vec();
    for x in &mut out {
        x.clock_unix_offset_s = Some(t0);
        x.steps.iter_mut().for_each(|v| v.t -= t0);
        x.azimuth.iter_mut().for_each(|v| v.t -= t0);
        x.pressure.iter_mut().for_each(|v| v.t -= t0);
        x.gnss.iter_mut().for_each(|v| v.t -= t0);
        x.wifi.iter_mut().for_each(|v| v.t -= t0);
        x.checkpoints.iter_mut().for_each(|v| v.t -= t0);
    }
    out
}

/// A Sensor Logger push body of a session's compass, barometer and GNSS, moved to just
/// before [`NOW`], and raw IMU records it ignores.
fn sensorlogger_body(s: &Session) -> Vec<u8> {
    let t0 = s.orientation.first().map_or(0.0, |o| o.t);
    let ns = |t: f64| ((t - t0 + NOW - 120.0) * 1e9) as i64;
    let mut payload = Vec::new();
    for o in s.orientation.iter().step_by(20).take(40) {
        payload.push(serde_json::json!({"name": "compass", "time": ns(o.t), "values": {"magneticBearing": o.azimuth_deg}}));
    }
    for p in s.pressure.iter().step_by(10).take(20) {
        payload.push(serde_json::json!({"name": "barometer", "time": ns(p.t), "values": {"pressure": p.value, "relativeAltitude": 0.1}}));
    }
    for g in s.gnss.iter().take(20) {
        payload.push(serde_json::json!({"name": "location", "time": ns(g.t), "values": {
            "latitude": g.lat, "longitude": g.lon, "altitude": g.alt_m, "speed": g.speed_mps, "bearing": g.bearing_deg,
            "horizontalAccuracy": g.accuracy_m}}));
    }
    for a in s.accel.iter().step_by(50).take(10) {
        payload.push(serde_json::json!({"name": "accelerometer", "time": ns(a.t), "values": {"x": a.v.x, "y": a.v.y, "z": a.v.z}}));
    }
    let m = serde_json::json!({"messageId": 1, "sessionId": "sim-session", "deviceId": "sim-device", "payload": payload});
    serde_json::to_vec(&m).unwrap_or_default()
}
