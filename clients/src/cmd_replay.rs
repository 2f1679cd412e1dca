//! `krok-client replay`: stream a log to the server in timed batches, resumably.

use crate::SessionArgs;
use crate::progress;
use anyhow::Context;
use clap::Args;
use krok_client::api::Client;
use krok_client::replay::{self, ReplayJob};
use krok_client::retry::{Backoff, RetryPolicy};
use krok_client::state;
use krok_client::steps_source::StepSource;
use krok_engine::Format;
use krok_engine::ingest::IngestOptions;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Log file (text, .gz, .zip) or folder.
    pub log: PathBuf,
    /// Send into this existing session instead of creating one.
    #[arg(long)]
    pub session: Option<String>,
    #[command(flatten)]
    pub new: SessionArgs,
    /// Multiple of real time; 0 sends as fast as the server answers.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Session time each batch covers, seconds.
    #[arg(long, default_value_t = 1.0)]
    pub batch_seconds: f64,
    /// Resume file; default `<log>.replay.json`.
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Retries of one transient failure before giving up (default: practically never).
    #[arg(long, default_value_t = 1_000_000)]
    pub max_retries: u32,
    /// Longest wait between retries, seconds.
    #[arg(long, default_value_t = 30.0)]
    pub max_backoff: f64,
    /// Log format; `auto` detects it from the content.
    #[arg(long = "log-format", default_value = "auto")]
    pub log_format: String,
    /// Print the batches as JSON lines to stdout instead of sending them (no server needed).
    #[arg(long)]
    pub dry_run: bool,
}

pub async fn run(client: &Client, server: &str, a: &ReplayArgs) -> anyhow::Result<()> {
    if !(a.speed.is_finite() && a.speed >= 0.0) {
        anyhow::bail!("--speed must be 0 (as fast as possible) or a positive multiple of real time");
    }
    if !(a.max_backoff.is_finite() && a.max_backoff > 0.0) {
        anyhow::bail!("--max-backoff must be a positive number of seconds");
    }
    let format = match a.log_format.as_str() {
        "auto" => None,
        f => Some(f.parse::<Format>().map_err(anyhow::Error::msg)?),
    };
    let log = a.log.clone();
    let batch_seconds = a.batch_seconds;
    // Parsing and the step pipeline are CPU-bound: keep them off the async workers.
    let prepared = tokio::task::spawn_blocking(move || replay::prepare(&log, &IngestOptions { format, ..IngestOptions::default() }, batch_seconds))
        .await
        .context("preparing the replay")?
        .with_context(|| format!("{}", a.log.display()))?;
    let source = match prepared.step_source {
        StepSource::AndroidEvents => "Android step events",
        StepSource::Detected => "steps detected by Krok",
        StepSource::None => "no steps",
    };
    eprintln!("{} batches, {} steps ({source})", prepared.plan.len(), prepared.steps);
    if a.dry_run {
        let mut lines = Vec::new();
        for p in &prepared.plan {
            serde_json::to_writer(&mut lines, &p.batch)?;
            lines.push(b'\n');
        }
        return Ok(crate::output::emit(&lines)?);
    }
    let job = ReplayJob {
        server: server.to_string(),
        session: a.session.clone(),
        new_session: a.new.new_session(),
        state_path: a.state.clone().unwrap_or_else(|| state::default_path(&a.log)),
        batch_seconds: a.batch_seconds,
        speed: a.speed,
        retry: RetryPolicy { max_retries: a.max_retries, backoff: Backoff { cap: std::time::Duration::from_secs_f64(a.max_backoff), ..Backoff::default() } },
    };
    let pb = progress::batches(prepared.plan.len() as u64);
    // Ctrl-C drops the request in flight; every acked batch is already in the state file, so
    // the same command picks up from there.
    let s = tokio::select! {
        r = replay::run(client, &prepared.plan, &job, &pb) => r?,
        _ = tokio::signal::ctrl_c() => {
            pb.abandon();
            let st = state::load(&job.state_path).ok().flatten();
            let after = st.map_or(0, |s| s.last_acked_seq);
            anyhow::bail!(
                "interrupted after batch {after}; run the same command again to resume (state in {})",
                job.state_path.display()
            );
        }
    };
    eprintln!(
        "session {}: sent {} batches ({} steps), {} already on the server, {} retries{}",
        s.session_id,
        s.sent,
        s.steps_sent,
        s.duplicates,
        s.retries,
        if s.resumed_after > 0 { format!(", resumed after batch {}", s.resumed_after) } else { String::new() }
    );
    Ok(crate::output::emit(s.session_id.as_bytes())?)
}
