//! Map matching: a particle filter over the PDR steps that does not walk through walls.
//!
//! Each particle carries a position, a heading bias and a step-length scale, like the EKF's
//! state (`ekf`), and is moved by every PDR step with its own bias, scale and noise. A
//! particle whose step crosses a wall of the floor plan dies; fixes (GNSS, WiFi,
//! checkpoints) reweight the rest. Where every particle would die (a door the plan does not
//! show, a plan that is off) the step is taken through the wall. Uploaded sessions are
//! smoothed by following the surviving particles' ancestry back to the start (the paths the
//! plan allows), live ones take the filtered cloud at each step.
//!
//! A Kalman filter cannot do this: walls make the position's distribution many-peaked (this
//! corridor or the next), which is what a particle set represents and a Gaussian does not.

use super::ekf::{Estimate, Fusion, Gate, GateState, Measurement, Smoothing};
use super::floor_plan::Walls;
use crate::track::TrackPoint;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Particle filter tuning; defaults measured on the MSFT paths (docs/corrections.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ParticleParams {
    /// Particles. Memory for smoothing: 12 bytes per particle per step; sessions over
    /// 16 000 steps (about 2.5 hours) get proportionally fewer, at least 100.
    pub count: usize,
    /// Start position spread, metres per axis.
    pub init_pos_sd_m: f64,
    /// Start heading-bias spread, degrees. Wider lets the walls undo a larger compass error
    /// at the start but opens wrong corridors: on the MSFT paths 15–20° and a 20 % share of
    /// 45° guesses both did worse overall than 10°.
    pub init_heading_bias_sd_deg: f64,
    /// Heading-bias random walk per step, degrees.
    pub heading_rw_deg: f64,
    /// Start step-length scale spread (1 = the PDR's model), and its random walk per step.
    pub init_scale_sd: f64,
    pub scale_rw: f64,
    /// The scale is kept within this band.
    pub scale_band: (f64, f64),
    /// Position noise per step, metres per axis.
    pub step_pos_sd_m: f64,
    /// Share of a fix's likelihood that is flat (a fix may be an outlier the gate missed).
    pub outlier_share: f64,
    /// Seed of the random numbers: the same inputs give the same track.
    pub seed: u64,
}

impl Default for ParticleParams {
    fn default() -> Self {
        ParticleParams {
            count: 1000,
            init_pos_sd_m: 0.2,
            init_heading_bias_sd_deg: 10.0,
            heading_rw_deg: 1.0,
            init_scale_sd: 0.1,
            scale_rw: 0.01,
            scale_band: (0.6, 1.5),
            step_pos_sd_m: 0.05,
            outlier_share: 0.02,
            seed: 1,
        }
    }
}

/// What the walls did, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct WallStats {
    /// Steps where some particles were stopped by a wall.
    pub steps_constrained: usize,
    /// Steps where every particle would have crossed a wall, so the step went through.
    pub steps_through_walls: usize,
}

/// Particle × point entries the smoothing may keep (12 bytes each: 190 MB).
const MAX_HISTORY: usize = 16_000_000;
const MIN_PARTICLES: usize = 100;

#[derive(Clone, Copy)]
struct Particle {
    e: f64,
    n: f64,
    bias: f64,
    scale: f64,
}

