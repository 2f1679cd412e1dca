//! Batch evaluation: many runs (log × strategy × system), aggregated into the thesis's
//! tables (mean ± std over runs, Tables 27–28) and drawn as SVG plots. Pure: the CLI and the
//! server's evaluation jobs produce the runs and write the outputs.

mod aggregate;
pub mod baseline;
pub mod best_aid;
pub mod folds;
mod plots;
mod svg;
mod tables;

pub use aggregate::{Group, MeanStd, Metric, SegmentGroup, aggregate};
pub use best_aid::{FusedVsBest, fused_vs_best};
pub use plots::{error_cdf_svg, error_vs_distance_svg, tracks_svg};
pub use tables::{markdown, runs_csv};

use crate::eval::{CheckpointError, Evaluation, StepCount};
use crate::session::Checkpoint;
use crate::track::{System, Track};
use serde::Serialize;

/// A report's Markdown, as `krok evaluate` and the server's evaluation jobs give it: the
/// thesis's tables, fused against its best aid, and, given a baseline (its label and the
/// comparison), every run against it.
pub fn report_markdown(groups: &[Group], vs_best: &[FusedVsBest], against: Option<(&str, &baseline::Comparison)>) -> String {
    let mut md = markdown(groups);
    md.push_str(&best_aid::markdown(vs_best));
    if let Some((label, c)) = against {
        md.push_str(&baseline::markdown(c, label));
    }
    md
}

/// One evaluated track.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// The log's name (file or folder name).
    pub log: String,
    pub strategy: String,
    pub system: System,
    #[serde(skip)]
    pub track: Track,
    #[serde(skip)]
    pub checkpoints: Vec<Checkpoint>,
    /// Against the log's checkpoints; `None` for a log with step truth only (Oxford).
    pub eval: Option<Evaluation>,
    /// Detected against true steps, where the log has step truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_count: Option<StepCount>,
    /// The group the run was held out in, under leave-one-group-out evaluation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fold: Option<String>,
}

impl Run {
    /// The scored checkpoints (none without a checkpoint evaluation).
    pub fn scored(&self) -> &[CheckpointError] {
        self.eval.as_ref().map_or(&[], |e| &e.checkpoints)
    }

    /// (walked distance at the checkpoint's time, error) for every scored checkpoint.
    pub fn error_by_distance(&self) -> Vec<(f64, f64)> {
        let t0 = self.checkpoints.first().map_or(f64::NEG_INFINITY, |c| c.t);
        self.scored()
            .iter()
            .map(|c| {
                let walked: f64 = self.track.points.iter().filter(|p| p.t > t0 && p.t <= c.t).filter_map(|p| p.step_length_m).sum();
                (walked, c.error_m)
            })
            .collect()
    }
}
