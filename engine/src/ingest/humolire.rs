//! HuMoLiRe (Ghaoui et al., IEEE Sensors J. 2023): one walk is a folder (or zip) of
//! Senslogs text files plus the dataset's ground truth.
//!
//! - `accelerometer-calibrated.txt` (m/s²), `gyroscope-calibrated.txt` (rad/s): text header
//!   lines, then the column header `elapsed-time-system elapsed-time-sensor x y z`, then
//!   space-separated rows; times in seconds since the recording started. `t` is the
//!   system column (the clock of the tap times), `sensor_t` the sensor's.
//! - `keypoints.json`: `starting_position {x,y}`, `starting_heading` (degrees), `count`, and
//!   keypoints `"0"…` as `{x,y}` metres in the map's frame. The frame is right-handed: the
//!   gyroscope's turn directions on the walks agree with the route's turns with x east and
//!   y north (a y-down image frame would mirror every turn), so x, y are used as east, north.
//!   `starting_heading` is the upstream PDR's initial heading: an angle from +x, counter-
//!   clockwise (0 walks the `forward` route's first leg along +x), i.e. 90° − it clockwise
//!   from north.
//! - `references.txt`: header lines, `elapsed-time-system`, then one row per tap
//!   (`t 0.0 0.0`); row i is when the walker passed keypoint i.
//! - `record.properties`: Senslogs `Key=Value` lines; `Manufacturer`, `Model`, and
//!   `StartTime` (Unix s of `t = 0`).
//! - `participant.txt` (the dataset's `data/participant.txt`, where given): `number height
//!   gender age` rows, height in cm. The walker is the folder above the sequence
//!   (`imus/<walker>/<sequence>/`).
//!
//! Checkpoints: the starting position at `t = 0` (label `start`), then each keypoint at its
//! tap time (label = its key), all [`CheckpointPos::Local`].

use super::LogFile;
use super::lines::{Lines, is_blank, parse_f64, show, text, trim};
use super::report::{IngestError, Sink};
use super::wrap360;
use crate::session::{Checkpoint, CheckpointPos, Session, Vec3Sample};
use nalgebra::Vector3;

/// The column header line every Senslogs sensor file has before its rows.
const COLUMNS: &[u8] = b"elapsed-time-system";

/// Base names (lower case) this reader knows.
pub(crate) const FILES: [&str; 6] =
    ["accelerometer-calibrated.txt", "gyroscope-calibrated.txt", "keypoints.json", "references.txt", "record.properties", "participant.txt"];

fn base(name: &str) -> String {
    name.rsplit(['/', '\\']).next().unwrap_or(name).to_ascii_lowercase()
}

/// Whether one file's content is a HuMoLiRe/Senslogs file (for format detection).
pub(crate) fn sniff(data: &[u8]) -> bool {
    let head = &data[..data.len().min(4096)];
    let first = Lines::new(head).map(|(_, l)| trim(l)).find(|l| !l.is_empty()).unwrap_or_default();
    // Senslogs starts each file with its own name; the properties file with a section.
    let named = |suffix: &[u8]| first.ends_with(suffix) && !first.contains(&b',') && !first.contains(&b' ');
    if named(b"-calibrated.txt") || named(b"-uncalibrated.txt") || first == b"references.txt" || first == b"[Device]=" {
        return true;
    }
    first.starts_with(b"{") && memchr::memmem::find(head, b"\"starting_position\"").is_some()
}

#[derive(Default)]
struct Keypoints {
    start: Option<(f64, f64)>,
    heading_deg: Option<f64>,
    points: Vec<(String, f64, f64)>,
}

