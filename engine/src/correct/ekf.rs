//! Extended Kalman filter over the PDR steps, with Rauch–Tung–Striebel smoothing.
//!
//! State `x = [east, north, heading bias (rad), step-length scale, GNSS bias east, north,
//! WiFi bias east, north]`.
//! Each PDR step (its displacement's length `L` and heading `h`, taken from the PDR track)
//! predicts `east += s·L·sin(h + b)`, `north += s·L·cos(h + b)`; heading bias and scale are
//! random walks. GNSS errors are correlated over tens of seconds (indoors: metres of slowly
//! wandering bias), so a GNSS fix measures position + a first-order Gauss–Markov bias;
//! treating 1 Hz fixes as independent would let a biased minute of fixes drag the track.
//! WiFi fixes likewise carry a bias: where the radio map has no point near the walker, kNN
//! lands consistently on the nearest mapped area. Checkpoint fixes measure position alone.
//! Every fix but a checkpoint passes a Mahalanobis gate, and inside it counts less the farther
//! it lands from the prediction (Student-t noise, `robust_dof`), rather than fully up to the gate.
//! A source's noise is not taken at its word: per source, the fixes' innovations (how far
//! each lands from where the filter expected it, beyond what the filter's own uncertainty
//! explains) are averaged over its last ~20 fixes, and a source whose fixes scatter more
//! than they claim has its noise raised to what they show, and its bias allowed to wander
//! as far (innovation-based adaptive estimation; GNSS bias only: on WiFi it cost IPIN
//! 0.14 m). Indoor GNSS that claims 8 m while scattering 20 m then weighs as 20 m. Fixes
//! the gate refused do not count, so a multipath jump cannot widen its own gate.
//! A GNSS fix's claimed error is taken as error that may persist, not as fresh noise each
//! second: indoors a receiver is off by much the same metres for minutes (IPIN: fixes
//! claiming 15 m sit ~10 m off one way for the whole basement), so the GNSS bias may be as
//! large as the fixes claim (`gnss_bias_from_claim`), and a minute of 1 Hz fixes weighs as
//! about one fix, not sixty.
//! A receiver can also jump to a new offset and stay there (indoors: fixes 20–40 m off that
//! still claim 8 m; [`super::receiver_jump`]). GNSS fixes landing over 10 m (plus 0.2 m/s)
//! from where the last admitted fix lay relative to the track are refused while that lasts;
//! a reflection ends within seconds. Held for 20 s, the new offset is taken as the
//! receiver's bias (its variance raised by the jump, its correlation time 300 s from then
//! on), so the fixes after it steer the track's shape more than its place; the fix is
//! reported as a `receiver_jump`.
//! A source whose fixes came back before that flips rather than jumps (a reflection, or
//! noise between two levels), and for a minute its fixes are left to the gate and scatter.
//! Uploaded sessions are smoothed backwards (RTS); live ones are not.

use super::receiver_jump::{JumpWatch, Look};
use crate::track::TrackPoint;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

type Mat6 = SMatrix<f64, 8, 8>;
type Vec6 = SVector<f64, 8>;
type Mat2x6 = SMatrix<f64, 2, 8>;
use serde::{Deserialize, Serialize};

/// Filter tuning; defaults measured on the IPIN training trials (docs/corrections.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EkfParams {
    /// Start position uncertainty (the first checkpoint), metres per axis.
    pub init_pos_sd_m: f64,
    /// Start heading-bias uncertainty, degrees (compass offset left after the PDR).
    pub init_heading_bias_sd_deg: f64,
    /// Start step-length scale uncertainty (1 = the PDR's model).
    pub init_scale_sd: f64,
    /// Position noise per step beyond the modelled errors, metres per axis.
    pub step_pos_sd_m: f64,
    /// Heading-bias random walk per step, degrees (gyro drift, compass offset changes).
    pub heading_rw_deg: f64,
    /// Scale random walk per step (pace changes).
    pub scale_rw: f64,
    /// The scale is kept within this band after every update.
    pub scale_band: (f64, f64),
    /// GNSS bias: standard deviation per axis (m) and correlation time (s).
    pub gnss_bias_sd_m: f64,
    pub gnss_bias_tau_s: f64,
    /// The GNSS bias's variance is at least this times the newest fix's claimed variance
    /// (0: the fixed `gnss_bias_sd_m` alone). 1 = a fix's claimed error may be all bias.
    pub gnss_bias_from_claim: f64,
    /// The GNSS bias's correlation time once the receiver has jumped to a new offset and
    /// stayed there (a receiver indoors holds such an offset for minutes), seconds.
    pub gnss_bias_tau_after_jump_s: f64,
    /// WiFi bias: standard deviation per axis (m) and correlation time (s). σ 1.5 m, chosen
    /// leave one IPIN trial out of 3 / 1.5 / 0.75 / 0.3 (docs/corrections.md): at 3 m the
    /// fixes' disagreement with a drifting PDR was taken for a bias for minutes.
    pub wifi_bias_sd_m: f64,
    pub wifi_bias_tau_s: f64,
    /// Uploaded sessions with both GNSS and WiFi fixes: scale `heading_rw_deg` to what the
    /// walk's fixes make most likely ([`super::drift_fit`]).
    pub fit_drift: bool,
    /// Robust updates: a gated fix's noise is taken as Student-t with this many degrees of
    /// freedom, so a fix far from the prediction counts less, smoothly, instead of fully until
    /// the gate refuses it (0: Gaussian, the gate alone). 4, the usual textbook choice, not
    /// fitted (1, 4 and 16 gave the same IPIN and MSFT figures; docs/corrections.md).
    pub robust_dof: f64,
}

