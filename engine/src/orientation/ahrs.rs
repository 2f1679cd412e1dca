//! A complementary AHRS after x-io Technologies' Fusion library (`FusionAhrs`), in the
//! Android/ENU convention, with magnetic-disturbance gating added for indoor walking.
//!
//! Design (as Fusion's): the gyro is integrated, and the accelerometer and magnetometer each
//! contribute an error vector — the cross product of the measured and the predicted direction
//! (gravity "up"; for the magnetometer the horizontal "west" = up × field, so the magnetometer
//! only ever corrects heading) — added to the gyro rate with a gain. The gain starts high and
//! ramps linearly down to its final value over the initial period. Each sensor is ignored
//! while its error exceeds a rejection angle (linear acceleration while walking; a field that
//! disagrees with the gyro-propagated heading). A recovery trigger rises while a sensor is
//! rejected and falls nine times faster while it is accepted; once it exceeds the recovery
//! period the sensor is trusted again (so a wrong attitude, or a gyro that drifted, cannot
//! lock the sensor out for ever). A gyro reading beyond the gyro range restarts the ramp.
//!
//! Added here: the magnetometer is also gated on the field itself — its magnitude and its dip
//! angle (measured against the estimated vertical) must be near the expected earth field
//! (e.g. from the WMM, [`crate::geodesy::magnetic_field`], or a calibration). While they are
//! not, heading is carried by the gyro alone and the recovery trigger is frozen, because a
//! wrong magnitude says the field is not the earth's whatever the heading; only if the field
//! stays "wrong" for `field_recovery_period_s` is it accepted again (the expectation itself
//! is then probably wrong, e.g. an uncalibrated magnetometer).
//!
//! Units: gyro rad/s, accelerometer any (normalised), magnetometer µT (only the optional
//! magnitude gate needs µT).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::quat::{Attitude, azimuth_deg};

/// AHRS settings. Defaults follow Fusion's recommended values (gain 0.5, rejection 10°,
/// recovery after 5 s, initial gain 10 ramped over 3 s) with the field gates off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AhrsSettings {
    /// Final gain (Fusion: 0.5). 0 means gyro only.
    pub gain: f64,
    /// Gyro full-scale range, rad/s; a reading above 98 % of it restarts the ramp. 0 = off.
    pub gyro_range_rad_s: f64,
    /// Accelerometer rejection angle, degrees. 0 = never reject.
    pub acceleration_rejection_deg: f64,
    /// Magnetometer rejection angle (heading disagreement), degrees. 0 = never reject.
    pub magnetic_rejection_deg: f64,
    /// Recovery trigger period, s. 0 disables both rejections (as Fusion).
    pub recovery_trigger_period_s: f64,
    /// Gain at start (Fusion: 10).
    pub initial_gain: f64,
    /// Duration of the linear ramp from `initial_gain` to `gain`, s (Fusion: 3).
    pub initial_period_s: f64,
    /// Expected total field, µT (Prague ≈ 49 µT by WMM; the thesis's phone read 46). None = no magnitude gate.
    pub expected_field_ut: Option<f64>,
    /// Accepted deviation from `expected_field_ut`, µT.
    pub field_tolerance_ut: f64,
    /// Expected dip (inclination) angle, degrees, positive down (Prague ≈ 66° WMM, 63° thesis). None = no dip gate.
    pub expected_dip_deg: Option<f64>,
    /// Accepted deviation from `expected_dip_deg`, degrees.
    pub dip_tolerance_deg: f64,
    /// After the field has failed the magnitude/dip gate continuously this long, s, it is used anyway.
    pub field_recovery_period_s: f64,
}

impl Default for AhrsSettings {
    fn default() -> Self {
        Self {
            gain: 0.5,
            gyro_range_rad_s: 0.0,
            acceleration_rejection_deg: 10.0,
            magnetic_rejection_deg: 10.0,
            recovery_trigger_period_s: 5.0,
            initial_gain: 10.0,
            initial_period_s: 3.0,
            expected_field_ut: None,
            field_tolerance_ut: 8.0,
            expected_dip_deg: None,
            dip_tolerance_deg: 8.0,
            field_recovery_period_s: 30.0,
        }
    }
}

