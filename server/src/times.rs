//! Plausible times: a live batch, a push or a log line whose time cannot be right (Unix
//! time before 2000, more than a day in the future, or a session spanning longer than the
//! configured maximum) is refused or skipped, so it never poisons a session's track.
//!
//! Only times meant to be Unix times are judged against the calendar: a clock counting
//! from boot or app start (IPIN, Kaggle's traces from 0, a phone without
//! `clock_unix_offset_s`) is judged by the span alone.

use crate::error::ApiError;
use krok_engine::Session;
use krok_engine::clock::MIN_UNIX_S;
use krok_engine::ingest::{IngestError, LineIssue, ParseReport};
use krok_engine::live::Batch;
use krok_engine::session::Timed;

/// How far ahead of the server's clock a time may be (phones' clocks drift; time zones
/// mistaken for UTC are within a day).
pub const FUTURE_SLACK_S: f64 = 86_400.0;

/// The default longest span of one session, seconds (a week).
pub const DEFAULT_MAX_SPAN_S: f64 = 7.0 * 86_400.0;

pub fn now_s() -> f64 {
    crate::model::now_ms() as f64 / 1000.0
}

/// Why a Unix time is implausible, if it is.
pub fn unix_problem(u: f64, now: f64) -> Option<String> {
    if !u.is_finite() {
        return Some("is not a number".into());
    }
    if u < MIN_UNIX_S {
        return Some(format!("{u} s is before 2000-01-01 (Unix seconds expected)"));
    }
    if u > now + FUTURE_SLACK_S {
        return Some(format!("{u} s is more than a day in the future"));
    }
    None
}

/// One timed record of a batch: its stream, index and time.
#[derive(Debug, Clone, Copy)]
pub struct At {
    pub stream: &'static str,
    pub index: usize,
    pub t: f64,
}

impl At {
    pub fn field(&self) -> String {
        format!("{}[{}].t", self.stream, self.index)
    }
}

fn batch_times(b: &Batch) -> impl Iterator<Item = At> + '_ {
    fn each<'a, T: 'a>(stream: &'static str, v: &'a [T], t: impl Fn(&T) -> f64 + 'a) -> impl Iterator<Item = At> + 'a {
        v.iter().enumerate().map(move |(index, x)| At { stream, index, t: t(x) })
    }
    each("steps", &b.steps, |x| x.t)
        .chain(each("azimuth", &b.azimuth, |x| x.t))
        .chain(each("pressure", &b.pressure, |x| x.t))
        .chain(each("gnss", &b.gnss, |x| x.t))
        .chain(each("wifi", &b.wifi, |x| x.t))
        .chain(each("checkpoints", &b.checkpoints, |x| x.t))
}

/// The batch's earliest and latest records (on the session clock), after checking each
/// time: with `clock_unix_offset_s` every `t + offset` must be a plausible Unix time;
/// without it, times at or after 2000 are Unix times and must not be in the future (earlier
/// ones are a relative clock, judged by the span). The batch alone must fit in `max_span_s`.
pub fn check_batch(b: &Batch, now: f64, max_span_s: f64) -> Result<Option<(At, At)>, ApiError> {
    if let Some(o) = b.clock_unix_offset_s
        && o > now + FUTURE_SLACK_S
    {
        return Err(ApiError::invalid_field("clock_unix_offset_s", format!("clock_unix_offset_s {o} s is more than a day in the future")));
    }
    let mut range: Option<(At, At)> = None;
    for at in batch_times(b) {
        let judged = match b.clock_unix_offset_s {
            Some(o) => Some(at.t + o),
            None => (at.t >= MIN_UNIX_S).then_some(at.t),
        };
        if let Some(why) = judged.and_then(|u| unix_problem(u, now)) {
            return Err(ApiError::invalid_field(at.field(), format!("{}: time {why}", at.field())));
        }
        range = Some(match range {
            None => (at, at),
            Some((lo, hi)) => (if at.t < lo.t { at } else { lo }, if at.t > hi.t { at } else { hi }),
        });
    }
    if let Some((lo, hi)) = range
        && hi.t - lo.t > max_span_s
    {
        return Err(span_error(&hi, lo.t, hi.t, max_span_s));
    }
    Ok(range)
}

/// The 422 for a record that would stretch its session over `max_span_s`.
pub fn span_error(at: &At, lo: f64, hi: f64, max_span_s: f64) -> ApiError {
    ApiError::invalid_field(
        at.field(),
        format!(
            "{}: time {} s would make the session span {:.0} s ({} to {}), more than the maximum of {:.0} s",
            at.field(),
            at.t,
            hi - lo,
            lo,
            hi,
            max_span_s
        ),
    )
}

/// Every time of a parsed session, all streams.
fn all_times(s: &Session) -> Vec<f64> {
    fn add<T: Timed>(out: &mut Vec<f64>, v: &[T]) {
        out.extend(v.iter().map(Timed::t));
    }
    let mut out = Vec::new();
    add(&mut out, &s.accel);
    add(&mut out, &s.accel_uncal);
    add(&mut out, &s.gyro);
    add(&mut out, &s.gyro_uncal);
    add(&mut out, &s.mag);
    add(&mut out, &s.mag_uncal);
    add(&mut out, &s.pressure);
    add(&mut out, &s.orientation);
    add(&mut out, &s.step_events);
    add(&mut out, &s.gnss);
    add(&mut out, &s.wifi);
    add(&mut out, &s.ble);
    add(&mut out, &s.checkpoints);
    add(&mut out, &s.true_steps);
    out
}

