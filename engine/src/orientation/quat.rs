//! Attitude helpers on `nalgebra::UnitQuaternion`.
//!
//! Convention everywhere in `orientation`: the attitude quaternion `q` rotates device-frame
//! vectors into the earth frame, `v_enu = q * v_device` (Android's rotation-vector and
//! `getRotationMatrix` convention; also Madgwick's and x-io Fusion's). Device axes are
//! Android's (X right, Y top edge, Z out of the screen); the earth frame is ENU (X east,
//! Y north, Z up). Azimuths are compass angles of device +Y: degrees clockwise from north.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// Attitude: device → ENU.
pub type Attitude = UnitQuaternion<f64>;

/// Wraps an angle to [0, 360).
pub fn wrap_360(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    // rem_euclid can return 360.0 for tiny negative inputs.
    if w >= 360.0 { 0.0 } else { w }
}

/// Wraps an angle to [−180, 180).
pub fn wrap_180(deg: f64) -> f64 {
    wrap_360(deg + 180.0) - 180.0
}

/// Wraps an angle in radians to [−π, π).
pub fn wrap_pi(rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (rad + PI).rem_euclid(TAU);
    if w >= TAU { -PI } else { w - PI }
}

/// Signed smallest difference `a − b` in degrees, in [−180, 180).
pub fn angle_diff_deg(a: f64, b: f64) -> f64 {
    wrap_180(a - b)
}

/// Unwraps a sequence of angles in degrees in place (removes 360° jumps), so it can be
/// smoothed by a linear filter.
pub fn unwrap_deg(angles: &mut [f64]) {
    let mut offset = 0.0;
    let mut prev: Option<f64> = None;
    for a in angles.iter_mut() {
        let raw = *a;
        if let Some(p) = prev {
            offset += angle_diff_deg(raw, p) - (raw - p);
        }
        prev = Some(raw);
        *a = raw + offset;
    }
}

/// Circular mean of angles in degrees, in [0, 360); `None` when empty or when the angles
/// cancel out (no meaningful mean).
pub fn circular_mean_deg(angles: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0usize);
    for a in angles {
        let r = a.to_radians();
        s += r.sin();
        c += r.cos();
        n += 1;
    }
    if n == 0 || (s * s + c * c).sqrt() < 1e-9 * n as f64 {
        return None;
    }
    Some(wrap_360(s.atan2(c).to_degrees()))
}

/// Compass azimuth of device +Y in degrees clockwise from north, [0, 360).
///
/// Same as Android `getOrientation()[0]` (converted to degrees and wrapped): undefined (returns
/// an arbitrary value) when +Y points straight up or down.
pub fn azimuth_deg(q: &Attitude) -> f64 {
    let y = q * Vector3::y();
    wrap_360(y.x.atan2(y.y).to_degrees())
}

/// Tilt: angle between device +Z (out of the screen) and up, degrees (0 = lying flat, screen up).
pub fn tilt_deg(q: &Attitude) -> f64 {
    let z = q * Vector3::z();
    z.z.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Android `getOrientation` angles of an attitude: `[azimuth, pitch, roll]` in radians, with
/// azimuth in (−π, π] clockwise from north, pitch = asin(−R₂₁) (negative when the top edge is
/// raised) and roll = atan2(−R₂₀, R₂₂).
pub fn android_orientation(q: &Attitude) -> [f64; 3] {
    let r = q.to_rotation_matrix();
    let m = r.matrix();
    [m[(0, 1)].atan2(m[(1, 1)]), (-m[(2, 1)]).clamp(-1.0, 1.0).asin(), (-m[(2, 0)]).atan2(m[(2, 2)])]
}

/// Android `SensorManager.getRotationMatrix(R, I, gravity, geomagnetic)`: the device → ENU
/// rotation matrix from an accelerometer reading (pointing up at rest) and a magnetometer
/// reading, both in the device frame. `None` when the readings are degenerate (free fall,
/// field parallel to gravity, non-finite), like Android returning `false`.
pub fn android_rotation_matrix(accel: &Vector3<f64>, mag: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let a_norm = accel.norm();
    let e_norm = mag.norm();
    if !(a_norm.is_finite() && e_norm.is_finite()) || a_norm < 0.1 || e_norm == 0.0 {
        return None;
    }
    let h = mag.cross(accel);
    let h_norm = h.norm();
    // Android rejects |E×A| < 0.1 in its raw units; here relative to |E|·|A| (about 0.6° of
    // separation) so the check does not depend on the units of the readings.
    if h_norm < 1e-2 * a_norm * e_norm {
        return None;
    }
    let h = h / h_norm;
    let a = accel / a_norm;
    let m = a.cross(&h);
    // Rows: east, north, up expressed in device coordinates.
    Some(Matrix3::new(h.x, h.y, h.z, m.x, m.y, m.z, a.x, a.y, a.z))
}

/// Attitude from accelerometer + magnetometer (tilt-compensated compass, magnetic north).
pub fn attitude_from_accel_mag(accel: &Vector3<f64>, mag: &Vector3<f64>) -> Option<Attitude> {
    let r = android_rotation_matrix(accel, mag)?;
    Some(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)))
}