impl Default for EkfParams {
    fn default() -> Self {
        EkfParams {
            init_pos_sd_m: 1.0,
            init_heading_bias_sd_deg: 10.0,
            init_scale_sd: 0.1,
            step_pos_sd_m: 0.08,
            heading_rw_deg: 0.4,
            scale_rw: 0.003,
            scale_band: (0.6, 1.5),
            gnss_bias_sd_m: 3.0,
            gnss_bias_tau_s: 60.0,
            gnss_bias_from_claim: 1.0,
            gnss_bias_tau_after_jump_s: 300.0,
            wifi_bias_sd_m: 1.5,
            wifi_bias_tau_s: 120.0,
            fit_drift: true,
            robust_dof: 4.0,
        }
    }
}

/// Backward smoothing or not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Smoothing {
    /// Uploaded sessions: forward filter, then RTS backward pass.
    #[default]
    Rts,
    /// Live sessions: each position uses only what came before it.
    ForwardOnly,
}

/// A position measurement in the track's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub t: f64,
    pub east_m: f64,
    pub north_m: f64,
    /// Standard deviation per axis, metres.
    pub sd_m: f64,
    /// Apply the innovation gate (checkpoints are not gated).
    pub gate: bool,
    /// Which source it is (gates reopen per source): 0 GNSS, 1 WiFi, 2 checkpoint.
    pub source: u8,
}

/// One state estimate (at a track point).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub t: f64,
    pub east_m: f64,
    pub north_m: f64,
    pub heading_bias_deg: f64,
    pub scale: f64,
    /// √(mean of the two position variances), metres.
    pub pos_sd_m: f64,
}

/// Filter output: one estimate per track point, and which measurements were used.
#[derive(Debug, Clone, PartialEq)]
pub struct Fusion {
    pub estimates: Vec<Estimate>,
    /// Per measurement (input order): used by the filter.
    pub accepted: Vec<bool>,
    /// Per measurement: refused by the innovation gate.
    pub gated: Vec<bool>,
    /// Per measurement used: the standard deviation per axis the filter gave it, metres.
    pub effective_sd_m: Vec<Option<f64>>,
    /// Per measurement: a GNSS fix at which the receiver jumped to a new offset.
    pub jumps: Vec<bool>,
}

/// Gate settings the filter applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    pub chi2: f64,
    pub reopen_after_s: f64,
}

fn step_of(a: &TrackPoint, b: &TrackPoint) -> (f64, f64) {
    let (de, dn) = (b.east_m - a.east_m, b.north_m - a.north_m);
    (de.hypot(dn), de.atan2(dn))
}

/// The innovation gate over a run: per source, the time of the first refusal since the
/// last accepted fix (after `reopen_after_s` of refusals the filter, not the source, is
/// probably lost, and the next fix is let in).
#[derive(Debug, Default)]
pub(super) struct GateState {
    refused_since: [Option<f64>; 3],
}

impl GateState {
    /// Whether measurement `z`, at squared Mahalanobis distance `d2`, is let in (the
    /// gate's clock runs on).
    pub(super) fn admit(&mut self, gate: &Gate, z: &Measurement, d2: f64) -> bool {
        let src = (z.source as usize).min(2);
        let ok = self.would_admit(gate, z, d2);
        if ok {
            self.refused_since[src] = None;
        } else {
            self.refused_since[src].get_or_insert(z.t);
        }
        ok
    }

