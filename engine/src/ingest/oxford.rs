//! The Oxford Step Counter data set's recordings (Salvi et al., EMBC 2018): a folder (or
//! zip) of headerless CSV files. `accelerometer.csv`: `timestamp_ns,accuracy,x,y,z` (ns since
//! boot, m/s² with gravity, Android axes). `stepcounter.csv`: `timestamp_ns,left,right`, the
//! foot-contact device's state of each foot (0/1); a rising edge of either column is one true
//! step. Other files (`metadata.txt`, `notes.txt`) are skipped and counted.
//!
//! The foot device bounces: in some recordings a foot "touches down" twice within a
//! fraction of a stride with no step of the other foot between (Pixel_Jamie_Hard_Armband_1:
//! 13 such edges, all under 0.45 s, where that foot's stride is ~1.05 s). Such a repeat closer
//! than half the foot's median stride is dropped as a contact bounce and counted in the
//! report's notes; the data set's own totals (`stats.csv`) count it as a step.

use super::LogFile;
use super::lines::{Cursor, Lines, is_blank, trim};
use super::report::{IngestError, Sink};
use crate::session::{Session, Vec3Sample};
use nalgebra::Vector3;

/// The file's base name without `.csv`, lower-cased.
fn sensor_of(path: &str) -> String {
    let base = path.rsplit(['/', '\\']).next().unwrap_or(path).to_ascii_lowercase();
    base.strip_suffix(".csv").map(str::to_string).unwrap_or(base)
}

/// Integer nanoseconds as seconds (split so the nanoseconds survive f64).
fn ns_to_s(ns: i64) -> f64 {
    ns.div_euclid(1_000_000_000) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9
}