/// Run the particle filter over `points` (the PDR track) inside `walls`, with `meas`. The
/// walls hold only for points on the plan's floor: the first point's (a plan is one floor's;
/// after a floor change the walk is dead-reckoned and fixed as the EKF would).
pub fn match_plan(points: &[TrackPoint], meas: &[Measurement], walls: &Walls, p: &ParticleParams, gate: Gate, smoothing: Smoothing) -> (Fusion, WallStats) {
    let n_pts = points.len();
    let mut accepted = vec![false; meas.len()];
    let mut gated = vec![false; meas.len()];
    let mut stats = WallStats::default();
    let smooth = smoothing == Smoothing::Rts;
    // Smoothing keeps every particle of every point: a long session gets fewer particles
    // rather than unbounded memory (a 1-hour walk keeps all 1000).
    let np = if smooth { p.count.min(MAX_HISTORY / n_pts.max(1)) } else { p.count }.max(MIN_PARTICLES);
    let Some(first) = points.first() else {
        return (Fusion { estimates: Vec::new(), accepted, gated }, stats);
    };
    let buckets = super::ekf::buckets(points, meas);
    // Xoshiro: a fifth of the cost of the default ChaCha, and nothing here needs more.
    let mut rng = rand::rngs::SmallRng::seed_from_u64(p.seed);
    let normal = |sd: f64| Normal::new(0.0, sd.max(1e-9)).unwrap_or_else(|_| Normal::new(0.0, 1e-9).expect("positive sd"));
    let (g_pos0, g_bias0, g_scale0) = (normal(p.init_pos_sd_m), normal(p.init_heading_bias_sd_deg.to_radians()), normal(p.init_scale_sd));
    let (g_step, g_bias, g_scale) = (normal(p.step_pos_sd_m), normal(p.heading_rw_deg.to_radians()), normal(p.scale_rw));
    let band = |s: f64| s.clamp(p.scale_band.0, p.scale_band.1);
    let mut cloud: Vec<Particle> = (0..np)
        .map(|_| Particle {
            e: first.east_m + g_pos0.sample(&mut rng),
            n: first.north_m + g_pos0.sample(&mut rng),
            bias: g_bias0.sample(&mut rng),
            scale: band(1.0 + g_scale0.sample(&mut rng)),
        })
        .collect();
    let mut w = vec![1.0 / np as f64; np];
    // Per point: each particle's position and parent (smoothing only).
    let mut history: Vec<Vec<(f32, f32, u32)>> = Vec::with_capacity(if smooth { n_pts } else { 0 });
    let mut estimates = Vec::with_capacity(n_pts);
    let mut gates = GateState::default();
    let mut moved = cloud.clone();
    for k in 0..n_pts {
        let mut parent: Vec<u32> = (0..np as u32).collect();
        if k > 0 {
            let (a, b) = (&points[k - 1], &points[k]);
            let (de, dn) = (b.east_m - a.east_m, b.north_m - a.north_m);
            let (l, h) = (de.hypot(dn), de.atan2(dn));
            if l > 1e-3 {
                let on_plan = b.floor == first.floor;
                let mut blocked = vec![false; np];
                for (i, q) in cloud.iter().enumerate() {
                    let bias = q.bias + g_bias.sample(&mut rng);
                    let scale = band(q.scale + g_scale.sample(&mut rng));
                    let (s, c) = (h + bias).sin_cos();
                    let to = Particle { e: q.e + scale * l * s + g_step.sample(&mut rng), n: q.n + scale * l * c + g_step.sample(&mut rng), bias, scale };
                    blocked[i] = on_plan && walls.crosses((q.e, q.n), (to.e, to.n));
                    moved[i] = to;
                }
                let n_blocked = blocked.iter().filter(|b| **b).count();
                if n_blocked == np {
                    stats.steps_through_walls += 1;
                } else if n_blocked > 0 {
                    stats.steps_constrained += 1;
                    for (wi, _) in w.iter_mut().zip(&blocked).filter(|(_, b)| **b) {
                        *wi = 0.0;
                    }
                }
                std::mem::swap(&mut cloud, &mut moved);
            }
        }
        for &m in &buckets[k] {
            let z = &meas[m];
            let var = z.sd_m.max(0.05).powi(2);
            let (me, mn, cov) = moments(&cloud, &w);
            // Mahalanobis distance of the fix from the cloud (its spread plus the fix's).
            let (sxx, syy, sxy) = (cov.0 + var, cov.1 + var, cov.2);
            let det = sxx * syy - sxy * sxy;
            let (dx, dy) = (z.east_m - me, z.north_m - mn);
            let d2 = if det > 0.0 { (syy * dx * dx - 2.0 * sxy * dx * dy + sxx * dy * dy) / det } else { f64::INFINITY };
            if !gates.admit(&gate, z, d2) {
                gated[m] = true;
                continue;
            }
            for (q, wi) in cloud.iter().zip(w.iter_mut()) {
                let r2 = (q.e - z.east_m).powi(2) + (q.n - z.north_m).powi(2);
                *wi *= (1.0 - p.outlier_share) * (-0.5 * r2 / var).exp() + p.outlier_share;
            }
            accepted[m] = true;
        }
        let sum: f64 = w.iter().sum();
        if sum > 0.0 && sum.is_finite() {
            w.iter_mut().for_each(|x| *x /= sum);
        } else {
            w.iter_mut().for_each(|x| *x = 1.0 / np as f64);
        }
        if 1.0 / w.iter().map(|x| x * x).sum::<f64>() < 0.5 * np as f64 {
            systematic_resample(&mut cloud, &mut w, &mut parent, rng.random::<f64>());
        }
        if smooth {
            history.push(cloud.iter().zip(&parent).map(|(q, &pa)| (q.e as f32, q.n as f32, pa)).collect());
        }
        estimates.push(estimate(points[k].t, &cloud, &w));
    }
    if smooth {
        // Follow every final particle's ancestry back, weighted by its final weight.
        let mut idx: Vec<u32> = (0..np as u32).collect();
        for k in (0..n_pts).rev() {
            let (mut e, mut n) = (0.0, 0.0);
            for (wi, &j) in w.iter().zip(&idx) {
                let h = history[k][j as usize];
                e += wi * h.0 as f64;
                n += wi * h.1 as f64;
            }
            let (mut v, mut wsum) = (0.0, 0.0);
            for (wi, &j) in w.iter().zip(&idx) {
                let h = history[k][j as usize];
                v += wi * ((h.0 as f64 - e).powi(2) + (h.1 as f64 - n).powi(2)) / 2.0;
                wsum += wi;
            }
            estimates[k].east_m = e;
            estimates[k].north_m = n;
            estimates[k].pos_sd_m = (v / wsum.max(1e-12)).max(0.0).sqrt();
            for j in idx.iter_mut() {
                *j = history[k][*j as usize].2;
            }
        }
    }
    (Fusion { estimates, accepted, gated }, stats)
}

