//! How fast this walk's dead-reckoned heading drifts, fitted to its fixes. The filter's
//! default heading random walk (0.4° per step) is a phone's usual gyro; some walks drift far
//! faster (a magnetometer the attitude filter trusted near steel, a phone turned in the
//! hand), and then the default holds the track to a wrong heading between fixes. When a walk
//! has two independent aids (GNSS and WiFi), the factor on the heading drift's variance is
//! the one under which their fixes are most likely: maximum likelihood over a grid, the
//! forward filter's prediction-error decomposition with each fix a Gaussian mixed with an
//! outlier share ([`super::ekf::log_likelihood`]).
//!
//! Not fitted, and why (measured on the 37 IPIN walks, `docs/corrections.md`):
//! - with one aid alone: a drifting heading and a biased aid explain its fixes equally well
//!   (on the simulated indoor walk whose GNSS lies by 30 m the fit chose the drift, and the
//!   fused error went from 10.6 to 23.9 m);
//! - the aids' bias and noise variances: their fixes' errors are correlated from second to
//!   second and the GNSS bias is held at least at each fix's claim, so the likelihood always
//!   asked for less and trusted the aids more than they deserve (fused median 2.39 → 2.86 m
//!   with the noise fitted too; synthetic walks with a GNSS offset got worse);
//! - live sessions: the fit reads every fix, and a live track uses only the past.

use super::ekf::{self, EkfParams, Gate, Measurement};
use crate::track::TrackPoint;
use serde::{Deserialize, Serialize};

/// Factors tried on the drift's variance per step: a factor of 4 in σ either way. Not more:
/// on IPIN the most likely factor was often the top, but going on to 64 and 256 let two aids
/// that are wrong together take the track (an IPIN walk with a radio map of other routes:
/// 2.92 m with the default, 4.68 m at 16, 10.0 m at 256).
const GRID: [f64; 9] = [0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];

/// Log-likelihood the fitted factor must gain over the default before it is used (a
/// likelihood ratio of e³ ≈ 20): the default stands unless the fixes clearly say otherwise.
const MIN_GAIN: f64 = 3.0;

/// Fixes each aid needs before the walk is fitted.
const MIN_FIXES: usize = 5;

/// What the fit found (reported with the corrected track).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct DriftFit {
    /// Factor on the heading drift's variance per step under which the fixes are most likely.
    pub heading_drift_factor: f64,
    /// How much more likely the fixes are with it than with the default, natural log.
    pub log_likelihood_gain: f64,
    /// Whether the factor was used (the gain was over 3).
    pub used: bool,
}

impl DriftFit {
    /// `p` with the factor applied (as it is when it is not used).
    pub fn apply(&self, p: &EkfParams) -> EkfParams {
        if !self.used {
            return *p;
        }
        EkfParams { heading_rw_deg: p.heading_rw_deg * self.heading_drift_factor.sqrt(), ..*p }
    }
}

