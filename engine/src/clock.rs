//! How a log's own clock maps to UTC, so exports carry real times (or say they cannot).
//!
//! MSFT, GnssLogger, Sensor Logger and native logs time in Unix seconds; IPIN counts from the
//! app's start and HuMoLiRe from its recording's start, each with a way back to UTC (GNSS
//! lines' UTC, the `StartTime` header); a live client may send the offset itself. Oxford's
//! boot clock has none: its tracks stay relative, never given a made-up date.

use crate::session::Session;
use serde::{Deserialize, Serialize};

/// Times below this are not Unix seconds (2000-01-01): a clock counting from boot or app start.
pub const MIN_UNIX_S: f64 = 946_684_800.0;

/// Where an offset from the log clock to UTC comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ClockSource {
    /// The log's GNSS fixes' UTC times less their log-clock times (median).
    GnssUtc,
    /// A start time in the log's header (HuMoLiRe `StartTime`).
    LogHeader,
    /// Given by the client that streamed the session (live batches' `clock_unix_offset_s`).
    Client,
}

impl ClockSource {
    pub fn name(self) -> &'static str {
        match self {
            ClockSource::GnssUtc => "gnss_utc",
            ClockSource::LogHeader => "log_header",
            ClockSource::Client => "client",
        }
    }
}

/// How a track's times (`TrackPoint::t`, the log's own clock) map to UTC.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Clock {
    /// The log's clock is Unix time.
    Unix,
    /// Unix time = `t + offset_s`.
    Offset { offset_s: f64, source: ClockSource },
    /// No way to UTC: times are seconds on the log's own clock only.
    #[default]
    Relative,
}

impl Clock {
    /// Unix seconds of log-clock time `t`, when the clock maps to UTC.
    pub fn unix(&self, t: f64) -> Option<f64> {
        match *self {
            Clock::Unix => Some(t),
            Clock::Offset { offset_s, .. } => Some(t + offset_s),
            Clock::Relative => None,
        }
    }

    /// `log_clock`, `gnss_utc`, `log_header`, `client` or `none` (the exports' `time_source`).
    pub fn source_name(&self) -> &'static str {
        match self {
            Clock::Unix => "log_clock",
            Clock::Offset { source, .. } => source.name(),
            Clock::Relative => "none",
        }
    }

    /// The clock of a session whose motion starts at `t0` (log clock).
    pub fn of_session(session: &Session, t0: f64) -> Clock {
        if t0 >= MIN_UNIX_S {
            return Clock::Unix;
        }
        let plausible = |o: &f64| o.is_finite() && o + t0 >= MIN_UNIX_S;
        if let Some(offset_s) = session.meta.clock_unix_offset_s.filter(plausible) {
            return Clock::Offset { offset_s, source: session.meta.clock_source.unwrap_or(ClockSource::GnssUtc) };
        }
        // Any other log whose fixes carry UTC on a relative clock: the median skips stale fixes.
        let mut offs: Vec<f64> = session.gnss.iter().filter_map(|f| f.fix_time_unix.map(|u| u - f.t)).filter(plausible).collect();
        if offs.is_empty() {
            return Clock::Relative;
        }
        offs.sort_by(f64::total_cmp);
        Clock::Offset { offset_s: offs[offs.len() / 2], source: ClockSource::GnssUtc }
    }
}

/// RFC 3339 / ISO 8601 UTC with milliseconds (`2023-06-14T08:01:18.963Z`): what GPX's
/// xsd:dateTime, gpxpy and GeoJSON tools all read. `None` outside the calendar's range.
pub fn iso_utc(unix_s: f64) -> Option<String> {
    if !unix_s.is_finite() {
        return None;
    }
    let ms = (unix_s * 1000.0).round() as i128;
    let t = time::OffsetDateTime::from_unix_timestamp_nanos(ms * 1_000_000).ok()?;
    Some(format!("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", t.year(), u8::from(t.month()), t.day(), t.hour(), t.minute(), t.second(), t.millisecond()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::GnssFix;

    fn fix(t: f64, utc: f64) -> GnssFix {
        GnssFix {
            t,
            fix_time_unix: Some(utc),
            provider: "gnss".into(),
            lat: 0.0,
            lon: 0.0,
            alt_m: None,
            accuracy_m: None,
            speed_mps: None,
            bearing_deg: None,
            satellites_in_view: None,
            satellites_used: None,
        }
    }

    #[test]
    fn formats_utc_with_milliseconds() {
        assert_eq!(iso_utc(1_686_729_678.963_3).as_deref(), Some("2023-06-14T08:01:18.963Z"));
        assert_eq!(iso_utc(0.0).as_deref(), Some("1970-01-01T00:00:00.000Z"));
        assert_eq!(iso_utc(f64::NAN), None);
    }

    #[test]
    fn a_relative_clock_maps_through_its_fixes_or_stays_relative() {
        let mut s = Session::default();
        assert_eq!(Clock::of_session(&s, 1.7e9), Clock::Unix);
        assert_eq!(Clock::of_session(&s, 3.0), Clock::Relative);
        // A stale fix (19 s old UTC) is outvoted by the median.
        s.gnss = vec![fix(1.0, 1_700_000_001.0), fix(2.0, 1_699_999_983.0), fix(3.0, 1_700_000_003.0)];
        let c = Clock::of_session(&s, 0.5);
        assert_eq!(c, Clock::Offset { offset_s: 1_700_000_000.0, source: ClockSource::GnssUtc });
        assert_eq!(c.unix(0.5), Some(1_700_000_000.5));
        s.meta.clock_unix_offset_s = Some(1_600_000_000.0);
        s.meta.clock_source = Some(ClockSource::LogHeader);
        assert_eq!(Clock::of_session(&s, 0.5).source_name(), "log_header");
        assert_eq!(Clock::Relative.unix(1.0), None);
    }
}
