//! Madgwick's gradient-descent MARG/IMU filter (Madgwick 2010 report; thesis eqs. 21–32),
//! adapted to Android axes with an ENU earth frame, and the thesis's decaying gain.
//!
//! Derivation for ENU. The attitude `q = (q0, q1, q2, q3)` rotates device vectors into the
//! earth frame (`R(q)`, see [`super::quat`]), so an earth-frame direction `d` is seen by the
//! sensor as `Rᵀ d`. The objective is `f = Rᵀ d − s` for each sensor:
//!
//! * gravity, `d = [0, 0, 1]` (ENU up; an accelerometer at rest reads +g up):
//!   `f_g = [2(q1q3 − q0q2) − ax, 2(q0q1 + q2q3) − ay, 2(½ − q1² − q2²) − az]`
//!   (the third row of R), the same as Madgwick's.
//! * magnetic field, `d = b = [0, b_y, b_z]`: north lies on ENU Y, so the horizontal component
//!   goes in `b_y` instead of Madgwick's `b_x` (NWU-like `[b_x, 0, b_z]`). `Rᵀ b` is
//!   `b_y·(row 1 of R) + b_z·(row 2 of R)`:
//!   `f_b = [2b_y(q1q2 + q0q3) + 2b_z(q1q3 − q0q2) − mx,
//!           2b_y(½ − q1² − q3²) + 2b_z(q0q1 + q2q3) − my,
//!           2b_y(q2q3 − q0q1) + 2b_z(½ − q1² − q2²) − mz]`.
//!
//! Jacobians (rows ∂f_i/∂(q0, q1, q2, q3)):
//! `J_g = [[−2q2, 2q3, −2q0, 2q1], [2q1, 2q0, 2q3, 2q2], [0, −4q1, −4q2, 0]]`,
//! `J_b = [[2b_y q3 − 2b_z q2, 2b_y q2 + 2b_z q3, 2b_y q1 − 2b_z q0, 2b_y q0 + 2b_z q1],
//!         [2b_z q1, −4b_y q1 + 2b_z q0, 2b_z q3, −4b_y q3 + 2b_z q2],
//!         [−2b_y q1, −2b_y q0 − 4b_z q1, 2b_y q3 − 4b_z q2, 2b_y q2]]`.
//! The step is `∇f = J_gᵀ f_g + J_bᵀ f_b`, and `q̇ = ½ q ⊗ (0, ω) − β ∇f/|∇f|`. The reference
//! `b` is re-estimated every update from the measured field rotated into the earth frame,
//! `h = R m`: `b_y = √(h_x² + h_y²)`, `b_z = h_z` (Madgwick's magnetic distortion compensation,
//! his eqs. 45–46, with the horizontal part put on Y). The `gradient_matches_numeric` test
//! checks these Jacobians against finite differences of ½|f|².
//!
//! Gain: the thesis starts at 100× its target (β = 5 rad/s) and decays to β = 0.05 so that
//! initialisation takes ~1 s. The schedule here is exponential in time:
//! `β(t) = β_f + (β₀ − β_f)·e^(−t/τ)` with τ = 0.3 s by default, i.e. β = 0.23 at 1 s, 0.056 at
//! 2 s. Because the gradient step is normalised, β is the attitude's maximum correction rate
//! (the rotation angle moves at up to 2β rad/s), so the decay's total authority is about
//! 2(β₀ − β_f)τ ≈ 170°: enough to converge from an unknown start within ~1–1.5 s (tested),
//! while a decay that reached 0.05 already at 1 s (geometric 5 → 0.05) has only ~60° of authority
//! and then crawls at 2β_f ≈ 5.7°/s. With `init_from_first_sample` the attitude starts
//! converged and the gain starts at β_f (a large normalised step would only add noise there).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::quat::{Attitude, attitude_from_accel, attitude_from_accel_mag};

/// Madgwick filter settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MadgwickSettings {
    /// Gain at start, rad/s (thesis: 5, i.e. 100× the target).
    pub beta_initial: f64,
    /// Gain after the decay, rad/s (thesis: 0.05; Madgwick recommends 0.041 for MARG).
    pub beta_final: f64,
    /// Time constant τ of the exponential decay from `beta_initial` to `beta_final`, seconds.
    pub decay_tau_s: f64,
    /// Start from the first sample's accelerometer (+ magnetometer) attitude instead of the
    /// identity. The thesis starts from the identity and lets the high gain converge.
    pub init_from_first_sample: bool,
}

