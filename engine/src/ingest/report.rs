//! What parsing found: counts, the malformed lines with their reasons, and the errors.

use crate::session::{CleanupCounts, Format};
use serde::Serialize;
use std::collections::BTreeMap;

/// A line that could not be used, with where it is and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LineIssue {
    pub file: String,
    /// 1-based line number within `file`.
    pub line: u64,
    pub reason: String,
}

impl std::fmt::Display for LineIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}: {}", self.file, self.line, self.reason)
    }
}

/// The parse report: what was read, what was skipped and why.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ParseReport {
    pub format: Option<Format>,
    pub files: Vec<String>,
    /// Non-empty, non-comment lines seen.
    pub lines_read: u64,
    /// Records kept (before de-duplication).
    pub records: u64,
    /// Malformed lines skipped (see `issues`).
    pub malformed: u64,
    /// The first malformed lines, with reasons (at most [`ParseReport::MAX_ISSUES`]).
    pub issues: Vec<LineIssue>,
    /// Records of types Krok does not use, by type (skipped, not errors).
    pub unknown_types: BTreeMap<String, u64>,
    /// Records left unparsed because the caller does not need them
    /// (`IngestOptions::skip_uncalibrated`, `skip_radio`).
    pub not_parsed: u64,
    /// Columns or files Krok does not use, by name (skipped, not errors).
    pub ignored: BTreeMap<String, u64>,
    pub cleanup: CleanupCounts,
    /// Records per stream after sorting and de-duplication.
    pub streams: BTreeMap<String, u64>,
    /// Conversions and assumptions worth telling the user (e.g. an assumed platform).
    pub notes: Vec<String>,
}

impl ParseReport {
    pub const MAX_ISSUES: usize = 100;

    /// Add the report of a file parsed on its own (after this one's files, in order).
    pub(crate) fn absorb(&mut self, part: ParseReport) {
        let ParseReport { format: _, files, lines_read, records, malformed, issues, unknown_types, not_parsed, ignored, cleanup: _, streams, notes } = part;
        self.files.extend(files);
        self.lines_read += lines_read;
        self.records += records;
        self.malformed += malformed;
        let room = Self::MAX_ISSUES.saturating_sub(self.issues.len());
        self.issues.extend(issues.into_iter().take(room));
        for (k, v) in unknown_types {
            *self.unknown_types.entry(k).or_default() += v;
        }
        self.not_parsed += not_parsed;
        for (k, v) in ignored {
            *self.ignored.entry(k).or_default() += v;
        }
        for (k, v) in streams {
            *self.streams.entry(k).or_default() += v;
        }
        self.notes.extend(notes);
    }
}

/// Why a log could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IngestError {
    /// A malformed line in `--strict` mode.
    #[error("{0}")]
    Malformed(LineIssue),
    #[error("could not tell the log format: {0}")]
    UnknownFormat(String),
    #[error("{file}: {reason}")]
    Archive { file: String, reason: String },
    /// The log expands (gzip, zip) past the cap it was read with.
    #[error("{file}: expands past {cap_mib} MiB (the limit on a log's expanded size); refused")]
    TooLarge { file: String, cap_mib: u64 },
    #[error("no usable motion data: {0}")]
    NoMotion(String),
    /// The input breaks a rule of its format as a whole (not one line), e.g. a native
    /// folder mixing two sessions.
    #[error("{file}: {reason}")]
    Invalid { file: String, reason: String },
}

/// Where parsers send what they skip: counts malformed lines and keeps the first issues, or
/// turns the first one into an error in strict mode.
pub(crate) struct Sink<'r> {
    pub(crate) report: &'r mut ParseReport,
    pub(crate) strict: bool,
}

impl Sink<'_> {
    /// Record a malformed line; `Err` in strict mode.
    #[cold]
    pub(crate) fn malformed(&mut self, file: &str, line: u64, reason: String) -> Result<(), IngestError> {
        let issue = LineIssue { file: file.to_string(), line, reason };
        if self.strict {
            return Err(IngestError::Malformed(issue));
        }
        self.report.malformed += 1;
        if self.report.issues.len() < ParseReport::MAX_ISSUES {
            self.report.issues.push(issue);
        }
        Ok(())
    }

    pub(crate) fn ignore(&mut self, key: impl Into<String>, n: u64) {
        *self.report.ignored.entry(key.into()).or_default() += n;
    }

    pub(crate) fn note(&mut self, note: impl Into<String>) {
        self.report.notes.push(note.into());
    }
}
