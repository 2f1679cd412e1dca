//! Reading a log from disk into the engine's input, and the options every command shares.

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use krok_engine::Session;
use krok_engine::attitude::AttitudeMode;
use krok_engine::correct::Strategy;
use krok_engine::ingest::{self, IngestOptions, Ingested, LogFile, LogInput};
use krok_engine::output::OutputError;
use krok_engine::pipeline::{self, Declination, PipelineError, Start, TrackOptions, TrackOutput};
use krok_engine::step_length::StepLengthModel;
use krok_engine::steps::StepDetector;
use krok_engine::{Format, System};
use std::path::{Path, PathBuf};

/// Options shared by `track` and `eval`.
#[derive(Args, Debug, Clone)]
pub struct EngineArgs {
    /// Log format; `auto` detects it from the content.
    #[arg(long, default_value = "auto")]
    pub format: String,
    /// Which system: a (compass + gyro, Android steps) or b (Krok's AHRS and detector).
    #[arg(long, default_value = "b")]
    pub system: System,
    /// Where the track starts: first-checkpoint, or LAT,LON in degrees.
    #[arg(long, default_value = "first-checkpoint")]
    pub start: Start,
    /// Altitude of the start, metres: GPX <ele> and GeoJSON elevations are it plus the
    /// barometer's change (default: the first good GNSS fixes' altitude, if the log has any).
    #[arg(long, allow_hyphen_values = true)]
    pub start_alt: Option<f64>,
    /// Step-length model: linear (a + b·f), weinberg, or auto (linear; `krok evaluate
    /// --folds` fits both on the training groups and takes the one that explains them best).
    #[arg(long, default_value = "auto")]
    pub step_model: String,
    /// Walker's step-length constants for the linear model, metres and metre-seconds.
    #[arg(long, num_args = 2, value_names = ["A", "B"])]
    pub step_ab: Option<Vec<f64>>,
    /// Weinberg constant K.
    #[arg(long)]
    pub weinberg_k: Option<f64>,
    /// The walker's height in metres: step lengths scale with it (the model is for 1.75 m).
    #[arg(long, value_name = "METRES")]
    pub walker_height: Option<f64>,
    /// Magnetic declination: auto (the World Magnetic Model at the log's position, else at
    /// its floor plan's; magnetic headings when neither is known), off, or degrees east.
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub declination: Declination,
    /// Attitude filter for System B: auto (default: chosen per log, the gyro debiased at rest), ahrs (raw gyro), ahrs-rest-bias (Fusion's rest estimator), madgwick (the thesis's) or lowpass.
    #[arg(long, default_value = "auto")]
    pub attitude: AttitudeMode,
    /// System B's step detector: adaptive (default: gait rhythm and the signal's own
    /// amplitude; docs/steps.md) or thesis (the thesis's fixed 1.8 m/s² peak/valley detector).
    #[arg(long, default_value = "adaptive")]
    pub step_detector: StepDetector,
    /// Make the first malformed line fatal instead of skipping it.
    #[arg(long)]
    pub strict: bool,
    /// Correction: pdr (none), checkpoints, checkpoints-reset, gnss, wifi, plan, fused or
    /// fused+checkpoints (docs/corrections.md).
    #[arg(long, default_value = "pdr")]
    pub strategy: Strategy,
    /// WiFi radio map (JSON from `krok radiomap build`) for wifi, fused, fused+checkpoints.
    #[arg(long)]
    pub radio_map: Option<PathBuf>,
    /// Floor plan (GeoJSON; every polygon ring and line is a wall) for plan and fused.
    /// WGS84, or with a floor_info.json beside it (MSFT) in the log's
    /// local metres.
    #[arg(long)]
    pub floor_plan: Option<PathBuf>,
    /// The floor plan is in the log's local metres, this WIDTH,HEIGHT (overrides floor_info.json).
    #[arg(long, value_parser = crate::floor_plan_file::parse_size, requires = "floor_plan")]
    pub floor_size: Option<(f64, f64)>,
}

impl EngineArgs {
    pub fn ingest_options(&self) -> Result<IngestOptions> {
        let format = match self.format.as_str() {
            "auto" => None,
            f => Some(f.parse::<Format>().map_err(anyhow::Error::msg)?),
        };
        // track and eval use the calibrated IMU streams only, and radio only for WiFi.
        // System B heads by the magnetometer; only A needs the phone's orientation sensor.
        let skip_orientation = self.system == System::B && self.attitude != AttitudeMode::LowPass;
        Ok(IngestOptions { format, strict: self.strict, skip_uncalibrated: true, skip_radio: !self.strategy.uses_wifi(), skip_orientation, max_expanded: None })
    }

    pub fn track_options(&self) -> Result<TrackOptions> {
        let step_length = match self.step_model.to_ascii_lowercase().as_str() {
            "linear" => match self.step_ab.as_deref() {
                Some([a, b]) => StepLengthModel::Linear { a: *a, b: *b },
                _ => StepLengthModel::DEFAULT_LINEAR,
            },
            "weinberg" => match self.weinberg_k {
                Some(k) => StepLengthModel::Weinberg { k },
                None => StepLengthModel::DEFAULT_WEINBERG,
            },
            "auto" => StepLengthModel::DEFAULT_LINEAR,
            m => bail!("unknown step model `{m}` (expected linear, weinberg or auto)"),
        };
        let (lo, hi) = krok_engine::step_length::PLAUSIBLE_HEIGHT_M;
        if let Some(h) = self.walker_height.filter(|h| !(h.is_finite() && (lo..=hi).contains(h))) {
            bail!("--walker-height {h}: expected the height in metres, {lo}–{hi}");
        }
        if let Some(a) = self.start_alt.filter(|a| !(a.is_finite() && (-1000.0..=10000.0).contains(a))) {
            bail!("--start-alt {a}: expected the start's altitude in metres, −1000–10000");
        }
        Ok(TrackOptions {
            system: self.system,
            start: self.start,
            step_length,
            attitude: self.attitude,
            declination: self.declination,
            step_detector: self.step_detector,
            walker_height_m: self.walker_height,
            start_alt_m: self.start_alt,
            ..TrackOptions::default()
        })
    }
}