/// Attitude from the accelerometer alone with zero yaw chosen so that device +Y's azimuth is
/// 0 when the device is not vertical (heading unknown without a magnetometer).
pub fn attitude_from_accel(accel: &Vector3<f64>) -> Option<Attitude> {
    let n = accel.norm();
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    // Rotation taking measured "up" onto ENU up, then remove the resulting azimuth.
    let tilt = UnitQuaternion::rotation_between(&(accel / n), &Vector3::z())
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let az = azimuth_deg(&tilt);
    Some(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), az.to_radians()) * tilt)
}

/// Android `TYPE_ROTATION_VECTOR` values `[x, y, z]` or `[x, y, z, w]` (`x·sin(θ/2)`, …,
/// `cos(θ/2)`) to the device → ENU attitude. When `w` is missing (older devices) it is
/// `√(1 − x² − y² − z²)`, clamped at 0 (`getQuaternionFromVector`). `None` for non-finite
/// values or fewer than three.
pub fn attitude_from_rotation_vector(values: &[f64]) -> Option<Attitude> {
    let (x, y, z) = match values {
        [x, y, z, ..] => (*x, *y, *z),
        _ => return None,
    };
    let w = match values.get(3) {
        Some(&w) => w,
        None => (1.0 - x * x - y * y - z * z).max(0.0).sqrt(),
    };
    let q = Quaternion::new(w, x, y, z);
    if !q.coords.iter().all(|c| c.is_finite()) || q.norm() == 0.0 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(q))
}

/// An attitude from compass azimuth (device +Y, clockwise from north), Android pitch and roll
/// (radians, as [`android_orientation`] returns them). Useful to build test and start states.
pub fn attitude_from_android_angles(azimuth_deg: f64, pitch: f64, roll: f64) -> Attitude {
    // R = Rz(−azimuth) · Rx(−pitch) · Ry(roll) reproduces Android's getOrientation
    // decomposition (its pitch is asin(−R₂₁), hence the sign).
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -azimuth_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll)
}