impl Default for MadgwickSettings {
    fn default() -> Self {
        Self { beta_initial: 5.0, beta_final: 0.05, decay_tau_s: 0.3, init_from_first_sample: false }
    }
}

/// Madgwick MARG/IMU filter state.
#[derive(Debug, Clone)]
pub struct Madgwick {
    settings: MadgwickSettings,
    q: [f64; 4],
    elapsed_s: f64,
    started: bool,
    /// Initialised from a measurement: skip the high-gain phase.
    converged_start: bool,
}

/// Normalised copy of `v`, or `None` if it is zero or not finite.
#[inline]
fn unit(v: &Vector3<f64>) -> Option<[f64; 3]> {
    let n = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
    if n > 0.0 && n.is_finite() { Some([v.x / n, v.y / n, v.z / n]) } else { None }
}

/// Gradient `J_gᵀ f_g + J_bᵀ f_b` for unit accel `a`, unit field `m` and reference `(by, bz)`.
#[inline]
fn marg_gradient(q: &[f64; 4], a: &[f64; 3], m: &[f64; 3], by: f64, bz: f64) -> [f64; 4] {
    let [q0, q1, q2, q3] = *q;
    let f1 = 2.0 * (q1 * q3 - q0 * q2) - a[0];
    let f2 = 2.0 * (q0 * q1 + q2 * q3) - a[1];
    let f3 = 2.0 * (0.5 - q1 * q1 - q2 * q2) - a[2];
    let f4 = 2.0 * by * (q1 * q2 + q0 * q3) + 2.0 * bz * (q1 * q3 - q0 * q2) - m[0];
    let f5 = 2.0 * by * (0.5 - q1 * q1 - q3 * q3) + 2.0 * bz * (q0 * q1 + q2 * q3) - m[1];
    let f6 = 2.0 * by * (q2 * q3 - q0 * q1) + 2.0 * bz * (0.5 - q1 * q1 - q2 * q2) - m[2];
    let (by2, bz2) = (2.0 * by, 2.0 * bz);
    [
        -2.0 * q2 * f1 + 2.0 * q1 * f2 + (by2 * q3 - bz2 * q2) * f4 + bz2 * q1 * f5 - by2 * q1 * f6,
        2.0 * q3 * f1 + 2.0 * q0 * f2 - 4.0 * q1 * f3 + (by2 * q2 + bz2 * q3) * f4 + (-2.0 * by2 * q1 + bz2 * q0) * f5 + (-by2 * q0 - 2.0 * bz2 * q1) * f6,
        -2.0 * q0 * f1 + 2.0 * q3 * f2 - 4.0 * q2 * f3 + (by2 * q1 - bz2 * q0) * f4 + bz2 * q3 * f5 + (by2 * q3 - 2.0 * bz2 * q2) * f6,
        2.0 * q1 * f1 + 2.0 * q2 * f2 + (by2 * q0 + bz2 * q1) * f4 + (-2.0 * by2 * q3 + bz2 * q2) * f5 + by2 * q2 * f6,
    ]
}

/// Gravity-only gradient `J_gᵀ f_g`.
#[inline]
fn imu_gradient(q: &[f64; 4], a: &[f64; 3]) -> [f64; 4] {
    let [q0, q1, q2, q3] = *q;
    let f1 = 2.0 * (q1 * q3 - q0 * q2) - a[0];
    let f2 = 2.0 * (q0 * q1 + q2 * q3) - a[1];
    let f3 = 2.0 * (0.5 - q1 * q1 - q2 * q2) - a[2];
    [
        -2.0 * q2 * f1 + 2.0 * q1 * f2,
        2.0 * q3 * f1 + 2.0 * q0 * f2 - 4.0 * q1 * f3,
        -2.0 * q0 * f1 + 2.0 * q3 * f2 - 4.0 * q2 * f3,
        2.0 * q1 * f1 + 2.0 * q2 * f2,
    ]
}

impl Madgwick {
    /// A filter at the identity attitude (device flat, top edge north), gain at `beta_initial`.
    pub fn new(settings: MadgwickSettings) -> Self {
        Self { settings, q: [1.0, 0.0, 0.0, 0.0], elapsed_s: 0.0, started: false, converged_start: false }
    }

