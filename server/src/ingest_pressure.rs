//! The stored-track refresh yields to live ingest. Each refresh recomputes a whole session
//! (a growing one is recomputed again and again), so while batches pour in it takes the CPU
//! and the single SQLite writer from them: under the batch-POST load of issue 13 it was about
//! a third of the server's CPU. While this process stores more than [`BUSY_PER_S`] batches a
//! second the refresh loop waits before a round, but never longer than [`MAX_DEFER`] in a
//! row: under sustained load a round (every session due) starts about once a minute instead
//! of every `--live-track-refresh-s` (and a request for a track always gets it up to date,
//! whatever the table holds).

use crate::state::AppState;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

/// Batches a second this process stores above which the refresh waits.
pub const BUSY_PER_S: u64 = 1_000;
/// Longest wait in a row.
pub const MAX_DEFER: Duration = Duration::from_secs(60);
/// The window the rate is measured over.
const WINDOW: Duration = Duration::from_millis(200);

/// Batches a second stored over `window`, from the counter before and after it.
fn rate(before: u64, after: u64, window: Duration) -> u64 {
    let secs = window.as_secs_f64().max(1e-3);
    (after.saturating_sub(before) as f64 / secs) as u64
}

/// Wait while live batches arrive faster than [`BUSY_PER_S`], at most [`MAX_DEFER`] (or until
/// the server is closing); returns how long it waited.
pub async fn defer_while_busy(state: &AppState) -> Duration {
    let start = Instant::now();
    loop {
        let before = state.metrics.batches.load(Relaxed);
        let t0 = Instant::now();
        tokio::time::sleep(WINDOW).await;
        let per_s = rate(before, state.metrics.batches.load(Relaxed), t0.elapsed());
        let waited = start.elapsed();
        if per_s <= BUSY_PER_S || waited >= MAX_DEFER || *state.closing.borrow() {
            if waited > WINDOW * 2 {
                tracing::debug!(waited_ms = waited.as_millis() as u64, per_s, "track refresh waited for live ingest");
            }
            return waited;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::rate;
    use std::time::Duration;

    #[test]
    fn rate_is_per_second_and_never_negative() {
        assert_eq!(rate(100, 300, Duration::from_millis(200)), 1000);
        assert_eq!(rate(300, 100, Duration::from_millis(200)), 0);
        assert_eq!(rate(0, 5, Duration::ZERO), 5000);
    }
}
