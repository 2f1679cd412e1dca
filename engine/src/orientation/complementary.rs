//! System A heading: the thesis's compass + gyro complementary filter (eq. 33),
//! `θ_est = α·(θ_est−1 + ω·Δt) + (1 − α)·θ_compass`, done on the circle.
//!
//! * Angles are compass azimuths (degrees clockwise from north, [0, 360)). The blend is
//!   `θ_pred + (1 − α)·Δ(θ_compass, θ_pred)` with Δ the signed smallest difference, which is
//!   eq. 33 without the 359°→0° jump artefact.
//! * ω is the rotation rate about the earth vertical (see [`super::quat::vertical_rate`]),
//!   not the device z rate, so a tilted phone turns correctly. A gyro is positive
//!   counter-clockwise and azimuth grows clockwise, so the prediction is `θ − ω·Δt`.
//! * The initial heading is the circular mean of the compass over the first `init_s` seconds
//!   (thesis: 5 s, the phone held still); nothing is output before that.

use super::quat::{angle_diff_deg, wrap_360};

/// Complementary heading filter state.
#[derive(Debug, Clone)]
pub struct ComplementaryHeading {
    alpha: f64,
    init_s: f64,
    elapsed_s: f64,
    sum_sin: f64,
    sum_cos: f64,
    count: usize,
    heading: Option<f64>,
}

impl ComplementaryHeading {
    /// `alpha` in [0, 1] is the weight of the gyro prediction (the thesis tunes it from data;
    /// near 1 at 100 Hz); `init_s` the initial averaging window (thesis: 5 s).
    pub fn new(alpha: f64, init_s: f64) -> Self {
        Self {
            alpha: if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { 1.0 },
            init_s: if init_s.is_finite() { init_s.max(0.0) } else { 0.0 },
            elapsed_s: 0.0,
            sum_sin: 0.0,
            sum_cos: 0.0,
            count: 0,
            heading: None,
        }
    }

    /// Current heading (degrees clockwise from north), once initialised.
    pub fn heading_deg(&self) -> Option<f64> {
        self.heading
    }

    /// Feeds the vertical gyro rate (rad/s, CCW positive), the compass azimuth (degrees) and
    /// the time since the previous sample (s). Returns the heading once initialised. A
    /// non-finite compass reading is skipped by the blend (gyro-only step); a bad `dt` or
    /// rate leaves the state unchanged.
    pub fn update(&mut self, vertical_rate_rad_s: f64, compass_deg: f64, dt: f64) -> Option<f64> {
        let Some(h) = self.heading else {
            // Time is counted from the first sample (its own `dt` precedes the log).
            if self.count > 0 && dt.is_finite() && dt >= 0.0 {
                self.elapsed_s += dt;
            }
            if compass_deg.is_finite() {
                let r = compass_deg.to_radians();
                self.sum_sin += r.sin();
                self.sum_cos += r.cos();
                self.count += 1;
            }
            // Tolerance so that 500 steps of 0.01 s count as 5 s.
            if self.count > 0 && self.elapsed_s >= self.init_s - 1e-9 * self.init_s.max(1.0) {
                // Circular mean: direction of the summed unit vectors.
                self.heading = Some(wrap_360(self.sum_sin.atan2(self.sum_cos).to_degrees()));
            }
            return self.heading;
        };
        if !(dt.is_finite() && dt >= 0.0 && vertical_rate_rad_s.is_finite()) {
            return Some(h);
        }
        let pred = h - (vertical_rate_rad_s * dt).to_degrees();
        let next = if compass_deg.is_finite() { pred + (1.0 - self.alpha) * angle_diff_deg(compass_deg, pred) } else { pred };
        let next = wrap_360(next);
        self.heading = Some(next);
        Some(next)
    }
}

/// Batch form: headings for every sample, the initial window back-filled with the initial
/// heading. Slices must have equal length; `dt[i]` is the step before sample `i`. Returns
/// `None` if the lengths differ or no compass value is usable.
pub fn complementary_headings(alpha: f64, init_s: f64, vertical_rate: &[f64], compass_deg: &[f64], dt: &[f64]) -> Option<Vec<f64>> {
    if vertical_rate.len() != compass_deg.len() || compass_deg.len() != dt.len() {
        return None;
    }
    let mut f = ComplementaryHeading::new(alpha, init_s);
    let mut out: Vec<Option<f64>> = Vec::with_capacity(dt.len());
    for i in 0..dt.len() {
        out.push(f.update(vertical_rate[i], compass_deg[i], dt[i]));
    }
    let first = out.iter().flatten().next().copied()?;
    Some(out.into_iter().map(|h| h.unwrap_or(first)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_heading_is_circular_mean_across_north() {
        let mut f = ComplementaryHeading::new(0.98, 5.0);
        let mut out = None;
        // Samples at t = 0.00 … 5.00 s; the heading appears at t = 5 s.
        for i in 0..=500 {
            // 250 readings at 356°, 250 at 6° and the last at 1°: circular mean exactly 1°
            // (an arithmetic mean would give ~180°).
            let c = if i == 500 {
                1.0
            } else if i % 2 == 0 {
                356.0
            } else {
                6.0
            };
            out = f.update(0.0, c, 0.01);
            if i < 500 {
                assert!(out.is_none(), "output before 5 s at sample {i}");
            }
        }
        let h = out.unwrap();
        assert!(angle_diff_deg(h, 1.0).abs() < 1e-9, "got {h}");
    }

    #[test]
    fn tracks_gyro_turn_and_blends_compass_across_wrap() {
        // Initialise at 350°, then turn clockwise (negative CCW rate) at 20°/s for 1 s with a
        // compass that agrees: heading passes 0° smoothly and ends at 10°.
        let mut f = ComplementaryHeading::new(0.98, 0.0);
        f.update(0.0, 350.0, 0.0);
        let rate = -20f64.to_radians();
        let mut h = 0.0;
        for i in 1..=100 {
            let truth = wrap_360(350.0 + 0.2 * i as f64);
            h = f.update(rate, truth, 0.01).unwrap();
            assert!(angle_diff_deg(h, truth).abs() < 1e-6);
        }
        assert!((h - 10.0).abs() < 1e-6);
        // With the gyro still and the compass 10° away, the error decays geometrically by α.
        let mut f = ComplementaryHeading::new(0.9, 0.0);
        f.update(0.0, 0.0, 0.0);
        let h1 = f.update(0.0, 350.0, 0.01).unwrap();
        assert!((angle_diff_deg(h1, 0.0) + 1.0).abs() < 1e-9, "first step {h1}");
    }

    #[test]
    fn batch_backfills_initial_window() {
        let n = 20;
        let rates = vec![0.0; n];
        let compass = vec![45.0; n];
        let dts = vec![0.1; n];
        let h = complementary_headings(0.95, 1.0, &rates, &compass, &dts).unwrap();
        assert!(h.iter().all(|v| (v - 45.0).abs() < 1e-9));
        assert!(complementary_headings(0.95, 1.0, &rates, &compass[..3], &dts).is_none());
    }
}
