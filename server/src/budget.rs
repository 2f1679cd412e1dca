//! The global memory budget: bytes that log parsing (uploads, and stored logs read back)
//! may hold at once across every request. A request asks for its estimate before it
//! expands anything; when the budget is spent it waits a while, then gets 503 with
//! `Retry-After` instead of an allocation the machine cannot make.

use crate::error::ApiError;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// Permits are KiB, so a budget of many GiB fits the semaphore's count.
const UNIT: u64 = 1024;

pub struct MemoryBudget {
    sem: Arc<Semaphore>,
    units: u32,
    /// How long a request waits for memory before it is told to come back.
    wait: Duration,
}

/// Memory held for one request; released when dropped.
#[derive(Debug)]
pub struct Held {
    _permit: OwnedSemaphorePermit,
    pub bytes: u64,
}

impl MemoryBudget {
    pub fn new(bytes: u64, wait: Duration) -> Self {
        let units = (bytes / UNIT).clamp(1, u64::from(u32::MAX)) as u32;
        MemoryBudget { sem: Arc::new(Semaphore::new(units as usize)), units, wait }
    }

    /// Hold `bytes` (at most the whole budget: one request larger than it runs alone).
    pub async fn hold(&self, bytes: u64, what: &str) -> Result<Held, ApiError> {
        let units = bytes.div_ceil(UNIT).clamp(1, u64::from(self.units)) as u32;
        match tokio::time::timeout(self.wait, self.sem.clone().acquire_many_owned(units)).await {
            Ok(Ok(p)) => Ok(Held { _permit: p, bytes }),
            Ok(Err(_)) => Err(ApiError::Internal("memory budget closed".into())),
            Err(_) => {
                tracing::warn!(bytes, what, "memory budget spent; request refused for now");
                Err(ApiError::Unavailable {
                    detail: format!(
                        "the server's memory budget for parsing logs ({} MiB) is in use; retry {what} shortly",
                        (u64::from(self.units) * UNIT) >> 20
                    ),
                    retry_after_s: 5,
                })
            }
        }
    }

    /// Bytes held right now (for /metrics).
    pub fn in_use(&self) -> u64 {
        (u64::from(self.units) - self.sem.available_permits() as u64) * UNIT
    }
}

/// What parsing a log holds at its peak: the bytes received (or stored), their expansion,
/// and the parsed records and their working copies, which measure about the size of the
/// text they came from.
pub fn parse_estimate(raw: u64, expanded: u64) -> u64 {
    raw + expanded.saturating_mul(2)
}

/// What rebuilding a live session from `bytes` of batch JSON holds at its peak: the
/// stored bodies, the decoded batches and the session made of them (measured with
/// `server/probes/hostile.py caches`: 200 MB of compass-reading batches peaked at 1.07 GiB
/// over the idle server, 5.4x).
pub fn live_estimate(bytes: u64) -> u64 {
    bytes.saturating_mul(11) / 2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_spent_budget_answers_503_after_the_wait_and_frees_on_drop() {
        let b = MemoryBudget::new(10 << 20, Duration::from_millis(50));
        let a = b.hold(8 << 20, "the upload").await.unwrap();
        assert_eq!(b.in_use(), 8 << 20);
        let e = b.hold(4 << 20, "the upload").await.unwrap_err();
        assert!(matches!(e, ApiError::Unavailable { retry_after_s: 5, .. }), "{e:?}");
        drop(a);
        // Larger than the whole budget: runs alone.
        let big = b.hold(50 << 20, "x").await.unwrap();
        assert_eq!(b.in_use(), 10 << 20);
        drop(big);
        assert_eq!(b.in_use(), 0);
    }
}
