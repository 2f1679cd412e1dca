//! Krok's engine: pedestrian dead reckoning from phone logs, with no I/O.
//!
//! ingest → align → orientation → steps → step length → height → dead reckoning → evaluation.
//! The `krok` CLI and the server both call it.

pub mod align;
pub mod altitude;
pub mod attitude;
pub mod clock;
pub mod correct;
pub mod dead_reckoning;
pub mod dsp;
pub mod eval;
pub mod evaluation;
pub mod fnv;
pub mod geodesy;
pub mod heading;
pub mod height;
pub mod ingest;
pub mod live;
pub mod live_track;
pub mod orientation;
pub mod output;
pub mod pipeline;
pub mod session;
pub mod simulate;
pub mod stats;
pub mod step_length;
pub mod steps;
pub mod track;

/// The engine's version: what a stored track was made by (the server recomputes tracks made
/// by another). The package version plus a hash of the engine's sources (`build.rs`), so
/// an upgrade that changes what the engine computes makes every stored track stale.
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "+", env!("KROK_ENGINE_SOURCE_HASH"));

pub use session::{Format, Session};
pub use track::{System, Track, TrackPoint};
