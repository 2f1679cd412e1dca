//! Prometheus counters in the text exposition format, hand-rolled: a few atomics.

use std::fmt::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::Relaxed};

#[derive(Default)]
pub struct Metrics {
    pub requests: [AtomicU64; 6],
    pub batches: AtomicU64,
    pub batches_duplicate: AtomicU64,
    pub uploads: AtomicU64,
    pub upload_bytes: AtomicU64,
    pub tracks_computed: AtomicU64,
    pub track_cache_hits: AtomicU64,
    /// Tracks served from the `tracks` table (no recomputation).
    pub tracks_from_table: AtomicU64,
    /// Tracks written to the `tracks` table.
    pub tracks_stored: AtomicU64,
    /// Live sessions' default tracks extended from their new batches only.
    pub live_tracks_extended: AtomicU64,
    /// Live sessions' default tracks computed whole from all their batches (no state at
    /// hand, or one it could not be extended from).
    pub live_tracks_recomputed: AtomicU64,
    /// Evaluation jobs this process ran to their end (done or failed).
    pub evaluations_finished: AtomicU64,
    /// Connections open now (the accept loop counts them).
    pub connections_open: Arc<AtomicUsize>,
}

/// A value sampled when `/metrics` is read.
pub struct Gauge {
    pub name: &'static str,
    pub help: &'static str,
    pub value: u64,
}

impl Metrics {
    pub fn request(&self, status: u16) {
        let class = (status / 100).clamp(1, 5) as usize;
        self.requests[class].fetch_add(1, Relaxed);
    }

    pub fn render(&self, gauges: &[Gauge]) -> String {
        let mut s = String::new();
        s.push_str("# HELP krok_http_requests_total HTTP requests by status class.\n# TYPE krok_http_requests_total counter\n");
        for class in 1..=5 {
            let _ = writeln!(s, "krok_http_requests_total{{class=\"{class}xx\"}} {}", self.requests[class].load(Relaxed));
        }
        let counters = [
            ("krok_batches_total", "Live batches stored.", &self.batches),
            ("krok_batches_duplicate_total", "Replayed live batches (no-ops).", &self.batches_duplicate),
            ("krok_uploads_total", "Logs uploaded and parsed.", &self.uploads),
            ("krok_upload_bytes_total", "Bytes of uploaded logs.", &self.upload_bytes),
            ("krok_tracks_computed_total", "Tracks computed by the engine.", &self.tracks_computed),
            ("krok_track_cache_hits_total", "Track requests served from the cache.", &self.track_cache_hits),
            ("krok_tracks_from_table_total", "Tracks served from the tracks table without recomputing.", &self.tracks_from_table),
            ("krok_tracks_stored_total", "Tracks computed and written to the tracks table.", &self.tracks_stored),
            ("krok_live_tracks_extended_total", "Live default tracks extended from their new batches only.", &self.live_tracks_extended),
            ("krok_live_tracks_recomputed_total", "Live default tracks computed whole from all their batches.", &self.live_tracks_recomputed),
            ("krok_evaluations_finished_total", "Evaluation jobs this process ran to their end (done or failed).", &self.evaluations_finished),
        ];
        for (name, help, c) in counters {
            let _ = writeln!(s, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}", c.load(Relaxed));
        }
        let open = Gauge { name: "krok_connections_open", help: "Connections open now.", value: self.connections_open.load(Relaxed) as u64 };
        for g in std::iter::once(&open).chain(gauges) {
            let _ = writeln!(s, "# HELP {} {}\n# TYPE {} gauge\n{} {}", g.name, g.help, g.name, g.name, g.value);
        }
        s
    }
}
