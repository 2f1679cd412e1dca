//! Inertial and magnetic streams from the true kinematics: accelerometer, gyroscope,
//! magnetometer and the Android TYPE_ORIENTATION compass.

use super::csv::{push_fixed, push_i64};
use super::environment::field_at;
use super::noise::{RandomWalk, gauss, jittered_times, stream};
use super::walker::{Cursor, Pose};
use super::world::World;
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

/// Half-width of the central differences, seconds.
const H: f64 = 0.002;

/// Device-to-ENU rotation of a pose: yaw about up (azimuth is clockwise), then pitch about
/// device X, then roll about device Y.
pub(crate) fn attitude(p: &Pose) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -p.yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), p.pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p.roll)
}

/// True specific force in device axes (m/s², what an ideal accelerometer reads) and the pose.
pub(crate) fn specific_force(w: &World, t: f64, cur: &mut Cursor) -> (Vector3<f64>, Pose) {
    let a = w.plan.pose(t - H, cur).pos;
    let b = w.plan.pose(t, cur);
    let c = w.plan.pose(t + H, cur).pos;
    let acc = Vector3::new(
        (a[0] - 2.0 * b.pos[0] + c[0]) / (H * H),
        (a[1] - 2.0 * b.pos[1] + c[1]) / (H * H),
        (a[2] - 2.0 * b.pos[2] + c[2]) / (H * H) + w.site.gravity_mps2,
    );
    (attitude(&b).inverse_transform_vector(&acc), b)
}

fn row3(out: &mut String, w: &World, t: f64, v: &Vector3<f64>, decimals: u32) {
    push_i64(out, w.ns(t));
    for k in 0..3 {
        out.push(',');
        push_fixed(out, v[k], decimals);
    }
    out.push('\n');
}

fn times(w: &World, rng: &mut rand::rngs::StdRng, p: [f64; 4]) -> Vec<f64> {
    jittered_times(rng, 0.0, w.plan.t_end, p[0], p[1], p[2], p[3])
}

pub(crate) fn accelerometer(w: &World) -> String {
    let mut rng = stream(w.seed, "accelerometer");
    let ts = times(w, &mut rng, w.phone.accel_period_s);
    let scale = w.phone.gravity_reading / w.site.gravity_mps2;
    let mut out = String::with_capacity(ts.len() * 48 + 32);
    out.push_str("timestamp_ns,x,y,z\n");
    let mut cur = Cursor::default();
    let sd = w.phone.accel_noise;
    for t in ts {
        let (f, _) = specific_force(w, t, &mut cur);
        let v = f * scale + Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * sd;
        row3(&mut out, w, t, &v, 4);
    }
    out
}

/// The gyro's true bias over time (device axes, rad/s).
pub(crate) struct GyroBias {
    walk: [RandomWalk; 3],
    ramp: f64,
    tau: f64,
    b0: [f64; 3],
}

impl GyroBias {
    pub(crate) fn new(w: &World) -> Self {
        let mut rng = stream(w.seed, "gyro-bias");
        let span = w.plan.t_end + 10.0;
        let p = w.phone;
        let walk = [0, 1, 2].map(|_| RandomWalk::new(&mut rng, p.gyro_bias_walk, 10.0, span));
        // Azimuth is clockwise, body rates counter-clockwise: a negative azimuth drift is a
        // positive Z rate error.
        let ramp = -p.gyro_azimuth_drift_deg_per_min.to_radians() / 60.0;
        GyroBias { walk, ramp, tau: p.gyro_drift_tau_s.max(1e-3), b0: p.gyro_bias }
    }

    pub(crate) fn at(&self, t: f64) -> Vector3<f64> {
        let ramp = self.ramp * (1.0 - (-t / self.tau).exp());
        Vector3::new(self.b0[0] + self.walk[0].at(t), self.b0[1] + self.walk[1].at(t), self.b0[2] + ramp + self.walk[2].at(t))
    }
}

/// True body rates in device axes, rad/s.
pub(crate) fn body_rate(w: &World, t: f64, cur: &mut Cursor) -> Vector3<f64> {
    let a = attitude(&w.plan.pose(t - H, cur));
    let b = attitude(&w.plan.pose(t + H, cur));
    (a.inverse() * b).scaled_axis() / (2.0 * H)
}

