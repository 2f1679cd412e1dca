//! Track writers: CSV (the `krok track` contract), GeoJSON (RFC 7946) and GPX 1.1, for the
//! CLI and the API alike. GeoJSON and GPX carry UTC times when the log's clock maps to UTC
//! ([`crate::clock`]) and elevation only when the absolute altitude is known.

mod csv;
mod geojson;
mod gpx;

pub use csv::{CSV_HEADER, write_csv};
pub use geojson::to_geojson;
pub use gpx::{KROK_NS, write_gpx};

use serde::{Deserialize, Serialize};

/// The output formats of a track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    #[default]
    Csv,
    Geojson,
    Gpx,
}

impl std::str::FromStr for OutputFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "csv" => Ok(Self::Csv),
            "geojson" | "json" => Ok(Self::Geojson),
            "gpx" => Ok(Self::Gpx),
            _ => Err(format!("unknown output `{s}` (expected csv, geojson or gpx)")),
        }
    }
}

/// Why a track cannot be written in a format.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Each caller says how to give a start position (the CLI's flag, the API's fields).
    #[error(
        "{0} needs latitude/longitude but this track has no geodetic anchor (no start position was given and the log has no WGS84 checkpoint or usable GNSS fix)"
    )]
    NoAnchor(&'static str),
    #[error("writing the track: {0}")]
    Io(#[from] std::io::Error),
}

/// Write `track` in `format` to `out`.
pub fn write(track: &crate::track::Track, format: OutputFormat, out: &mut impl std::io::Write) -> Result<(), OutputError> {
    match format {
        OutputFormat::Csv => write_csv(track, out),
        OutputFormat::Geojson => {
            let fc = to_geojson(track)?;
            out.write_all(fc.to_string().as_bytes())?;
            out.write_all(b"\n")?;
            Ok(())
        }
        OutputFormat::Gpx => write_gpx(track, out),
    }
}

#[cfg(test)]
mod tests;
