//! When to try a request again and how long to wait first.
//!
//! The contract: 5xx, 408, 429 and transport failures (refused, reset, timed out) are
//! transient; every other 4xx is the client's fault and retrying cannot fix it. Batches are
//! idempotent by `seq`, so retrying one the server did store is harmless.

use rand::Rng;
use std::time::Duration;

/// What to do after a failed attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Retry,
    GiveUp,
}

/// Classify an HTTP status of a failed response.
pub fn classify_status(status: u16) -> Verdict {
    match status {
        408 | 429 => Verdict::Retry,
        500..=599 => Verdict::Retry,
        _ => Verdict::GiveUp,
    }
}

/// Exponential backoff with jitter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    pub base: Duration,
    pub cap: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff { base: Duration::from_millis(200), cap: Duration::from_secs(30) }
    }
}

impl Backoff {
    /// The wait before retry number `attempt` (0 = first retry): uniformly random in
    /// `[d/2, d]` with `d = min(cap, base·2^attempt)`. Half is kept fixed so waits still grow;
    /// the random half spreads out clients that failed together (a restarted server is not
    /// hit by all of them at once). A server's `Retry-After` is a floor on the wait.
    pub fn delay(&self, attempt: u32, retry_after: Option<Duration>, rng: &mut impl Rng) -> Duration {
        let exp = self.base.saturating_mul(1u32.checked_shl(attempt.min(31)).unwrap_or(u32::MAX));
        let d = exp.min(self.cap);
        let half = d / 2;
        let jitter = if half.is_zero() { Duration::ZERO } else { rng.random_range(Duration::ZERO..=half) };
        let wait = half + jitter;
        match retry_after {
            Some(ra) => wait.max(ra.min(self.cap)),
            None => wait,
        }
    }
}

/// How many times to retry and how to wait in between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetryPolicy {
    /// Retries after the first attempt; a transient failure is retried this often before
    /// the caller sees it.
    pub max_retries: u32,
    pub backoff: Backoff,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        RetryPolicy { max_retries: 5, backoff: Backoff::default() }
    }
}

/// An error that can say whether it is worth retrying.
pub trait Transient {
    fn verdict(&self) -> Verdict;
    /// The server's `Retry-After`, if it sent one.
    fn retry_after(&self) -> Option<Duration> {
        None
    }
}

/// Run `op` until it succeeds, fails permanently, or has been retried `max_retries` times.
/// `on_retry(attempt, error, wait)` is told about each retry (for logs and progress bars).
pub async fn retrying<T, E, F, Fut>(policy: &RetryPolicy, mut op: F, mut on_retry: impl FnMut(u32, &E, Duration)) -> Result<T, E>
where
    E: Transient,
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, E>>,
{
    let mut attempt: u32 = 0;
    loop {
        match op().await {
            Ok(v) => return Ok(v),
            Err(e) if e.verdict() == Verdict::Retry && attempt < policy.max_retries => {
                let wait = policy.backoff.delay(attempt, e.retry_after(), &mut rand::rng());
                on_retry(attempt + 1, &e, wait);
                tokio::time::sleep(wait).await;
                attempt += 1;
            }
            Err(e) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn transient_statuses_are_retried_and_client_errors_are_not() {
        for s in [500, 502, 503, 504, 599, 408, 429] {
            assert_eq!(classify_status(s), Verdict::Retry, "{s}");
        }
        for s in [400, 401, 403, 404, 409, 413, 415, 422, 200, 301] {
            assert_eq!(classify_status(s), Verdict::GiveUp, "{s}");
        }
    }

    #[test]
    fn backoff_grows_stays_within_bounds_and_caps() {
        let b = Backoff { base: Duration::from_millis(100), cap: Duration::from_secs(5) };
        let mut rng = StdRng::seed_from_u64(7);
        for attempt in 0..40 {
            let d = Duration::from_millis(100).saturating_mul(1 << attempt.min(31)).min(b.cap);
            for _ in 0..20 {
                let w = b.delay(attempt, None, &mut rng);
                assert!(w >= d / 2 && w <= d, "attempt {attempt}: {w:?} not in [{:?}, {d:?}]", d / 2);
            }
        }
        assert!(b.delay(1000, None, &mut rng) <= b.cap);
    }

    #[test]
    fn backoff_jitters() {
        let b = Backoff::default();
        let mut rng = StdRng::seed_from_u64(1);
        let waits: std::collections::BTreeSet<_> = (0..20).map(|_| b.delay(4, None, &mut rng)).collect();
        assert!(waits.len() > 10);
    }

    #[test]
    fn retry_after_is_a_floor_but_capped() {
        let b = Backoff { base: Duration::from_millis(10), cap: Duration::from_secs(5) };
        let mut rng = StdRng::seed_from_u64(3);
        assert!(b.delay(0, Some(Duration::from_secs(2)), &mut rng) >= Duration::from_secs(2));
        assert_eq!(b.delay(0, Some(Duration::from_secs(3600)), &mut rng), Duration::from_secs(5));
    }

    #[derive(Debug)]
    struct E(Verdict);
    impl Transient for E {
        fn verdict(&self) -> Verdict {
            self.0
        }
    }

    fn fast(max_retries: u32) -> RetryPolicy {
        RetryPolicy { max_retries, backoff: Backoff { base: Duration::from_millis(1), cap: Duration::from_millis(2) } }
    }

    #[tokio::test]
    async fn retrying_retries_transient_errors_until_success() {
        let mut calls = 0;
        let mut seen = 0;
        let r: Result<u32, E> = retrying(
            &fast(10),
            || {
                calls += 1;
                let n = calls;
                async move { if n < 4 { Err(E(Verdict::Retry)) } else { Ok(n) } }
            },
            |_, _, _| seen += 1,
        )
        .await;
        assert_eq!(r.unwrap(), 4);
        assert_eq!(seen, 3);
    }

    #[tokio::test]
    async fn retrying_stops_at_permanent_errors_and_at_the_limit() {
        let mut calls = 0;
        let r: Result<(), E> = retrying(
            &fast(10),
            || {
                calls += 1;
                async { Err(E(Verdict::GiveUp)) }
            },
            |_, _, _| {},
        )
        .await;
        assert!(r.is_err());
        assert_eq!(calls, 1);
        let mut calls = 0;
        let r: Result<(), E> = retrying(
            &fast(3),
            || {
                calls += 1;
                async { Err(E(Verdict::Retry)) }
            },
            |_, _, _| {},
        )
        .await;
        assert!(r.is_err());
        assert_eq!(calls, 4);
    }
}
