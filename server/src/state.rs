//! What every handler shares: the store, caches and counters.

use crate::metrics::Metrics;
use crate::model::KeyGrant;
use crate::store::Store;
use krok_engine::Session;
use krok_engine::pipeline::TrackOutput;
use std::collections::HashMap;
use std::hash::Hash;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

#[derive(Clone)]
pub struct AppState {
    pub store: Arc<dyn Store>,
    pub key_cache: Arc<Cache<Vec<u8>, KeyGrant>>,
    /// Parsed sessions by (session id, rev): a new rev is new data, so entries never go stale.
    pub sessions: Arc<Cache<(String, i64), Arc<Session>>>,
    /// Tracks by (session id, rev, system, options hash).
    pub tracks: Arc<Cache<(String, i64, String), Arc<TrackOutput>>>,
    pub metrics: Arc<Metrics>,
    /// Where uploads are spooled before parsing.
    pub spool_dir: PathBuf,
    /// Spool files' name prefix, one per database ([`crate::spool_prefix`]).
    pub spool_prefix: Arc<str>,
    pub upload_limit: u64,
    /// Longest span of one session's times, seconds (`Config::max_session_span_s`).
    pub max_span_s: f64,
    /// Open event streams per tenant.
    pub event_streams: Arc<crate::routes::events::StreamSlots>,
    /// Failed authentications per client address.
    pub auth_limiter: Arc<crate::ratelimit::AuthLimiter>,
    /// Map tiles for the dashboard (`krok serve --tile-url`).
    pub tile_url: Option<Arc<str>>,
    /// Becomes true when the server starts shutting down (long-lived responses end).
    pub closing: tokio::sync::watch::Receiver<bool>,
    /// Wakes the evaluation worker when a job is queued.
    pub jobs: Arc<tokio::sync::Notify>,
    /// Runs one tenant may have queued (`Config::max_queued_runs_per_tenant`).
    pub max_queued_runs: i64,
    /// SHA-256 of the key `/metrics` needs, if it needs one.
    pub metrics_key: Option<Arc<[u8]>>,
}

/// A small bounded map; when full it is emptied (entries are cheap to recompute).
pub struct Cache<K, V> {
    cap: usize,
    map: Mutex<HashMap<K, V>>,
}

impl<K: Eq + Hash, V: Clone> Cache<K, V> {
    pub fn new(cap: usize) -> Self {
        Cache { cap, map: Mutex::new(HashMap::new()) }
    }
    pub fn get(&self, k: &K) -> Option<V> {
        self.map.lock().ok()?.get(k).cloned()
    }
    pub fn put(&self, k: K, v: V) {
        if let Ok(mut m) = self.map.lock() {
            if m.len() >= self.cap {
                m.clear();
            }
            m.insert(k, v);
        }
    }
    pub fn clear(&self) {
        if let Ok(mut m) = self.map.lock() {
            m.clear();
        }
    }
}
