//! What every handler shares: the store, caches and counters.

use crate::metrics::Metrics;
use crate::model::KeyGrant;
use crate::store::Store;
use krok_engine::Session;
use std::collections::{HashMap, VecDeque};
use std::hash::Hash;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// How long a key read from the database is trusted without reading it again.
pub const KEY_CACHE_TTL: std::time::Duration = std::time::Duration::from_secs(5);

#[derive(Clone)]
pub struct AppState {
    pub store: Arc<dyn Store>,
    /// Grants by key hash, with when they were read: used for [`KEY_CACHE_TTL`] only, so a
    /// key revoked through another replica stops working here within it.
    pub key_cache: Arc<Cache<Vec<u8>, (KeyGrant, std::time::Instant)>>,
    /// Parsed sessions by (session id, rev): a new rev is new data, so entries never go stale.
    /// Bounded by bytes (`Config::session_cache_mib`).
    pub sessions: Arc<Cache<(String, i64), Arc<Session>>>,
    /// Engine tracks and served tracks (corrected, with reports; behind them the `tracks`
    /// table) by session, rev, system, strategy and options hash, bounded by bytes together
    /// (`Config::track_cache_bytes`).
    pub tracks: Arc<crate::track_cache::TrackCache>,
    /// What live sessions' default tracks are extended from, by session id (each entry says
    /// which rev and options it is at; [`crate::live_tracks`]). Bounded by bytes.
    pub live_tracks: Arc<Cache<String, Arc<crate::live_tracks::LiveEntry>>>,
    /// Parsed floor plans and radio maps by version.
    pub aids: Arc<AidCache>,
    /// Wakes the loop that refreshes stored tracks when a session's data changed.
    pub track_jobs: Arc<tokio::sync::Notify>,
    /// How often at most a growing live session's stored track is recomputed in the
    /// background (`Config::live_track_refresh`).
    pub live_track_refresh: std::time::Duration,
    pub metrics: Arc<Metrics>,
    /// Where uploads are spooled before parsing.
    pub spool_dir: PathBuf,
    /// Spool files' name prefix, one per database ([`crate::spool_prefix`]).
    pub spool_prefix: Arc<str>,
    pub upload_limit: u64,
    /// Most bytes an upload may expand to (`Config::max_expanded`).
    pub max_expanded: u64,
    /// Memory that parsing logs may hold at once, across all requests.
    pub memory: Arc<crate::budget::MemoryBudget>,
    /// Longest span of one session's times, seconds (`Config::max_session_span_s`).
    pub max_span_s: f64,
    /// What one live session may grow to (span, batch bytes, steps).
    pub batch_limits: crate::store::BatchLimits,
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

/// Parsed aids by (tenant, site[, floor], version): a put makes a new version, so entries
/// never go stale, and a replica sees another's put by the version it reads. Bounded by bytes.
pub struct AidCache {
    /// `None`: the plan has no walls to match against (cached too).
    pub plans: Cache<(String, String, String, i64), Option<Arc<krok_engine::correct::FloorPlan>>>,
    pub radio_maps: Cache<(String, String, i64), Arc<krok_engine::correct::RadioMap>>,
}

impl AidCache {
    /// `bytes` shared evenly by plans and maps.
    pub fn new(bytes: usize) -> Self {
        AidCache { plans: Cache::new(bytes / 2), radio_maps: Cache::new(bytes / 2) }
    }
}

/// A bounded map: each entry has a weight (1, or its size in bytes) and the total stays
/// under the cap, the oldest entries going first (entries are cheap to recompute). An entry
/// heavier than the whole cap is not kept.
pub struct Cache<K, V> {
    cap: usize,
    inner: Mutex<CacheInner<K, V>>,
}

struct CacheInner<K, V> {
    map: HashMap<K, (V, usize)>,
    /// Keys oldest first (a key put again is moved to the back).
    order: VecDeque<K>,
    weight: usize,
}

impl<K: Eq + Hash + Clone, V: Clone> Cache<K, V> {
    pub fn new(cap: usize) -> Self {
        Cache { cap, inner: Mutex::new(CacheInner { map: HashMap::new(), order: VecDeque::new(), weight: 0 }) }
    }
    pub fn get(&self, k: &K) -> Option<V> {
        self.inner.lock().ok()?.map.get(k).map(|(v, _)| v.clone())
    }
    /// Put with weight 1 (a cache bounded by entry count).
    pub fn put(&self, k: K, v: V) {
        self.put_weighted(k, v, 1);
    }
    pub fn put_weighted(&self, k: K, v: V, weight: usize) {
        let Ok(mut c) = self.inner.lock() else { return };
        if let Some((_, w)) = c.map.remove(&k) {
            c.weight -= w;
            c.order.retain(|o| o != &k);
        }
        if weight > self.cap {
            return;
        }
        while c.weight + weight > self.cap {
            let Some(old) = c.order.pop_front() else { break };
            if let Some((_, w)) = c.map.remove(&old) {
                c.weight -= w;
            }
        }
        c.weight += weight;
        c.order.push_back(k.clone());
        c.map.insert(k, (v, weight));
    }
    /// Total weight held (bytes, for the byte-bounded caches).
    pub fn weight(&self) -> usize {
        self.inner.lock().map_or(0, |c| c.weight)
    }
    pub fn clear(&self) {
        if let Ok(mut c) = self.inner.lock() {
            c.map.clear();
            c.order.clear();
            c.weight = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Cache;

    #[test]
    fn the_oldest_entries_go_when_the_weight_is_over_the_cap() {
        let c = Cache::new(100);
        c.put_weighted(1, "a", 40);
        c.put_weighted(2, "b", 40);
        c.put_weighted(3, "c", 40);
        assert_eq!((c.get(&1), c.get(&2), c.get(&3), c.weight()), (None, Some("b"), Some("c"), 80));
        // Put again: moved to the back, its weight replaced.
        c.put_weighted(2, "b2", 10);
        c.put_weighted(4, "d", 60);
        assert_eq!((c.get(&2), c.get(&3), c.get(&4), c.weight()), (Some("b2"), None, Some("d"), 70));
        // Heavier than the cap: not kept, nothing evicted for it.
        c.put_weighted(5, "e", 101);
        assert_eq!((c.get(&5), c.weight()), (None, 70));
        c.clear();
        assert_eq!((c.get(&4), c.weight()), (None, 0));
    }
}