pub(crate) fn parse(files: &[&LogFile<'_>], s: &mut Session, sink: &mut Sink<'_>) -> Result<(), IngestError> {
    for f in files {
        let sensor = sensor_of(&f.name);
        if sensor != "accelerometer" && sensor != "stepcounter" {
            sink.ignore(format!("file:{}", f.name), 1);
            continue;
        }
        sink.report.files.push(f.name.clone());
        // Foot states of the previous line: the first line gives the state, not a step.
        let mut feet: Option<(i64, i64)> = None;
        let mut edges: Vec<(f64, u8)> = Vec::new();
        for (ln, line) in Lines::new(&f.data) {
            if is_blank(line, b',') {
                continue;
            }
            sink.report.lines_read += 1;
            let mut c = Cursor::new(trim(line), b',');
            let row = if sensor == "accelerometer" {
                accel_row(&mut c).map(|v| {
                    s.accel.push(v);
                    true
                })
            } else {
                step_row(&mut c, &mut feet, &mut edges)
            };
            match row {
                Ok(true) => sink.report.records += 1,
                Ok(false) => {}
                Err(reason) => sink.malformed(&f.name, ln, reason)?,
            }
        }
        if !edges.is_empty() {
            let (steps, bounces) = debounce(&edges);
            if bounces > 0 {
                sink.note(format!(
                    "{}: {bounces} of {} rising edges repeat the same foot within half its stride with no step of the other foot between; dropped as contact bounces",
                    f.name,
                    edges.len()
                ));
            }
            s.true_steps.extend(steps);
        }
    }
    Ok(())
}

/// Step times without contact bounces, and how many edges were bounces.
fn debounce(edges: &[(f64, u8)]) -> (Vec<f64>, usize) {
    let mut stride: Vec<f64> = Vec::new();
    let mut last: [Option<f64>; 2] = [None, None];
    for &(t, foot) in edges {
        if let Some(p) = last[foot as usize] {
            stride.push(t - p);
        }
        last[foot as usize] = Some(t);
    }
    stride.sort_by(f64::total_cmp);
    let Some(&median) = stride.get(stride.len() / 2) else { return (edges.iter().map(|e| e.0).collect(), 0) };
    let mut out = Vec::with_capacity(edges.len());
    let mut prev: Option<(f64, u8)> = None;
    let mut bounces = 0;
    for &(t, foot) in edges {
        match prev {
            Some((pt, pf)) if pf == foot && t - pt < 0.5 * median => bounces += 1,
            _ => {
                out.push(t);
                prev = Some((t, foot));
            }
        }
    }
    (out, bounces)
}

fn accel_row(c: &mut Cursor<'_>) -> Result<Vec3Sample, String> {
    let t = ns_to_s(c.int("timestamp_ns")?);
    c.field("accuracy")?;
    let v = Vector3::new(c.num("x")?, c.num("y")?, c.num("z")?);
    Ok(Vec3Sample { t, sensor_t: t, v })
}

/// One foot-contact line; pushes a true step per foot that went 0 → 1 since the line before.
fn step_row(c: &mut Cursor<'_>, feet: &mut Option<(i64, i64)>, out: &mut Vec<(f64, u8)>) -> Result<bool, String> {
    let t = ns_to_s(c.int("timestamp_ns")?);
    let (l, r) = (c.int("left")?, c.int("right")?);
    if !(0..=1).contains(&l) || !(0..=1).contains(&r) {
        return Err(format!("foot contact must be 0 or 1, got left {l}, right {r}"));
    }
    let mut n = 0;
    if let Some((pl, pr)) = *feet {
        for (foot, now, before) in [(0u8, l, pl), (1, r, pr)] {
            if now > before {
                out.push((t, foot));
                n += 1;
            }
        }
    }
    *feet = Some((l, r));
    Ok(n > 0)
}

/// Whether a line looks like an Oxford file's data: headerless `ns,accuracy,x,y,z` or
/// `ns,left,right` with 0/1 feet.
pub(crate) fn sniff_line(line: &[u8]) -> bool {
    let mut c = Cursor::new(line, b',');
    let mut fields = Vec::with_capacity(5);
    while let Some(f) = c.next_raw() {
        fields.push(trim(f));
        if fields.len() > 5 {
            return false;
        }
    }
    let int = |f: &[u8]| !f.is_empty() && f.iter().all(u8::is_ascii_digit);
    let num = |f: &[u8]| super::lines::parse_f64(f).is_some();
    match fields.as_slice() {
        [ts, acc, x, y, z] => int(ts) && ts.len() >= 6 && int(acc) && num(x) && num(y) && num(z),
        [ts, l, r] => int(ts) && ts.len() >= 6 && matches!(*l, b"0" | b"1") && matches!(*r, b"0" | b"1"),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{IngestOptions, LogInput, ingest};
    use super::*;
    use crate::session::Format;

    fn folder(acc: &str, steps: &str) -> LogInput<'static> {
        LogInput {
            files: vec![
                LogFile { name: "accelerometer.csv".into(), data: acc.as_bytes().to_vec().into() },
                LogFile { name: "metadata.txt".into(), data: b"accelerometer : MPU6515 Accelerometer\n".to_vec().into() },
                LogFile { name: "stepcounter.csv".into(), data: steps.as_bytes().to_vec().into() },
            ],
        }
    }

    #[test]
    fn reads_accelerometer_and_rising_edges_of_either_foot() {
        let acc = "263239144953734,2,1.94,5.16,10.16\n263239149989134,2,1.51,4.97,9.89\n";
        // Left 1→0→1 (one edge at line 3), right 1→1→0→1 (one edge at line 4); the first line
        // is a state, not a step.
        let steps = "263239000000000,1,1\n263239100000000,0,1\n263239200000000,1,0\n263239300000000,1,1\n";
        let ing = ingest(folder(acc, steps), &IngestOptions::default()).unwrap();
        assert_eq!(ing.report.format, Some(Format::Oxford));
        let s = &ing.session;
        assert_eq!(s.accel.len(), 2);
        assert!((s.accel[0].t - 263239.144953734).abs() < 1e-9);
        assert_eq!(s.accel[1].v, Vector3::new(1.51, 4.97, 9.89));
        assert_eq!(s.true_steps, vec![263239.2, 263239.3]);
        assert_eq!(ing.report.ignored.get("file:metadata.txt"), Some(&1));
        assert!(ing.report.notes.is_empty());
    }

    #[test]
    fn a_foot_touching_down_twice_within_half_a_stride_is_one_step() {
        // L R L R L R with strides of 1.0 s, and the left foot bouncing 0.2 s after t = 2.0.
        let edges = [(0.0, 0), (0.5, 1), (1.0, 0), (1.5, 1), (2.0, 0), (2.2, 0), (2.5, 1), (3.0, 0)];
        let (steps, bounces) = debounce(&edges);
        assert_eq!(bounces, 1);
        assert_eq!(steps, vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
    }

    #[test]
    fn a_bad_line_is_named_and_strict_makes_it_fatal() {
        let acc = "263239144953734,2,1.94,5.16,10.16\n263239149989134,2,1.51,oops,9.89\n263239155024534,2,1,1,1\n";
        let steps = "263239000000000,1,1\n263239100000000,2,1\n";
        let ing = ingest(folder(acc, steps), &IngestOptions::default()).unwrap();
        assert_eq!(ing.report.malformed, 2);
        assert_eq!(ing.report.issues[0].to_string(), "accelerometer.csv:2: field 4 (y) \"oops\" is not a number");
        assert!(ing.report.issues[1].reason.contains("0 or 1"), "{}", ing.report.issues[1]);
        let strict = IngestOptions { strict: true, ..IngestOptions::default() };
        let e = ingest(folder(acc, steps), &strict).unwrap_err();
        assert!(e.to_string().starts_with("accelerometer.csv:2:"), "{e}");
    }

    #[test]
    fn sniffs_only_headerless_oxford_lines() {
        assert!(sniff_line(b"263239144953734,2,1.9400482,5.161789,10.162003"));
        assert!(sniff_line(b"263239180928096,1,0"));
        assert!(!sniff_line(b"263239180928096,2,0"));
        assert!(!sniff_line(b"timestamp_ns,x,y,z"));
        assert!(!sniff_line(b"1,2,3,4,5,6"));
    }
}
