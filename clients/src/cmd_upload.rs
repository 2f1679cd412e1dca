//! `krok-client upload`: create a session (unless given one), upload the log, print the report.

use crate::SessionArgs;
use crate::progress;
use anyhow::Context;
use bytes::Bytes;
use clap::Args;
use futures_util::stream;
use krok_client::api::Client;
use krok_client::logfile;
use krok_client::retry::{RetryPolicy, retrying};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct UploadArgs {
    /// Log file (text, .gz, .zip) or a folder of a native / Sensor Logger recording.
    pub log: PathBuf,
    /// Upload into this existing session instead of creating one.
    #[arg(long)]
    pub session: Option<String>,
    #[command(flatten)]
    pub new: SessionArgs,
    /// Retries of a transient failure (5xx, 408, 429, connection errors).
    #[arg(long, default_value_t = 5)]
    pub max_retries: u32,
}

/// Upload chunk size: small enough for a smooth progress bar, large enough to be cheap.
const CHUNK: usize = 64 * 1024;

/// A streaming body over `data` that advances `pb` as the chunks are taken by the connection.
fn body_with_progress(data: Bytes, pb: indicatif::ProgressBar) -> reqwest::Body {
    pb.set_position(0);
    let chunks: Vec<Bytes> = (0..data.len()).step_by(CHUNK).map(|i| data.slice(i..(i + CHUNK).min(data.len()))).collect();
    let s = stream::iter(chunks.into_iter().map(move |c| {
        pb.inc(c.len() as u64);
        Ok::<Bytes, std::io::Error>(c)
    }));
    reqwest::Body::wrap_stream(s)
}

pub async fn run(client: &Client, a: &UploadArgs) -> anyhow::Result<()> {
    let up = logfile::read_upload(&a.log)?;
    let len = up.data.len() as u64;
    let data = Bytes::from(up.data);
    let policy = RetryPolicy { max_retries: a.max_retries, ..RetryPolicy::default() };
    let id = match &a.session {
        Some(id) => id.clone(),
        None => {
            let new = a.new.new_session();
            let created = retrying(
                &policy,
                || client.create_session(&new),
                |n, e, w| {
                    tracing::warn!("creating the session failed ({e}); retry {n} in {w:.1?}");
                },
            )
            .await
            .context("creating a session")?;
            created.id
        }
    };
    eprintln!("session {id}");
    let pb = progress::bytes(len);
    // Re-uploading the same log into the same session is what the server expects of a retry.
    let report = retrying(
        &policy,
        || client.upload_log(&id, Some(&up.name), len, up.content_type, body_with_progress(data.clone(), pb.clone())),
        |n, e, w| {
            pb.set_message(format!("retry {n}"));
            tracing::warn!("upload failed ({e}); retry {n} in {w:.1?}");
        },
    )
    .await
    .with_context(|| format!("uploading {}", a.log.display()))?;
    pb.finish_and_clear();
    crate::output::emit_json(&report)
}