/// Fit the walk: `None` when it has fewer than [`MIN_FIXES`] GNSS or WiFi fixes.
pub fn fit(points: &[TrackPoint], meas: &[Measurement], p: &EkfParams, gate: Gate) -> Option<DriftFit> {
    let count = |s: u8| meas.iter().filter(|m| m.source == s).count();
    if count(0) < MIN_FIXES || count(1) < MIN_FIXES {
        return None;
    }
    let at = |k: f64| ekf::log_likelihood(points, meas, &DriftFit { heading_drift_factor: k, log_likelihood_gain: 0.0, used: true }.apply(p), gate);
    let default = at(1.0);
    let (k, ll) = GRID.iter().filter(|&&k| k != 1.0).map(|&k| (k, at(k))).fold((1.0, default), |best, c| if c.1 > best.1 { c } else { best });
    let gain = ll - default;
    let fit = DriftFit { heading_drift_factor: k, log_likelihood_gain: gain, used: gain > MIN_GAIN };
    tracing::debug!(?fit, "heading drift fitted to the walk");
    Some(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correct::ekf::Smoothing;

    /// A deterministic uniform draw in [-1, 1) (the test needs no rand).
    fn noise(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (*seed >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Truth: 400 steps of 0.7 m due east. The PDR's heading error wanders by `drift_deg`
    /// per step (uniform ±); GNSS (1 Hz) and WiFi (every 4 s) fixes claim σ 3 m and are
    /// within ±3 m of the truth. Mean error of the fused track with the default drift and
    /// with the fitted one, and the fit.
    fn walk(drift_deg: f64) -> (f64, f64, Option<DriftFit>) {
        let mut seed = 7;
        let (mut e, mut n, mut err) = (0.0, 0.0, 0.0f64);
        let mut pdr = vec![TrackPoint { t: 0.0, east_m: 0.0, north_m: 0.0, up_m: None, floor: None, heading_deg: 90.0, step_length_m: None }];
        for i in 1..=400 {
            err += drift_deg * noise(&mut seed);
            let h = (90.0 + err).to_radians();
            e += 0.7 * h.sin();
            n += 0.7 * h.cos();
            pdr.push(TrackPoint { t: i as f64 * 0.5, east_m: e, north_m: n, up_m: None, floor: None, heading_deg: 90.0 + err, step_length_m: Some(0.7) });
        }
        let mut meas = Vec::new();
        for s in 1..200 {
            let t = s as f64;
            let truth = 1.4 * t;
            meas.push(Measurement { t, east_m: truth + 3.0 * noise(&mut seed), north_m: 3.0 * noise(&mut seed), sd_m: 3.0, gate: true, source: 0 });
            if s % 4 == 0 {
                meas.push(Measurement { t, east_m: truth + 3.0 * noise(&mut seed), north_m: 3.0 * noise(&mut seed), sd_m: 3.0, gate: true, source: 1 });
            }
        }
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        let p = EkfParams::default();
        let mean_err = |q: &EkfParams| {
            let est = ekf::fuse(&pdr, &meas, q, gate, Smoothing::Rts).estimates;
            est.iter().map(|x| (x.east_m - 1.4 * x.t).hypot(x.north_m)).sum::<f64>() / est.len() as f64
        };
        let f = fit(&pdr, &meas, &p, gate);
        (mean_err(&p), mean_err(&f.map_or(p, |f| f.apply(&p))), f)
    }

    #[test]
    fn a_heading_that_wanders_fast_is_let_wander_and_the_track_follows_the_fixes() {
        // Measured: factor 16 (gain 10.6), mean error 2.89 m with the default, 0.70 m fitted.
        let (default, fitted, f) = walk(4.0);
        let f = f.expect("both aids have fixes");
        assert!(f.used && f.heading_drift_factor > 1.0, "{f:?}");
        assert!(fitted < 0.9 * default, "mean error with the default drift {default:.2} m, fitted {fitted:.2} m, {f:?}");
    }

    #[test]
    fn a_heading_that_holds_keeps_the_default() {
        // Measured: the best factor (1/16) gains 0.75 only, so the default stays (0.32 m).
        let (default, fitted, f) = walk(0.2);
        assert!(fitted <= default * 1.02, "mean error with the default drift {default:.2} m, fitted {fitted:.2} m, {f:?}");
    }

    #[test]
    fn one_aid_alone_is_not_fitted() {
        let pdr: Vec<TrackPoint> = (0..=100)
            .map(|i| TrackPoint { t: i as f64, east_m: i as f64 * 0.7, north_m: 0.0, up_m: None, floor: None, heading_deg: 90.0, step_length_m: Some(0.7) })
            .collect();
        let meas: Vec<Measurement> =
            (0..100).map(|i| Measurement { t: i as f64, east_m: i as f64 * 0.7, north_m: 9.0, sd_m: 3.0, gate: true, source: 0 }).collect();
        let gate = Gate { chi2: 13.8, reopen_after_s: 30.0 };
        assert_eq!(fit(&pdr, &meas, &EkfParams::default(), gate), None);
    }
}
