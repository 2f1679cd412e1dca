//! Map matching: a particle filter over the PDR steps that does not walk through walls.
//!
//! Each particle carries a position and a heading bias, and is moved by every PDR step with
//! its own bias and noise. A particle whose step crosses a wall of the floor plan dies;
//! fixes (GNSS, WiFi, checkpoints) reweight the rest. Uploaded sessions are smoothed by
//! following the surviving particles' ancestry back to the start (the paths the plan
//! allows), live ones take the filtered cloud at each step.
//!
//! The step-length scale is the walker's, one value shared by every particle (the caller's
//! calibration from the fixes, `scale`), not a state of each particle: walls select the
//! particles that hit fewer of them, and those are the ones that walk less, so a free scale
//! per particle drifted short (an MSFT path shrank from 57.5 m to 42.3 m, truth 58.9 m).
//! Each step's length still varies per particle (white noise, which selection cannot
//! accumulate into a shorter walk).
//!
//! When the cloud collapses it is re-spread around where it was: a step every particle
//! would take through a wall (the cloud is in a corridor the walk leaves), or a fix none of
//! the particles explains (beyond [`COLLAPSE_SIGMAS`] of every one). Where even the re-spread
//! cloud cannot take the step (a door the plan does not show, a plan that is off) the step is
//! taken through the wall.
//!
//! A short walk's track is the mean of four independent clouds ([`ParticleParams::runs`]):
//! one cloud's choice between corridors is luck its seed decides for the whole walk.
//!
//! A Kalman filter cannot do this: walls make the position's distribution many-peaked (this
//! corridor or the next), which is what a particle set represents and a Gaussian does not.
//!
//! GNSS fixes are taken as the EKF takes them: the receiver has a bias, at least as uncertain
//! as the newest fix's claim and correlated over `gnss_bias_tau_s`, so a minute of biased
//! fixes weighs about as one, not as sixty independent ones. Each particle carries the bias's
//! mean as its own path explains it (a Kalman filter per particle, Rao-Blackwellised: the
//! bias is linear and Gaussian given the path, and its variance is the same for every
//! particle, so it is kept once). Fixes that scatter more than they claim weigh less (the
//! EKF's learned scatter, per source). And the receiver-jump rule ([`super::receiver_jump`]):
//! fixes that jump from the cloud are refused while the jump lasts, and once it has held, the
//! bias may be as far off as the jump (correlated over `gnss_jump_tau_s` from then on), so a
//! receiver that jumps along a corridor does not drag the cloud after it.

use super::ekf::{EkfParams, Estimate, Fusion, Gate, GateState, Measurement, Scatter, Smoothing, claimed_m2, gnss_claim_m2};
use super::floor_plan::Walls;
use super::receiver_jump::{JumpWatch, Look};
use crate::track::TrackPoint;
use nalgebra::{Matrix2, Vector2};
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
    /// Spread of the particles' step-length factor around the walker's scale, drawn once
    /// per particle and kept (no random walk, so the walls cannot walk it short).
    pub scale_sd: f64,
    /// Step-length noise per step and particle, a share of the step (white).
    pub step_len_sd: f64,
    /// Position noise per step, metres per axis.
    pub step_pos_sd_m: f64,
    /// Share of a fix's likelihood that is flat (a fix may be an outlier the gate missed).
    pub outlier_share: f64,
    /// Re-spread after a collapse: position spread around the cloud, metres per axis (at
    /// least half the distance to the fix that showed the collapse), and heading spread,
    /// degrees.
    pub respread_pos_sd_m: f64,
    pub respread_heading_sd_deg: f64,
    /// The posterior check ([`plan_trust`]): a walk whose contradicted share of steps is
    /// surely (one-sided 95 % bound) at most `trust_full_below` keeps its match, one surely
    /// above `trust_none_above` falls back to the track without the plan, linear between.
    pub trust_full_below: f64,
    pub trust_none_above: f64,
    /// The GNSS bias's correlation time once the receiver has jumped to a new offset and
    /// held it ([`super::receiver_jump`]), seconds (as the EKF's `gnss_bias_tau_after_jump_s`).
    pub gnss_jump_tau_s: f64,
    /// The GNSS receiver's bias, as the EKF models it ([`super::ekf::EkfParams`]): standard
    /// deviation per axis (m), correlation time (s), and its variance's floor as a multiple
    /// of the newest fix's claimed variance.
    pub gnss_bias_sd_m: f64,
    pub gnss_bias_tau_s: f64,
    pub gnss_bias_from_claim: f64,
    /// Seed of the random numbers: the same inputs give the same track.
    pub seed: u64,
    /// Independent clouds (seeds `seed`, `seed + 1`, …) whose tracks are averaged, at most;
    /// a walk gets fewer when `runs × count × steps` would pass [`ENSEMBLE_BUDGET`] (an hour
    /// gets one). Why: on a short walk one cloud's choice between two corridors is a coin
    /// toss that resampling makes for the whole walk, so one seed's track is luck (MSFT
    /// path 5dd3bbd6: 0.95, 0.75, 6.15, 5.97 m for seeds 1–4; 4000 particles in one cloud do
    /// not help), and the average of independent clouds is the posterior mean the single
    /// cloud only samples (docs/corrections.md, "One seed is luck").
    pub runs: usize,
}

/// Particle × step budget of the ensemble ([`ParticleParams::runs`]): four clouds of 1000
/// for walks up to 500 steps (about four minutes), two up to 1000, one past that.
pub const ENSEMBLE_BUDGET: usize = 2_000_000;

