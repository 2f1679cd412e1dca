//! Ingest: phone log bytes in, one typed [`Session`] and a parse report out.
//!
//! Pure: the caller reads files (or a request body) into memory; zip archives and gzip are
//! expanded here. Formats are detected from content, never from file names alone.

mod archive;
mod detect;
mod gnsslogger;
mod humolire;
mod ipin;
mod lines;
mod msft;
mod native;
mod oxford;
mod report;
mod rotation;
mod sensorlogger;
mod table;

pub use archive::{MAX_EXPANDED, expanded_size};
pub use report::{IngestError, LineIssue, ParseReport};
pub(crate) use rotation::wrap360;

use crate::session::{Format, Session, WifiReading, WifiScan};
use report::Sink;
use std::borrow::Cow;

/// One file of a log: a name (used in messages and, for folder formats, to tell the sensor)
/// and its bytes.
#[derive(Debug, Clone)]
pub struct LogFile<'a> {
    pub name: String,
    pub data: Cow<'a, [u8]>,
}

/// A log as handed to the engine: one file (text, `.gz` or `.zip`) or the files of a folder.
#[derive(Debug, Clone, Default)]
pub struct LogInput<'a> {
    pub files: Vec<LogFile<'a>>,
}

impl<'a> LogInput<'a> {
    pub fn single(name: impl Into<String>, data: impl Into<Cow<'a, [u8]>>) -> Self {
        LogInput { files: vec![LogFile { name: name.into(), data: data.into() }] }
    }
}

/// How to read a log.
#[derive(Debug, Clone, Copy, Default)]
pub struct IngestOptions {
    /// `None` detects the format from content.
    pub format: Option<Format>,
    /// Make the first malformed line fatal instead of skipping and counting it.
    pub strict: bool,
    /// Do not parse uncalibrated IMU records when the calibrated stream is in the log too
    /// (dead reckoning uses the calibrated one; the MSFT logs carry both, ~40 % of their
    /// lines). They are still read if the calibrated stream turns out to be missing.
    pub skip_uncalibrated: bool,
    /// Do not parse WiFi and BLE records (MSFT, IPIN): dead reckoning alone does not use
    /// them, and building their strings is a tenth of the parse time. Counted in
    /// `ParseReport::not_parsed`.
    pub skip_radio: bool,
    /// Do not parse the phone's orientation / rotation vector while a magnetometer is in the
    /// log (System B computes heading from the magnetometer; MSFT only). Read anyway if the
    /// magnetometer turns out to be missing.
    pub skip_orientation: bool,
    /// Most bytes the log may expand to (its `.gz` and `.zip` contents); `None`:
    /// [`MAX_EXPANDED`].
    pub max_expanded: Option<u64>,
}

/// A parsed log.
#[derive(Debug, Clone)]
pub struct Ingested {
    pub session: Session,
    pub report: ParseReport,
}

/// Parse a log. Malformed lines are skipped and counted (or fatal with `strict`); a log with
/// no usable motion data is an error.
///
/// `.gz` files and `.zip` archives are expanded first. With `opts.format = None` the format
/// is detected from content; a forced format parses every file of the input as that format.
pub fn ingest(input: LogInput<'_>, opts: &IngestOptions) -> Result<Ingested, IngestError> {
    let files = named(archive::expand(named(input.files), opts.max_expanded.unwrap_or(MAX_EXPANDED))?);
    if files.is_empty() {
        return Err(IngestError::UnknownFormat(format!("the input has no files; {}", detect::LOOKED_FOR)));
    }
    let (format, chosen) = match opts.format {
        Some(f) => (f, (0..files.len()).collect::<Vec<_>>()),
        None => {
            let d = detect::detect(&files)?;
            (d.format, d.files)
        }
    };
    let mut report = ParseReport { format: Some(format), ..Default::default() };
    let mut session = Session::default();
    session.meta.format = Some(format);
    {
        let mut sink = Sink { report: &mut report, strict: opts.strict };
        for (i, f) in files.iter().enumerate() {
            if !chosen.contains(&i) {
                sink.ignore(format!("file:{}", f.name), 1);
            }
        }
        let picked: Vec<&LogFile<'_>> = chosen.iter().filter_map(|&i| files.get(i)).collect();
        match format {
            Format::Native => native::parse(&picked, &mut session, &mut sink)?,
            Format::Sensorlogger => sensorlogger::parse(&picked, &mut session, &mut sink)?,
            Format::Oxford => oxford::parse(&picked, &mut session, &mut sink)?,
            Format::Humolire => humolire::parse(&picked, &mut session, &mut sink)?,
            Format::Msft | Format::Ipin | Format::Gnsslogger => {
                for f in picked {
                    sink.report.files.push(f.name.clone());
                    match format {
                        Format::Msft => msft::parse(f, &mut session, &mut sink, opts.skip_uncalibrated, opts.skip_orientation, opts.skip_radio)?,
                        Format::Ipin => ipin::parse(f, &mut session, &mut sink, opts.skip_radio)?,
                        _ => gnsslogger::parse(f, &mut session, &mut sink)?,
                    }
                }
            }
        }
    }
    report.cleanup = session.finish();
    if format == Format::Ipin {
        report.cleanup.duplicates += ipin::dedupe_fixes(&mut session.gnss);
    }
    report.streams = stream_counts(&session);
    if !any_motion(&session) {
        return Err(IngestError::NoMotion(no_motion_message(&report)));
    }
    Ok(Ingested { session, report })
}

