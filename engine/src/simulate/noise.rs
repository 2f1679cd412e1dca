//! Seeded randomness: one independent stream per component, smooth random functions.
//!
//! Every sensor and every part of the walker draws from its own stream derived from the seed
//! and a name, so switching one stream on or off (GNSS, quirks) leaves the others unchanged.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// splitmix64 finaliser: spreads nearby seeds over the whole state space.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random stream `name` of simulation `seed`.
pub(crate) fn stream(seed: u64, name: &str) -> StdRng {
    // Hashed, so streams are stable when others are added.
    StdRng::seed_from_u64(mix(seed ^ mix(crate::fnv::fnv1a(name.bytes()))))
}

/// One standard normal draw.
pub(crate) fn gauss(rng: &mut StdRng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

/// A smooth, zero-mean random function of time: a sum of sinusoids with random periods and
/// phases (hand wander, slow attitude changes). Smooth so its derivatives stay physical.
#[derive(Debug, Clone)]
pub(crate) struct Wander {
    comps: Vec<(f64, f64, f64)>,
}

impl Wander {
    /// `rms` overall, periods drawn uniformly in `[min_period, max_period]` seconds.
    pub(crate) fn new(rng: &mut StdRng, rms: f64, min_period: f64, max_period: f64, n: usize) -> Self {
        let amp = rms * (2.0 / n.max(1) as f64).sqrt();
        let comps = (0..n)
            .map(|_| {
                let period = rng.random_range(min_period..=max_period);
                let phase = rng.random_range(0.0..std::f64::consts::TAU);
                (amp * rng.random_range(0.6..1.4), std::f64::consts::TAU / period, phase)
            })
            .collect();
        Wander { comps }
    }

    pub(crate) fn zero() -> Self {
        Wander { comps: Vec::new() }
    }

    pub(crate) fn at(&self, t: f64) -> f64 {
        self.comps.iter().map(|&(a, w, p)| a * (w * t + p).sin()).sum()
    }
}

/// A random walk sampled at fixed knots and linearly interpolated (bias instability).
#[derive(Debug, Clone)]
pub(crate) struct RandomWalk {
    dt: f64,
    v: Vec<f64>,
}

impl RandomWalk {
    /// Starts at 0 at t = 0; `sigma_per_sqrt_s` is the diffusion rate.
    pub(crate) fn new(rng: &mut StdRng, sigma_per_sqrt_s: f64, dt: f64, span_s: f64) -> Self {
        let n = (span_s / dt).ceil().max(1.0) as usize + 2;
        let step = sigma_per_sqrt_s * dt.sqrt();
        let mut v = Vec::with_capacity(n);
        let mut x = 0.0;
        for _ in 0..n {
            v.push(x);
            x += step * gauss(rng);
        }
        RandomWalk { dt, v }
    }

    pub(crate) fn at(&self, t: f64) -> f64 {
        let x = (t / self.dt).max(0.0);
        let i = x.floor() as usize;
        match (self.v.get(i), self.v.get(i + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (x - i as f64),
            (Some(a), None) => *a,
            _ => self.v.last().copied().unwrap_or(0.0),
        }
    }
}

/// Sample instants from `t0` to `t1` with Gaussian jittered periods clamped to `[lo, hi]`
/// (the thesis's Galaxy S4 accelerometer: 10.01 ± 1.67 ms, 4–18 ms).
pub(crate) fn jittered_times(rng: &mut StdRng, t0: f64, t1: f64, mean: f64, sd: f64, lo: f64, hi: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(((t1 - t0) / mean).max(0.0) as usize + 2);
    // Random first offset so streams do not start on the same instant.
    let mut t = t0 + rng.random_range(0.0..mean);
    while t <= t1 {
        out.push(t);
        t += (mean + sd * gauss(rng)).clamp(lo, hi);
    }
    out
}

/// Smoothstep 3u² − 2u³: 0→1 with zero slope at both ends.
pub(crate) fn smooth(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Wrap an angle in radians to (−π, π].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a.rem_euclid(t);
    if x > std::f64::consts::PI {
        x -= t;
    }
    x
}