impl Default for ParticleParams {
    fn default() -> Self {
        // The GNSS receiver's model is the EKF's.
        let ekf = EkfParams::default();
        ParticleParams {
            count: 1000,
            init_pos_sd_m: 0.2,
            init_heading_bias_sd_deg: 10.0,
            heading_rw_deg: 1.0,
            scale_sd: 0.03,
            step_len_sd: 0.05,
            step_pos_sd_m: 0.05,
            outlier_share: 0.02,
            respread_pos_sd_m: 1.0,
            respread_heading_sd_deg: 10.0,
            trust_full_below: 0.25,
            trust_none_above: 0.35,
            gnss_jump_tau_s: ekf.gnss_bias_tau_after_jump_s,
            gnss_bias_sd_m: ekf.gnss_bias_sd_m,
            gnss_bias_tau_s: ekf.gnss_bias_tau_s,
            gnss_bias_from_claim: ekf.gnss_bias_from_claim,
            seed: 1,
            runs: 4,
        }
    }
}

/// What the walls did, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct WallStats {
    /// Steps where some particles were stopped by a wall.
    pub steps_constrained: usize,
    /// Steps where every particle would have crossed a wall, even after a re-spread, so the
    /// step went through.
    pub steps_through_walls: usize,
    /// Times the cloud collapsed and was re-spread.
    pub respreads: usize,
    /// Distance walked by the dead-reckoned track and by the matched one, metres.
    pub walked_before_m: f64,
    pub walked_after_m: f64,
    /// Steps taken on the plan's floor (the walls held for them).
    pub steps_on_plan: usize,
    /// Steps where the walls stopped most of the cloud (half its weight or more): the walk
    /// contradicted the plan there (or the cloud was in the wrong corridor).
    pub steps_contradicted: usize,
    /// How much of the match the track keeps, 0–1 ([`plan_trust`]): 1 keeps the matched
    /// track, 0 falls back to the track without the plan (the PDR, or the EKF over the same
    /// fixes), in between a blend of the two.
    pub plan_trust: f64,
}

impl WallStats {
    /// Share of the steps on the plan that contradicted it.
    pub fn contradicted_share(&self) -> f64 {
        self.steps_contradicted as f64 / self.steps_on_plan.max(1) as f64
    }
}

/// A fix farther than this many of its σ from every particle shows the cloud is lost.
pub const COLLAPSE_SIGMAS: f64 = 4.0;

/// Particle × point entries the smoothing may keep (12 bytes each: 190 MB).
const MAX_HISTORY: usize = 16_000_000;
const MIN_PARTICLES: usize = 100;

#[derive(Clone, Copy)]
struct Particle {
    e: f64,
    n: f64,
    bias: f64,
    /// Step-length factor on the walker's scale.
    f: f64,
    /// The GNSS receiver's bias as this particle's history explains it, east and north
    /// (the mean of its Kalman filter; the variance is the same for every particle).
    ge: f64,
    gn: f64,
}

/// Run the particle filter over `points` (the PDR track) inside `walls`, with `meas`;
/// `scale[k]` is the walker's step-length scale at point `k` (1 = the PDR's own; missing
/// entries count as 1). The walls hold only for points on the plan's floor: the first
/// point's (a plan is one floor's; after a floor change the walk is dead-reckoned and fixed
/// as the EKF would).
pub fn match_plan(
    points: &[TrackPoint],
    meas: &[Measurement],
    scale: &[f64],
    walls: &Walls,
    p: &ParticleParams,
    gate: Gate,
    smoothing: Smoothing,
) -> (Fusion, WallStats) {
    let runs = p.runs.min(ENSEMBLE_BUDGET / p.count.max(1).saturating_mul(points.len().max(1))).max(1);
    let members: Vec<(Fusion, WallStats)> =
        (0..runs as u64).map(|i| match_one(points, meas, scale, walls, &ParticleParams { seed: p.seed.wrapping_add(i), ..*p }, gate, smoothing)).collect();
    average(members, p)
}

/// The ensemble's track: each point the mean of the members' (its spread the members' own
/// plus theirs about the mean); a fix's verdict the majority's (a tie refuses it); the wall
/// counts the members' mean, rounded, and the plan's trust that of the mean count (one member's doubt is not
/// the ensemble's).
fn average(mut members: Vec<(Fusion, WallStats)>, p: &ParticleParams) -> (Fusion, WallStats) {
    if members.len() == 1 {
        return members.pop().expect("one member");
    }
    let r = members.len() as f64;
    let (mut f, mut stats) = members[0].clone();
    for (k, out) in f.estimates.iter_mut().enumerate() {
        let of = |g: fn(&Estimate) -> f64| members.iter().map(|(m, _)| g(&m.estimates[k])).sum::<f64>() / r;
        let (e, n) = (of(|x| x.east_m), of(|x| x.north_m));
        let about = members.iter().map(|(m, _)| (m.estimates[k].east_m - e).powi(2) + (m.estimates[k].north_m - n).powi(2)).sum::<f64>() / (2.0 * r);
        *out = Estimate {
            t: out.t,
            east_m: e,
            north_m: n,
            heading_bias_deg: of(|x| x.heading_bias_deg),
            scale: of(|x| x.scale),
            pos_sd_m: (of(|x| x.pos_sd_m.powi(2)) + about).sqrt(),
        };
    }
    let most = |g: &dyn Fn(&Fusion) -> bool| 2 * members.iter().filter(|(m, _)| g(m)).count() > members.len();
    for j in 0..f.accepted.len() {
        (f.accepted[j], f.gated[j], f.jumps[j]) = (most(&|m| m.accepted[j]), most(&|m| m.gated[j]), most(&|m| m.jumps[j]));
        let sds: Vec<f64> = members.iter().filter_map(|(m, _)| m.effective_sd_m[j]).collect();
        f.effective_sd_m[j] = (f.accepted[j] && !sds.is_empty()).then(|| sds.iter().sum::<f64>() / sds.len() as f64);
    }
    let mean = |g: fn(&WallStats) -> usize| (members.iter().map(|(_, s)| g(s)).sum::<usize>() as f64 / r).round() as usize;
    stats.steps_constrained = mean(|s| s.steps_constrained);
    stats.steps_through_walls = mean(|s| s.steps_through_walls);
    stats.respreads = mean(|s| s.respreads);
    stats.steps_contradicted = mean(|s| s.steps_contradicted);
    stats.plan_trust = plan_trust(stats.steps_contradicted, stats.steps_on_plan, p);
    stats.walked_after_m = walked(&f.estimates);
    (f, stats)
}

