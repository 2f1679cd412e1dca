//! Step detection: the thesis's peak/valley detector, Krok's adaptive detector (System B's
//! alternative), and Android step events (System A).

pub mod adaptive;
pub mod detector;
pub mod period;

pub use adaptive::{AdaptiveParams, StepSignal};
pub use detector::{DetectedStep, DetectorParams, detect};

use serde::{Deserialize, Serialize};

/// Which detector System B runs. The default is the adaptive one: the thesis's fixed
/// 1.8 m/s² threshold misses gentle hand-held steps (27 % of one Oxford walk), which no
/// step-length constant can make up for on a phone nobody tuned on (docs/steps.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepDetector {
    /// Thesis 3.4.2: fixed peak-to-valley threshold on the band-passed vertical acceleration.
    Thesis,
    /// Gait rhythm by autocorrelation, steps by cycle in a band around the step frequency.
    #[default]
    Adaptive,
}

impl StepDetector {
    pub fn name(self) -> &'static str {
        match self {
            StepDetector::Thesis => "thesis",
            StepDetector::Adaptive => "adaptive",
        }
    }
}

impl std::fmt::Display for StepDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for StepDetector {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "thesis" => Ok(StepDetector::Thesis),
            "adaptive" => Ok(StepDetector::Adaptive),
            _ => Err(format!("unknown step detector `{s}` (expected thesis or adaptive)")),
        }
    }
}
