//! `krok worker`: jobs only (evaluations, stored tracks), no API listener (at most
//! `/metrics` and `/healthz`), on the database the servers use;
//! and the options it shares with `krok serve`.

use anyhow::{Context, Result};
use clap::Args;

/// What both `krok serve` and `krok worker` are told: the database and how jobs and the
/// logs they read are run.
#[derive(Args, Debug)]
pub struct JobArgs {
    /// Database URL: sqlite://path (created if missing; one server) or
    /// postgres://user[:password]@host[:port]/db (the database must exist; several servers
    /// and workers may share it).
    #[arg(long, visible_alias = "database-url", env = "KROK_DATABASE_URL", default_value = "sqlite://krok.db")]
    pub db: String,
    /// Connections to PostgreSQL this process holds at most (about the requests it serves at
    /// once; mind the server's max_connections over all replicas). SQLite: unused.
    #[arg(long, env = "KROK_DB_MAX_CONNECTIONS", default_value_t = krok_server::store::PG_MAX_CONNECTIONS, value_parser = clap::value_parser!(u32).range(2..=1000))]
    pub db_max_connections: u32,
    /// Longest span of one session, hours: a live batch that would stretch a session further
    /// is refused (422), an uploaded log's records outside it are skipped and counted.
    #[arg(long, env = "KROK_MAX_SESSION_SPAN_HOURS", default_value_t = 168.0)]
    pub max_session_span_hours: f64,
    /// MiB that parsing logs (uploads, stored logs read back) may hold at once over all
    /// requests; a request that does not fit waits --memory-wait-s, then gets 503.
    #[arg(long, env = "KROK_MEMORY_BUDGET_MIB", default_value_t = 1024)]
    pub memory_budget_mib: u64,
    #[arg(long, env = "KROK_MEMORY_WAIT_S", default_value_t = 10)]
    pub memory_wait_s: u64,
    /// MiB of parsed sessions kept in memory.
    #[arg(long, env = "KROK_SESSION_CACHE_MIB", default_value_t = 256)]
    pub session_cache_mib: usize,
    /// MiB of computed tracks kept in memory.
    #[arg(long, env = "KROK_TRACK_CACHE_MIB", default_value_t = 64)]
    pub track_cache_mib: usize,
    /// MiB of parsed floor plans and radio maps kept in memory.
    #[arg(long, env = "KROK_AID_CACHE_MIB", default_value_t = 128)]
    pub aid_cache_mib: usize,
    /// Evaluation jobs this process runs at once (0 for `krok serve`: none, leave them to
    /// `krok worker`s or other replicas); tenants take turns, and a tenant gets a second
    /// worker only when no other tenant is waiting.
    #[arg(long, env = "KROK_EVALUATION_WORKERS", default_value_t = 2, value_parser = clap::value_parser!(u32).range(0..=64))]
    pub evaluation_workers: u32,
    /// Seconds a claimed job stays this process's without a renewal (renewed every third of
    /// it); a crashed process's job is taken over by another once it runs out.
    #[arg(long, env = "KROK_EVALUATION_LEASE_S", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    pub evaluation_lease_s: u64,
    /// Seconds between background recomputations of a growing live session's stored track
    /// (at most; a request for the track always gets it up to date).
    #[arg(long, env = "KROK_LIVE_TRACK_REFRESH_S", default_value_t = 15)]
    pub live_track_refresh_s: u64,
}

impl JobArgs {
    pub fn apply(&self, c: krok_server::Config) -> krok_server::Config {
        krok_server::Config {
            database_url: self.db.clone(),
            db_max_connections: self.db_max_connections,
            max_session_span_s: self.max_session_span_hours * 3600.0,
            memory_budget: self.memory_budget_mib.max(1) << 20,
            memory_wait: std::time::Duration::from_secs(self.memory_wait_s),
            session_cache_bytes: self.session_cache_mib << 20,
            track_cache_bytes: self.track_cache_mib << 20,
            aid_cache_bytes: self.aid_cache_mib << 20,
            evaluation_workers: self.evaluation_workers as usize,
            evaluation_lease: std::time::Duration::from_secs(self.evaluation_lease_s),
            live_track_refresh: std::time::Duration::from_secs(self.live_track_refresh_s),
            ..c
        }
    }
}

#[derive(Args, Debug)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub jobs: JobArgs,
    /// Serve `/metrics` (the job and track counters) and `/healthz` at this address, e.g.
    /// 127.0.0.1:9100, so a deployment can watch its workers; nothing when unset.
    #[arg(long, env = "KROK_WORKER_METRICS_ADDR")]
    pub metrics_addr: Option<String>,
    /// When set, that `/metrics` needs `Authorization: Bearer <this key>` (else 401).
    #[arg(long, env = "KROK_METRICS_KEY", hide_env_values = true)]
    pub metrics_key: Option<String>,
}

pub fn run(a: &WorkerArgs) -> Result<()> {
    if a.jobs.evaluation_workers == 0 {
        anyhow::bail!("a worker needs --evaluation-workers of at least 1");
    }
    let config = krok_server::Config {
        worker_metrics_addr: a.metrics_addr.clone(),
        metrics_key: a.metrics_key.clone().filter(|k| !k.is_empty()),
        ..a.jobs.apply(krok_server::Config::default())
    };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting the async runtime")?;
    rt.block_on(krok_server::work(config))?;
    Ok(())
}