    /// Back to the start state (identity, initial gain).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    /// Current gain β, rad/s.
    pub fn beta(&self) -> f64 {
        let s = &self.settings;
        // Past 40 τ the decayed part is < 1e-17 of β₀: skip the exp() in the hot loop.
        if self.converged_start || !(s.decay_tau_s > 0.0 && s.decay_tau_s.is_finite()) || self.elapsed_s > 40.0 * s.decay_tau_s {
            return s.beta_final;
        }
        s.beta_final + (s.beta_initial - s.beta_final) * (-self.elapsed_s / s.decay_tau_s).exp()
    }

    /// Seconds of updates processed so far.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// Current attitude (device → ENU).
    pub fn attitude(&self) -> Attitude {
        UnitQuaternion::new_unchecked(Quaternion::new(self.q[0], self.q[1], self.q[2], self.q[3]))
    }

    /// Overrides the attitude (e.g. from a known start).
    pub fn set_attitude(&mut self, q: &Attitude) {
        let c = q.quaternion().coords; // (i, j, k, w)
        self.q = [c[3], c[0], c[1], c[2]];
        self.started = true;
    }

    /// One MARG update: gyro (rad/s), accelerometer (any units, pointing up at rest),
    /// magnetometer (any units), time step (s). A zero/non-finite magnetometer falls back to
    /// [`Self::update_imu`]; a zero/non-finite accelerometer integrates the gyro only; a
    /// non-positive or non-finite `dt` is ignored.
    pub fn update(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, mag: &Vector3<f64>, dt: f64) {
        let Some(m) = unit(mag) else {
            self.update_imu(gyro, accel, dt);
            return;
        };
        if !(dt > 0.0 && dt.is_finite() && gyro.iter().all(|g| g.is_finite())) {
            return;
        }
        if !self.started {
            self.started = true;
            if self.settings.init_from_first_sample
                && let Some(q0) = attitude_from_accel_mag(accel, mag)
            {
                self.set_attitude(&q0);
                self.converged_start = true;
            }
        }
        let step = unit(accel).map(|a| {
            let [q0, q1, q2, q3] = self.q;
            // Measured field in the earth frame, h = R m.
            let hx = (1.0 - 2.0 * (q2 * q2 + q3 * q3)) * m[0] + 2.0 * (q1 * q2 - q0 * q3) * m[1] + 2.0 * (q1 * q3 + q0 * q2) * m[2];
            let hy = 2.0 * (q1 * q2 + q0 * q3) * m[0] + (1.0 - 2.0 * (q1 * q1 + q3 * q3)) * m[1] + 2.0 * (q2 * q3 - q0 * q1) * m[2];
            let hz = 2.0 * (q1 * q3 - q0 * q2) * m[0] + 2.0 * (q2 * q3 + q0 * q1) * m[1] + (1.0 - 2.0 * (q1 * q1 + q2 * q2)) * m[2];
            let by = (hx * hx + hy * hy).sqrt();
            marg_gradient(&self.q, &a, &m, by, hz)
        });
        self.integrate(gyro, step, dt);
    }

    /// One IMU update (no magnetometer): gyro (rad/s), accelerometer, time step (s). Heading
    /// is then only carried by the gyro.
    pub fn update_imu(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt: f64) {
        if !(dt > 0.0 && dt.is_finite() && gyro.iter().all(|g| g.is_finite())) {
            return;
        }
        if !self.started {
            self.started = true;
            if self.settings.init_from_first_sample
                && let Some(q0) = attitude_from_accel(accel)
            {
                self.set_attitude(&q0);
                self.converged_start = true;
            }
        }
        let step = unit(accel).map(|a| imu_gradient(&self.q, &a));
        self.integrate(gyro, step, dt);
    }