/// What the filter is doing (Fusion's flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AhrsFlags {
    /// Gain still ramping down from the initial gain.
    pub initialising: bool,
    /// Ramp restarted because the gyro range was exceeded.
    pub angular_rate_recovery: bool,
    /// Accelerometer forced back in after prolonged rejection.
    pub acceleration_recovery: bool,
    /// Magnetometer forced back in after prolonged rejection.
    pub magnetic_recovery: bool,
}

/// Per-update diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AhrsStates {
    /// Angle between measured and predicted gravity, degrees.
    pub acceleration_error_deg: f64,
    /// The accelerometer did not correct the last update.
    pub accelerometer_ignored: bool,
    /// Recovery trigger as a fraction of the period (0..1).
    pub acceleration_recovery_trigger: f64,
    /// Angle between measured and predicted horizontal field, degrees.
    pub magnetic_error_deg: f64,
    /// The magnetometer did not correct the last update.
    pub magnetometer_ignored: bool,
    /// Recovery trigger as a fraction of the period (0..1).
    pub magnetic_recovery_trigger: f64,
    /// The field failed the magnitude/dip gate on the last update.
    pub field_disturbed: bool,
}

/// Rejection with a recovery trigger (one per sensor), in seconds.
#[derive(Debug, Clone, Copy, Default)]
struct Rejection {
    trigger: f64,
    timeout: f64,
}

impl Rejection {
    /// Returns whether the sensor is used this update; `within` = error below threshold.
    fn step(&mut self, within: bool, initialising: bool, period: f64, dt: f64) -> bool {
        let mut used = false;
        if initialising || within {
            used = true;
            self.trigger -= 9.0 * dt;
        } else {
            self.trigger += dt;
        }
        if self.trigger > self.timeout {
            // Recovery: keep using the sensor until the trigger has drained.
            self.timeout = 0.0;
            used = true;
        } else {
            self.timeout = period;
        }
        self.trigger = self.trigger.clamp(0.0, period);
        used
    }

    fn recovering(&self) -> bool {
        self.trigger > self.timeout
    }
}

/// Fusion-style AHRS state.
#[derive(Debug, Clone)]
pub struct Ahrs {
    settings: AhrsSettings,
    /// Squared sine thresholds (f64::MAX = disabled).
    acc_threshold: f64,
    mag_threshold: f64,
    q: [f64; 4],
    initialising: bool,
    ramped_gain: f64,
    angular_rate_recovery: bool,
    acc: Rejection,
    mag: Rejection,
    field_bad_s: f64,
    states: AhrsStates,
}

#[inline]
fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Unit copy, `None` when zero or not finite.
#[inline]
fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = norm(&v);
    if n > 0.0 && n.is_finite() { Some([v[0] / n, v[1] / n, v[2] / n]) } else { None }
}

/// Error vector `sensor × reference` (|·| = sine of the angle); past 90° it is set to twice
/// the unit vector so the correction is strongest, not weakest, when far off (as Fusion).
#[inline]
fn feedback(sensor: &[f64; 3], reference: &[f64; 3]) -> [f64; 3] {
    let c = cross(sensor, reference);
    if dot(sensor, reference) < 0.0
        && let Some(u) = unit(c)
    {
        return [2.0 * u[0], 2.0 * u[1], 2.0 * u[2]];
    }
    c
}

fn threshold(angle_deg: f64, disabled: bool) -> f64 {
    if disabled || angle_deg == 0.0 { f64::MAX } else { angle_deg.to_radians().sin().powi(2) }
}

impl Ahrs {
    /// A filter at the identity attitude, initialising.
    pub fn new(settings: AhrsSettings) -> Self {
        let off = settings.gain == 0.0 || settings.recovery_trigger_period_s <= 0.0;
        let mut a = Self {
            settings,
            acc_threshold: threshold(settings.acceleration_rejection_deg, off),
            mag_threshold: threshold(settings.magnetic_rejection_deg, off),
            q: [1.0, 0.0, 0.0, 0.0],
            initialising: true,
            ramped_gain: settings.initial_gain,
            angular_rate_recovery: false,
            acc: Rejection::default(),
            mag: Rejection::default(),
            field_bad_s: 0.0,
            states: AhrsStates::default(),
        };
        a.restart();
        a
    }

    /// Restarts the gain ramp and rejection state, keeping the settings (attitude → identity).
    pub fn reset(&mut self) {
        self.q = [1.0, 0.0, 0.0, 0.0];
        self.restart();
    }

