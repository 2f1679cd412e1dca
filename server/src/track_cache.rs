//! The one memory cache of tracks: the engine's PDR tracks and the served tracks (corrected,
//! with their reports) share `--track-cache-mib`, so the flag bounds all of it.

use crate::state::Cache;
use crate::stored_tracks::{Served, ServedKey};
use krok_engine::pipeline::TrackOutput;
use std::sync::Arc;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum TrackKey {
    /// The engine's track: (session id, rev, system, options hash).
    Pdr(String, i64, String, String),
    /// A served track and its report.
    Served(ServedKey),
}

#[derive(Clone)]
pub enum TrackEntry {
    Pdr(Arc<TrackOutput>),
    Served(Arc<Served>),
}

pub type TrackCache = Cache<TrackKey, TrackEntry>;

impl Cache<TrackKey, TrackEntry> {
    pub fn pdr(&self, k: &TrackKey) -> Option<Arc<TrackOutput>> {
        match self.get(k)? {
            TrackEntry::Pdr(t) => Some(t),
            TrackEntry::Served(_) => None,
        }
    }

    pub fn served(&self, k: &TrackKey) -> Option<Arc<Served>> {
        match self.get(k)? {
            TrackEntry::Served(s) => Some(s),
            TrackEntry::Pdr(_) => None,
        }
    }
}