    #[inline]
    fn integrate(&mut self, g: &Vector3<f64>, step: Option<[f64; 4]>, dt: f64) {
        let [q0, q1, q2, q3] = self.q;
        let mut qd = [
            0.5 * (-q1 * g.x - q2 * g.y - q3 * g.z),
            0.5 * (q0 * g.x + q2 * g.z - q3 * g.y),
            0.5 * (q0 * g.y - q1 * g.z + q3 * g.x),
            0.5 * (q0 * g.z + q1 * g.y - q2 * g.x),
        ];
        if let Some(s) = step {
            let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + s[3] * s[3]).sqrt();
            // A (near-)zero gradient means the measurement already fits; normalising it would
            // turn rounding noise into a full-size step.
            if n > 1e-12 && n.is_finite() {
                let beta = self.beta();
                for (d, si) in qd.iter_mut().zip(s) {
                    *d -= beta * si / n;
                }
            }
        }
        let mut q = [q0 + qd[0] * dt, q1 + qd[1] * dt, q2 + qd[2] * dt, q3 + qd[3] * dt];
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n > 0.0 && n.is_finite() {
            q.iter_mut().for_each(|c| *c /= n);
            self.q = q;
        }
        self.elapsed_s += dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_numeric() {
        let q = {
            let v = [0.8, -0.3, 0.4, 0.33];
            let n = v.iter().map(|c: &f64| c * c).sum::<f64>().sqrt();
            v.map(|c| c / n)
        };
        let a = [0.1, 0.3, 0.95];
        let m = [0.2, 0.4, -0.89];
        let (by, bz) = (0.45, -0.89);
        let cost = |q: &[f64; 4]| -> f64 {
            let [q0, q1, q2, q3] = *q;
            let f = [
                2.0 * (q1 * q3 - q0 * q2) - a[0],
                2.0 * (q0 * q1 + q2 * q3) - a[1],
                2.0 * (0.5 - q1 * q1 - q2 * q2) - a[2],
                2.0 * by * (q1 * q2 + q0 * q3) + 2.0 * bz * (q1 * q3 - q0 * q2) - m[0],
                2.0 * by * (0.5 - q1 * q1 - q3 * q3) + 2.0 * bz * (q0 * q1 + q2 * q3) - m[1],
                2.0 * by * (q2 * q3 - q0 * q1) + 2.0 * bz * (0.5 - q1 * q1 - q2 * q2) - m[2],
            ];
            0.5 * f.iter().map(|v| v * v).sum::<f64>()
        };
        let g = marg_gradient(&q, &a, &m, by, bz);
        for i in 0..4 {
            let h = 1e-6;
            let (mut qp, mut qm) = (q, q);
            qp[i] += h;
            qm[i] -= h;
            let num = (cost(&qp) - cost(&qm)) / (2.0 * h);
            assert!((num - g[i]).abs() < 1e-7, "d/dq{i}: numeric {num}, analytic {}", g[i]);
        }
        // The objective's f_b is Rᵀ b: at the true attitude with m = Rᵀ b it vanishes.
        let att = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
        let b = Vector3::new(0.0, by, bz).normalize();
        let m_true = att.inverse() * b;
        let a_true = att.inverse() * Vector3::z();
        let g0 = marg_gradient(&q, &[a_true.x, a_true.y, a_true.z], &[m_true.x, m_true.y, m_true.z], b.y, b.z);
        assert!(g0.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn gain_schedule_decays_exponentially() {
        let mut f = Madgwick::new(MadgwickSettings::default());
        assert!((f.beta() - 5.0).abs() < 1e-12);
        let z = Vector3::zeros();
        let up = Vector3::new(0.0, 0.0, 9.81);
        for _ in 0..30 {
            f.update_imu(&z, &up, 0.01);
        }
        // One time constant: β_f + (β₀ − β_f)/e.
        let expected = 0.05 + 4.95 * (-1f64).exp();
        assert!((f.beta() - expected).abs() < 1e-9, "β(0.3 s) = {}", f.beta());
        for _ in 0..470 {
            f.update_imu(&z, &up, 0.01);
        }
        assert!((f.beta() - 0.05).abs() < 1e-6);
    }

    #[test]
    fn bad_inputs_do_not_corrupt_state() {
        let mut f = Madgwick::new(MadgwickSettings::default());
        let q0 = f.attitude();
        f.update(&Vector3::new(f64::NAN, 0.0, 0.0), &Vector3::z(), &Vector3::y(), 0.01);
        f.update(&Vector3::zeros(), &Vector3::z(), &Vector3::y(), -0.01);
        f.update(&Vector3::zeros(), &Vector3::z(), &Vector3::y(), f64::NAN);
        assert_eq!(f.attitude(), q0);
        // Zero accelerometer: gyro integration only (0.1 rad about z over 1 s).
        for _ in 0..100 {
            f.update(&Vector3::new(0.0, 0.0, 0.1), &Vector3::zeros(), &Vector3::zeros(), 0.01);
        }
        // First-order integration with renormalisation: 2·atan(ω·dt/2) per step.
        assert!((f.attitude().angle() - 0.1).abs() < 1e-7);
    }
}