/// Weighted mean and covariance (xx, yy, xy) of the positions.
fn moments(cloud: &[Particle], w: &[f64]) -> (f64, f64, (f64, f64, f64)) {
    let (mut e, mut n) = (0.0, 0.0);
    for (q, wi) in cloud.iter().zip(w) {
        e += wi * q.e;
        n += wi * q.n;
    }
    let (mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0);
    for (q, wi) in cloud.iter().zip(w) {
        xx += wi * (q.e - e).powi(2);
        yy += wi * (q.n - n).powi(2);
        xy += wi * (q.e - e) * (q.n - n);
    }
    (e, n, (xx, yy, xy))
}

fn estimate(t: f64, cloud: &[Particle], w: &[f64]) -> Estimate {
    let (e, n, (xx, yy, _)) = moments(cloud, w);
    let bias: f64 = cloud.iter().zip(w).map(|(q, wi)| wi * q.bias).sum();
    let scale: f64 = cloud.iter().zip(w).map(|(q, wi)| wi * q.scale).sum();
    Estimate { t, east_m: e, north_m: n, heading_bias_deg: bias.to_degrees(), scale, pos_sd_m: ((xx + yy) / 2.0).max(0.0).sqrt() }
}

/// Systematic resampling: `parent[k]` becomes the index each new particle was copied from.
fn systematic_resample(cloud: &mut Vec<Particle>, w: &mut [f64], parent: &mut [u32], u: f64) {
    let np = cloud.len();
    let mut out = Vec::with_capacity(np);
    let (mut c, mut j) = (w[0], 0usize);
    for (k, pa) in parent.iter_mut().enumerate() {
        let target = (u + k as f64) / np as f64;
        while target > c && j + 1 < np {
            j += 1;
            c += w[j];
        }
        *pa = j as u32;
        out.push(cloud[j]);
    }
    *cloud = out;
    w.iter_mut().for_each(|x| *x = 1.0 / np as f64);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, e: f64, n: f64) -> TrackPoint {
        TrackPoint { t, east_m: e, north_m: n, up_m: None, floor: None, heading_deg: 0.0, step_length_m: Some(0.7) }
    }

    /// An L-shaped corridor 2 m wide: east 30 m along y ∈ [0, 2], then north 30 m along
    /// x ∈ [28, 30]. The PDR walks it with a heading 8° too far left and steps 10 % short.
    fn corridor() -> (Walls, Vec<TrackPoint>, Vec<(f64, f64)>) {
        let ring = [(0.0, 0.0), (30.0, 0.0), (30.0, 32.0), (28.0, 32.0), (28.0, 2.0), (0.0, 2.0), (0.0, 0.0)];
        let edges = ring.windows(2).map(|w| [w[0].0, w[0].1, w[1].0, w[1].1]).collect();
        let (mut truth, mut pdr) = (vec![(1.0, 1.0)], vec![pt(0.0, 1.0, 1.0)]);
        let (mut te, mut tn) = (1.0, 1.0);
        let (mut pe, mut pn) = (1.0, 1.0);
        let step = 0.7;
        let bias = 8f64.to_radians();
        for i in 1..=80 {
            let h = if te < 29.0 { std::f64::consts::FRAC_PI_2 } else { 0.0 };
            if te < 29.0 { te += step } else { tn += step }
            truth.push((te, tn));
            pe += 0.9 * step * (h - bias).sin();
            pn += 0.9 * step * (h - bias).cos();
            pdr.push(pt(i as f64 * 0.5, pe, pn));
        }
        (Walls::new(edges), pdr, truth)
    }

    fn max_err(est: &[Estimate], truth: &[(f64, f64)]) -> f64 {
        est.iter().zip(truth).map(|(e, t)| (e.east_m - t.0).hypot(e.north_m - t.1)).fold(0.0, f64::max)
    }

    #[test]
    fn walls_keep_a_biased_walk_in_its_corridor() {
        let (walls, pdr, truth) = corridor();
        let pdr_err = pdr.iter().zip(&truth).map(|(p, t)| (p.east_m - t.0).hypot(p.north_m - t.1)).fold(0.0, f64::max);
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, stats) = match_plan(&pdr, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        let err = max_err(&f.estimates, &truth);
        assert!(pdr_err > 6.0, "the PDR leaves the corridor: {pdr_err:.1} m");
        // The turn's position along the corridor is known only to the scale: within 3.5 m.
        assert!(err < 3.5, "max error {err:.2} m (PDR {pdr_err:.2} m), {stats:?}");
        assert!(stats.steps_constrained > 10 && stats.steps_through_walls == 0, "{stats:?}");
        // Every smoothed point is inside the corridor.
        assert!(f.estimates.iter().all(|e| (e.north_m <= 2.2 && e.east_m <= 30.2) || (e.east_m >= 27.8 && e.east_m <= 30.2)));
        // The same inputs give the same track.
        assert_eq!(match_plan(&pdr, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts).0, f);
    }

    #[test]
    fn fixes_pull_and_outliers_are_gated() {
        let (walls, pdr, truth) = corridor();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let mut meas: Vec<Measurement> = (1..=40)
            .map(|i| {
                let k = i * 2;
                Measurement { t: pdr[k].t, east_m: truth[k].0, north_m: truth[k].1, sd_m: 1.0, gate: true, source: 1 }
            })
            .collect();
        meas[20].east_m += 40.0; // one wild fix
        let (f, _) = match_plan(&pdr, &meas, &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert!(f.gated[20] && !f.accepted[20]);
        assert!(f.accepted.iter().filter(|a| **a).count() >= 38);
        let err = max_err(&f.estimates, &truth);
        assert!(err < 1.5, "max error with fixes {err:.2} m");
        // Forward only: each estimate uses what came before it.
        let (a, _) = match_plan(&pdr, &meas, &walls, &ParticleParams::default(), gate, Smoothing::ForwardOnly);
        let (b, _) = match_plan(&pdr, &meas[..10], &walls, &ParticleParams::default(), gate, Smoothing::ForwardOnly);
        assert_eq!(a.estimates[..20], b.estimates[..20]);
    }

    #[test]
    fn a_step_every_particle_would_block_goes_through() {
        // A wall across the whole walk: the plan is wrong (or a door is missing).
        let walls = Walls::new(vec![[5.0, -100.0, 5.0, 100.0]]);
        let pdr: Vec<_> = (0..=20).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 0.0)).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, stats) = match_plan(&pdr, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert!(stats.steps_through_walls >= 1, "{stats:?}");
        // Past the wall, though behind the PDR's 14 m: until the step that every particle
        // would block, the ones with short steps are the survivors.
        assert!(f.estimates.last().is_some_and(|e| e.east_m > 6.0), "{:?}", f.estimates.last());
    }

    #[test]
    fn walls_hold_only_on_the_plans_floor() {
        // The same wall across the walk, but the walk is a floor up by then.
        let walls = Walls::new(vec![[5.0, -100.0, 5.0, 100.0]]);
        let pdr: Vec<_> = (0..=20).map(|i| TrackPoint { floor: Some(if i < 3 { 0 } else { 1 }), ..pt(i as f64 * 0.5, 0.7 * i as f64, 0.0) }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, stats) = match_plan(&pdr, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert_eq!(stats, WallStats::default());
        assert!(f.estimates.last().is_some_and(|e| (e.east_m - 14.0).abs() < 2.0), "{:?}", f.estimates.last());
    }
}
