//! Storage behind a small trait: [`sqlite::SqliteStore`] (one machine, the default) or
//! [`postgres::PgStore`] (several replicas on one database); [`open`] picks by URL.

mod floor_plans;
mod group_commit;
pub mod postgres;
mod postgres_jobs;
mod postgres_listen;
mod postgres_tracks;
mod rows;
pub mod sqlite;
mod tracks;

use crate::model::*;
use async_trait::async_trait;
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("no {0} with that id")]
    NotFound(&'static str),
    #[error("{0}")]
    Conflict(String),
    #[error("database: {0}")]
    Db(sqlx::Error),
    /// The live-batch writer's own SQLite connection (not sqlx) failed, or the writer is gone.
    #[error("database: {0}")]
    Sqlite(String),
    /// Text the database cannot hold (PostgreSQL refuses U+0000 in text): bad input, not a
    /// server fault.
    #[error("{0}")]
    Unstorable(String),
    #[error("migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A batch would stretch its session over the longest span allowed; the session's
    /// current range (session clock, seconds) is given.
    #[error("the batch would make the session span more than {max_span_s} s")]
    SpanTooLong { lo: f64, hi: f64, max_span_s: f64 },
    /// A live session would hold more batch bytes or steps than [`BatchLimits`] allow.
    #[error("the batch would make the session hold {have} {what}, more than the {max} allowed; start a new session")]
    SessionFull { what: &'static str, have: i64, max: i64 },
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        // 22021 character_not_in_repertoire, 22P05 untranslatable_character: what PostgreSQL
        // answers for a NUL character in a text value.
        if let sqlx::Error::Database(d) = &e
            && matches!(d.code().as_deref(), Some("22021" | "22P05"))
        {
            return StoreError::Unstorable("text with a NUL character (U+0000) cannot be stored".into());
        }
        StoreError::Db(e)
    }
}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        StoreError::Sqlite(e.to_string())
    }
}

/// Which backend a database URL names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    /// `sqlite:…` or `postgres://…`/`postgresql://…`; anything else is not a database URL.
    pub fn of(url: &str) -> Option<Backend> {
        let scheme = url.split_once(':')?.0.to_ascii_lowercase();
        match scheme.as_str() {
            "sqlite" => Some(Backend::Sqlite),
            "postgres" | "postgresql" => Some(Backend::Postgres),
            _ => None,
        }
    }
}

/// Connections a PostgreSQL store keeps at most, by default: about one per request a busy
/// replica serves at once (fewer make concurrent batch POSTs queue for a connection).
pub const PG_MAX_CONNECTIONS: u32 = 32;

/// Open (and migrate) the database at `url` with the backend its scheme names.
pub async fn open(url: &str) -> Result<Arc<dyn Store>> {
    open_with(url, PG_MAX_CONNECTIONS).await
}

/// As [`open`], a PostgreSQL store holding at most `pg_max_connections` connections (SQLite
/// has its own one writer and four readers).
pub async fn open_with(url: &str, pg_max_connections: u32) -> Result<Arc<dyn Store>> {
    match Backend::of(url) {
        Some(Backend::Sqlite) => Ok(Arc::new(sqlite::SqliteStore::open(url).await?)),
        Some(Backend::Postgres) => Ok(Arc::new(postgres::PgStore::open(url, pg_max_connections.max(2)).await?)),
        None => Err(StoreError::Db(sqlx::Error::Configuration(
            format!("unsupported database URL scheme `{}`: use sqlite://path or postgres://user@host/db", url.split_once(':').map_or("", |(s, _)| s)).into(),
        ))),
    }
}

/// A running job as its worker holds it: `claim_seq` is this claim's own number, so a
/// worker whose lease ran out (and whose job another replica took over) can no longer write.
#[derive(Debug, Clone)]
pub struct ClaimedJob {
    pub job: EvaluationRec,
    pub claim_seq: i64,
}

/// What one live session may grow to.
#[derive(Debug, Clone, Copy)]
pub struct BatchLimits {
    pub max_span_s: f64,
    /// Bytes of batch JSON.
    pub max_bytes: i64,
    pub max_steps: i64,
}

pub type Result<T> = std::result::Result<T, StoreError>;

/// A session's data changed (its rev) or it was deleted, as the store tells it after commit.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionChange {
    Session(Arc<str>),
    /// Changes may have been missed (the PostgreSQL listener reconnected): every watcher
    /// looks again.
    Any,
}

/// How many changes a slow watcher may fall behind before it is told [`SessionChange::Any`]
/// (by `Lagged`).
pub const SESSION_CHANGES_BUFFER: usize = 1024;