/// The angular rate about the earth vertical (rad/s, positive counter-clockwise seen from
/// above, i.e. azimuth decreasing) from a device-frame gyro reading and the device-frame "up"
/// direction (e.g. a low-passed accelerometer reading; need not be unit length).
pub fn vertical_rate(gyro: &Vector3<f64>, up_device: &Vector3<f64>) -> Option<f64> {
    let n = up_device.norm();
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    Some(gyro.dot(up_device) / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn wrapping_helpers() {
        assert_eq!(wrap_360(-10.0), 350.0);
        assert_eq!(wrap_360(720.0), 0.0);
        assert_eq!(wrap_360(-1e-18), 0.0);
        assert_eq!(wrap_180(190.0), -170.0);
        assert_eq!(wrap_180(180.0), -180.0);
        assert_eq!(angle_diff_deg(10.0, 350.0), 20.0);
        assert_eq!(angle_diff_deg(350.0, 10.0), -20.0);
        assert!(close(wrap_pi(3.0 * PI / 2.0), -PI / 2.0, 1e-12));
        let mut a = vec![350.0, 355.0, 2.0, 10.0, 5.0, 355.0];
        unwrap_deg(&mut a);
        assert_eq!(a, vec![350.0, 355.0, 362.0, 370.0, 365.0, 355.0]);
        assert!(close(circular_mean_deg([350.0, 10.0]).unwrap(), 0.0, 1e-9) || close(circular_mean_deg([350.0, 10.0]).unwrap(), 360.0, 1e-9));
        assert!(close(circular_mean_deg([80.0, 100.0, 90.0]).unwrap(), 90.0, 1e-9));
        assert!(circular_mean_deg([0.0, 180.0]).is_none());
        assert!(circular_mean_deg(std::iter::empty()).is_none());
    }

    /// Readings for a device whose axes (in ENU) are the columns of `r`, in a field with
    /// horizontal component 20 (pointing north) and 40 down.
    fn readings(r: &Matrix3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let up = Vector3::new(0.0, 0.0, 9.81);
        let field = Vector3::new(0.0, 20.0, -40.0);
        (r.transpose() * up, r.transpose() * field)
    }

    #[test]
    fn get_rotation_matrix_hand_built_cases() {
        // Flat, screen up, top edge north: identity, azimuth 0.
        let (a, m) = readings(&Matrix3::identity());
        let r = android_rotation_matrix(&a, &m).unwrap();
        assert!((r - Matrix3::identity()).norm() < 1e-12);
        assert_eq!(a, Vector3::new(0.0, 0.0, 9.81));
        assert_eq!(m, Vector3::new(0.0, 20.0, -40.0));

        // Flat, top edge east: device Y = east, X = south. Hand-derived readings:
        // north = −X so the field reads (−20, 0, −40); azimuth 90°.
        let a = Vector3::new(0.0, 0.0, 9.81);
        let m = Vector3::new(-20.0, 0.0, -40.0);
        let q = attitude_from_accel_mag(&a, &m).unwrap();
        assert!(close(azimuth_deg(&q), 90.0, 1e-9));
        let o = android_orientation(&q);
        assert!(close(o[0], FRAC_PI_2, 1e-12) && close(o[1], 0.0, 1e-12) && close(o[2], 0.0, 1e-12));
        assert!((q * Vector3::y() - Vector3::x()).norm() < 1e-12);

        // Upright portrait facing the user to the south: Y up, Z south, X east.
        // Gravity reading (0, 9.81, 0); field: north = −Z, down = −Y → (0, −40, −20).
        let a = Vector3::new(0.0, 9.81, 0.0);
        let m = Vector3::new(0.0, -40.0, -20.0);
        let r = android_rotation_matrix(&a, &m).unwrap();
        let expected = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        assert!((r - expected).norm() < 1e-12);
        let q = attitude_from_accel_mag(&a, &m).unwrap();
        let o = android_orientation(&q);
        assert!(close(o[1], -FRAC_PI_2, 1e-9), "pitch {}", o[1]);
        assert!(close(tilt_deg(&q), 90.0, 1e-9));

        // Flat, screen up, rolled 30° to the right (right edge down): roll = atan2(-ax, az).
        let roll = 30f64.to_radians();
        let a = Vector3::new(-9.81 * roll.sin(), 0.0, 9.81 * roll.cos());
        let o = android_orientation(&attitude_from_accel_mag(&a, &Vector3::new(0.0, 20.0, -40.0)).unwrap());
        assert!(close(o[2], roll, 1e-9), "roll {}", o[2]);

        // Degenerate: field parallel to gravity, or no gravity.
        assert!(android_rotation_matrix(&Vector3::new(0.0, 0.0, 9.81), &Vector3::new(0.0, 0.0, -40.0)).is_none());
        assert!(android_rotation_matrix(&Vector3::zeros(), &m).is_none());
    }

    #[test]
    fn android_angles_round_trip_and_readings() {
        for &(az, p, r) in &[(0.0, 0.0, 0.0), (40.0, -0.3, 0.2), (250.0, 0.5, -1.0), (359.0, -1.2, 2.5)] {
            let q = attitude_from_android_angles(az, p, r);
            let o = android_orientation(&q);
            assert!(close(wrap_360(o[0].to_degrees()), az, 1e-9), "az {az}");
            assert!(close(o[1], p, 1e-9) && close(o[2], r, 1e-9));
            assert!(close(azimuth_deg(&q), az, 1e-9));
            // getRotationMatrix on the readings this attitude would produce gives it back.
            let (a, m) = readings(q.to_rotation_matrix().matrix());
            let back = attitude_from_accel_mag(&a, &m).unwrap();
            assert!(q.angle_to(&back) < 1e-9);
        }
    }

    #[test]
    fn quaternion_algebra_against_hand_values() {
        // 90° about ENU up maps east to north (counter-clockwise seen from above).
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
        assert!((rz * Vector3::x() - Vector3::y()).norm() < 1e-12);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((rz.quaternion().coords - nalgebra::Vector4::new(0.0, 0.0, h, h)).norm() < 1e-12);
        // Composition: first 90° about x, then 90° about z: y → z → z; x → x → y.
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
        let c = rz * rx;
        assert!((c * Vector3::y() - Vector3::z()).norm() < 1e-12);
        assert!((c * Vector3::x() - Vector3::y()).norm() < 1e-12);
        // Inverse undoes it.
        assert!(((c.inverse() * c) * Vector3::new(0.3, -0.2, 0.9) - Vector3::new(0.3, -0.2, 0.9)).norm() < 1e-12);
        // Slerp half-way between identity and 90° about z is 45° about z.
        let half = UnitQuaternion::identity().slerp(&rz, 0.5);
        let v = half * Vector3::x();
        assert!((v - Vector3::new(h, h, 0.0)).norm() < 1e-12);
        // A device turned 90° CCW (seen from above) from north has its top edge west: 270°.
        assert!(close(azimuth_deg(&rz), 270.0, 1e-9));
    }

    #[test]
    fn rotation_vector_conversion() {
        // Rotation vector for 90° about z: (0, 0, sin 45°) with or without w.
        let s = 45f64.to_radians().sin();
        let q3 = attitude_from_rotation_vector(&[0.0, 0.0, s]).unwrap();
        let q4 = attitude_from_rotation_vector(&[0.0, 0.0, s, s, 0.0]).unwrap();
        assert!(q3.angle_to(&q4) < 1e-12);
        assert!((q3 * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!(attitude_from_rotation_vector(&[0.1, 0.2]).is_none());
        assert!(attitude_from_rotation_vector(&[f64::NAN, 0.0, 0.0]).is_none());
        // Slightly out-of-range magnitude (rounding on the phone) clamps w to 0.
        let q = attitude_from_rotation_vector(&[1.0000001, 0.0, 0.0]).unwrap();
        assert!(close(q.angle(), PI, 1e-6));
    }

    #[test]
    fn accel_only_attitude_and_vertical_rate() {
        let q = attitude_from_accel(&Vector3::new(0.0, 3.0, 9.0)).unwrap();
        assert!(((q * Vector3::new(0.0, 3.0, 9.0).normalize()) - Vector3::z()).norm() < 1e-12);
        assert!(close(azimuth_deg(&q), 0.0, 1e-9) || close(azimuth_deg(&q), 360.0, 1e-9));
        assert!(attitude_from_accel(&Vector3::zeros()).is_none());
        // Upright phone (Y up): turning about the vertical shows on the gyro's y axis.
        assert_eq!(vertical_rate(&Vector3::new(0.0, 0.5, 0.1), &Vector3::new(0.0, 9.81, 0.0)), Some(0.5));
    }
}
