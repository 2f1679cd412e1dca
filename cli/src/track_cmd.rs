//! `krok track`: logs in, tracks out (several logs run in parallel, one per core).

use crate::logfile::{EngineArgs, load, make_track, output_error};
use anyhow::{Context, Result, bail};
use clap::Args;
use krok_engine::output::{self, OutputFormat};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Args, Debug)]
pub struct TrackArgs {
    /// The log(s): a file (text, .gz or .zip) or a folder of per-sensor files. More than one
    /// needs --out-dir.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// csv, geojson or gpx.
    #[arg(long, default_value = "csv")]
    pub output: OutputFormat,
    /// Write here instead of standard output (one log).
    #[arg(long, conflicts_with = "out_dir")]
    pub out: Option<PathBuf>,
    /// Write one track per log into this folder, named after the log.
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Worker threads for several logs (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
}

pub fn run(a: &TrackArgs) -> Result<()> {
    match (&a.out_dir, a.logs.as_slice()) {
        (None, [log]) => one(a, log, a.out.as_deref()),
        (None, _) => bail!("several logs need --out-dir"),
        (Some(dir), logs) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            let failed = AtomicUsize::new(0);
            crate::parallel::for_each(logs.len(), a.jobs, |i| {
                let out = dir.join(out_name(&logs[i], a.output));
                if let Err(e) = one(a, &logs[i], Some(&out)) {
                    eprintln!("krok: {e:#}");
                    failed.fetch_add(1, Ordering::Relaxed);
                }
            });
            match failed.into_inner() {
                0 => Ok(()),
                n => bail!("{n} of {} logs failed", logs.len()),
            }
        }
    }
}

/// `walk.txt.gz` → `walk.csv` (the extension of the output format).
fn out_name(log: &Path, format: OutputFormat) -> String {
    let name = log.file_name().map_or_else(|| "log".to_string(), |n| n.to_string_lossy().into_owned());
    let stem = name.split('.').next().filter(|s| !s.is_empty()).unwrap_or("log");
    let ext = match format {
        OutputFormat::Csv => "csv",
        OutputFormat::Geojson => "geojson",
        OutputFormat::Gpx => "gpx",
    };
    format!("{stem}.{ext}")
}

fn one(a: &TrackArgs, log: &Path, out_path: Option<&Path>) -> Result<()> {
    let ing = load(log, &a.engine)?;
    let map = crate::radiomap_cmd::map_of(&a.engine)?;
    let plan = crate::radiomap_cmd::plan_of(&a.engine)?;
    let out = make_track(&ing.session, &a.engine.track_options()?.sited_by(plan.as_ref()), log)?;
    let aids = krok_engine::correct::Aids { radio_map: map.as_ref(), floor_plan: plan.as_ref() };
    // make_track has logged the track's warnings (once: they were printed twice here).
    let mut out = out;
    out.track = crate::radiomap_cmd::apply(&a.engine, aids, &ing.session, out.track).with_context(|| log.display().to_string())?;
    tracing::info!(log = %log.display(), steps = out.track.steps(), distance_m = out.track.distance_m(), "track made");
    match out_path {
        // Whole or not at all: a failing run leaves an existing file as it was.
        Some(p) => crate::atomic::write_with(p, |mut w| output::write(&out.track, a.output, &mut w).map_err(output_error))?,
        None => {
            let stdout = std::io::stdout();
            let mut lock = std::io::BufWriter::new(stdout.lock());
            output::write(&out.track, a.output, &mut lock).map_err(output_error)?;
            lock.flush()?;
        }
    }
    Ok(())
}
