//! Failed authentications per client address: a token bucket each, so a client guessing
//! keys is slowed to a trickle (429 with `Retry-After`) before any database read, while a
//! client with a valid key is never counted.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::Instant;

/// Addresses tracked at most; past it the ones with a full bucket (nothing to remember)
/// are forgotten, then all, so a flood of addresses cannot grow the map without bound.
const MAX_ADDRS: usize = 100_000;

pub struct AuthLimiter {
    burst: f64,
    per_s: f64,
    buckets: Mutex<HashMap<IpAddr, Bucket>>,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// IPv6 clients are counted per /64 (one host usually has the whole prefix).
fn key(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => {
            let s = v6.segments();
            IpAddr::V6(std::net::Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
        }
        v4 => v4,
    }
}

impl AuthLimiter {
    /// `burst` failures in a row, then `per_s` a second; `burst` 0 turns limiting off.
    pub fn new(burst: u32, per_s: f64) -> Self {
        AuthLimiter { burst: f64::from(burst), per_s: per_s.max(0.0), buckets: Mutex::new(HashMap::new()) }
    }

    fn refill(&self, b: &mut Bucket, now: Instant) {
        b.tokens = (b.tokens + now.duration_since(b.at).as_secs_f64() * self.per_s).min(self.burst);
        b.at = now;
    }

    /// `Err(seconds to wait)` while the address has no failures left.
    pub fn check(&self, ip: Option<IpAddr>) -> Result<(), u64> {
        let (Some(ip), true) = (ip, self.burst > 0.0) else { return Ok(()) };
        let Ok(mut m) = self.buckets.lock() else { return Ok(()) };
        let Some(b) = m.get_mut(&key(ip)) else { return Ok(()) };
        self.refill(b, Instant::now());
        if b.tokens >= 1.0 {
            return Ok(());
        }
        let wait = if self.per_s > 0.0 { ((1.0 - b.tokens) / self.per_s).ceil() } else { 3600.0 };
        Err((wait as u64).max(1))
    }

    /// Count one failed authentication from `ip`.
    pub fn failed(&self, ip: Option<IpAddr>) {
        let (Some(ip), true) = (ip, self.burst > 0.0) else { return };
        let Ok(mut m) = self.buckets.lock() else { return };
        let now = Instant::now();
        if m.len() >= MAX_ADDRS {
            m.retain(|_, b| b.tokens + now.duration_since(b.at).as_secs_f64() * self.per_s < self.burst);
            if m.len() >= MAX_ADDRS {
                m.clear();
            }
        }
        let b = m.entry(key(ip)).or_insert(Bucket { tokens: self.burst, at: now });
        self.refill(b, now);
        b.tokens = (b.tokens - 1.0).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_then_a_trickle_per_address() {
        let l = AuthLimiter::new(3, 0.5);
        let a: Option<IpAddr> = Some("10.0.0.1".parse().unwrap());
        let b: Option<IpAddr> = Some("10.0.0.2".parse().unwrap());
        for _ in 0..3 {
            assert!(l.check(a).is_ok());
            l.failed(a);
        }
        assert_eq!(l.check(a), Err(2), "one token back takes 2 s at 0.5/s");
        assert!(l.check(b).is_ok(), "another address is not affected");
        // An IPv6 host is one /64.
        l.failed(Some("2001:db8::1".parse().unwrap()));
        let v6 = AuthLimiter::new(1, 0.1);
        v6.failed(Some("2001:db8::1".parse().unwrap()));
        assert!(v6.check(Some("2001:db8::ffff".parse().unwrap())).is_err());
        assert!(AuthLimiter::new(0, 1.0).check(a).is_ok(), "burst 0 is off");
    }
}