    fn restart(&mut self) {
        self.initialising = true;
        self.ramped_gain = self.settings.initial_gain;
        self.angular_rate_recovery = false;
        let p = self.settings.recovery_trigger_period_s;
        self.acc = Rejection { trigger: 0.0, timeout: p };
        self.mag = Rejection { trigger: 0.0, timeout: p };
        self.field_bad_s = 0.0;
    }

    /// Current attitude (device → ENU).
    pub fn attitude(&self) -> Attitude {
        UnitQuaternion::new_unchecked(Quaternion::new(self.q[0], self.q[1], self.q[2], self.q[3]))
    }

    /// Overrides the attitude.
    pub fn set_attitude(&mut self, q: &Attitude) {
        let c = q.quaternion().coords;
        self.q = [c[3], c[0], c[1], c[2]];
    }

    /// Rotates the attitude about the vertical so that device +Y has the given azimuth
    /// (degrees clockwise from north).
    pub fn set_azimuth_deg(&mut self, azimuth: f64) {
        let q = self.attitude();
        let turn = (azimuth - azimuth_deg(&q)).to_radians();
        // Azimuth is clockwise; rotations about ENU up are counter-clockwise.
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -turn) * q;
        self.set_attitude(&r);
    }

    /// Flags of the last update.
    pub fn flags(&self) -> AhrsFlags {
        AhrsFlags {
            initialising: self.initialising,
            angular_rate_recovery: self.angular_rate_recovery,
            acceleration_recovery: self.acc.recovering(),
            magnetic_recovery: self.mag.recovering(),
        }
    }

    /// Diagnostics of the last update.
    pub fn states(&self) -> AhrsStates {
        self.states
    }

    /// Current (possibly ramping) gain.
    pub fn gain(&self) -> f64 {
        self.ramped_gain
    }

    /// Predicted "up" (`Rᵀ e_z`) and "west" (`−Rᵀ e_x`) in the device frame.
    #[inline]
    fn predicted(&self) -> ([f64; 3], [f64; 3]) {
        let [w, x, y, z] = self.q;
        let up = [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 2.0 * (w * w - 0.5 + z * z)];
        let west = [-2.0 * (w * w - 0.5 + x * x), 2.0 * (w * z - x * y), -2.0 * (x * z + w * y)];
        (up, west)
    }

    /// One update with gyro (rad/s), accelerometer and magnetometer (µT; a zero vector means
    /// "no magnetometer sample"), time step `dt` (s). Non-finite gyro or a bad `dt` skip the update.
    pub fn update(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, mag: &Vector3<f64>, dt: f64) {
        if !(dt > 0.0 && dt.is_finite() && gyro.iter().all(|g| g.is_finite())) {
            return;
        }
        let s = self.settings;
        if s.gyro_range_rad_s > 0.0 && gyro.iter().any(|g| g.abs() > 0.98 * s.gyro_range_rad_s) {
            self.restart();
            self.angular_rate_recovery = true;
        }
        if self.initialising {
            let step = if s.initial_period_s > 0.0 { (s.initial_gain - s.gain) / s.initial_period_s } else { f64::MAX };
            self.ramped_gain -= step * dt;
            if self.ramped_gain < s.gain || s.gain == 0.0 || !self.ramped_gain.is_finite() {
                self.ramped_gain = s.gain;
                self.initialising = false;
                self.angular_rate_recovery = false;
            }
        }
        let (up, west_pred) = self.predicted();
        let period = s.recovery_trigger_period_s;
        let mut correction = [0.0; 3];

        self.states.accelerometer_ignored = true;
        if let Some(a) = unit([accel.x, accel.y, accel.z]) {
            let e = feedback(&a, &up);
            let e2 = dot(&e, &e);
            self.states.acceleration_error_deg = e2.sqrt().min(1.0).asin().to_degrees();
            if self.acc.step(e2 <= self.acc_threshold, self.initialising, period, dt) {
                self.states.accelerometer_ignored = false;
                correction = e;
            }
        }
        self.states.acceleration_recovery_trigger = if period > 0.0 { self.acc.trigger / period } else { 0.0 };

        self.states.magnetometer_ignored = true;
        self.states.field_disturbed = false;
        let m = [mag.x, mag.y, mag.z];
        let m_norm = norm(&m);
        if m_norm > 0.0 && m_norm.is_finite() {
            let field_ok = self.field_ok(&m, m_norm, &up);
            self.states.field_disturbed = !field_ok;
            self.field_bad_s = if field_ok { 0.0 } else { self.field_bad_s + dt };
            let field_pass = field_ok || self.field_bad_s > s.field_recovery_period_s;
            if let (true, Some(west)) = (field_pass, unit(cross(&up, &m))) {
                let e = feedback(&west, &west_pred);
                let e2 = dot(&e, &e);
                self.states.magnetic_error_deg = e2.sqrt().min(1.0).asin().to_degrees();
                if self.mag.step(e2 <= self.mag_threshold, self.initialising, period, dt) {
                    self.states.magnetometer_ignored = false;
                    correction = [correction[0] + e[0], correction[1] + e[1], correction[2] + e[2]];
                }
            }
        }
        self.states.magnetic_recovery_trigger = if period > 0.0 { self.mag.trigger / period } else { 0.0 };

        let k = self.ramped_gain;
        let w = [gyro.x + k * correction[0], gyro.y + k * correction[1], gyro.z + k * correction[2]];
        let [q0, q1, q2, q3] = self.q;
        let h = 0.5 * dt;
        let mut q = [
            q0 + h * (-q1 * w[0] - q2 * w[1] - q3 * w[2]),
            q1 + h * (q0 * w[0] + q2 * w[2] - q3 * w[1]),
            q2 + h * (q0 * w[1] - q1 * w[2] + q3 * w[0]),
            q3 + h * (q0 * w[2] + q1 * w[1] - q2 * w[0]),
        ];
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n > 0.0 && n.is_finite() {
            q.iter_mut().for_each(|c| *c /= n);
            self.q = q;
        }
    }

    /// Magnitude and dip gates (true when no expectation is configured).
    fn field_ok(&self, m: &[f64; 3], m_norm: f64, up: &[f64; 3]) -> bool {
        let s = &self.settings;
        if let Some(f) = s.expected_field_ut
            && (m_norm - f).abs() > s.field_tolerance_ut
        {
            return false;
        }
        if let Some(d) = s.expected_dip_deg {
            let dip = (-dot(m, up) / m_norm).clamp(-1.0, 1.0).asin().to_degrees();
            if (dip - d).abs() > s.dip_tolerance_deg {
                return false;
            }
        }
        true
    }

    /// One update without a magnetometer. Heading is set to azimuth 0 while initialising (as
    /// Fusion) and is then carried by the gyro.
    pub fn update_no_mag(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt: f64) {
        self.update(gyro, accel, &Vector3::zeros(), dt);
        if self.initialising {
            self.set_azimuth_deg(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejection_trigger_recovers_after_period() {
        let mut r = Rejection { trigger: 0.0, timeout: 5.0 };
        let dt = 0.01;
        let mut used_at = None;
        for i in 0..1000 {
            if r.step(false, false, 5.0, dt) {
                used_at = Some(i);
                break;
            }
        }
        // Rejected for ~5 s, then forced back in.
        let i = used_at.unwrap();
        assert!((499..=502).contains(&i), "recovered after {i} samples");
        assert!(r.recovering());
        // Accepted samples drain the trigger nine times faster.
        for _ in 0..60 {
            r.step(true, false, 5.0, dt);
        }
        assert!(!r.recovering());
    }

    #[test]
    fn gain_ramps_linearly_then_settles() {
        let mut a = Ahrs::new(AhrsSettings::default());
        let up = Vector3::new(0.0, 0.0, 9.81);
        for _ in 0..150 {
            a.update_no_mag(&Vector3::zeros(), &up, 0.01);
        }
        assert!((a.gain() - (10.0 - 9.5 * 1.5 / 3.0)).abs() < 1e-9);
        assert!(a.flags().initialising);
        for _ in 0..200 {
            a.update_no_mag(&Vector3::zeros(), &up, 0.01);
        }
        assert_eq!(a.gain(), 0.5);
        assert!(!a.flags().initialising);
    }

    #[test]
    fn gyro_over_range_restarts_ramp() {
        let mut a = Ahrs::new(AhrsSettings { gyro_range_rad_s: 10.0, ..AhrsSettings::default() });
        let up = Vector3::new(0.0, 0.0, 9.81);
        for _ in 0..400 {
            a.update_no_mag(&Vector3::zeros(), &up, 0.01);
        }
        assert!(!a.flags().initialising);
        a.update_no_mag(&Vector3::new(0.0, 0.0, 9.9), &up, 0.01);
        let f = a.flags();
        assert!(f.initialising && f.angular_rate_recovery);
    }
}