/// What a file without a name (an upload without one, a zip entry named "") is called in
/// messages: every error names its file.
pub const UNNAMED: &str = "(unnamed file)";

fn named(mut files: Vec<LogFile<'_>>) -> Vec<LogFile<'_>> {
    for f in files.iter_mut().filter(|f| f.name.trim().is_empty()) {
        f.name = UNNAMED.to_string();
    }
    files
}

/// Any sensor a walk could be reconstructed from.
fn any_motion(s: &Session) -> bool {
    !(s.accel.is_empty()
        && s.accel_uncal.is_empty()
        && s.gyro.is_empty()
        && s.gyro_uncal.is_empty()
        && s.mag.is_empty()
        && s.mag_uncal.is_empty()
        && s.orientation.is_empty()
        && s.step_events.is_empty())
}

fn stream_counts(s: &Session) -> std::collections::BTreeMap<String, u64> {
    let all = [
        ("accel", s.accel.len()),
        ("accel_uncal", s.accel_uncal.len()),
        ("gyro", s.gyro.len()),
        ("gyro_uncal", s.gyro_uncal.len()),
        ("mag", s.mag.len()),
        ("mag_uncal", s.mag_uncal.len()),
        ("pressure", s.pressure.len()),
        ("orientation", s.orientation.len()),
        ("step_events", s.step_events.len()),
        ("gnss", s.gnss.len()),
        ("wifi", s.wifi.len()),
        ("ble", s.ble.len()),
        ("checkpoints", s.checkpoints.len()),
        ("true_steps", s.true_steps.len()),
    ];
    all.into_iter().filter(|(_, n)| *n > 0).map(|(k, n)| (k.to_string(), n as u64)).collect()
}

fn no_motion_message(r: &ParseReport) -> String {
    let fmt = r.format.map_or("the log", Format::name);
    let mut found: Vec<String> = r.streams.iter().map(|(k, n)| format!("{n} {k}")).collect();
    if r.malformed > 0 {
        found.push(format!("{} malformed lines", r.malformed));
    }
    let unknown: u64 = r.unknown_types.values().sum();
    if unknown > 0 {
        found.push(format!("{unknown} records of unused types"));
    }
    let found = if found.is_empty() { "nothing usable".to_string() } else { found.join(", ") };
    format!("{fmt} has no accelerometer, gyroscope, magnetometer, orientation or step data (found {found})")
}

/// WiFi readings logged at one time are one scan; readings of one scan may arrive apart
/// (MSFT interleaves batches), so they are grouped after a stable sort by time.
pub(crate) fn group_wifi(mut rows: Vec<(f64, WifiReading)>) -> Vec<WifiScan> {
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut scans: Vec<WifiScan> = Vec::new();
    for (t, r) in rows {
        match scans.last_mut() {
            Some(last) if last.t == t => last.readings.push(r),
            _ => scans.push(WifiScan { t, readings: vec![r] }),
        }
    }
    scans
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_of_a_file_without_a_name_still_name_one() {
        // Fuzz finding: an upload named "" gave `:1: …` messages naming no file.
        let opts = IngestOptions { format: Some(Format::Ipin), strict: true, ..Default::default() };
        let Err(IngestError::Malformed(i)) = ingest(LogInput::single("", &b"ACCE;x;1;2;3;4;3\n"[..]), &opts) else { panic!("not a malformed line") };
        assert_eq!((i.file.as_str(), i.line), (UNNAMED, 1));
    }
}