impl EngineArgs {
    /// The step-length models a fit may choose between: both for `--step-model auto`, else
    /// the one asked for.
    pub fn step_model_candidates(&self) -> Result<Vec<StepLengthModel>> {
        Ok(if self.step_model.eq_ignore_ascii_case("auto") {
            vec![StepLengthModel::DEFAULT_LINEAR, StepLengthModel::DEFAULT_WEINBERG]
        } else {
            vec![self.track_options()?.step_length]
        })
    }
}

/// Read a log file (text, .gz, .zip) or a folder of files.
pub fn read_log(path: &Path) -> Result<LogInput<'static>> {
    if path.is_dir() {
        let mut files = Vec::new();
        for entry in std::fs::read_dir(path).with_context(|| format!("reading folder {}", path.display()))? {
            let entry = entry?;
            let p = entry.path();
            if p.is_file() {
                let data = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
                files.push(LogFile { name: entry.file_name().to_string_lossy().into_owned(), data: data.into() });
            }
        }
        if files.is_empty() {
            bail!("{}: the folder holds no files", path.display());
        }
        files.sort_by(|a, b| a.name.cmp(&b.name));
        humolire_sidecar(path, &mut files);
        Ok(LogInput { files })
    } else {
        let data = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        Ok(LogInput::single(name, data))
    }
}

/// A HuMoLiRe sequence folder (`…/data/imus/<walker>/<sequence>/`) keeps the walkers'
/// heights outside itself, in the dataset's `data/participant.txt`: name the folder's files
/// with the walker's folder (the reader takes the walker from it) and add that file.
fn humolire_sidecar(dir: &Path, files: &mut Vec<LogFile<'static>>) {
    let is_seq = files.iter().any(|f| {
        let n = f.name.to_ascii_lowercase();
        n == "keypoints.json" || n == "references.txt" || n.ends_with("-calibrated.txt") || n.ends_with("-calibrated.txt.gz")
    });
    if !is_seq || files.iter().any(|f| f.name.eq_ignore_ascii_case("participant.txt")) {
        return;
    }
    let abs = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    let name = |p: Option<&Path>| p.and_then(Path::file_name).map(|n| n.to_string_lossy().into_owned());
    let (Some(seq), Some(walker)) = (name(Some(&abs)), name(abs.parent())) else { return };
    for f in files.iter_mut() {
        f.name = format!("{walker}/{seq}/{}", f.name);
    }
    // data/imus/<walker>/<sequence>: participant.txt is three folders up.
    if let Some(p) = abs.ancestors().skip(1).take(3).map(|a| a.join("participant.txt")).find(|p| p.is_file())
        && let Ok(data) = std::fs::read(&p)
    {
        files.push(LogFile { name: "participant.txt".into(), data: data.into() });
    }
}

/// The engine's track, with its warnings shown and a missing start asked for by flag.
pub fn make_track(session: &Session, opts: &TrackOptions, log: &Path) -> Result<TrackOutput> {
    let out = pipeline::track(session, opts)
        .map_err(|e| match e {
            PipelineError::NoStart => anyhow!("{e}: give one with --start LAT,LON"),
            e => anyhow::Error::new(e),
        })
        .with_context(|| log.display().to_string())?;
    for w in &out.diagnostics.warnings {
        tracing::warn!("{}: {w}", log.display());
    }
    Ok(out)
}

/// An output error in the CLI's words (a missing anchor is given with `--start`).
pub fn output_error(e: OutputError) -> anyhow::Error {
    match e {
        OutputError::NoAnchor(_) => anyhow!("{e}: give a start position with --start LAT,LON"),
        e => anyhow::Error::new(e),
    }
}

/// Files at least this big are memory-mapped rather than read: copying a 36 MB batch of
/// MSFT logs out of the page cache was a quarter of `krok track`'s time.
const MMAP_MIN_BYTES: u64 = 1 << 20;

/// Read and parse a log, logging what parsing skipped.
pub fn load(path: &Path, args: &EngineArgs) -> Result<Ingested> {
    let opts = args.ingest_options()?;
    let big = std::fs::metadata(path).map(|m| m.is_file() && m.len() >= MMAP_MIN_BYTES).unwrap_or(false);
    let ing = if big {
        let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
        // SAFETY: the map is only read, and dropped before this function returns (the
        // session owns copies of what it keeps). A log truncated by another process while
        // it is parsed would fault (SIGBUS) rather than be misread; logs are read once
        // they are written, as by grep-like tools that map files the same way.
        let map = unsafe { memmap2::Mmap::map(&file) }.with_context(|| format!("mapping {}", path.display()))?;
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        ingest::ingest(LogInput::single(name, &map[..]), &opts)
    } else {
        ingest::ingest(read_log(path)?, &opts)
    };
    let ing = ing.with_context(|| format!("{}", path.display()))?;
    let r = &ing.report;
    if r.malformed > 0 {
        tracing::warn!("{}: skipped {} malformed line(s); first: {}", path.display(), r.malformed, r.issues.first().map(|i| i.to_string()).unwrap_or_default());
    }
    Ok(ing)
}
