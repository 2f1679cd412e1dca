//! What a correction did, kept with the corrected track so exports can say so (GPX
//! `<extensions>`, GeoJSON properties): the strategy and every fix's verdict.

use super::{FixVerdict, Strategy, WifiFix};
use serde::{Deserialize, Serialize};

/// Which sensor a fix came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FixSource {
    Gnss,
    Wifi,
}

impl FixSource {
    pub fn name(self) -> &'static str {
        match self {
            FixSource::Gnss => "gnss",
            FixSource::Wifi => "wifi",
        }
    }
}

/// One fix and what the correction made of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixNote {
    /// Log-clock time of the fix.
    pub t: f64,
    pub source: FixSource,
    pub used: bool,
    /// Why it was not used (`stale_clock`, `innovation`, …; the report's reasons), if known.
    pub reason: Option<String>,
}

/// The strategy of a corrected track and its fixes' verdicts, in time order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorrectionNote {
    pub strategy: Strategy,
    pub fixes: Vec<FixNote>,
}

impl CorrectionNote {
    pub fn of(strategy: Strategy, gnss: &[FixVerdict], wifi: &[WifiFix]) -> CorrectionNote {
        let reason = |v: &FixVerdict| v.reason.and_then(|r| serde_json::to_value(r).ok()).and_then(|j| j.as_str().map(str::to_string));
        let mut fixes: Vec<FixNote> = gnss
            .iter()
            .map(|v| FixNote { t: v.t, source: FixSource::Gnss, used: v.used, reason: reason(v) })
            .chain(wifi.iter().map(|w| FixNote { t: w.t, source: FixSource::Wifi, used: w.used, reason: None }))
            .collect();
        fixes.sort_by(|a, b| a.t.total_cmp(&b.t));
        CorrectionNote { strategy, fixes }
    }

    /// (used, not used) fixes of `source`.
    pub fn counts(&self, source: FixSource) -> (usize, usize) {
        let of = self.fixes.iter().filter(|f| f.source == source);
        let used = of.clone().filter(|f| f.used).count();
        (used, of.count() - used)
    }
}
