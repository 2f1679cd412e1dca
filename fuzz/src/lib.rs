//! Krok's bounded fuzz harness, on stable Rust (no libFuzzer): seeds from the real logs
//! (`KROK_DATA_DIR`), the simulator in every format, live batches and push bodies;
//! structure-aware mutations from a seeded RNG; every input through ingest (detected and
//! each forced format, strict and not), the server's time checks, the track and its exports.
//! A panic, a hang or an unclear rejection is a finding, saved to disk with its seed and
//! iteration so `--seed S --only I` replays it.

pub mod json;
pub mod mutate;
pub mod runner;
pub mod seeds;
pub mod targets;

/// One fuzz input.
#[derive(Debug, Clone)]
pub enum Input {
    /// A log as uploaded: one file or a folder's files (name, bytes).
    Log(Vec<(String, Vec<u8>)>),
    /// A live session's batch bodies (JSON), posted one after the other.
    Batches(Vec<Vec<u8>>),
    /// A Sensor Logger HTTP Push body (JSON).
    SensorLogger(Vec<u8>),
    /// An OsmAnd / Traccar push: the query string and the form body.
    Osmand { query: Vec<u8>, body: Vec<u8> },
}

impl Input {
    pub fn kind(&self) -> &'static str {
        match self {
            Input::Log(_) => "log",
            Input::Batches(_) => "batches",
            Input::SensorLogger(_) => "sensorlogger",
            Input::Osmand { .. } => "osmand",
        }
    }
}

/// A named starting point for mutations.
#[derive(Debug, Clone)]
pub struct Seed {
    pub name: String,
    pub input: Input,
}

/// The fixed "server clock" (Unix s, 2027-01-15) the push and batch checks judge times by,
/// so a run is reproducible whatever the date.
pub const NOW: f64 = 1_800_000_000.0;
