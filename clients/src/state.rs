//! The replay's resume file: which server and session, and the last batch the server acked.
//!
//! Written after every ack by writing a temporary file beside it and renaming it over the
//! old one, so a crash leaves either the old state or the new, never half a file.

use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayState {
    pub server: String,
    pub session_id: String,
    /// Every batch with `seq <= last_acked_seq` has been acknowledged (batches go out in
    /// order, one at a time, so acks form a prefix). 0: none yet.
    pub last_acked_seq: u64,
    /// The plan these seqs number: resuming with another window size or another log would
    /// make the same seq mean different data, so both are checked on resume.
    pub batch_seconds: f64,
    pub batches_total: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("reading replay state {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("replay state {path} is not valid ({reason}); delete it to start over")]
    Corrupt { path: PathBuf, reason: String },
    #[error("writing replay state {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The state at `path`, or `None` if there is no file yet.
pub fn load(path: &Path) -> Result<Option<ReplayState>, StateError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(StateError::Read { path: path.into(), source: e }),
    };
    serde_json::from_slice(&bytes).map(Some).map_err(|e| StateError::Corrupt { path: path.into(), reason: e.to_string() })
}

/// Write `state` to `path` atomically.
pub fn save(path: &Path, state: &ReplayState) -> Result<(), StateError> {
    let werr = |e: std::io::Error| StateError::Write { path: path.into(), source: e };
    let mut tmp_name = path.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "replay-state".into());
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let json = serde_json::to_vec_pretty(state).map_err(|e| werr(std::io::Error::other(e)))?;
    {
        let mut f = std::fs::File::create(&tmp).map_err(werr)?;
        f.write_all(&json).map_err(werr)?;
        f.write_all(b"\n").map_err(werr)?;
        // Flush to disk before the rename, or a power cut could leave an empty file in place.
        f.sync_all().map_err(werr)?;
    }
    std::fs::rename(&tmp, path).map_err(werr)
}

/// The default state file: `<log>.replay.json` beside the log (a folder's goes beside it too).
pub fn default_path(log: &Path) -> PathBuf {
    let trimmed = log.components().as_path();
    let mut name = trimmed.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "log".into());
    name.push(".replay.json");
    trimmed.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> krok_testdata::Scratch {
        krok_testdata::scratch(&format!("client-state-{tag}"))
    }

    #[test]
    fn save_then_load_round_trips_and_leaves_no_tmp() {
        let d = tmpdir("rt");
        let p = d.join("walk.txt.replay.json");
        assert_eq!(load(&p).unwrap(), None);
        let s = ReplayState { server: "http://x".into(), session_id: "s1".into(), last_acked_seq: 3, batch_seconds: 1.0, batches_total: 9 };
        save(&p, &s).unwrap();
        save(&p, &ReplayState { last_acked_seq: 4, ..s.clone() }).unwrap();
        assert_eq!(load(&p).unwrap().unwrap().last_acked_seq, 4);
        let names: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn corrupt_state_is_an_error_not_a_fresh_start() {
        let d = tmpdir("bad");
        let p = d.join("s.json");
        std::fs::write(&p, b"{not json").unwrap();
        assert!(matches!(load(&p), Err(StateError::Corrupt { .. })));
    }

    #[test]
    fn default_path_sits_beside_the_log() {
        assert_eq!(default_path(Path::new("/d/walk.txt.gz")), PathBuf::from("/d/walk.txt.gz.replay.json"));
        assert_eq!(default_path(Path::new("/d/folder/")), PathBuf::from("/d/folder.replay.json"));
    }
}
