//! CSV files with a header row, columns matched by name (native and Sensor Logger).

use super::lines::{Lines, bad_number, is_blank, parse_f64, parse_i64, show, split_csv, trim};
use super::report::{IngestError, LineIssue, Sink};

/// One CSV file: its header (lower-cased, trimmed names) and its data lines.
pub(crate) struct Table<'a> {
    pub(crate) file: &'a str,
    pub(crate) header: Vec<String>,
    header_line: u64,
    data: &'a [u8],
}

impl<'a> Table<'a> {
    /// Bytes of text in the file.
    pub(crate) fn len(&self) -> usize {
        self.data.len()
    }

    /// `None` for a file without any non-blank line.
    pub(crate) fn open(file: &'a str, data: &'a [u8]) -> Option<Self> {
        let mut fields = Vec::new();
        for (ln, line) in Lines::new(data) {
            if is_blank(line, b',') {
                continue;
            }
            split_csv(line, b',', &mut fields);
            let header = fields.iter().map(|f| String::from_utf8_lossy(trim(f)).to_ascii_lowercase()).collect();
            return Some(Table { file, header, header_line: ln, data });
        }
        None
    }

    pub(crate) fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// A required column, or an error naming the file and the column.
    pub(crate) fn require(&self, name: &str) -> Result<usize, IngestError> {
        self.col(name).ok_or_else(|| self.header_error(&format!("missing required column `{name}`")))
    }

    /// A fatal problem of the header row, naming the file and what the header has.
    pub(crate) fn header_error(&self, what: &str) -> IngestError {
        IngestError::Malformed(LineIssue {
            file: self.file.to_string(),
            line: self.header_line,
            reason: format!("{what} (header has: {})", shown_header(&self.header)),
        })
    }

    /// Count the header's columns that are not in `known` as ignored (`prefix` + name).
    pub(crate) fn ignore_unknown_columns(&self, known: &[&str], prefix: &str, sink: &mut Sink<'_>) {
        for h in &self.header {
            if !known.contains(&h.as_str()) {
                sink.ignore(format!("{prefix}{h}"), 1);
            }
        }
    }

    /// Feed every data line to `row` (1-based line number, fields). `row` returns whether
    /// it kept a record, or why the line is malformed. Returns (lines read, records kept).
    pub(crate) fn rows(&self, sink: &mut Sink<'_>, mut row: impl FnMut(&[&[u8]]) -> Result<bool, String>) -> Result<(u64, u64), IngestError> {
        let mut fields: Vec<&[u8]> = Vec::with_capacity(self.header.len() + 1);
        let (mut read, mut kept) = (0u64, 0u64);
        for (ln, line) in Lines::new(self.data) {
            if ln <= self.header_line || is_blank(line, b',') {
                continue;
            }
            read += 1;
            split_csv(line, b',', &mut fields);
            match row(&fields) {
                Ok(true) => kept += 1,
                Ok(false) => {}
                Err(reason) => sink.malformed(self.file, ln, reason)?,
            }
        }
        Ok((read, kept))
    }
}

/// Cell helpers: the column's header name goes into messages, numbered from 1.
pub(crate) struct Cells<'t> {
    pub(crate) header: &'t [String],
}

impl Cells<'_> {
    fn name(&self, i: usize) -> &str {
        self.header.get(i).map_or("?", String::as_str)
    }

    pub(crate) fn raw<'f>(&self, f: &[&'f [u8]], i: usize) -> Result<&'f [u8], String> {
        f.get(i).copied().ok_or_else(|| format!("missing field {} ({})", i + 1, self.name(i)))
    }

    /// A required finite number.
    pub(crate) fn num(&self, f: &[&[u8]], i: usize) -> Result<f64, String> {
        let r = self.raw(f, i)?;
        parse_f64(r).ok_or_else(|| bad_number(i + 1, self.name(i), r))
    }

    /// An optional number: no column, a missing or an empty cell is `None`.
    pub(crate) fn opt(&self, f: &[&[u8]], i: Option<usize>) -> Result<Option<f64>, String> {
        let Some(i) = i else { return Ok(None) };
        match f.get(i) {
            None => Ok(None),
            Some(r) if trim(r).is_empty() => Ok(None),
            Some(r) => parse_f64(r).map(Some).ok_or_else(|| bad_number(i + 1, self.name(i), r)),
        }
    }

    /// An optional integer (`floor`, satellite counts).
    pub(crate) fn opt_int(&self, f: &[&[u8]], i: Option<usize>) -> Result<Option<i64>, String> {
        let Some(i) = i else { return Ok(None) };
        match f.get(i) {
            None => Ok(None),
            Some(r) if trim(r).is_empty() => Ok(None),
            Some(r) => parse_i64(r).map(Some).ok_or_else(|| format!("field {} ({}) \"{}\" is not an integer", i + 1, self.name(i), show(trim(r)))),
        }
    }

    /// A required nanosecond timestamp as seconds (split so the nanoseconds survive f64).
    pub(crate) fn ns_to_s(&self, f: &[&[u8]], i: usize) -> Result<f64, String> {
        let r = self.raw(f, i)?;
        if let Some(ns) = parse_i64(r) {
            return Ok((ns.div_euclid(1_000_000_000)) as f64 + (ns.rem_euclid(1_000_000_000)) as f64 * 1e-9);
        }
        // Some exporters write the nanoseconds as a float (`1.7e18`).
        parse_f64(r).map(|v| v * 1e-9).ok_or_else(|| format!("field {} ({}) \"{}\" is not a timestamp", i + 1, self.name(i), show(trim(r))))
    }
}

/// Most header columns a message lists.
const SHOWN_COLUMNS: usize = 12;

/// A header for a message: the first columns, each cut short (a binary or one-line file's
/// "header" can be megabytes).
fn shown_header(header: &[String]) -> String {
    let mut cols: Vec<String> = header.iter().take(SHOWN_COLUMNS).map(|h| show(h.as_bytes())).collect();
    if header.len() > SHOWN_COLUMNS {
        cols.push(format!("… {} more", header.len() - SHOWN_COLUMNS));
    }
    cols.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_header_is_shown_short() {
        // Fuzz finding: a 100 kB first line came back whole in the error.
        let data = format!("{},{}\n1,2\n", "9".repeat(100_000), vec!["x"; 40].join(","));
        let t = Table::open("a.csv", data.as_bytes()).unwrap();
        let IngestError::Malformed(issue) = t.require("time").unwrap_err() else { panic!("not a line issue") };
        assert_eq!((issue.file.as_str(), issue.line), ("a.csv", 1));
        assert!(issue.reason.len() < 400, "{}", issue.reason);
        assert!(issue.reason.starts_with("missing required column `time` (header has: 9999"), "{}", issue.reason);
        assert!(issue.reason.ends_with("… 29 more)"), "{}", issue.reason);
    }
}