pub(crate) fn gyroscope(w: &World) -> String {
    let mut rng = stream(w.seed, "gyroscope");
    let ts = times(w, &mut rng, w.phone.gyro_period_s);
    let bias = GyroBias::new(w);
    let mut out = String::with_capacity(ts.len() * 2 * 52 + 32);
    out.push_str("timestamp_ns,x,y,z\n");
    let mut cur = Cursor::default();
    let sd = w.phone.gyro_noise;
    for (i, &t) in ts.iter().enumerate() {
        let k = w.phone.gyro_scale;
        let v = body_rate(w, t, &mut cur).component_mul(&Vector3::new(k[0], k[1], k[2]))
            + bias.at(t)
            + Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * sd;
        row3(&mut out, w, t, &v, 6);
        // The S4 logs at 200 Hz but its values change at 100 Hz: most values appear twice.
        if rng.random_bool(w.phone.gyro_duplicate_fraction.clamp(0.0, 1.0)) {
            let next = ts.get(i + 1).copied().unwrap_or(t + w.phone.gyro_period_s[0]);
            let dup = t + (next - t) * rng.random_range(0.35..0.65);
            row3(&mut out, w, dup, &v, 6);
        }
    }
    out
}

/// True (disturbed) field in device axes at a pose, µT.
fn field_device(w: &World, p: &Pose) -> Vector3<f64> {
    let b = field_at(&w.earth, w.patches, p.pos);
    attitude(p).inverse_transform_vector(&Vector3::new(b[0], b[1], b[2]))
}

fn mag_noise(w: &World, rng: &mut rand::rngs::StdRng) -> Vector3<f64> {
    Vector3::new(gauss(rng) * w.phone.mag_noise_xy, gauss(rng) * w.phone.mag_noise_xy, gauss(rng) * w.phone.mag_noise_z)
}

pub(crate) fn magnetometer(w: &World) -> String {
    let mut rng = stream(w.seed, "magnetometer");
    let ts = times(w, &mut rng, w.phone.mag_period_s);
    let mut out = String::with_capacity(ts.len() * 48 + 32);
    out.push_str("timestamp_ns,x,y,z\n");
    let mut cur = Cursor::default();
    for t in ts {
        let p = w.plan.pose(t, &mut cur);
        let v = field_device(w, &p) + mag_noise(w, &mut rng);
        row3(&mut out, w, t, &v, 3);
    }
    out
}

/// Android's getRotationMatrix + getOrientation on (gravity-ish) acceleration and field:
/// azimuth of device +Y from magnetic north (0..360°), and the legacy TYPE_ORIENTATION pitch
/// (positive when device Z moves toward +Y, i.e. the top edge goes down) and roll (positive
/// when device X moves toward +Z, i.e. the right edge goes up), degrees.
pub(crate) fn compass(acc: &Vector3<f64>, mag: &Vector3<f64>) -> Option<[f64; 3]> {
    let h = mag.cross(acc);
    let hn = h.norm();
    let an = acc.norm();
    if hn < 1e-6 || an < 1e-6 {
        return None;
    }
    let h = h / hn;
    let a = acc / an;
    let m = a.cross(&h);
    let az = h.y.atan2(m.y).to_degrees().rem_euclid(360.0);
    let pitch = (-a.y).clamp(-1.0, 1.0).asin().to_degrees();
    let roll = a.x.atan2(a.z).to_degrees();
    Some([az, pitch, roll])
}

pub(crate) fn orientation(w: &World) -> String {
    let mut rng = stream(w.seed, "orientation");
    let ts = times(w, &mut rng, w.phone.orientation_period_s);
    let scale = w.phone.gravity_reading / w.site.gravity_mps2;
    let mut out = String::with_capacity(ts.len() * 40 + 48);
    out.push_str("timestamp_ns,azimuth_deg,pitch_deg,roll_deg\n");
    let mut cur = Cursor::default();
    let k = w.phone.compass_smoothing.clamp(1e-3, 1.0);
    let mut acc_f: Option<Vector3<f64>> = None;
    let mut mag_f: Option<Vector3<f64>> = None;
    for t in ts {
        let (f, pose) = specific_force(w, t, &mut cur);
        let acc = f * scale + Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * w.phone.accel_noise;
        let mag = field_device(w, &pose) + mag_noise(w, &mut rng);
        // The fused sensor low-passes its inputs a little.
        let a = acc_f.map_or(acc, |p| p + (acc - p) * k);
        let m = mag_f.map_or(mag, |p| p + (mag - p) * k);
        acc_f = Some(a);
        mag_f = Some(m);
        let Some([az, pitch, roll]) = compass(&a, &m) else { continue };
        push_i64(&mut out, w.ns(t));
        out.push(',');
        push_fixed(&mut out, az, 3);
        out.push(',');
        push_fixed(&mut out, pitch, 3);
        out.push(',');
        push_fixed(&mut out, roll, 3);
        out.push('\n');
    }
    out
}