    /// Whether `z` would be let in, the gate's clock left as it is.
    pub(super) fn would_admit(&self, gate: &Gate, z: &Measurement, d2: f64) -> bool {
        if !(z.gate && d2 > gate.chi2) {
            return true;
        }
        let since = self.refused_since[(z.source as usize).min(2)].unwrap_or(z.t);
        z.t - since > gate.reopen_after_s
    }
}

/// Measurement indices per track point: each goes to the point nearest in time, in time order.
pub(super) fn buckets(points: &[TrackPoint], meas: &[Measurement]) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut order: Vec<usize> = (0..meas.len()).collect();
    order.sort_by(|&a, &b| meas[a].t.total_cmp(&meas[b].t));
    let nearest = |t: f64| {
        let i = points.partition_point(|q| q.t <= t);
        if i == 0 {
            0
        } else if i >= n {
            n - 1
        } else if t - points[i - 1].t <= points[i].t - t {
            i - 1
        } else {
            i
        }
    };
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &m in &order {
        buckets[nearest(meas[m].t)].push(m);
    }
    buckets
}

/// Weight of each new fix in a source's scatter estimate (≈ the last 20 fixes).
const SCATTER_WEIGHT: f64 = 0.05;
/// One fix's excess is capped here (m² per axis): a single wild fix should not silence a
/// source, only a run of them.
const SCATTER_CAP_M2: f64 = 30.0 * 30.0;
/// Fixes a source needs before its scatter overrides its claim.
const SCATTER_MIN_FIXES: usize = 5;

/// Per learning source (GNSS, WiFi; checkpoints are truth and learn nothing): what its
/// fixes' scatter says their variance per axis is, m².
#[derive(Debug, Default)]
pub(super) struct Scatter {
    var_m2: [f64; 2],
    fixes: [usize; 2],
}

impl Scatter {
    /// The slot of a source that learns its scatter: 0 GNSS, 1 WiFi.
    fn slot(source: u8) -> Option<usize> {
        (source < 2).then_some(usize::from(source))
    }

    /// What the source's fixes have shown, once it has enough of them.
    pub(super) fn learned_m2(&self, source: u8) -> Option<f64> {
        Self::slot(source).filter(|&s| self.fixes[s] >= SCATTER_MIN_FIXES).map(|s| self.var_m2[s])
    }

    /// The variance to use for a fix claiming `claimed_m2`: the claim, or what the
    /// source's earlier fixes showed if that is more.
    pub(super) fn variance(&self, source: u8, claimed_m2: f64) -> f64 {
        self.learned_m2(source).map_or(claimed_m2, |v| claimed_m2.max(v))
    }

    /// The GNSS bias's variance per axis to decay towards: its prior `prior_m2`, or as far
    /// as the receiver's fixes have scattered, or the newest fix's claim share
    /// (`claimed_bias_m2`), whichever is most. A source that scatters more than its prior
    /// bias allows may be that far off for a while too.
    pub(super) fn gnss_bias_m2(&self, prior_m2: f64, claimed_bias_m2: f64) -> f64 {
        prior_m2.max(self.learned_m2(0).unwrap_or(0.0)).max(claimed_bias_m2)
    }

    /// Learn from a fix's innovation `y` whose predicted covariance (without the fix's
    /// noise) is `hph`.
    pub(super) fn learn(&mut self, source: u8, y: &Vector2<f64>, hph: &Matrix2<f64>, claimed_m2: f64) {
        let Some(s) = Self::slot(source) else { return };
        let excess = ((y.norm_squared() - hph.trace()) / 2.0).clamp(0.0, SCATTER_CAP_M2);
        self.var_m2[s] = if self.fixes[s] == 0 { excess.max(claimed_m2) } else { (1.0 - SCATTER_WEIGHT) * self.var_m2[s] + SCATTER_WEIGHT * excess };
        self.fixes[s] += 1;
    }
}

/// Run the filter over `points` (the PDR track) with `meas` (any order).
pub fn fuse(points: &[TrackPoint], meas: &[Measurement], p: &EkfParams, gate: Gate, smoothing: Smoothing) -> Fusion {
    run(points, meas, p, gate, smoothing, None)
}

