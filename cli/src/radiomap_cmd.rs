//! `krok radiomap build`, and applying `--strategy` / `--radio-map` / `--floor-plan` for track and eval.

use crate::logfile::{EngineArgs, read_log};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use krok_engine::correct::{self, AidUse, Aids, BuildOptions, CorrectOptions, DriftFit, FixVerdict, FloorPlan, Placement, RadioMap, WallStats, WifiFix};
use krok_engine::ingest::{self, Ingested};
use krok_engine::{Session, Track};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RadioMapArgs {
    #[command(subcommand)]
    pub command: RadioMapCommand,
}

#[derive(Subcommand, Debug)]
pub enum RadioMapCommand {
    /// Build a WiFi radio map from logs with checkpoints (scans placed on each log's
    /// checkpoint-corrected track), and with `--from-fused` from logs without (placed on
    /// their fused track where it is sure). `--radio-map` grows an existing map.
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
    /// Logs with fewer than two checkpoints are placed on their fused track (their GNSS,
    /// the map built so far, `--floor-plan`) instead of refused: crowdsourcing.
    #[arg(long)]
    pub from_fused: bool,
    /// With `--from-fused`: keep a scan only where the fused track's position σ is at most
    /// this, metres.
    #[arg(long, default_value_t = 2.0, value_parser = positive)]
    pub max_pos_sd_m: f64,
    /// Retire an access point that places where it was heard strongly no longer hear, in
    /// fingerprints taken this many days after its last sighting; 0: never.
    #[arg(long, default_value_t = 30.0, value_parser = non_negative)]
    pub retire_after_days: f64,
    /// "Where it was heard": within this many metres, same floor.
    #[arg(long, default_value_t = 10.0, value_parser = positive)]
    pub retire_radius_m: f64,
}

impl BuildArgs {
    /// The engine's build options (the server's `POST /v1/sites/{site}/radiomap/build`
    /// takes the same).
    pub fn build_options(&self) -> BuildOptions {
        BuildOptions {
            from_fused: self.from_fused,
            max_pos_sd_m: self.max_pos_sd_m,
            retire_after_days: (self.retire_after_days > 0.0).then_some(self.retire_after_days),
            retire_radius_m: self.retire_radius_m,
        }
    }
}

fn number(s: &str) -> Result<f64, String> {
    s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("`{s}` is not a number"))
}

fn positive(s: &str) -> Result<f64, String> {
    number(s).and_then(|v| if v > 0.0 { Ok(v) } else { Err(format!("{v} must be above 0")) })
}

fn non_negative(s: &str) -> Result<f64, String> {
    number(s).and_then(|v| if v >= 0.0 { Ok(v) } else { Err(format!("{v} must not be negative")) })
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
    let build = b.build_options();
    let mut map = map_of(&b.engine)?.unwrap_or_else(|| RadioMap::new(b.site.clone()));
    if b.site.is_some() {
        map.site = b.site.clone();
    }
    let plan = plan_of(&b.engine)?;
    let opts = b.engine.track_options()?.sited_by(plan.as_ref());
    for path in &b.logs {
        let ing = load_with_radio(path, &b.engine)?;
        let out = crate::logfile::make_track(&ing.session, &opts, path)?;
        let (n, how) = map
            .add_session_with(&ing.session, &out.track, plan.as_ref(), &build, Some(path.display().to_string()))
            .with_context(|| path.display().to_string())?;
        let how = match how {
            Placement::Checkpoints => "placed by its checkpoints",
            Placement::Fused => "placed by its fused track",
        };
        eprintln!("{}: {n} fingerprints ({how})", path.display());
    }
    let retired = map.finish_build(&build);
    if map.fingerprints.is_empty() {
        bail!("no fingerprints: the logs have no WiFi scans between their checkpoints (or, with --from-fused, none where the fused track is sure)");
    }
    crate::atomic::write(&b.out, map.to_json()?)?;
    eprintln!("{}: {} fingerprints, floors {:?}, {retired} access points retired", b.out.display(), map.fingerprints.len(), map.floors());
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
    Ok(correct_reported(strategy, aids, session, pdr)?.0)
}

/// What a correction made of the session's fixes: the fields of the API's report
/// (`GET /v1/sessions/{id}/report`) beside its evaluation, for `krok eval --json`.
#[derive(Debug, Serialize)]
pub struct FixReport {
    /// Every raw GNSS fix with its verdict: used (and the σ it was given), or why not.
    pub gnss_fixes: Vec<FixVerdict>,
    /// Every fix the radio map gave, with whether the filter used it and the σ it got.
    pub wifi_fixes: Vec<WifiFix>,
    /// Filter strategies: per aid, fixes offered, used, and their median σ.
    pub aids: Vec<AidUse>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub walls: Option<WallStats>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wifi_device_offset_db: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift: Option<DriftFit>,
}

/// [`correct_with`], and what the correction made of the fixes (`None` for `pdr`).
pub fn correct_reported(strategy: correct::Strategy, aids: Aids<'_>, session: &Session, pdr: Track) -> Result<(Track, Option<FixReport>)> {
    if strategy == correct::Strategy::Pdr {
        return Ok((pdr, None));
    }
    let opts = CorrectOptions { strategy, ..CorrectOptions::default() };
    let c = correct::correct_with(session, &pdr, aids, &opts)?;
    let used = c.gnss.iter().filter(|v| v.used).count();
    tracing::info!(strategy = %strategy, gnss_used = used, gnss = c.gnss.len(), wifi_fixes = c.wifi.len(), wifi_device_offset_db = ?c.wifi_device_offset_db, walls = ?c.walls, "corrected");
    let report =
        FixReport { gnss_fixes: c.gnss, wifi_fixes: c.wifi, aids: c.aids, walls: c.walls, wifi_device_offset_db: c.wifi_device_offset_db, drift: c.drift };
    Ok((c.track, Some(report)))
}