pub(crate) fn parse(files: &[&LogFile<'_>], s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    let mut keypoints: Option<Keypoints> = None;
    let mut taps: Option<Vec<f64>> = None;
    let mut heights: Option<Vec<(String, f64)>> = None;
    let mut walker_dir: Option<String> = None;
    for f in files {
        let name = base(&f.name);
        if !FILES.contains(&name.as_str()) {
            sink.ignore(format!("file:{}", f.name), 1);
            continue;
        }
        sink.report.files.push(f.name.clone());
        match name.as_str() {
            "accelerometer-calibrated.txt" => sensor(f, &mut s.accel, sink)?,
            "gyroscope-calibrated.txt" => sensor(f, &mut s.gyro, sink)?,
            "keypoints.json" => keypoints = Some(parse_keypoints(f, sink)?),
            "references.txt" => taps = Some(references(f, sink)?),
            "record.properties" => properties(f, s, sink)?,
            _ => heights = Some(participants(f, sink)?),
        }
        // imus/<walker>/<sequence>/<file>: the folder two above the file.
        if name != "participant.txt" {
            let parts: Vec<&str> = f.name.split(['/', '\\']).collect();
            if parts.len() >= 3 {
                walker_dir.get_or_insert_with(|| parts[parts.len() - 3].to_string());
            }
        }
    }
    checkpoints(keypoints, taps, s, sink);
    walker(walker_dir, heights, s, sink);
    Ok(())
}

/// A sensor file: rows after the `elapsed-time-system …` column header.
fn sensor(f: &LogFile<'_>, out: &mut Vec<Vec3Sample>, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    let mut cols: Option<[usize; 5]> = None;
    let (mut read, mut kept) = (0u64, 0u64);
    let mut fields: Vec<&[u8]> = Vec::with_capacity(8);
    out.reserve(f.data.len() / 48);
    for (ln, line) in Lines::new(&f.data) {
        if is_blank(line, b' ') {
            continue;
        }
        let Some(c) = cols else {
            if trim(line).starts_with(COLUMNS) {
                cols = Some(columns(f, ln, line)?);
            }
            continue;
        };
        read += 1;
        fields.clear();
        fields.extend(line.split(|b| b.is_ascii_whitespace()).filter(|x| !x.is_empty()));
        let num = |k: usize| -> Result<f64, String> {
            let i = c[k];
            let raw = fields.get(i).ok_or_else(|| format!("missing field {} ({})", i + 1, COLUMN_NAMES[k]))?;
            parse_f64(raw).ok_or_else(|| super::lines::bad_number(i + 1, COLUMN_NAMES[k], raw))
        };
        let row = (|| Ok::<_, String>((num(0)?, num(1)?, Vector3::new(num(2)?, num(3)?, num(4)?))))();
        match row {
            Ok((t, st, v)) => {
                out.push(Vec3Sample { t, sensor_t: st, v });
                kept += 1;
            }
            Err(reason) => sink.malformed(&f.name, ln, reason)?,
        }
    }
    if cols.is_none() {
        return Err(IngestError::Invalid { file: f.name.clone(), reason: "no `elapsed-time-system elapsed-time-sensor x y z` column header line".into() });
    }
    sink.report.lines_read += read;
    sink.report.records += kept;
    Ok(())
}

const COLUMN_NAMES: [&str; 5] = ["elapsed-time-system", "elapsed-time-sensor", "x", "y", "z"];

/// Positions of the five columns in the header line; extra columns are counted as ignored.
fn columns(f: &LogFile<'_>, ln: u64, line: &[u8]) -> Result<[usize; 5], IngestError> {
    let names: Vec<&[u8]> = line.split(|b| b.is_ascii_whitespace()).filter(|x| !x.is_empty()).collect();
    let mut out = [0usize; 5];
    for (k, want) in COLUMN_NAMES.iter().enumerate() {
        out[k] = names.iter().position(|n| n.eq_ignore_ascii_case(want.as_bytes())).ok_or_else(|| IngestError::Invalid {
            file: f.name.clone(),
            reason: format!("line {ln}: the column header lacks `{want}` (has: {})", show(line)),
        })?;
    }
    Ok(out)
}

/// Tap times: the first field of each row after the `elapsed-time-system` line.
fn references(f: &LogFile<'_>, sink: &mut Sink<'_>) -> Result<Vec<f64>, IngestError> {
    let mut started = false;
    let mut taps = Vec::new();
    for (ln, line) in Lines::new(&f.data) {
        let l = trim(line);
        if l.is_empty() {
            continue;
        }
        if !started {
            started = l.starts_with(COLUMNS);
            continue;
        }
        sink.report.lines_read += 1;
        let first = l.split(|b| b.is_ascii_whitespace()).next().unwrap_or_default();
        match parse_f64(first) {
            Some(t) => {
                taps.push(t);
                sink.report.records += 1;
            }
            None => sink.malformed(&f.name, ln, super::lines::bad_number(1, "elapsed-time-system", first))?,
        }
    }
    if !started {
        return Err(IngestError::Invalid { file: f.name.clone(), reason: "no `elapsed-time-system` line before the tap times".into() });
    }
    Ok(taps)
}

fn parse_keypoints(f: &LogFile<'_>, sink: &mut Sink<'_>) -> Result<Keypoints, IngestError> {
    let bad = |reason: String| IngestError::Invalid { file: f.name.clone(), reason };
    let v: serde_json::Value = serde_json::from_slice(&f.data).map_err(|e| bad(format!("not JSON: {e}")))?;
    let obj = v.as_object().ok_or_else(|| bad("expected a JSON object".into()))?;
    let xy = |key: &str, p: &serde_json::Value| -> Result<(f64, f64), IngestError> {
        let c = |a: &str| p.get(a).and_then(serde_json::Value::as_f64).filter(|x| x.is_finite());
        c("x").zip(c("y")).ok_or_else(|| bad(format!("`{key}` needs numbers `x` and `y`")))
    };
    let mut k = Keypoints::default();
    if let Some(p) = obj.get("starting_position") {
        k.start = Some(xy("starting_position", p)?);
    }
    if let Some(h) = obj.get("starting_heading") {
        k.heading_deg = Some(h.as_f64().filter(|x| x.is_finite()).ok_or_else(|| bad("`starting_heading` is not a number".into()))?);
    }
    let count = match obj.get("count") {
        Some(c) => c.as_u64().ok_or_else(|| bad("`count` is not a whole number".into()))? as usize,
        // Without a count, the keys 0, 1, … that are there.
        None => (0..).take_while(|i| obj.contains_key(&i.to_string())).count(),
    };
    if count > obj.len() {
        return Err(bad(format!("`count` is {count} but the file has {} keys", obj.len())));
    }
    for i in 0..count {
        let key = i.to_string();
        let p = obj.get(&key).ok_or_else(|| bad(format!("`count` is {count} but keypoint \"{key}\" is missing")))?;
        let (x, y) = xy(&key, p)?;
        k.points.push((key, x, y));
    }
    let known = ["starting_position", "starting_heading", "count"];
    let extra = obj.keys().filter(|key| !known.contains(&key.as_str()) && key.parse::<usize>().map_or(true, |i| i >= count)).count();
    if extra > 0 {
        sink.ignore(format!("column:{}.extra-keys", f.name), extra as u64);
    }
    Ok(k)
}

/// `Key=Value` lines: the phone and the recording's start time.
fn properties(f: &LogFile<'_>, s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    let (mut maker, mut model) = (String::new(), String::new());
    for (ln, line) in Lines::new(&f.data) {
        let Some(i) = memchr::memchr(b'=', line) else { continue };
        let (k, v) = (trim(&line[..i]), trim(&line[i + 1..]));
        match k {
            b"Manufacturer" => maker = text(v),
            b"Model" => model = text(v),
            b"StartTime" if !v.is_empty() => match parse_f64(v) {
                Some(t) => {
                    s.meta.clock_unix_offset_s = Some(t);
                    s.meta.clock_source = Some(crate::clock::ClockSource::LogHeader);
                }
                None => sink.malformed(&f.name, ln, super::lines::bad_number(1, "StartTime", v))?,
            },
            _ => {}
        }
    }
    let dev = format!("{maker} {model}").trim().to_string();
    if !dev.is_empty() {
        s.meta.device = Some(dev);
    }
    Ok(())
}

/// `number height gender age` rows (tab or space separated), height in cm.
fn participants(f: &LogFile<'_>, sink: &mut Sink<'_>) -> Result<Vec<(String, f64)>, IngestError> {
    let mut out = Vec::new();
    for (ln, line) in Lines::new(&f.data) {
        let mut it = line.split(|b| b.is_ascii_whitespace()).filter(|x| !x.is_empty());
        let (Some(id), Some(h)) = (it.next(), it.next()) else { continue };
        if id.eq_ignore_ascii_case(b"number") {
            continue; // the header row
        }
        match parse_f64(h).filter(|cm| (50.0..=250.0).contains(cm)) {
            Some(cm) => out.push((text(id), cm / 100.0)),
            None => sink.malformed(&f.name, ln, format!("field 2 (height) \"{}\" is not a height in cm", show(h)))?,
        }
    }
    Ok(out)
}

fn checkpoints(k: Option<Keypoints>, taps: Option<Vec<f64>>, s: &mut Session, sink: &mut Sink<'_>) {
    let Some(k) = k else {
        if taps.is_some_and(|t| !t.is_empty()) {
            sink.note("references.txt without keypoints.json: the tap times have no positions, so no checkpoints");
        }
        return;
    };
    let local = |east_m, north_m| CheckpointPos::Local { east_m, north_m };
    if let Some((x, y)) = k.start {
        s.checkpoints.push(Checkpoint { t: 0.0, pos: local(x, y), floor: None, label: Some("start".into()), up_m: None, walked_m: None });
    }
    if let Some(h) = k.heading_deg {
        s.meta.start_heading_deg = Some(wrap360(90.0 - h));
    }
    let taps = taps.unwrap_or_default();
    if taps.len() != k.points.len() {
        sink.note(format!(
            "keypoints.json has {} keypoints and references.txt {} taps: the first {} are paired",
            k.points.len(),
            taps.len(),
            taps.len().min(k.points.len())
        ));
    }
    for ((label, x, y), t) in k.points.into_iter().zip(taps) {
        s.checkpoints.push(Checkpoint { t, pos: local(x, y), floor: None, label: Some(label), up_m: None, walked_m: None });
    }
}

fn walker(dir: Option<String>, heights: Option<Vec<(String, f64)>>, s: &mut Session, sink: &mut Sink<'_>) {
    let Some(id) = dir else { return };
    match heights {
        Some(rows) => match rows.iter().find(|(n, _)| *n == id) {
            Some((n, h)) => {
                s.meta.walker = Some(n.clone());
                s.meta.walker_height_m = Some(*h);
            }
            None => sink.note(format!("walker folder `{id}` is not in participant.txt: walker unknown")),
        },
        // Without the participants list, only a participant number is taken as the walker.
        None if !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()) => s.meta.walker = Some(id),
        None => {}
    }
}

