//! Run-time gyroscope bias estimation at rest, after x-io Fusion's `FusionOffset`/`FusionBias`.
//!
//! While every axis of the bias-corrected rate stays below a threshold for a while, the
//! device is taken to be at rest and the bias follows the raw reading through a first-order
//! low-pass. Fusion uses a fixed 0.02 Hz cut-off (time constant 8 s); a phone log starts with
//! only a few seconds of stillness, so here the first stationary samples are averaged
//! exactly (the low-pass coefficient is at least 1/number-of-samples-averaged) and the
//! filter settles on Fusion's cut-off after that: the bias is known after the first still
//! phase rather than after ~30 s.

use nalgebra::Vector3;

/// Gyro bias estimator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroBiasSettings {
    /// Rest threshold per axis on the corrected rate, rad/s (Fusion: 3 °/s).
    pub threshold_rad_s: f64,
    /// How long the rate must stay below the threshold before the bias is updated, s
    /// (Fusion: 3 s in FusionBias, 5 s in the older FusionOffset).
    pub stationary_period_s: f64,
    /// Low-pass cut-off of the bias once settled, Hz (Fusion: 0.02 Hz).
    pub cutoff_hz: f64,
}

impl Default for GyroBiasSettings {
    fn default() -> Self {
        Self { threshold_rad_s: 3f64.to_radians(), stationary_period_s: 1.0, cutoff_hz: 0.02 }
    }
}

/// Gyro bias estimator state.
#[derive(Debug, Clone)]
pub struct GyroBias {
    settings: GyroBiasSettings,
    offset: Vector3<f64>,
    still_s: f64,
    averaged_s: f64,
}

impl GyroBias {
    /// An estimator with zero bias.
    pub fn new(settings: GyroBiasSettings) -> Self {
        Self { settings, offset: Vector3::zeros(), still_s: 0.0, averaged_s: 0.0 }
    }

    /// Current bias estimate, rad/s.
    pub fn offset(&self) -> Vector3<f64> {
        self.offset
    }

    /// Overrides the bias estimate (e.g. from calibration).
    pub fn set_offset(&mut self, offset: Vector3<f64>) {
        self.offset = offset;
    }

    /// Whether the device is currently judged at rest (long enough to update the bias).
    pub fn is_stationary(&self) -> bool {
        self.still_s >= self.settings.stationary_period_s
    }

    /// Feeds one raw gyro sample (rad/s) taken `dt` seconds after the previous one and returns
    /// the bias-corrected rate. Non-finite samples or steps leave the estimate untouched.
    pub fn update(&mut self, gyro: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let corrected = gyro - self.offset;
        if !(dt > 0.0 && dt.is_finite() && corrected.iter().all(|v| v.is_finite())) {
            return corrected;
        }
        let th = self.settings.threshold_rad_s;
        if corrected.iter().any(|v| v.abs() > th) {
            self.still_s = 0.0;
            return corrected;
        }
        if self.still_s < self.settings.stationary_period_s {
            self.still_s += dt;
            return corrected;
        }
        self.averaged_s += dt;
        let k_lp = std::f64::consts::TAU * self.settings.cutoff_hz * dt;
        let k = k_lp.max(dt / self.averaged_s).min(1.0);
        self.offset += corrected * k;
        corrected
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_bias_during_first_still_phase_and_holds_it_while_moving() {
        let bias = Vector3::new(0.0061, -0.0086, 0.0087); // the thesis's Galaxy S4 (3.3)
        let mut est = GyroBias::new(GyroBiasSettings::default());
        let dt = 0.01;
        // 4 s at rest with small alternating noise.
        for i in 0..400 {
            let noise = if i % 2 == 0 { 0.004 } else { -0.004 };
            est.update(&(bias + Vector3::repeat(noise)), dt);
        }
        assert!((est.offset() - bias).norm() < 5e-4, "offset {:?}", est.offset());
        assert!(est.is_stationary());
        // Turning at 60 °/s: not at rest, the estimate must not move.
        let before = est.offset();
        let turning = bias + Vector3::new(0.0, 0.0, 60f64.to_radians());
        for _ in 0..300 {
            let out = est.update(&turning, dt);
            assert!((out.z - 60f64.to_radians()).abs() < 1e-3);
        }
        assert!(!est.is_stationary());
        assert_eq!(est.offset(), before);
    }

    #[test]
    fn slow_rotation_below_threshold_after_settling_moves_bias_only_slowly() {
        let mut est = GyroBias::new(GyroBiasSettings::default());
        for _ in 0..3000 {
            est.update(&Vector3::zeros(), 0.01);
        }
        // A genuine 1 °/s turn for 2 s: the settled 0.02 Hz low-pass absorbs at most
        // 1 − e^(−2π·0.02·2) ≈ 22 % of it.
        for _ in 0..200 {
            est.update(&Vector3::new(0.0, 0.0, 1f64.to_radians()), 0.01);
        }
        assert!(est.offset().z < 0.25 * 1f64.to_radians(), "absorbed {}", est.offset().z);
    }
}
