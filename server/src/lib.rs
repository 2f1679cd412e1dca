//! Krok's REST server: tenants and API keys, walkers, sessions, log upload, live batches,
//! push endpoints and tracks, over one SQLite database or a PostgreSQL database that several
//! replicas share.
//!
//! [`app`] builds the router (for tests and embedding); [`start`] binds and runs it;
//! [`serve`] runs until SIGINT/SIGTERM; [`start_worker`]/[`work`] run evaluation jobs only.

pub mod auth;
pub mod budget;
pub mod compute;
pub mod conn;
pub mod dashboard;
pub mod demo;
pub mod error;
pub mod extract;
pub mod ingest_pressure;
pub mod jobs;
pub mod live_tracks;
pub mod metrics;
pub mod model;
pub mod push;
pub mod ratelimit;
pub mod routes;
pub mod state;
pub mod store;
pub mod stored_tracks;
pub mod times;
pub mod track_cache;

pub use routes::{app, openapi};
pub use state::AppState;

use state::Cache;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use store::{Backend, Store, StoreError};

/// Name of the tenant the first admin key belongs to.
pub const ADMIN_TENANT: &str = "admin";

#[derive(Debug, Clone)]
pub struct Config {
    pub addr: String,
    /// `sqlite://path/to/krok.db` (the default) or `postgres://user@host/db` (several
    /// replicas may share it).
    pub database_url: String,
    /// Connections to PostgreSQL this process holds at most (SQLite: unused).
    pub db_max_connections: u32,
    /// The admin key to accept (stored hashed on first sight); generated when none exists.
    pub admin_key: Option<String>,
    pub upload_limit: u64,
    /// Where uploads are spooled while they arrive; the system temp dir by default.
    pub spool_dir: Option<PathBuf>,
    /// Seed a demo tenant and session at start (`krok serve --demo`).
    pub demo: bool,
    /// A slippy-map tile URL template (`https://…/{z}/{x}/{y}.png`) the dashboard draws under
    /// tracks that have a geodetic anchor; `None`: a metric grid only (works offline).
    pub tile_url: Option<String>,
    /// Longest span of one session's times, seconds: a batch that would stretch a live
    /// session further is refused, a log's records outside it are skipped (default a week).
    pub max_session_span_s: f64,
    /// Failed authentications (unknown or expired keys and push tokens) one client address
    /// may make in a row before it gets 429; 0 turns the limit off.
    pub auth_fail_burst: u32,
    /// Failed authentications a second an address earns back.
    pub auth_fail_per_s: f64,
    /// Event streams (`GET /v1/sessions/{id}/events`) one tenant may hold open at once.
    pub max_event_streams_per_tenant: usize,
    /// A connection that has not sent a whole request head within this long of starting it is
    /// closed, so a slow or stalled sender holds no connection for good.
    pub header_read_timeout: std::time::Duration,
    /// A request body that sends nothing for this long is cut off (a slow sender holds no
    /// connection or spool file for good).
    pub body_read_timeout: std::time::Duration,
    /// Most bytes an uploaded log may expand to (its `.gz`/`.zip` contents), checked before
    /// any of it is held.
    pub max_expanded: u64,
    /// Memory that log parsing may hold at once across all requests (uploads and stored
    /// logs read back); a request that does not fit waits `memory_wait`, then gets 503.
    pub memory_budget: u64,
    pub memory_wait: std::time::Duration,
    /// Bytes of parsed sessions and of tracks kept in the caches.
    pub session_cache_bytes: usize,
    pub track_cache_bytes: usize,
    /// Bytes of parsed floor plans and radio maps kept.
    pub aid_cache_bytes: usize,
    /// Connections served at once; `None`: from the open-file limit (see [`conn::Limits`]).
    /// Past it a few more are let in for `/healthz` and `/metrics` only.
    pub max_connections: Option<usize>,
    /// Event streams open at once over all tenants.
    pub max_event_streams: usize,
    /// Bytes of batch JSON and steps one live session may hold (rebuilding it takes memory
    /// in proportion); a batch past either is refused with 422.
    pub max_live_session_bytes: i64,
    pub max_session_steps: i64,
    /// Evaluation jobs this process runs at once; 0: none (another replica or `krok worker`
    /// runs them).
    pub evaluation_workers: usize,
    /// How long a claimed job stays this process's without a renewal; renewed every third of
    /// it while the job runs. A crashed replica's job is taken over once it runs out.
    pub evaluation_lease: std::time::Duration,
    /// How often at most the background refresh recomputes a growing live session's stored
    /// track (a request for the track always gets it up to date): each recomputation is the
    /// whole session, so this bounds the CPU that many phones streaming at once cost.
    pub live_track_refresh: std::time::Duration,
    /// Runs (sessions × systems × strategies) one tenant may have queued or running; a job
    /// past it is refused with 429.
    pub max_queued_runs_per_tenant: i64,
    /// When set, `/metrics` needs `Authorization: Bearer <this>`.
    pub metrics_key: Option<String>,
    /// `krok worker` only: where it serves `/metrics` and `/healthz` (nothing when unset).
    pub worker_metrics_addr: Option<String>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            addr: "127.0.0.1:8080".into(),
            database_url: "sqlite://krok.db".into(),
            db_max_connections: store::PG_MAX_CONNECTIONS,
            admin_key: None,
            upload_limit: 256 << 20,
            spool_dir: None,
            demo: false,
            tile_url: None,
            max_session_span_s: times::DEFAULT_MAX_SPAN_S,
            auth_fail_burst: 20,
            auth_fail_per_s: 1.0,
            max_event_streams_per_tenant: 32,
            header_read_timeout: std::time::Duration::from_secs(10),
            body_read_timeout: std::time::Duration::from_secs(30),
            max_expanded: 512 << 20,
            memory_budget: 1 << 30,
            memory_wait: std::time::Duration::from_secs(10),
            session_cache_bytes: 256 << 20,
            track_cache_bytes: 64 << 20,
            aid_cache_bytes: 128 << 20,
            max_connections: None,
            max_event_streams: 512,
            max_live_session_bytes: 256 << 20,
            max_session_steps: 1_000_000,
            evaluation_workers: 2,
            evaluation_lease: std::time::Duration::from_secs(30),
            worker_metrics_addr: None,
            live_track_refresh: std::time::Duration::from_secs(15),
            max_queued_runs_per_tenant: 20_000,
            metrics_key: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("storage: {0}")]
    Store(#[from] StoreError),
    #[error("cannot listen on {addr}: {source}")]
    Bind { addr: String, source: std::io::Error },
    #[error("server: {0}")]
    Io(#[from] std::io::Error),
    #[error("configuration: {0}")]
    Config(String),
}

/// The name prefix of one database's upload spool files (the system temp dir may be
/// shared by several servers: each removes only its own leftovers).
pub fn spool_prefix(database_url: &str) -> String {
    use sha2::Digest;
    format!("krok-spool-{}-", &hex::encode(sha2::Sha256::digest(database_url.as_bytes()))[..12])
}

/// A running server.
pub struct Running {
    pub addr: SocketAddr,
    /// The admin key made at this start, if one was (it is shown only now).
    pub generated_admin_key: Option<String>,
    pub store: Arc<dyn Store>,
    /// What the handlers share (the demo seed computes its session's track with it).
    pub state: AppState,
    shutdown: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Running {
    /// Stop accepting, finish in-flight requests, close the database.
    pub async fn stop(self) -> Result<(), ServerError> {
        let _ = self.shutdown.send(());
        let r = self.task.await.map_err(|e| ServerError::Io(std::io::Error::other(e)))?;
        self.store.close().await;
        Ok(r?)
    }
}

/// Make sure an admin key exists: the configured one, or a generated one (returned). A
/// configured key retires every other bootstrap key (the previous `KROK_ADMIN_KEY` or the
/// generated one); keys made through the API stay.
async fn bootstrap(store: &dyn Store, admin_key: Option<&str>) -> Result<Option<String>, StoreError> {
    let tenant = match store.tenant_by_name(ADMIN_TENANT).await? {
        Some(t) => t,
        None => store.create_tenant(ADMIN_TENANT).await?,
    };
    let new_key = |hash: &[u8], label: &'static str| {
        let hash = hash.to_vec();
        let tenant_id = tenant.id.clone();
        async move {
            store.create_key(model::NewKeyRec { tenant_id: &tenant_id, admin: true, label: Some(label), hash: &hash, expires_ms: None, bootstrap: true }).await
        }
    };
    if let Some(k) = admin_key {
        let h = auth::hash_key(k);
        if store.key_by_hash(&h).await?.is_none() {
            new_key(&h, "KROK_ADMIN_KEY").await?;
        }
        let retired = store.retire_bootstrap_keys(&h).await?;
        if retired > 0 {
            tracing::info!(retired, "KROK_ADMIN_KEY changed: the previous bootstrap admin key no longer works");
        }
        return Ok(None);
    }
    if store.count_admin_keys().await? > 0 {
        return Ok(None);
    }
    let k = auth::generate_key("krok");
    new_key(&auth::hash_key(&k), "generated at first start").await?;
    Ok(Some(k))
}

fn check(config: &Config) -> Result<(), ServerError> {
    if Backend::of(&config.database_url).is_none() {
        return Err(ServerError::Config("the database URL must start with sqlite:, postgres:// or postgresql://".into()));
    }
    if !(config.max_session_span_s.is_finite() && config.max_session_span_s > 0.0) {
        return Err(ServerError::Config("the maximum session span must be a positive number of seconds".into()));
    }
    if config.header_read_timeout.is_zero() || config.body_read_timeout.is_zero() {
        return Err(ServerError::Config("the header and body read timeouts must be above zero".into()));
    }
    if config.evaluation_lease < std::time::Duration::from_secs(1) {
        return Err(ServerError::Config("the evaluation lease must be at least a second".into()));
    }
    if config.max_queued_runs_per_tenant < 1 {
        return Err(ServerError::Config("the queued-runs limit must be at least 1".into()));
    }
    if config.metrics_key.as_deref().is_some_and(|k| k.trim().is_empty()) {
        return Err(ServerError::Config("the metrics key is empty".into()));
    }
    if let Some(u) = &config.tile_url {
        dashboard::check_tile_url(u).map_err(ServerError::Config)?;
    }
    Ok(())
}

/// What the handlers and job workers share, over `store`; the sender ends the open event
/// streams.
fn state(config: &Config, store: Arc<dyn Store>) -> (AppState, tokio::sync::watch::Sender<bool>) {
    let spool_dir = config.spool_dir.clone().unwrap_or_else(std::env::temp_dir);
    let spool_prefix = spool_prefix(&config.database_url);
    let (closing_tx, closing) = tokio::sync::watch::channel(false);
    let state = AppState {
        store,
        key_cache: Arc::new(Cache::new(10_000)),
        sessions: Arc::new(Cache::new(config.session_cache_bytes)),
        tracks: Arc::new(Cache::new(config.track_cache_bytes)),
        // The states replace, for the live default track, the parsed sessions cached.
        live_tracks: Arc::new(Cache::new(config.session_cache_bytes / 2)),
        aids: Arc::new(state::AidCache::new(config.aid_cache_bytes)),
        track_jobs: Arc::new(tokio::sync::Notify::new()),
        live_track_refresh: config.live_track_refresh,
        metrics: Arc::default(),
        spool_dir,
        spool_prefix: Arc::from(spool_prefix.as_str()),
        upload_limit: config.upload_limit,
        max_expanded: config.max_expanded,
        memory: Arc::new(budget::MemoryBudget::new(config.memory_budget, config.memory_wait)),
        max_span_s: config.max_session_span_s,
        batch_limits: store::BatchLimits {
            max_span_s: config.max_session_span_s,
            max_bytes: config.max_live_session_bytes,
            max_steps: config.max_session_steps,
        },
        event_streams: Arc::new(routes::events::StreamSlots::new(config.max_event_streams_per_tenant, config.max_event_streams)),
        auth_limiter: Arc::new(ratelimit::AuthLimiter::new(config.auth_fail_burst, config.auth_fail_per_s)),
        jobs: Arc::new(tokio::sync::Notify::new()),
        max_queued_runs: config.max_queued_runs_per_tenant,
        metrics_key: config.metrics_key.as_deref().map(|k| Arc::from(auth::hash_key(k))),
        tile_url: config.tile_url.as_deref().map(Arc::from),
        closing,
    };
    (state, closing_tx)
}

/// Open the database, migrate, bind and serve in the background.
pub async fn start(config: Config) -> Result<Running, ServerError> {
    check(&config)?;
    let store = store::open_with(&config.database_url, config.db_max_connections).await?;
    let generated_admin_key = bootstrap(store.as_ref(), config.admin_key.as_deref()).await?;
    let (state, closing_tx) = state(&config, store.clone());
    // A kill -9 mid-upload leaves its spool file; nothing else can still be using it (each
    // replica of a shared database needs its own spool directory).
    let stale = routes::logs::remove_stale_spool(&state.spool_dir, &state.spool_prefix);
    if stale > 0 {
        tracing::info!(files = stale, dir = %state.spool_dir.display(), "removed upload spool files left by a crash");
    }
    let workers = jobs::spawn_workers(state.clone(), config.evaluation_workers, config.evaluation_lease);
    // Stored tracks are kept fresh where jobs run (a `--no-jobs` replica leaves it to them).
    if config.evaluation_workers > 0 {
        stored_tracks::spawn_refresh(state.clone());
    }
    let listener = conn::Listener(tokio::net::TcpListener::bind(&config.addr).await.map_err(|source| ServerError::Bind { addr: config.addr.clone(), source })?);
    let addr = listener.0.local_addr()?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let router = app(state.clone());
    let limits = conn::Limits::new(config.header_read_timeout, config.body_read_timeout, config.max_connections, state.metrics.connections_open.clone());
    tracing::info!(max_connections = limits.max, "connection limit");
    let task = tokio::spawn(async move {
        let r = conn::serve(listener, router, limits, async move {
            let _ = rx.await;
            // End the open event streams, or graceful shutdown would wait for them.
            let _ = closing_tx.send(true);
        })
        .await;
        workers.stop().await;
        r
    });
    tracing::info!(%addr, "krok server listening");
    Ok(Running { addr, generated_admin_key, store, state, shutdown: tx, task })
}

/// A process running evaluation jobs only (`krok worker`).
pub struct RunningWorker {
    pub store: Arc<dyn Store>,
    pub state: AppState,
    /// Where `/metrics` and `/healthz` are served (`Config::worker_metrics_addr`).
    pub metrics_addr: Option<SocketAddr>,
    workers: jobs::Workers,
    /// Ends the stored-track refresh loop.
    closing: tokio::sync::watch::Sender<bool>,
}

impl RunningWorker {
    /// Stop claiming; a job running now is left to its lease (another replica takes it over
    /// once the lease runs out), then close the database.
    pub async fn stop(self) {
        let _ = self.closing.send(true);
        self.workers.stop().await;
        self.store.close().await;
    }
}

/// Open the database and run `config.evaluation_workers` job workers (at least one), no
/// HTTP listener.
pub async fn start_worker(config: Config) -> Result<RunningWorker, ServerError> {
    check(&config)?;
    let store = store::open_with(&config.database_url, config.db_max_connections).await?;
    let (state, closing) = state(&config, store.clone());
    let metrics_addr = match &config.worker_metrics_addr {
        Some(a) => Some(serve_worker_metrics(a, state.clone()).await?),
        None => None,
    };
    let workers = jobs::spawn_workers(state.clone(), config.evaluation_workers.max(1), config.evaluation_lease);
    stored_tracks::spawn_refresh(state.clone());
    tracing::info!(workers = config.evaluation_workers.max(1), "krok worker running evaluation jobs and keeping stored tracks fresh");
    Ok(RunningWorker { store, state, metrics_addr, workers, closing })
}

/// A worker's `/metrics` (its job and track counters; `Config::metrics_key` applies) and
/// `/healthz`, until it closes.
async fn serve_worker_metrics(addr: &str, state: AppState) -> Result<SocketAddr, ServerError> {
    let listener = tokio::net::TcpListener::bind(addr).await.map_err(|source| ServerError::Bind { addr: addr.to_string(), source })?;
    let bound = listener.local_addr()?;
    let mut closing = state.closing.clone();
    let router = axum::Router::new()
        .route("/healthz", axum::routing::get(routes::system::healthz))
        .route("/metrics", axum::routing::get(routes::system::metrics))
        .with_state(state);
    tokio::spawn(async move {
        let done = async move {
            let _ = closing.wait_for(|c| *c).await;
        };
        if let Err(e) = axum::serve(listener, router).with_graceful_shutdown(done).await {
            tracing::warn!("worker metrics endpoint: {e}");
        }
    });
    tracing::info!(addr = %bound, "krok worker serving /metrics and /healthz");
    Ok(bound)
}

/// Run jobs until SIGINT or SIGTERM.
pub async fn work(config: Config) -> Result<(), ServerError> {
    let running = start_worker(config).await?;
    println!("krok: worker running evaluation jobs");
    if let Some(a) = running.metrics_addr {
        println!("krok: worker metrics on http://{a}/metrics");
    }
    shutdown_signal().await;
    tracing::info!("shutting down");
    running.stop().await;
    Ok(())
}

/// Serve until SIGINT or SIGTERM, then shut down gracefully.
pub async fn serve(config: Config) -> Result<(), ServerError> {
    let demo = config.demo;
    let running = start(config).await?;
    if let Some(k) = &running.generated_admin_key {
        // Shown once: only its hash is stored.
        println!("krok: first start; admin key (shown only now): {k}");
    }
    println!("krok: listening on http://{}", running.addr);
    if demo {
        match demo::seed(&running.state).await {
            Ok(d) => print_demo(&running.addr, &d),
            Err(e) => tracing::warn!("demo data not created: {e}"),
        }
    }
    shutdown_signal().await;
    tracing::info!("shutting down");
    running.stop().await
}

fn print_demo(addr: &SocketAddr, d: &demo::Demo) {
    let u = format!("http://{addr}");
    println!("krok: demo tenant key (shown only now): {}", d.key);
    println!("krok: demo session {} ({}): a simulated walk of the thesis's FEL course", d.session_id, if d.created { "created" } else { "already there" });
    println!("  curl -H 'Authorization: Bearer {}' '{u}/v1/sessions/{}/report'", d.key, d.session_id);
    println!("  curl -H 'Authorization: Bearer {}' '{u}/v1/sessions/{}/track?format=geojson' > fel.geojson", d.key, d.session_id);
    println!("  API explorer: {u}/docs");
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}
