//! `krok radiomap build`, and applying `--strategy` / `--radio-map` / `--floor-plan` for track and eval.

use crate::logfile::{EngineArgs, read_log};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use krok_engine::correct::{self, Aids, CorrectOptions, FloorPlan, RadioMap};
use krok_engine::ingest::{self, Ingested};
use krok_engine::{Session, Track};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RadioMapArgs {
    #[command(subcommand)]
    pub command: RadioMapCommand,
}

#[derive(Subcommand, Debug)]
pub enum RadioMapCommand {
    /// Build a WiFi radio map from logs with checkpoints (scans placed on each log's
    /// checkpoint-corrected track).
    Build(BuildArgs),
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    /// Logs with checkpoints and WiFi scans (one site).
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Where to write the map (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Site name stored in the map.
    #[arg(long)]
    pub site: Option<String>,
}

pub fn run(a: &RadioMapArgs) -> Result<()> {
    match &a.command {
        RadioMapCommand::Build(b) => build(b),
    }
}

/// Parse a log with its WiFi scans (whatever the strategy).
pub fn load_with_radio(path: &Path, args: &EngineArgs) -> Result<Ingested> {
    let opts = ingest::IngestOptions { skip_radio: false, ..args.ingest_options()? };
    ingest::ingest(read_log(path)?, &opts).with_context(|| path.display().to_string())
}

fn build(b: &BuildArgs) -> Result<()> {
    let opts = b.engine.track_options()?;
    let mut map = RadioMap::new(b.site.clone());
    for path in &b.logs {
        let ing = load_with_radio(path, &b.engine)?;
        let out = crate::logfile::make_track(&ing.session, &opts, path)?;
        let n = map
            .add_session(&ing.session, &out.track, Some(path.display().to_string()))
            .with_context(|| path.display().to_string())?;
        eprintln!("{}: {n} fingerprints", path.display());
    }
    if map.fingerprints.is_empty() {
        bail!("no fingerprints: the logs have no WiFi scans between their checkpoints");
    }
    crate::atomic::write(&b.out, map.to_json()?)?;
    eprintln!("{}: {} fingerprints, floors {:?}", b.out.display(), map.fingerprints.len(), map.floors());
    Ok(())
}

/// Read a radio map file.
pub fn load_map(path: &Path) -> Result<RadioMap> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    RadioMap::from_json(&text).with_context(|| path.display().to_string())
}

/// The engine args' `--radio-map`, read once.
pub fn map_of(args: &EngineArgs) -> Result<Option<RadioMap>> {
    args.radio_map.as_deref().map(load_map).transpose()
}

/// The floor plan the engine args name.
pub fn plan_of(args: &EngineArgs) -> Result<Option<FloorPlan>> {
    args.floor_plan.as_deref().map(|p| crate::floor_plan_file::load(p, args.floor_size)).transpose()
}

/// Correct a PDR track with the engine args' `--strategy`.
pub fn apply(args: &EngineArgs, aids: Aids<'_>, session: &Session, pdr: Track) -> Result<Track> {
    correct_with(args.strategy, aids, session, pdr)
}

/// Correct a PDR track with `strategy` (default options).
pub fn correct_with(strategy: correct::Strategy, aids: Aids<'_>, session: &Session, pdr: Track) -> Result<Track> {
    if strategy == correct::Strategy::Pdr {
        return Ok(pdr);
    }
    let opts = CorrectOptions { strategy, ..CorrectOptions::default() };
    let c = correct::correct_with(session, &pdr, aids, &opts)?;
    let used = c.gnss.iter().filter(|v| v.used).count();
    tracing::info!(strategy = %strategy, gnss_used = used, gnss = c.gnss.len(), wifi_fixes = c.wifi.len(), wifi_device_offset_db = ?c.wifi_device_offset_db, walls = ?c.walls, "corrected");
    Ok(c.track)
}
