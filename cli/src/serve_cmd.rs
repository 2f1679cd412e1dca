//! `krok serve`: the REST server (see the krok-server crate).

use anyhow::{Context, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "KROK_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    #[command(flatten)]
    pub jobs: crate::worker_cmd::JobArgs,
    /// Run no evaluation jobs here (as --evaluation-workers 0): `krok worker`s or other
    /// replicas on the same database run them.
    #[arg(long)]
    pub no_jobs: bool,
    /// Largest log upload, MiB.
    #[arg(long, env = "KROK_UPLOAD_LIMIT_MIB", default_value_t = 256)]
    pub upload_limit_mib: u64,
    /// Also create a demo tenant and a session with a simulated walk, and print how to fetch it.
    #[arg(long)]
    pub demo: bool,
    /// Map tiles for the dashboard, drawn under tracks that have a latitude/longitude: a URL
    /// template with {z}, {x} and {y} (e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png,
    /// respecting its usage policy). Without it the dashboard needs no internet.
    #[arg(long, env = "KROK_TILE_URL")]
    pub tile_url: Option<String>,
    /// Failed authentications (unknown or expired keys, unknown push tokens) a client address
    /// may make in a row before it is answered 429; 0 turns the limit off.
    #[arg(long, env = "KROK_AUTH_FAIL_BURST", default_value_t = 20)]
    pub auth_fail_burst: u32,
    /// Failed authentications a second an address earns back after the burst.
    #[arg(long, env = "KROK_AUTH_FAIL_PER_S", default_value_t = 1.0)]
    pub auth_fail_per_s: f64,
    /// Event streams (live session updates) one tenant may hold open at once; past it 503.
    #[arg(long, env = "KROK_MAX_EVENT_STREAMS_PER_TENANT", default_value_t = 32)]
    pub max_event_streams_per_tenant: usize,
    /// Seconds a connection may take to send a whole request head (a slow or stalled sender
    /// is closed after it).
    #[arg(long, env = "KROK_HEADER_READ_TIMEOUT_S", default_value_t = 10)]
    pub header_read_timeout_s: u64,
    /// Seconds a request body may go without sending anything (a stalled upload is answered
    /// 408 and its spool file removed).
    #[arg(long, env = "KROK_BODY_READ_TIMEOUT_S", default_value_t = 30)]
    pub body_read_timeout_s: u64,
    /// Most MiB an uploaded log may expand to (gzip, zip); checked before any of it is held,
    /// past it 413.
    #[arg(long, env = "KROK_MAX_EXPANDED_MIB", default_value_t = 512)]
    pub max_expanded_mib: u64,
    /// Connections served at once (default: the open-file limit less 224); 32 more are let
    /// in for /healthz and /metrics only.
    #[arg(long, env = "KROK_MAX_CONNECTIONS")]
    pub max_connections: Option<usize>,
    /// Event streams open at once over all tenants; past it 503.
    #[arg(long, env = "KROK_MAX_EVENT_STREAMS", default_value_t = 512)]
    pub max_event_streams: usize,
    /// Runs (sessions × systems × strategies) one tenant may have queued or running; an
    /// evaluation past it is answered 429.
    #[arg(long, env = "KROK_MAX_QUEUED_RUNS", default_value_t = 20_000, value_parser = clap::value_parser!(i64).range(1..))]
    pub max_queued_runs: i64,
    /// When set, `/metrics` needs `Authorization: Bearer <this key>` (else 401).
    #[arg(long, env = "KROK_METRICS_KEY", hide_env_values = true)]
    pub metrics_key: Option<String>,
    /// MiB of batch JSON one live session may hold; a batch past it is refused (422).
    #[arg(long, env = "KROK_MAX_LIVE_SESSION_MIB", default_value_t = 256)]
    pub max_live_session_mib: i64,
    /// Steps one live session may hold (a day of walking is ~100,000); past it 422.
    #[arg(long, env = "KROK_MAX_SESSION_STEPS", default_value_t = 1_000_000)]
    pub max_session_steps: i64,
    /// Print the OpenAPI document and exit.
    #[arg(long)]
    pub print_openapi: bool,
}

pub fn run(a: &ServeArgs) -> Result<()> {
    if a.print_openapi {
        println!("{}", krok_server::openapi().to_pretty_json().context("rendering the OpenAPI document")?);
        return Ok(());
    }
    let mut config = krok_server::Config {
        addr: a.addr.clone(),
        // Read from the environment only, so the key never shows in `ps`.
        admin_key: std::env::var("KROK_ADMIN_KEY").ok().filter(|k| !k.is_empty()),
        upload_limit: a.upload_limit_mib << 20,
        spool_dir: None,
        demo: a.demo,
        tile_url: a.tile_url.clone().filter(|u| !u.is_empty()),
        auth_fail_burst: a.auth_fail_burst,
        auth_fail_per_s: a.auth_fail_per_s,
        max_event_streams_per_tenant: a.max_event_streams_per_tenant,
        header_read_timeout: std::time::Duration::from_secs(a.header_read_timeout_s.max(1)),
        body_read_timeout: std::time::Duration::from_secs(a.body_read_timeout_s.max(1)),
        max_expanded: a.max_expanded_mib << 20,
        max_connections: a.max_connections,
        max_event_streams: a.max_event_streams,
        max_live_session_bytes: a.max_live_session_mib.max(1) << 20,
        max_session_steps: a.max_session_steps,
        max_queued_runs_per_tenant: a.max_queued_runs,
        metrics_key: a.metrics_key.clone().filter(|k| !k.is_empty()),
        ..a.jobs.apply(krok_server::Config::default())
    };
    if a.no_jobs {
        config.evaluation_workers = 0;
    }
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting the async runtime")?;
    rt.block_on(krok_server::serve(config))?;
    Ok(())
}