#[cfg(test)]
mod tests {
    use crate::ingest::{IngestOptions, LogFile, LogInput, ingest};
    use crate::session::{CheckpointPos, Format};

    fn senslogs(name: &str, rows: &[&str]) -> String {
        format!("{name}\n\nAll values are in SI units.\nhttp://x\n\nelapsed-time-system elapsed-time-sensor x y z\n{}\n", rows.join("\n"))
    }

    fn folder(extra: Vec<(&str, String)>) -> LogInput<'static> {
        let mut files = vec![
            (
                "imus/3/walk/accelerometer-calibrated.txt",
                senslogs("accelerometer-calibrated.txt", &["0.10 0.09 0.1 0.2 9.8", "0.11 0.10 0.1 zz 9.8", "0.12 0.11 0.1 0.2 9.7"]),
            ),
            ("imus/3/walk/gyroscope-calibrated.txt", senslogs("gyroscope-calibrated.txt", &["0.10 0.09 0.01 0.02 0.03"])),
            (
                "imus/3/walk/keypoints.json",
                r#"{"starting_position":{"x":1.5,"y":2.0},"starting_heading":0,"count":2,"0":{"x":5,"y":2},"1":{"x":5,"y":9},"note":1}"#.into(),
            ),
            ("imus/3/walk/references.txt", "references.txt\n\nhttp://\n\nelapsed-time-system\n3.5 0.0 0.0\n9.25 0.0 0.0\n".into()),
            ("imus/3/walk/record.properties", "[Device]=\nManufacturer=OnePlus\nModel=ONEPLUS A6010\n[Time]=\nStartTime=1621350037.172\n".into()),
            ("participant.txt", "number\theight\tgender\tage\n1\t186\tM\t24\n3\t180\tM\t37\n".into()),
        ];
        files.extend(extra);
        LogInput { files: files.into_iter().map(|(n, d)| LogFile { name: n.into(), data: d.into_bytes().into() }).collect() }
    }

    #[test]
    fn a_folder_becomes_imu_checkpoints_and_meta() {
        let r = ingest(folder(vec![("imus/3/walk/README.MD", "notes".into())]), &IngestOptions::default()).unwrap();
        let s = &r.session;
        assert_eq!(r.report.format, Some(Format::Humolire));
        assert_eq!((s.accel.len(), s.gyro.len()), (2, 1));
        assert_eq!((s.accel[1].t, s.accel[1].sensor_t, s.accel[1].v.z), (0.12, 0.11, 9.7));
        assert_eq!(r.report.malformed, 1);
        assert_eq!(r.report.issues[0].line, 8);
        assert!(r.report.issues[0].reason.contains("field 4 (y) \"zz\""), "{:?}", r.report.issues);
        // The start, then the keypoints at their tap times, in the map's metres.
        let cps: Vec<_> = s.checkpoints.iter().map(|c| (c.t, c.pos, c.label.as_deref())).collect();
        assert_eq!(
            cps,
            vec![
                (0.0, CheckpointPos::Local { east_m: 1.5, north_m: 2.0 }, Some("start")),
                (3.5, CheckpointPos::Local { east_m: 5.0, north_m: 2.0 }, Some("0")),
                (9.25, CheckpointPos::Local { east_m: 5.0, north_m: 9.0 }, Some("1")),
            ]
        );
        // starting_heading 0 = along +x = east = 90° clockwise from north.
        assert_eq!(s.meta.start_heading_deg, Some(90.0));
        assert_eq!(s.meta.clock_unix_offset_s, Some(1621350037.172));
        assert_eq!(s.meta.device.as_deref(), Some("OnePlus ONEPLUS A6010"));
        assert_eq!((s.meta.walker.as_deref(), s.meta.walker_height_m), (Some("3"), Some(1.80)));
        assert_eq!(r.report.ignored.get("file:imus/3/walk/README.MD"), Some(&1));
        assert!(r.report.ignored.keys().any(|k| k.contains("extra-keys")), "{:?}", r.report.ignored);
    }

    #[test]
    fn a_heading_counter_clockwise_from_x_is_clockwise_from_north() {
        let mut input = folder(vec![]);
        input.files[2].data = br#"{"starting_position":{"x":0,"y":0},"starting_heading":90,"count":0}"#.to_vec().into();
        let r = ingest(input, &IngestOptions::default()).unwrap();
        // 90° counter-clockwise from +x is +y = north.
        assert_eq!(r.session.meta.start_heading_deg, Some(0.0));
        assert!(r.report.notes.iter().any(|n| n.contains("paired")), "{:?}", r.report.notes);
    }

    #[test]
    fn broken_ground_truth_names_the_file() {
        let mut input = folder(vec![]);
        input.files[2].data = br#"{"count":3,"0":{"x":1,"y":2}}"#.to_vec().into();
        let e = ingest(input, &IngestOptions::default()).unwrap_err().to_string();
        assert!(e.contains("keypoints.json") && e.contains("count"), "{e}");
        let mut input = folder(vec![]);
        input.files[0].data = b"accelerometer-calibrated.txt\n0.1 0.1 1 2 3\n".to_vec().into();
        let e = ingest(input, &IngestOptions::default()).unwrap_err().to_string();
        assert!(e.contains("accelerometer-calibrated.txt") && e.contains("column header"), "{e}");
    }

    #[test]
    fn sniffs_each_file_kind() {
        assert!(super::sniff(b"accelerometer-calibrated.txt\n\nAll values\n"));
        assert!(super::sniff(b"references.txt\n\ntimestamp\n"));
        assert!(super::sniff(b"[Device]=\nManufacturer=OnePlus\n"));
        assert!(super::sniff(b"{\n \"starting_position\": {\"x\": 1, \"y\": 2}}"));
        assert!(!super::sniff(b"{\"type\": \"FeatureCollection\"}"));
        assert!(!super::sniff(b"time,seconds_elapsed,z,y,x\n"));
    }
}