/// First and last time of every non-empty stream (streams are sorted after parsing).
fn stream_ends(s: &Session) -> Vec<(f64, f64)> {
    fn ends<T: Timed>(v: &[T]) -> Option<(f64, f64)> {
        Some((v.first()?.t(), v.last()?.t()))
    }
    [
        ends(&s.accel),
        ends(&s.accel_uncal),
        ends(&s.gyro),
        ends(&s.gyro_uncal),
        ends(&s.mag),
        ends(&s.mag_uncal),
        ends(&s.pressure),
        ends(&s.orientation),
        ends(&s.step_events),
        ends(&s.gnss),
        ends(&s.wifi),
        ends(&s.ble),
        ends(&s.checkpoints),
        ends(&s.true_steps),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The window of plausible times of a parsed log, or `None` when every time is plausible
/// (the usual case, decided from the streams' ends alone).
fn log_window(s: &Session, now: f64, max_span_s: f64) -> Option<(f64, f64, bool)> {
    let ends = stream_ends(s);
    let lo = ends.iter().map(|e| e.0).fold(f64::INFINITY, f64::min);
    let hi = ends.iter().map(|e| e.1).fold(f64::NEG_INFINITY, f64::max);
    if ends.is_empty() {
        return None;
    }
    let all_unix = lo >= MIN_UNIX_S && unix_problem(hi, now).is_none();
    let all_relative = hi < MIN_UNIX_S;
    if (all_unix || all_relative) && hi - lo <= max_span_s && lo.is_finite() && hi.is_finite() {
        return None;
    }
    // Something is off: the bulk of the log says what its clock is.
    let mut ts = all_times(s);
    ts.retain(|t| t.is_finite());
    ts.sort_by(f64::total_cmp);
    let median = *ts.get(ts.len() / 2)?;
    let unix = median >= MIN_UNIX_S;
    if unix {
        ts.retain(|&t| unix_problem(t, now).is_none());
    }
    if ts.is_empty() {
        // Nothing plausible at all: every record goes.
        return Some((f64::INFINITY, f64::NEG_INFINITY, unix));
    }
    // The span of `max_span_s` holding the most records.
    let (mut best, mut best_n, mut j) = ((median, median), 0usize, 0usize);
    for i in 0..ts.len() {
        while ts[i] - ts[j] > max_span_s {
            j += 1;
        }
        if i + 1 - j > best_n {
            best_n = i + 1 - j;
            best = (ts[j], ts[i]);
        }
    }
    Some((best.0, best.1, unix))
}

/// Drop a parsed log's records whose times are implausible (see the module). With a report
/// they are counted as malformed with the reason (`Err` in strict mode, as a malformed line
/// is); `file` names the log in the report.
pub fn drop_implausible(s: &mut Session, report: Option<&mut ParseReport>, file: &str, strict: bool, now: f64, max_span_s: f64) -> Result<(), IngestError> {
    let Some((lo, hi, unix)) = log_window(s, now, max_span_s) else { return Ok(()) };
    let why = |t: f64| -> String {
        match unix.then(|| unix_problem(t, now)).flatten() {
            Some(w) => format!("time {w}"),
            None => format!("time {t} s is outside the session's span {lo} to {hi} s (at most {max_span_s:.0} s)"),
        }
    };
    let mut first: Option<(String, f64)> = None;
    let mut dropped = 0u64;
    let mut per_stream: Vec<(&str, u64)> = Vec::new();
    macro_rules! filter {
        ($($name:literal => $v:expr),* $(,)?) => {$(
            let before = $v.len();
            let mut bad_t = None;
            $v.retain(|x| {
                let t = Timed::t(x);
                let ok = t >= lo && t <= hi;
                if !ok && bad_t.is_none() {
                    bad_t = Some(t);
                }
                ok
            });
            let n = (before - $v.len()) as u64;
            if n > 0 {
                dropped += n;
                per_stream.push(($name, n));
                if first.is_none() {
                    first = bad_t.map(|t| ($name.to_string(), t));
                }
            }
        )*};
    }
    filter!(
        "accel" => s.accel, "accel_uncal" => s.accel_uncal, "gyro" => s.gyro, "gyro_uncal" => s.gyro_uncal,
        "mag" => s.mag, "mag_uncal" => s.mag_uncal, "pressure" => s.pressure, "orientation" => s.orientation,
        "step_events" => s.step_events, "gnss" => s.gnss, "wifi" => s.wifi, "ble" => s.ble,
        "checkpoints" => s.checkpoints, "true_steps" => s.true_steps,
    );
    let Some((stream, t)) = first else { return Ok(()) };
    let reason = format!("{stream} record at {}", why(t));
    if strict {
        // The line is not known here (records are judged after parsing).
        return Err(IngestError::Invalid { file: file.to_string(), reason });
    }
    if let Some(r) = report {
        r.malformed += dropped;
        let streams: Vec<String> = per_stream.iter().map(|(k, n)| format!("{n} {k}")).collect();
        r.notes.push(format!("{file}: skipped {dropped} records at implausible times ({}), counted as malformed; the first: {reason}", streams.join(", ")));
        for (k, n) in per_stream {
            if let Some(c) = r.streams.get_mut(k) {
                *c = c.saturating_sub(n);
            }
        }
        r.streams.retain(|_, n| *n > 0);
        if r.issues.len() < ParseReport::MAX_ISSUES {
            // Line 0: the record was judged after parsing, so its line is not known.
            r.issues.push(LineIssue { file: file.to_string(), line: 0, reason: reason.clone() });
        }
    }
    Ok(())
}