/// Fraction of fixes taken as outliers in [`log_likelihood`], and their density (uniform
/// over a 100 m square, per m²): a fix far from the track costs a fixed amount, not more the
/// farther it is, so a few wild fixes do not decide how much a source is trusted.
const OUTLIER_SHARE: f64 = 0.05;
const OUTLIER_DENSITY: f64 = 1e-4;

/// How likely the fixes are under the filter (forward pass; each fix's density under the
/// prediction before it, a Gaussian mixed with a uniform outlier density), natural log.
/// Comparing it between noise settings tells which one the walk's fixes support.
pub fn log_likelihood(points: &[TrackPoint], meas: &[Measurement], p: &EkfParams, gate: Gate) -> f64 {
    let mut ll = 0.0;
    run(points, meas, p, gate, Smoothing::ForwardOnly, Some(&mut ll));
    ll
}

fn run(points: &[TrackPoint], meas: &[Measurement], p: &EkfParams, gate: Gate, smoothing: Smoothing, mut ll: Option<&mut f64>) -> Fusion {
    let n = points.len();
    let mut accepted = vec![false; meas.len()];
    let mut gated = vec![false; meas.len()];
    let mut effective_sd_m = vec![None; meas.len()];
    if n == 0 {
        return Fusion { estimates: Vec::new(), accepted, gated, effective_sd_m, jumps: vec![false; meas.len()] };
    }
    let buckets = buckets(points, meas);

    let d2r = std::f64::consts::PI / 180.0;
    let mut x = Vec6::from_column_slice(&[points[0].east_m, points[0].north_m, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    let gb2 = p.gnss_bias_sd_m.powi(2);
    let wb2 = p.wifi_bias_sd_m.powi(2);
    let mut pm = Mat6::from_diagonal(&Vec6::from_column_slice(&[
        p.init_pos_sd_m.powi(2),
        p.init_pos_sd_m.powi(2),
        (p.init_heading_bias_sd_deg * d2r).powi(2),
        p.init_scale_sd.powi(2),
        gb2,
        gb2,
        wb2,
        wb2,
    ]));
    let q = Mat6::from_diagonal(&Vec6::from_column_slice(&[
        p.step_pos_sd_m.powi(2),
        p.step_pos_sd_m.powi(2),
        (p.heading_rw_deg * d2r).powi(2),
        p.scale_rw.powi(2),
        0.0,
        0.0,
        0.0,
        0.0,
    ]));
    let smooth = smoothing == Smoothing::Rts;
    let cap = if smooth { n } else { 0 };
    let (mut xp, mut pp, mut xf, mut pf, mut fs) =
        (Vec::with_capacity(cap), Vec::with_capacity(cap), Vec::with_capacity(cap), Vec::with_capacity(cap), Vec::with_capacity(cap));
    let mut estimates = Vec::with_capacity(if ll.is_some() { 0 } else { n });
    let mut gates = GateState::default();
    let mut scatter = Scatter::default();
    // The newest GNSS fix's claimed variance per axis times `gnss_bias_from_claim`.
    let mut claimed_bias_m2 = 0.0f64;
    let mut watch = JumpWatch::default();
    let mut jumps = vec![false; meas.len()];
    let mut h_pos = Mat2x6::zeros();
    h_pos[(0, 0)] = 1.0;
    h_pos[(1, 1)] = 1.0;
    let (mut h_gnss, mut h_wifi) = (h_pos, h_pos);
    h_gnss[(0, 4)] = 1.0;
    h_gnss[(1, 5)] = 1.0;
    h_wifi[(0, 6)] = 1.0;
    h_wifi[(1, 7)] = 1.0;
    for k in 0..n {
        let mut f = Mat6::identity();
        if k > 0 {
            let (l, hd) = step_of(&points[k - 1], &points[k]);
            let th = hd + x[2];
            let (s, c) = th.sin_cos();
            let sc = x[3];
            x[0] += sc * l * s;
            x[1] += sc * l * c;
            f[(0, 2)] = sc * l * c;
            f[(0, 3)] = l * s;
            f[(1, 2)] = -sc * l * s;
            f[(1, 3)] = l * c;
            // Only a moving step adds position/heading/scale noise (a rest does not drift).
            let mut qk = if l > 1e-3 { q } else { Mat6::zeros() };
            // The GNSS bias decays towards zero with its correlation time.
            let dt = (points[k].t - points[k - 1].t).max(0.0);
            let tau = if watch.jumped() { p.gnss_bias_tau_after_jump_s } else { p.gnss_bias_tau_s };
            let phi = (-dt / tau.max(1e-3)).exp();
            f[(4, 4)] = phi;
            f[(5, 5)] = phi;
            let gb2k = scatter.gnss_bias_m2(gb2, claimed_bias_m2);
            qk[(4, 4)] = (1.0 - phi * phi) * gb2k;
            qk[(5, 5)] = (1.0 - phi * phi) * gb2k;
            x[4] *= phi;
            x[5] *= phi;
            let psi = (-dt / p.wifi_bias_tau_s.max(1e-3)).exp();
            f[(6, 6)] = psi;
            f[(7, 7)] = psi;
            qk[(6, 6)] = (1.0 - psi * psi) * wb2;
            qk[(7, 7)] = (1.0 - psi * psi) * wb2;
            x[6] *= psi;
            x[7] *= psi;
            pm = f * pm * f.transpose() + qk;
        }
        // GNSS fixes at this point may be off by as much as they claim, and may stay so:
        // the bias is at least that uncertain before they are taken in (part of the
        // prediction, so the RTS pass sees it).
        let claim = gnss_claim_m2(&buckets[k], meas);
        if let Some(c) = claim.filter(|_| p.gnss_bias_from_claim > 0.0) {
            claimed_bias_m2 = p.gnss_bias_from_claim * c;
            for i in [4, 5] {
                pm[(i, i)] = pm[(i, i)].max(claimed_bias_m2);
            }
        }
        // A receiver that jumped to a new offset and stayed there: once the filter takes such
        // a fix in, the offset is the receiver's bias, not the walker's move, so the bias may
        // be as far off as the fix lands from the prediction (likewise when it jumps back).
        let x_pred = x;
        let offset = |z: &Measurement| Vector2::new(z.east_m - x_pred[0], z.north_m - x_pred[1]);
        let mut look = Look::Gate;
        if let Some(&m) = buckets[k].iter().find(|&&m| meas[m].source == 0) {
            let z = &meas[m];
            look = watch.look(z.t, offset(z));
            if look == Look::Jumped {
                let r = Matrix2::from_diagonal_element(scatter.variance(0, claimed_m2(z)));
                let inn = innovation(z, &h_gnss, &x, &pm, &r);
                if gates.would_admit(&gate, z, inn.d2) {
                    for i in [4, 5] {
                        pm[(i, i)] += inn.y.norm_squared();
                    }
                    watch.taken();
                    jumps[m] = true;
                }
            }
        }
        if smooth {
            xp.push(x);
            pp.push(pm);
            fs.push(f);
        }
        for &m in &buckets[k] {
            let z = &meas[m];
            let claimed = claimed_m2(z);
            let r = Matrix2::from_diagonal_element(scatter.variance(z.source, claimed));
            let h = match z.source {
                0 => h_gnss,
                1 => h_wifi,
                _ => h_pos,
            };
            let Innovation { y, hph, s, si, d2 } = innovation(z, &h, &x, &pm, &r);
            let Some(mut si) = si else { continue };
            if let Some(ll) = ll.as_deref_mut() {
                let gauss = (-0.5 * d2).exp() / (2.0 * std::f64::consts::PI * s.determinant().max(1e-12).sqrt());
                *ll += ((1.0 - OUTLIER_SHARE) * gauss + OUTLIER_SHARE * OUTLIER_DENSITY).ln();
            }
            // The gate's clock runs through a held jump too.
            let admitted = gates.admit(&gate, z, d2);
            if !admitted || z.source == 0 && look == Look::Hold {
                gated[m] = true;
                continue;
            }
            // Only admitted fixes teach the scatter: a refused jump must not widen the gate
            // that refused it.
            // The likelihood is the model's own: the learned scatter, a safeguard outside it,
            // would let a setting that fits badly raise its fixes' noise and look better.
            if ll.is_none() {
                scatter.learn(z.source, &y, &hph, claimed);
            }
            let mut r = r;
            if let Some(w) = robust_weight(p.robust_dof, d2).filter(|_| z.gate) {
                r *= w;
                let Some(i) = (hph + r).try_inverse() else { continue };
                si = i;
            }
            let kg = pm * h.transpose() * si;
            x += kg * y;
            // Joseph form: stays symmetric positive definite.
            let ikh = Mat6::identity() - kg * h;
            pm = ikh * pm * ikh.transpose() + kg * r * kg.transpose();
            x[3] = x[3].clamp(p.scale_band.0, p.scale_band.1);
            accepted[m] = true;
            effective_sd_m[m] = Some(r[(0, 0)].sqrt());
            if z.source == 0 {
                watch.admitted(z.t, offset(z));
            }
        }
        if smooth {
            xf.push(x);
            pf.push(pm);
        }
        // Counting the likelihood only, nobody reads the estimates.
        if ll.is_none() {
            estimates.push(estimate(points[k].t, &x, &pm));
        }
    }
    if smooth && n > 1 {
        let mut xs = xf[n - 1];
        let mut ps = pf[n - 1];
        for k in (0..n - 1).rev() {
            let Some(ppi) = pp[k + 1].try_inverse() else {
                xs = xf[k];
                ps = pf[k];
                estimates[k] = estimate(points[k].t, &xs, &ps);
                continue;
            };
            let c = pf[k] * fs[k + 1].transpose() * ppi;
            xs = xf[k] + c * (xs - xp[k + 1]);
            ps = pf[k] + c * (ps - pp[k + 1]) * c.transpose();
            estimates[k] = estimate(points[k].t, &xs, &ps);
        }
    }
    Fusion { estimates, accepted, gated, effective_sd_m, jumps }
}

/// How much a fix's noise is raised under a Student-t noise model with `dof` degrees of freedom
/// (2 dimensions), given its squared Mahalanobis distance `d2`: the expected precision scale
/// (ν + 2) / (ν + d²) inverted, and never below 1 (a fix is not trusted more than it claims).
/// `None` when the model is off or the fix lands where expected.
fn robust_weight(dof: f64, d2: f64) -> Option<f64> {
    (dof > 0.0 && d2 > 2.0 && d2.is_finite()).then(|| (dof + d2) / (dof + 2.0))
}

/// A fix against the prediction: the innovation `y` (fix − prediction through `h`), its
/// covariance without the fix's noise `hph` and with it `s`, the inverse of `s`, and the
/// squared Mahalanobis distance (infinite when `s` is singular).
struct Innovation {
    y: Vector2<f64>,
    hph: Matrix2<f64>,
    s: Matrix2<f64>,
    si: Option<Matrix2<f64>>,
    d2: f64,
}

fn innovation(z: &Measurement, h: &Mat2x6, x: &Vec6, pm: &Mat6, r: &Matrix2<f64>) -> Innovation {
    let y = Vector2::new(z.east_m, z.north_m) - h * x;
    let hph = h * pm * h.transpose();
    let s = hph + r;
    let si = s.try_inverse();
    let d2 = si.map_or(f64::INFINITY, |si| (y.transpose() * si * y)[(0, 0)]);
    Innovation { y, hph, s, si, d2 }
}

/// The largest claimed variance of the GNSS fixes among `bucket` (indices into `meas`).
pub(super) fn gnss_claim_m2(bucket: &[usize], meas: &[Measurement]) -> Option<f64> {
    bucket.iter().filter(|&&m| meas[m].source == 0).map(|&m| claimed_m2(&meas[m])).reduce(f64::max)
}

/// A measurement's claimed variance per axis, m².
pub(super) fn claimed_m2(z: &Measurement) -> f64 {
    z.sd_m.max(0.05).powi(2)
}

fn estimate(t: f64, x: &Vec6, p: &Mat6) -> Estimate {
    Estimate { t, east_m: x[0], north_m: x[1], heading_bias_deg: x[2].to_degrees(), scale: x[3], pos_sd_m: ((p[(0, 0)] + p[(1, 1)]) / 2.0).max(0.0).sqrt() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, e: f64, n: f64) -> TrackPoint {
        TrackPoint { t, east_m: e, north_m: n, up_m: None, floor: None, heading_deg: 0.0, step_length_m: Some(0.7) }
    }

    #[test]
    fn learns_heading_bias_and_scale_from_fixes() {
        // Truth: 200 steps of 0.8 m due east. PDR: 0.7 m steps 10° north of east.
        let b = 10f64.to_radians();
        let pdr: Vec<_> = (0..=200).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64 * b.cos(), 0.7 * i as f64 * b.sin())).collect();
        let meas: Vec<_> = (1..=100).map(|i| Measurement { t: i as f64, east_m: 1.6 * i as f64, north_m: 0.0, sd_m: 1.0, gate: true, source: 0 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let f = fuse(&pdr, &meas, &EkfParams::default(), gate, Smoothing::Rts);
        let last = f.estimates.last().unwrap();
        assert!((last.east_m - 160.0).abs() < 1.5 && last.north_m.abs() < 1.5, "{last:?}");
        // The PDR heading is 10° too far left (anticlockwise): the bias is +10° clockwise.
        assert!((last.heading_bias_deg - 10.0).abs() < 2.0, "{last:?}");
        assert!((last.scale - 0.8 / 0.7).abs() < 0.05, "{last:?}");
        assert!(f.accepted.iter().all(|a| *a));
        // Smoothed start stays at the start.
        assert!(f.estimates[0].east_m.abs() < 1.0);
    }

    #[test]
    fn gate_refuses_a_jump_and_a_jump_that_stays_is_the_receivers() {
        let pdr: Vec<_> = (0..=400).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 0.0)).collect();
        let mut meas: Vec<_> = (1..=200).map(|i| Measurement { t: i as f64, east_m: 1.4 * i as f64, north_m: 0.0, sd_m: 1.5, gate: true, source: 0 }).collect();
        for m in meas.iter_mut().skip(50).take(5) {
            m.north_m += 25.0; // a multipath jump
        }
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let f = fuse(&pdr, &meas, &EkfParams::default(), gate, Smoothing::ForwardOnly);
        assert!(f.gated[50..55].iter().all(|g| *g));
        assert!(f.accepted[..50].iter().all(|a| *a) && f.accepted[55..].iter().all(|a| *a));
        // Every fix 40 m off from t = 120 s on (a receiver that jumped and stays there).
        for m in meas.iter_mut().skip(119) {
            m.north_m += 40.0;
        }
        let f = fuse(&pdr, &meas, &EkfParams::default(), gate, Smoothing::ForwardOnly);
        assert!(f.gated[119] && f.accepted[199], "reopened");
        // A walker cannot be 40 m elsewhere from one second to the next: the receiver jumped,
        // and once its new offset has held, it is taken as the receiver's bias.
        let first_jump = f.jumps.iter().position(|j| *j).expect("a receiver jump");
        assert!((119 + 20..=119 + 31).contains(&first_jump), "jump at fix {first_jump}");
        // The bias's 300 s correlation time still hands part of it to the track: measured
        // 8.4 m north 50 s after the jump (40 m, following the fixes, before the rule).
        assert!(f.estimates.last().unwrap().north_m.abs() < 12.0, "{:?}", f.estimates.last());
    }

    #[test]
    fn a_source_that_scatters_more_than_it_claims_weighs_less() {
        // The PDR walks east at 1 m/step along north = 0 (the truth). GNSS fixes claim 2 m
        // but scatter ±12 m north, alternating sign every 10 s; with the claim taken at its
        // word the track follows them, with the learned scatter it stays near the truth.
        let pdr: Vec<TrackPoint> = (0..200).map(|i| pt(i as f64, i as f64, 0.0)).collect();
        let meas: Vec<Measurement> = (0..200)
            .map(|i| {
                let off = if (i / 10) % 2 == 0 { 12.0 } else { -12.0 };
                Measurement { t: i as f64, east_m: i as f64, north_m: off, sd_m: 2.0, gate: true, source: 0 }
            })
            .collect();
        let gate = Gate { chi2: 1e9, reopen_after_s: 30.0 };
        // The scatter alone (the robust update, tested below, would down-weight the first fixes too).
        let f = fuse(&pdr, &meas, &EkfParams { robust_dof: 0.0, ..EkfParams::default() }, gate, Smoothing::ForwardOnly);
        let mean_off = f.estimates[50..].iter().map(|e| e.north_m.abs()).sum::<f64>() / 150.0;
        // Measured: 3.43 m (without the adaptation the same filter averages 5.47 m off).
        assert!(mean_off < 4.5, "mean |north| {mean_off:.2} m");
        // Each used fix says the σ it got: the first its claim, the late ones far more.
        assert_eq!(f.effective_sd_m[0], Some(2.0));
        assert!(f.effective_sd_m[150..].iter().all(|s| s.is_some_and(|s| s > 5.0)), "{:?}", &f.effective_sd_m[150..155]);
        let mut s = Scatter::default();
        let (y, hph) = (Vector2::new(12.0, 0.0), Matrix2::identity());
        for _ in 0..40 {
            s.learn(0, &y, &hph, 4.0);
        }
        assert!(s.variance(0, 4.0) > 50.0 && s.variance(2, 4.0) == 4.0, "{s:?}");
    }

    #[test]
    fn a_fix_far_from_the_prediction_counts_less_without_a_cliff() {
        // The PDR walks east along north = 0 (the truth); WiFi fixes claim σ 2 m and lie on
        // the truth, but for 100 s, one lands 7 m north: inside the gate (d² ≈ 10 < 13.8).
        let pdr: Vec<TrackPoint> = (0..200).map(|i| pt(i as f64 * 0.5, i as f64 * 0.7, 0.0)).collect();
        let mut meas: Vec<Measurement> =
            (0..100).map(|i| Measurement { t: i as f64, east_m: i as f64 * 1.4, north_m: 0.0, sd_m: 2.0, gate: true, source: 1 }).collect();
        meas[60].north_m = 7.0;
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let run = |dof: f64| fuse(&pdr, &meas, &EkfParams { robust_dof: dof, ..EkfParams::default() }, gate, Smoothing::ForwardOnly);
        let (gauss, robust) = (run(0.0), run(4.0));
        assert!(gauss.accepted[60] && robust.accepted[60]);
        // Step 120 is the fix's (t = 60 s): how far north it pulled the track.
        let (pg, pr) = (gauss.estimates[120].north_m, robust.estimates[120].north_m);
        // Measured: 1.05 m Gaussian, 0.48 m Student-t (σ 2 → 3.10 m, d² = 10.4).
        assert!(pr > 0.0 && pr < 0.6 * pg, "Gaussian {pg:.2} m, Student-t {pr:.2} m");
        // The report says why: its σ was raised; a fix where it was expected keeps its claim.
        assert!(robust.effective_sd_m[60].is_some_and(|s| s > 2.5), "{:?}", robust.effective_sd_m[60]);
        assert_eq!(robust.effective_sd_m[80], Some(2.0));
        assert_eq!(robust_weight(4.0, 1.5), None);
        assert_eq!(robust_weight(0.0, 30.0), None);
        assert!((robust_weight(4.0, 8.0).unwrap() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn fixes_off_the_same_way_for_minutes_weigh_as_few_not_as_many() {
        // The PDR walks east along north = 0 (the truth) for 120 s. GNSS fixes claim σ 7 m
        // (a 10.6 m 68 % radius, as indoors) and sit 10 m north the whole time: one error,
        // not 120 independent ones.
        let pdr: Vec<TrackPoint> = (0..120).map(|i| pt(i as f64, i as f64 * 0.7, 0.0)).collect();
        let meas: Vec<Measurement> =
            (0..120).map(|i| Measurement { t: i as f64, east_m: i as f64 * 0.7, north_m: 10.0, sd_m: 7.0, gate: true, source: 0 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let off = |rho: f64| {
            let p = EkfParams { gnss_bias_from_claim: rho, ..EkfParams::default() };
            let f = fuse(&pdr, &meas, &p, gate, Smoothing::Rts);
            f.estimates.iter().map(|e| e.north_m).sum::<f64>() / f.estimates.len() as f64
        };
        let (independent, persistent) = (off(0.0), off(1.0));
        // Measured (mean over the walk): 5.09 m pulled north with the fixed 3 m bias alone,
        // 3.24 m with the claim as bias.
        assert!(persistent < 0.7 * independent && persistent < 4.0, "independent {independent:.2} m, persistent {persistent:.2} m");
    }

    #[test]
    fn forward_only_is_causal_and_rts_uses_the_future() {
        let pdr: Vec<_> = (0..=100).map(|i| pt(i as f64 * 0.5, 0.7 * i as f64, 0.0)).collect();
        let meas: Vec<_> =
            (1..=50).map(|i| Measurement { t: i as f64, east_m: 0.8 * 2.0 * i as f64, north_m: 1.0, sd_m: 2.0, gate: true, source: 0 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let p = EkfParams::default();
        let all = fuse(&pdr, &meas, &p, gate, Smoothing::ForwardOnly);
        let early = fuse(&pdr, &meas[..20], &p, gate, Smoothing::ForwardOnly);
        // Up to t = 20 s (point 40) the live filter has seen the same fixes.
        assert_eq!(all.estimates[..40], early.estimates[..40]);
        let smooth = fuse(&pdr, &meas, &p, gate, Smoothing::Rts);
        assert_ne!(smooth.estimates[10], all.estimates[10]);
        assert_eq!(smooth.estimates[100], all.estimates[100], "the last state is the filtered one");
    }
}