#[async_trait]
pub trait Store: Send + Sync + 'static {
    async fn create_tenant(&self, name: &str) -> Result<Tenant>;
    async fn tenant_by_name(&self, name: &str) -> Result<Option<Tenant>>;
    async fn tenant_exists(&self, id: &str) -> Result<bool>;
    async fn create_key(&self, k: NewKeyRec<'_>) -> Result<(String, i64)>;
    async fn key_by_hash(&self, hash: &[u8]) -> Result<Option<(KeyGrant, Vec<u8>)>>;
    async fn count_admin_keys(&self) -> Result<i64>;
    /// Keys of one tenant, or of all (`None`), oldest first.
    async fn list_keys(&self, tenant_id: Option<&str>) -> Result<Vec<KeyInfo>>;
    /// Revoke (delete) a key; `tenant_id` limits it to that tenant's non-admin keys.
    async fn delete_key(&self, tenant_id: Option<&str>, id: &str) -> Result<()>;
    /// Delete the bootstrap keys other than the one with hash `keep`; how many went.
    async fn retire_bootstrap_keys(&self, keep: &[u8]) -> Result<u64>;

    async fn create_walker(&self, tenant_id: &str, p: &WalkerProfile) -> Result<Walker>;
    async fn get_walker(&self, tenant_id: &str, id: &str) -> Result<Walker>;
    async fn list_walkers(&self, tenant_id: &str) -> Result<Vec<Walker>>;
    /// A new step-length profile (a, b or height changed) drops the sessions' calibrations:
    /// they were measured against the old one.
    async fn update_walker(&self, tenant_id: &str, id: &str, p: &WalkerProfile) -> Result<Walker>;
    /// The walker's calibration from every session but `session_id`: a session's own track
    /// must not use what its own later checkpoints said.
    async fn walker_calibration_without(&self, tenant_id: &str, walker_id: &str, session_id: &str) -> Result<WalkerCalibration>;
    /// Record (or replace) what one session said of its walker's step length.
    async fn put_walker_calibration(&self, tenant_id: &str, walker_id: &str, session_id: &str, source: &str, scale: f64, true_distance_m: f64) -> Result<()>;
    /// Sessions of a deleted walker keep their data and fall back to the default profile.
    async fn delete_walker(&self, tenant_id: &str, id: &str) -> Result<()>;

    async fn create_session(&self, tenant_id: &str, s: &NewSession) -> Result<SessionRec>;
    async fn get_session(&self, tenant_id: &str, id: &str) -> Result<SessionRec>;
    /// A page of sessions and the cursor of the next page.
    async fn list_sessions(&self, tenant_id: &str, f: &SessionFilter) -> Result<(Vec<SessionRec>, Option<i64>)>;
    async fn delete_session(&self, tenant_id: &str, id: &str) -> Result<()>;
    /// Store a session's listing summary, if the session is still at `summary.rev`
    /// (`Ok(false)`: it changed since, the summary is stale and not kept).
    async fn put_session_summary(&self, session_id: &str, summary: &SessionSummary) -> Result<bool>;

    /// Store a session's log and parse report; a session has one log and no batches.
    async fn put_log(&self, tenant_id: &str, session_id: &str, log: StoredLog, report_json: &str) -> Result<()>;
    async fn get_log(&self, session_id: &str) -> Result<Option<StoredLog>>;
    /// Store a live batch whose records span `range` (session clock); a replayed seq changes
    /// nothing. A batch that would make the session span more than `max_span_s` is
    /// [`StoreError::SpanTooLong`]; past the byte or step cap [`StoreError::SessionFull`].
    async fn put_batch(&self, tenant_id: &str, session_id: &str, b: NewBatch<'_>, limits: BatchLimits) -> Result<BatchOutcome>;
    /// Remove one batch of a live session (a session left without batches has no data again).
    async fn delete_batch(&self, tenant_id: &str, session_id: &str, seq: i64) -> Result<()>;
    async fn batches(&self, session_id: &str) -> Result<Vec<String>>;
    /// The session's rev and the bodies of its batches after `seq` (in seq order), read in
    /// one statement so they agree: a live track extended from a state at an older rev
    /// checks that only these batches came since ([`crate::live_tracks`]).
    async fn batches_after(&self, session_id: &str, seq: i64) -> Result<(i64, Vec<String>)>;

    async fn create_push_token(&self, tenant_id: &str, device: &str, walker_id: Option<&str>, hash: &[u8]) -> Result<PushToken>;
    async fn revoke_push_token(&self, tenant_id: &str, id: &str) -> Result<()>;
    async fn push_token_by_hash(&self, hash: &[u8]) -> Result<Option<PushGrant>>;
    /// The session a pushing app's own session id maps to, made on first use.
    async fn push_session(&self, grant: &PushGrant, external_id: &str) -> Result<SessionRec>;

    /// Set a session's site and floor where they are still unset.
    async fn fill_place(&self, tenant_id: &str, session_id: &str, site: Option<&str>, floor: Option<&str>) -> Result<()>;
    /// Store (or replace) the plan of one floor of a site.
    async fn put_floor_plan(&self, tenant_id: &str, plan: &FloorPlan) -> Result<()>;
    async fn get_floor_plan(&self, tenant_id: &str, site: &str, floor: &str) -> Result<FloorPlan>;
    /// The floors of a site that have a plan, by name.
    async fn list_floors(&self, tenant_id: &str, site: &str) -> Result<Vec<FloorInfo>>;

    async fn create_evaluation(&self, tenant_id: &str, request_json: &str, total: i64) -> Result<EvaluationRec>;
    async fn get_evaluation(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec>;
    async fn list_evaluations(&self, tenant_id: &str) -> Result<Vec<EvaluationRec>>;
    /// The next queued job, now running for `worker` until `lease` from now: the oldest job
    /// of the tenant with the fewest running jobs, least recently served first, so one
    /// tenant's big queue does not hold another's small job (a tenant gets a second worker
    /// only when no other tenant waits). A running job whose lease ran out (its replica died)
    /// is queued again first, so it is claimable like any other.
    async fn claim_evaluation(&self, worker: &str, lease: Duration) -> Result<Option<ClaimedJob>>;
    /// Extend a claim's lease to `lease` from now; `Ok(false)`: the claim is no longer the
    /// job's (cancelled, finished, or taken over after the lease ran out).
    async fn renew_evaluation_lease(&self, id: &str, claim_seq: i64, lease: Duration) -> Result<bool>;
    /// Record a running job's progress; `Ok(false)`: the claim is no longer the job's.
    async fn evaluation_progress(&self, id: &str, claim_seq: i64, done: i64) -> Result<bool>;
    /// `Ok(result)` → done, `Err(reason)` → failed; a job no longer held by this claim
    /// (cancelled, taken over) stays as it is (`Ok(false)`).
    async fn finish_evaluation(&self, id: &str, claim_seq: i64, outcome: std::result::Result<&str, &str>) -> Result<bool>;
    /// Mark a queued or running job cancelled; a finished one is [`StoreError::Conflict`].
    async fn cancel_evaluation(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec>;
    /// Runs (whole totals) of the tenant's queued and running jobs.
    async fn queued_runs(&self, tenant_id: &str) -> Result<i64>;
    /// Put a running job of this claim back in the queue (its worker is shutting down).
    async fn release_evaluation(&self, id: &str, claim_seq: i64) -> Result<bool>;
    /// Running jobs whose lease ran out (their replica crashed or hung) go back to the queue;
    /// jobs other replicas hold stay.
    async fn requeue_expired_evaluations(&self) -> Result<u64>;

    /// A site's radio map (engine `RadioMap` JSON), replacing any earlier one.
    async fn put_radio_map(&self, tenant_id: &str, site: &str, json: &str, fingerprints: i64) -> Result<()>;
    async fn get_radio_map(&self, tenant_id: &str, site: &str) -> Result<Option<String>>;
    /// The versions (`updated_ms`, growing on every put) of a floor plan and a radio map:
    /// what parsed aids are cached by, read without the aid itself.
    async fn floor_plan_version(&self, tenant_id: &str, site: &str, floor: &str) -> Result<Option<i64>>;
    async fn radio_map_version(&self, tenant_id: &str, site: &str) -> Result<Option<i64>>;

    /// The stored track of `system` (`None`: the session's default) and `strategy`.
    async fn get_track(&self, session_id: &str, system: Option<&str>, strategy: &str) -> Result<Option<TrackRow>>;
    /// Store (or replace) a track, only if the session is still at `t.rev` (`Ok(false)`: it
    /// changed, nothing stored); a default row replaces the strategy's other default row.
    async fn put_track(&self, t: &TrackRow) -> Result<bool>;
    /// Sessions with data whose default `pdr` track is missing or stale (other engine
    /// version, marked stale, or an older rev computed at or before `grown_before_ms`: a live
    /// session's row is refreshed at most that often while it grows): (tenant id, session
    /// id), at most `limit`.
    async fn tracks_to_refresh(&self, engine_version: &str, grown_before_ms: i64, limit: i64) -> Result<Vec<(String, String)>>;
    /// Mark stale the stored tracks of the tenant's sessions at `site` and/or of `walker_id`
    /// (`None`: any).
    async fn mark_tracks_stale(&self, tenant_id: &str, site: Option<&str>, walker_id: Option<&str>) -> Result<u64>;
    /// A page of the tenant's stored default `pdr` tracks matching `f`, and the next cursor.
    async fn find_tracks(&self, tenant_id: &str, f: &TrackFilter) -> Result<(Vec<TrackHit>, Option<i64>)>;

    /// Session changes as they commit: this process's on SQLite (one process has the
    /// database), every process's on PostgreSQL (`LISTEN krok_session`, fed by a trigger).
    fn session_changes(&self) -> tokio::sync::broadcast::Receiver<SessionChange>;

    /// Close the connections (waits for the ones in use).
    async fn close(&self);
}