fn walked(estimates: &[Estimate]) -> f64 {
    estimates.windows(2).map(|p| (p[1].east_m - p[0].east_m).hypot(p[1].north_m - p[0].north_m)).sum()
}

/// One cloud.
fn match_one(
    points: &[TrackPoint],
    meas: &[Measurement],
    scale: &[f64],
    walls: &Walls,
    p: &ParticleParams,
    gate: Gate,
    smoothing: Smoothing,
) -> (Fusion, WallStats) {
    let n_pts = points.len();
    let mut accepted = vec![false; meas.len()];
    let mut gated = vec![false; meas.len()];
    let mut effective_sd_m = vec![None; meas.len()];
    let mut stats = WallStats::default();
    let smooth = smoothing == Smoothing::Rts;
    // Smoothing keeps every particle of every point: a long session gets fewer particles
    // rather than unbounded memory (a 1-hour walk keeps all 1000).
    let np = if smooth { p.count.min(MAX_HISTORY / n_pts.max(1)) } else { p.count }.max(MIN_PARTICLES);
    let Some(first) = points.first() else {
        return (Fusion { estimates: Vec::new(), accepted, gated, effective_sd_m, jumps: vec![false; meas.len()] }, stats);
    };
    let scale_at = |k: usize| scale.get(k).copied().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
    let buckets = super::ekf::buckets(points, meas);
    // Xoshiro: a fifth of the cost of the default ChaCha, and nothing here needs more.
    let mut rng = rand::rngs::SmallRng::seed_from_u64(p.seed);
    let normal = |sd: f64| Normal::new(0.0, sd.max(1e-9)).unwrap_or_else(|_| Normal::new(0.0, 1e-9).expect("positive sd"));
    let (g_pos0, g_bias0) = (normal(p.init_pos_sd_m), normal(p.init_heading_bias_sd_deg.to_radians()));
    let (g_step, g_bias, g_len) = (normal(p.step_pos_sd_m), normal(p.heading_rw_deg.to_radians()), normal(p.step_len_sd));
    let g_rbias = normal(p.respread_heading_sd_deg.to_radians());
    let g_f = normal(p.scale_sd);
    let mut cloud: Vec<Particle> = (0..np)
        .map(|_| Particle {
            e: first.east_m + g_pos0.sample(&mut rng),
            n: first.north_m + g_pos0.sample(&mut rng),
            bias: g_bias0.sample(&mut rng),
            f: (1.0 + g_f.sample(&mut rng)).clamp(0.5, 1.5),
            ge: 0.0,
            gn: 0.0,
        })
        .collect();
    let mut w = vec![1.0 / np as f64; np];
    // Per point: each particle's position and parent (smoothing only).
    let mut history: Vec<Vec<(f32, f32, u32)>> = Vec::with_capacity(if smooth { n_pts } else { 0 });
    let mut estimates = Vec::with_capacity(n_pts);
    let mut gates = GateState::default();
    let mut watch = JumpWatch::default();
    // The GNSS bias's variance per axis, shared by the particles' bias filters, and the
    // newest fix's claimed variance times `gnss_bias_from_claim` (its floor).
    let gb2 = p.gnss_bias_sd_m.powi(2);
    let (mut pb, mut claimed_bias_m2) = (gb2, 0.0f64);
    let has_gnss = meas.iter().any(|m| m.source == 0);
    // What each source's fixes have shown their noise to be (the EKF's learned scatter).
    let mut scatter = Scatter::default();
    let mut jumps = vec![false; meas.len()];
    let mut moved = cloud.clone();
    let mut blocked = vec![false; np];
    for k in 0..n_pts {
        let mut parent: Vec<u32> = (0..np as u32).collect();
        if k > 0 {
            // The GNSS bias decays towards zero with its correlation time (longer once the
            // receiver has jumped to an offset and held it), as in the EKF.
            let dt = (points[k].t - points[k - 1].t).max(0.0);
            let tau = if watch.jumped() { p.gnss_jump_tau_s } else { p.gnss_bias_tau_s };
            let phi = (-dt / tau.max(1e-3)).exp();
            pb = phi * phi * pb + (1.0 - phi * phi) * scatter.gnss_bias_m2(gb2, claimed_bias_m2);
            if phi < 1.0 && has_gnss {
                for q in cloud.iter_mut() {
                    q.ge *= phi;
                    q.gn *= phi;
                }
            }
            let (a, b) = (&points[k - 1], &points[k]);
            stats.walked_before_m += (b.east_m - a.east_m).hypot(b.north_m - a.north_m);
            let (de, dn) = (b.east_m - a.east_m, b.north_m - a.north_m);
            let (l, h) = (de.hypot(dn) * scale_at(k), de.atan2(dn));
            if l > 1e-3 {
                let on_plan = b.floor == first.floor;
                let step = |from: &[Particle], moved: &mut [Particle], blocked: &mut [bool], rng: &mut rand::rngs::SmallRng| {
                    for (i, q) in from.iter().enumerate() {
                        let bias = q.bias + g_bias.sample(rng);
                        let len = l * q.f * (1.0 + g_len.sample(rng)).max(0.0);
                        let (s, c) = (h + bias).sin_cos();
                        let to = Particle { e: q.e + len * s + g_step.sample(rng), n: q.n + len * c + g_step.sample(rng), bias, ..*q };
                        blocked[i] = on_plan && walls.crosses((q.e, q.n), (to.e, to.n));
                        moved[i] = to;
                    }
                    blocked.iter().filter(|b| **b).count()
                };
                let mut n_blocked = step(&cloud, &mut moved, &mut blocked, &mut rng);
                if n_blocked == np {
                    // No particle can take the step: spread the cloud where it stood and try
                    // again; a neighbouring corridor or a door may.
                    let mut spread = cloud.clone();
                    respread(&mut spread, &w, &mut parent, p.respread_pos_sd_m, Some(h), &g_rbias, on_plan.then_some(walls), &mut rng);
                    let mut moved2 = moved.clone();
                    let mut blocked2 = blocked.clone();
                    let n2 = step(&spread, &mut moved2, &mut blocked2, &mut rng);
                    stats.respreads += 1;
                    if n2 < np {
                        (moved, blocked, n_blocked) = (moved2, blocked2, n2);
                        w.iter_mut().for_each(|x| *x = 1.0 / np as f64);
                    } else {
                        parent.iter_mut().enumerate().for_each(|(i, pa)| *pa = i as u32);
                    }
                }
                if on_plan {
                    stats.steps_on_plan += 1;
                    let total: f64 = w.iter().sum();
                    let killed = if total > 0.0 { w.iter().zip(&blocked).filter(|(_, b)| **b).map(|(x, _)| x).sum::<f64>() / total } else { 0.0 };
                    if killed >= 0.5 {
                        stats.steps_contradicted += 1;
                    }
                }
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
        // GNSS fixes here may be off by as much as they claim, and may stay so (the EKF's
        // `gnss_bias_from_claim`): a minute of biased fixes then weighs about as one, not
        // as sixty independent ones.
        let claim = gnss_claim_m2(&buckets[k], meas);
        if let Some(c) = claim.filter(|_| p.gnss_bias_from_claim > 0.0) {
            claimed_bias_m2 = p.gnss_bias_from_claim * c;
            pb = pb.max(claimed_bias_m2);
        }
        for &m in &buckets[k] {
            let z = meas[m];
            let gnss = z.source == 0;
            let claimed = claimed_m2(&z);
            let var = scatter.variance(z.source, claimed);
            // What a particle predicts the fix to be: its position, plus its receiver bias
            // for a GNSS fix, whose variance the fix's own adds to.
            let pred = |q: &Particle| if gnss { (q.e + q.ge, q.n + q.gn) } else { (q.e, q.n) };
            normalize(&mut w);
            let (pe, pn, cov) = predicted_moments(&cloud, &w, pred);
            // The cloud's own mean (the prediction's, less the mean bias for GNSS).
            let (me, mn) = if gnss {
                let (be, bn) = cloud.iter().zip(&w).fold((0.0, 0.0), |(e, n), (q, wi)| (e + wi * q.ge, n + wi * q.gn));
                (pe - be, pn - bn)
            } else {
                (pe, pn)
            };
            let (dx, dy) = (z.east_m - pe, z.north_m - pn);
            // Mahalanobis distance of the fix from the cloud's prediction: the cloud's spread
            // plus the fix's variance `s_var`.
            let d2_of = |s_var: f64| {
                let (sxx, syy, sxy) = (cov.0 + s_var, cov.1 + s_var, cov.2);
                let det = sxx * syy - sxy * sxy;
                if det > 0.0 { (syy * dx * dx - 2.0 * sxy * dx * dy + sxx * dy * dy) / det } else { f64::INFINITY }
            };
            let s_of = |pb: f64| if gnss { pb + var } else { var };
            let mut look = Look::Gate;
            let offset = Vector2::new(z.east_m - me, z.north_m - mn);
            if gnss {
                // A receiver that jumped to a new offset and held it: once the filter takes
                // such a fix in, the offset is the receiver's bias, not the walker's move, so
                // the bias may be as far off as the fix lands from the cloud.
                look = watch.look(z.t, offset);
                if look == Look::Jumped && gates.would_admit(&gate, &z, d2_of(s_of(pb))) {
                    pb += dx * dx + dy * dy;
                    watch.taken();
                    jumps[m] = true;
                }
            }
            let s_var = s_of(pb);
            // The gate's clock runs through a held jump too.
            if !gates.admit(&gate, &z, d2_of(s_var)) || look == Look::Hold {
                gated[m] = true;
                continue;
            }
            if gnss {
                watch.admitted(z.t, offset);
            }
            // Only admitted fixes teach the scatter (a refused jump must not widen the gate
            // that refused it).
            let bias = if gnss { pb } else { 0.0 };
            scatter.learn(z.source, &Vector2::new(dx, dy), &Matrix2::new(cov.0 + bias, cov.2, cov.2, cov.1 + bias), claimed);
            let lik = |q: &Particle| {
                let (e, n) = pred(q);
                (-0.5 * ((e - z.east_m).powi(2) + (n - z.north_m).powi(2)) / s_var).exp()
            };
            let explained: f64 = cloud.iter().zip(&w).map(|(q, wi)| wi * lik(q)).sum();
            if z.gate && explained < (-0.5 * COLLAPSE_SIGMAS * COLLAPSE_SIGMAS).exp() {
                // A fix the gate let in (it had been refusing them for a while) that no
                // particle explains: the cloud is lost; spread it towards the fix.
                let sd = p.respread_pos_sd_m.max(0.5 * dx.hypot(dy));
                respread(&mut cloud, &w, &mut parent, sd, None, &g_rbias, (points[k].floor == first.floor).then_some(walls), &mut rng);
                w.iter_mut().for_each(|x| *x = 1.0 / np as f64);
                stats.respreads += 1;
            }
            for (q, wi) in cloud.iter().zip(w.iter_mut()) {
                *wi *= (1.0 - p.outlier_share) * lik(q) + p.outlier_share;
            }
            if gnss {
                // Each particle's bias filter takes the fix in (Rao-Blackwellised: the bias is
                // linear and Gaussian given the particle's path).
                let gain = pb / s_var;
                for q in cloud.iter_mut() {
                    q.ge += gain * (z.east_m - q.e - q.ge);
                    q.gn += gain * (z.north_m - q.n - q.gn);
                }
                pb *= 1.0 - gain;
            }
            accepted[m] = true;
            effective_sd_m[m] = Some(var.sqrt());
        }
        normalize(&mut w);
        if 1.0 / w.iter().map(|x| x * x).sum::<f64>() < 0.5 * np as f64 {
            systematic_resample(&mut cloud, &mut w, &mut parent, rng.random::<f64>());
        }
        if smooth {
            history.push(cloud.iter().zip(&parent).map(|(q, &pa)| (q.e as f32, q.n as f32, pa)).collect());
        }
        estimates.push(estimate(points[k].t, scale_at(k), &cloud, &w));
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
    stats.plan_trust = plan_trust(stats.steps_contradicted, stats.steps_on_plan, p);
    stats.walked_after_m = walked(&estimates);
    (Fusion { estimates, accepted, gated, effective_sd_m, jumps }, stats)
}

/// How much to trust a match whose walls stopped most of the cloud on `contradicted` of
/// `on_plan` steps. A walk that agrees with its plan loses a few particles at a time (those
/// drifting into a wall); a plan that is misplaced, or a cloud in the wrong part of it, stops
/// most of the cloud step after step. The share is judged by its Wilson lower bound (z 1.645),
/// so a short walk needs more contradicted steps than a long one before its match is doubted:
/// the evidence decides, not one step. On the 27 MSFT paths with their own plans the bound is
/// at most 0.24 (6 of 14 steps); with the plans moved 2–4 m, paths the walls then drag 10–20 m
/// off reach 0.36–0.56 (defaults chosen leave-one-floor-out, docs/corrections.md).
pub fn plan_trust(contradicted: usize, on_plan: usize, p: &ParticleParams) -> f64 {
    if on_plan == 0 {
        return 1.0;
    }
    let lb = wilson_lower(contradicted as f64, on_plan as f64, 1.645);
    let (c0, c1) = (p.trust_full_below, p.trust_none_above);
    if c1 <= c0 {
        return if lb <= c0 { 1.0 } else { 0.0 };
    }
    ((c1 - lb) / (c1 - c0)).clamp(0.0, 1.0)
}

/// Lower end of the Wilson score interval for `k` successes in `n` trials.
fn wilson_lower(k: f64, n: f64, z: f64) -> f64 {
    let ph = k / n;
    let z2 = z * z;
    ((ph + z2 / (2.0 * n) - z * (ph * (1.0 - ph) / n + z2 / (4.0 * n * n)).sqrt()) / (1.0 + z2 / n)).max(0.0)
}

/// Weights summing to one (all equal when none is left).
fn normalize(w: &mut [f64]) {
    let sum: f64 = w.iter().sum();
    if sum > 0.0 && sum.is_finite() {
        w.iter_mut().for_each(|x| *x /= sum);
    } else {
        let u = 1.0 / w.len().max(1) as f64;
        w.iter_mut().for_each(|x| *x = u);
    }
}

/// Replace the cloud by particles drawn from it by weight, each moved by `pos_sd_m` per axis
/// (only across `heading`, radians, when given: sideways to a step that could not be taken,
/// as a move back would only delay it) and its heading bias by `g_bias`. With `walls`, a
/// move that would cross one is drawn again (at most thrice, else the particle stays): on
/// the MSFT plans, moves through walls put the cloud in shops and outside the building
/// (F8 fused 1.94 -> 2.17 m). `parent` composes (a particle's parent stays the point before's
/// index, for the smoothing's ancestry).
#[allow(clippy::too_many_arguments)]
fn respread(
    cloud: &mut Vec<Particle>,
    w: &[f64],
    parent: &mut [u32],
    pos_sd_m: f64,
    heading: Option<f64>,
    g_bias: &Normal<f64>,
    walls: Option<&Walls>,
    rng: &mut rand::rngs::SmallRng,
) {
    let mut wn = w.to_vec();
    normalize(&mut wn);
    let mut idx: Vec<u32> = (0..cloud.len() as u32).collect();
    systematic_resample(cloud, &mut wn, &mut idx, rng.random::<f64>());
    let before = parent.to_vec();
    for (pa, &j) in parent.iter_mut().zip(&idx) {
        *pa = before[j as usize];
    }
    let g = Normal::new(0.0, pos_sd_m.max(1e-9)).unwrap_or_else(|_| Normal::new(0.0, 1e-9).expect("positive sd"));
    for q in cloud.iter_mut() {
        for _ in 0..3 {
            let d = g.sample(rng);
            let to = match heading {
                // Along the unit vector across the heading (east cos h, north −sin h).
                Some(h) => (q.e + d * h.cos(), q.n - d * h.sin()),
                None => (q.e + d, q.n + g.sample(rng)),
            };
            if !walls.is_some_and(|w| w.crosses((q.e, q.n), to)) {
                (q.e, q.n) = to;
                break;
            }
        }
        q.bias += g_bias.sample(rng);
    }
}

/// Weighted mean and covariance (xx, yy, xy) of the positions.
fn moments(cloud: &[Particle], w: &[f64]) -> (f64, f64, (f64, f64, f64)) {
    predicted_moments(cloud, w, |q| (q.e, q.n))
}

/// Weighted mean and covariance (xx, yy, xy) of what the particles predict (`pred`).
fn predicted_moments(cloud: &[Particle], w: &[f64], pred: impl Fn(&Particle) -> (f64, f64)) -> (f64, f64, (f64, f64, f64)) {
    let (mut e, mut n) = (0.0, 0.0);
    for (q, wi) in cloud.iter().zip(w) {
        let (qe, qn) = pred(q);
        e += wi * qe;
        n += wi * qn;
    }
    let (mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0);
    for (q, wi) in cloud.iter().zip(w) {
        let (qe, qn) = pred(q);
        xx += wi * (qe - e).powi(2);
        yy += wi * (qn - n).powi(2);
        xy += wi * (qe - e) * (qn - n);
    }
    (e, n, (xx, yy, xy))
}

fn estimate(t: f64, scale: f64, cloud: &[Particle], w: &[f64]) -> Estimate {
    let (e, n, (xx, yy, _)) = moments(cloud, w);
    let bias: f64 = cloud.iter().zip(w).map(|(q, wi)| wi * q.bias).sum();
    let f: f64 = cloud.iter().zip(w).map(|(q, wi)| wi * q.f).sum();
    Estimate { t, east_m: e, north_m: n, heading_bias_deg: bias.to_degrees(), scale: scale * f, pos_sd_m: ((xx + yy) / 2.0).max(0.0).sqrt() }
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
            if te < 29.0 {
                te += step
            } else {
                tn += step
            }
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
        let (f, stats) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        let err = max_err(&f.estimates, &truth);
        assert!(pdr_err > 6.0, "the PDR leaves the corridor: {pdr_err:.1} m");
        // The turn's position along the corridor is known only to the scale: within 3.5 m.
        assert!(err < 3.5, "max error {err:.2} m (PDR {pdr_err:.2} m), {stats:?}");
        assert!(stats.steps_constrained > 10 && stats.steps_through_walls == 0, "{stats:?}");
        // A walk that agrees with its plan keeps the whole match.
        assert!(stats.steps_on_plan == 80 && stats.contradicted_share() < 0.2 && stats.plan_trust == 1.0, "{stats:?}");
        // Every smoothed point is inside the corridor.
        assert!(f.estimates.iter().all(|e| e.east_m <= 30.2 && (e.north_m <= 2.2 || e.east_m >= 27.8)));
        // The same inputs give the same track.
        assert_eq!(match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts).0, f);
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
        let (f, _) = match_plan(&pdr, &meas, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert!(f.gated[20] && !f.accepted[20]);
        assert!(f.accepted.iter().filter(|a| **a).count() >= 38);
        let err = max_err(&f.estimates, &truth);
        assert!(err < 1.5, "max error with fixes {err:.2} m");
        // Forward only: each estimate uses what came before it.
        let (a, _) = match_plan(&pdr, &meas, &[], &walls, &ParticleParams::default(), gate, Smoothing::ForwardOnly);
        let (b, _) = match_plan(&pdr, &meas[..10], &[], &walls, &ParticleParams::default(), gate, Smoothing::ForwardOnly);
        assert_eq!(a.estimates[..20], b.estimates[..20]);
    }

    /// A corridor 300 m long, 2 m wide, walked due east at 1.4 m/s for 200 s (the PDR is
    /// right); GNSS at 1 Hz claiming 3 m, each fix `ahead(s)` metres ahead of the truth along
    /// the corridor (where the walls cannot refute it) at second `s`.
    fn a_long_corridor_with_gnss(ahead: impl Fn(usize) -> f64) -> (Fusion, Vec<(f64, f64)>) {
        let walls = Walls::new(
            [(0.0, 0.0, 300.0, 0.0), (0.0, 2.0, 300.0, 2.0), (0.0, 0.0, 0.0, 2.0), (300.0, 0.0, 300.0, 2.0)].iter().map(|&(a, b, c, d)| [a, b, c, d]).collect(),
        );
        let truth: Vec<(f64, f64)> = (0..=400).map(|i| (1.0 + 0.7 * i as f64, 1.0)).collect();
        let pdr: Vec<_> = truth.iter().enumerate().map(|(i, &(e, n))| pt(i as f64 * 0.5, e, n)).collect();
        let meas: Vec<Measurement> =
            (1..200).map(|s| Measurement { t: s as f64, east_m: truth[2 * s].0 + ahead(s), north_m: 1.0, sd_m: 3.0, gate: true, source: 0 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        (match_plan(&pdr, &meas, &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts).0, truth)
    }

    /// The long corridor with fixes on the truth, until at 60 s the receiver jumps 25 m ahead
    /// and stays there (until `back_at` seconds, if given).
    fn a_receiver_that_jumps_ahead(back_at: Option<usize>) -> (Fusion, Vec<(f64, f64)>) {
        a_long_corridor_with_gnss(|s| if s >= 60 && back_at.is_none_or(|b| s < b) { 25.0 } else { 0.0 })
    }

    #[test]
    fn a_receiver_that_jumps_and_stays_does_not_take_the_walker_with_it() {
        // Measured: max error 1.80 m, 1.12 m until 125 s; the jump was taken at 91 s. With
        // the jump taken off the later fixes instead of into the receiver's bias (before the
        // map matcher had one): 6.91 m and 3.3 m. Without the receiver-jump rule the gate
        // reopened after 30 s, the cloud was re-spread towards the fixes and the track was
        // 24.9 m ahead.
        let (f, truth) = a_receiver_that_jumps_ahead(None);
        let err = max_err(&f.estimates, &truth);
        let jumps: Vec<usize> = (0..f.jumps.len()).filter(|&i| f.jumps[i]).collect();
        assert_eq!(jumps.len(), 1, "{jumps:?}");
        // The fixes of the jump before it was taken were refused.
        assert!((59..jumps[0]).all(|i| f.gated[i]), "jump taken at fix {}", jumps[0]);
        assert!(err < 3.0, "max error {err:.2} m");
        let early = max_err(&f.estimates[..250], &truth[..250]);
        assert!(early < 2.0, "max error until 125 s {early:.2} m");
    }

    #[test]
    fn a_receiver_that_jumps_back_is_followed_back() {
        // Measured: max error 2.52 m (4.88 m with the jump taken off the later fixes, 25.2 m
        // without the rule); the jumps were taken at 91 s and 181 s, when the gate reopened
        // 30 s after each.
        let (f, truth) = a_receiver_that_jumps_ahead(Some(150));
        let err = max_err(&f.estimates, &truth);
        let jumps: Vec<usize> = (0..f.jumps.len()).filter(|&i| f.jumps[i]).collect();
        assert_eq!(jumps.len(), 2, "{jumps:?}");
        assert!(err < 4.0, "max error {err:.2} m");
    }

    /// The long corridor with a receiver 8 m ahead of the walker from the first fix on,
    /// claiming 3 m: 200 fixes that agree with each other, and the walls cannot refute them.
    /// They are one biased receiver, not 200 independent witnesses: the walker's start is
    /// known (the first checkpoint), the receiver's bias is not, so the offset is the bias.
    /// Measured: max error 0.55 m; 15.5 m when the map matcher took the fixes as
    /// independent (before it had the GNSS bias).
    #[test]
    fn a_receiver_biased_from_the_start_weighs_as_one_witness_not_two_hundred() {
        let (f, truth) = a_long_corridor_with_gnss(|_| 8.0);
        let err = max_err(&f.estimates, &truth);
        assert!(f.accepted.iter().filter(|a| **a).count() > 150, "the fixes are used");
        assert!(err < 3.0, "max error {err:.2} m");
    }

    #[test]
    fn a_step_every_particle_would_block_goes_through() {
        // A wall across the whole walk: the plan is wrong (or a door is missing).
        let walls = Walls::new(vec![[5.0, -100.0, 5.0, 100.0]]);
        let pdr: Vec<_> = (0..=20).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 0.0)).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, stats) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert!(stats.steps_through_walls >= 1, "{stats:?}");
        // The collapse is a contradicted step, but one of 20 is no evidence against the plan.
        assert!(stats.steps_contradicted >= 1 && stats.plan_trust == 1.0, "{stats:?}");
        // Past the wall, though behind the PDR's 14 m: until the step that every particle
        // would block, the ones with short steps are the survivors.
        assert!(f.estimates.last().is_some_and(|e| e.east_m > 6.0), "{:?}", f.estimates.last());
    }

    /// A walk due east through north–south walls 1 m apart without a door: a plan the walk
    /// contradicts (misplaced, or another floor's). Most steps cross a wall whatever the
    /// particle, so the cloud is stopped again and again.
    fn rooms() -> (Walls, Vec<TrackPoint>) {
        let edges = (1..=30).map(|i| [i as f64, -20.0, i as f64, 20.0]).collect();
        let pdr = (0..=40).map(|i| pt(i as f64 * 0.5, 0.3 + 0.7 * i as f64, 0.0)).collect();
        (Walls::new(edges), pdr)
    }

    #[test]
    fn a_short_walk_is_the_mean_of_four_clouds() {
        let (walls, pdr, _) = corridor();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, _) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        let one: Vec<Fusion> = (1..=4)
            .map(|seed| match_plan(&pdr, &[], &[], &walls, &ParticleParams { seed, runs: 1, ..ParticleParams::default() }, gate, Smoothing::Rts).0)
            .collect();
        assert!(one.windows(2).any(|w| w[0].estimates != w[1].estimates), "the seeds differ");
        for (k, e) in f.estimates.iter().enumerate() {
            let east = one.iter().map(|m| m.estimates[k].east_m).sum::<f64>() / 4.0;
            let north = one.iter().map(|m| m.estimates[k].north_m).sum::<f64>() / 4.0;
            assert!((e.east_m - east).abs() < 1e-9 && (e.north_m - north).abs() < 1e-9, "point {k}");
            // The σ holds each cloud's own spread and theirs about the mean.
            let sd2 = one.iter().map(|m| m.estimates[k].pos_sd_m.powi(2)).sum::<f64>() / 4.0;
            let about = one.iter().map(|m| (m.estimates[k].east_m - east).powi(2) + (m.estimates[k].north_m - north).powi(2)).sum::<f64>() / 8.0;
            assert!((e.pos_sd_m.powi(2) - (sd2 + about)).abs() < 1e-9, "point {k}");
        }
    }

    #[test]
    fn a_walk_past_the_budget_gets_one_cloud() {
        // 2001 points × 1000 particles: twice one cloud's share of the budget is past it.
        let pdr: Vec<TrackPoint> = (0..=2000).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 1.0)).collect();
        let walls = Walls::new(vec![[-1.0, 0.0, 2000.0, 0.0]]);
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, _) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::ForwardOnly);
        let (one, _) = match_plan(&pdr, &[], &[], &walls, &ParticleParams { runs: 1, ..ParticleParams::default() }, gate, Smoothing::ForwardOnly);
        assert_eq!(f, one);
    }

    #[test]
    fn a_plan_the_walk_contradicts_is_not_trusted() {
        let (walls, pdr) = rooms();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (_, stats) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert_eq!(stats.steps_on_plan, 40, "{stats:?}");
        // 32 of 40 steps contradicted (the four clouds' mean; seed 1's cloud alone 33 or more).
        assert!(stats.contradicted_share() >= 0.75 && stats.plan_trust == 0.0, "{stats:?}");
    }

    #[test]
    fn the_trust_needs_more_contradicted_steps_on_a_short_walk() {
        let p = ParticleParams::default();
        // A consistent walk, and one contradicted step in twenty: kept whole.
        assert_eq!(plan_trust(0, 100, &p), 1.0);
        assert_eq!(plan_trust(1, 20, &p), 1.0);
        assert_eq!(plan_trust(0, 0, &p), 1.0);
        // Nearly every step contradicted: not kept.
        assert_eq!(plan_trust(95, 100, &p), 0.0);
        // The same share, 43 %, on 14 and on 140 steps: the long walk is surer evidence (the
        // short one is kept whole: 6 of 14 is the most an MSFT path with its own plan shows).
        let (short, long) = (plan_trust(6, 14, &p), plan_trust(60, 140, &p));
        assert!(short == 1.0 && long == 0.0, "{short} {long}");
        assert!(plan_trust(50, 140, &p) > 0.0 && plan_trust(50, 140, &p) < 1.0);
        // Trust falls as the share grows.
        let t: Vec<f64> = (0..=100).map(|k| plan_trust(k, 100, &p)).collect();
        assert!(t.windows(2).all(|w| w[1] <= w[0]) && t.iter().all(|x| (0.0..=1.0).contains(x)));
    }

    #[test]
    fn walls_hold_only_on_the_plans_floor() {
        // The same wall across the walk, but the walk is a floor up by then.
        let walls = Walls::new(vec![[5.0, -100.0, 5.0, 100.0]]);
        let pdr: Vec<_> = (0..=20).map(|i| TrackPoint { floor: Some(if i < 3 { 0 } else { 1 }), ..pt(i as f64 * 0.5, 0.7 * i as f64, 0.0) }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let (f, stats) = match_plan(&pdr, &[], &[], &walls, &ParticleParams::default(), gate, Smoothing::Rts);
        assert_eq!((stats.steps_constrained, stats.steps_through_walls, stats.respreads), (0, 0, 0), "{stats:?}");
        assert!(f.estimates.last().is_some_and(|e| (e.east_m - 14.0).abs() < 2.0), "{:?}", f.estimates.last());
    }

    #[test]
    fn the_walls_do_not_walk_the_walk_short_and_the_walkers_scale_is_taken() {
        let (walls, pdr, truth) = corridor();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let p = ParticleParams::default();
        let (f, stats) = match_plan(&pdr, &[], &[], &walls, &p, gate, Smoothing::Rts);
        // Not shorter (a free scale per particle lost 10 % and more of a walk to the walls);
        // the matched path zigzags a little where the walls push the cloud (measured +5.4 %).
        let change = stats.walked_after_m / stats.walked_before_m - 1.0;
        assert!(change > -0.02 && change < 0.07, "walked {:.1} m, matched {:.1} m", stats.walked_before_m, stats.walked_after_m);
        // The PDR's steps are 10 % short; with a walker's scale of 1/0.9 (say from fixes)
        // the matched walk ends where the truth does.
        let scale = vec![1.0 / 0.9; pdr.len()];
        let (g, _) = match_plan(&pdr, &[], &scale, &walls, &p, gate, Smoothing::Rts);
        let end_err = |f: &Fusion| f.estimates.last().zip(truth.last()).map_or(f64::INFINITY, |(e, t)| (e.east_m - t.0).hypot(e.north_m - t.1));
        assert!(end_err(&g) < 1.0 && end_err(&f) > 1.5, "end errors {:.2} m scaled, {:.2} m not", end_err(&g), end_err(&f));
        assert!(max_err(&g.estimates, &truth) < max_err(&f.estimates, &truth), "the right scale must help");
        assert!(g.estimates.iter().all(|e| (e.scale - 1.0 / 0.9).abs() < 0.1), "estimates carry the scale");
    }

    #[test]
    fn a_door_beside_a_tight_cloud_is_found_by_a_re_spread() {
        // A corridor 2 m wide, closed at x = 10 but for a 0.4 m door at its north edge; the
        // PDR walks its middle, and the cloud is too tight to find the door by itself.
        let walls = Walls::new(vec![[0.0, 0.0, 30.0, 0.0], [0.0, 2.0, 30.0, 2.0], [0.0, 0.0, 0.0, 2.0], [10.0, 0.0, 10.0, 1.6]]);
        let pdr: Vec<_> = (0..=28).map(|i| pt(i as f64 * 0.5, 1.0 + 0.7 * i as f64, 1.0)).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let p = ParticleParams {
            init_pos_sd_m: 0.05,
            init_heading_bias_sd_deg: 1.0,
            heading_rw_deg: 0.1,
            step_pos_sd_m: 0.01,
            step_len_sd: 0.01,
            ..ParticleParams::default()
        };
        let (f, stats) = match_plan(&pdr, &[], &[], &walls, &p, gate, Smoothing::Rts);
        assert!(stats.respreads >= 1 && stats.steps_through_walls == 0, "{stats:?}");
        let end = f.estimates.last().expect("estimates");
        assert!(end.east_m > 15.0 && end.north_m > 0.0 && end.north_m < 2.0, "{end:?}");
        // Without the re-spread the step goes through the wall.
        let (_, stuck) = match_plan(&pdr, &[], &[], &walls, &ParticleParams { respread_pos_sd_m: 1e-6, ..p }, gate, Smoothing::Rts);
        assert!(stuck.steps_through_walls >= 1, "{stuck:?}");
    }

    #[test]
    fn fixes_no_particle_explains_re_spread_the_cloud_towards_them() {
        // No walls in the way; the PDR walks along y = 0, fixes say y = 12 from t = 5 s on
        // (the gate refuses them for 5 s, then lets them in: the cloud is lost).
        let walls = Walls::new(vec![[-50.0, 50.0, 50.0, 50.0]]);
        let pdr: Vec<_> = (0..=60).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 0.0)).collect();
        let meas: Vec<Measurement> =
            (10..=60).step_by(2).map(|k| Measurement { t: pdr[k].t, east_m: pdr[k].east_m, north_m: 12.0, sd_m: 2.0, gate: true, source: 1 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 5.0 };
        // A compass the cloud trusts (2° spread): it stays tight, far from every fix.
        let p = ParticleParams { init_heading_bias_sd_deg: 2.0, heading_rw_deg: 0.2, ..ParticleParams::default() };
        let (f, stats) = match_plan(&pdr, &meas, &[], &walls, &p, gate, Smoothing::ForwardOnly);
        assert!(stats.respreads >= 1, "{stats:?}");
        let end = f.estimates.last().expect("estimates");
        assert!((end.north_m - 12.0).abs() < 3.0, "{end:?}");
    }
}
