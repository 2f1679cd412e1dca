//! Ground truth: per step, per checkpoint, and a 10 Hz pose track.

use super::csv::{push_fixed, push_i64};
use super::imu::GyroBias;
use super::route::Terrain;
use super::walker::Cursor;
use super::world::World;

/// One true step, at its heel strike.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthStep {
    /// Seconds from the session start.
    pub t: f64,
    pub timestamp_ns: i64,
    /// Where the step ended, local ENU metres (true north); `up_m` is the floor-level height
    /// above the start (no body bob).
    pub east_m: f64,
    pub north_m: f64,
    pub up_m: f64,
    pub floor: i32,
    /// Azimuth of the step's horizontal displacement, degrees clockwise from true north, so
    /// that east += length·sin(heading), north += length·cos(heading) reproduces the track.
    pub heading_deg: f64,
    /// Horizontal length of the displacement, metres.
    pub step_length_m: f64,
    pub period_s: f64,
    pub terrain: Terrain,
}

/// A checkpoint as written to `…-checkpoints.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthCheckpoint {
    pub t: f64,
    pub timestamp_ns: i64,
    pub label: String,
    pub east_m: f64,
    pub north_m: f64,
    pub up_m: f64,
    pub floor: i32,
    pub lat_deg: f64,
    pub lon_deg: f64,
}

pub(crate) fn steps(w: &World) -> Vec<TruthStep> {
    let plan = w.plan;
    let mut seg = 0usize;
    let mut out = Vec::with_capacity(plan.steps.len());
    for st in &plan.steps {
        let (a, _, _) = plan.path_at(st.s0, &mut seg);
        let (b, _, _) = plan.path_at(st.s0 + st.len, &mut seg);
        let (de, dn) = (b[0] - a[0], b[1] - a[1]);
        let up = st.up0 + st.rise;
        out.push(TruthStep {
            t: st.t1,
            timestamp_ns: w.ns(st.t1),
            east_m: b[0],
            north_m: b[1],
            up_m: up,
            floor: plan.floor_of(up),
            heading_deg: de.atan2(dn).to_degrees().rem_euclid(360.0),
            step_length_m: de.hypot(dn),
            period_s: st.t1 - st.t0,
            terrain: st.terrain,
        });
    }
    out
}

pub(crate) fn checkpoints(w: &World) -> Vec<TruthCheckpoint> {
    let mut cur = Cursor::default();
    w.plan
        .marks
        .iter()
        .map(|m| {
            let p = w.plan.pose(m.t, &mut cur);
            // Checkpoints are where the walker is over the floor: drop sway and bob.
            let (e, n, up) = floor_point(w, m.t).unwrap_or((p.pos[0], p.pos[1], p.pos[2]));
            let (lat, lon) = w.site.to_geodetic(e, n);
            TruthCheckpoint {
                t: m.t,
                timestamp_ns: w.ns(m.t),
                label: m.label.clone(),
                east_m: e,
                north_m: n,
                up_m: up,
                floor: w.plan.floor_of(up),
                lat_deg: lat,
                lon_deg: lon,
            }
        })
        .collect()
}

/// The walker's point on the path (no sway or bob) at `t`.
fn floor_point(w: &World, t: f64) -> Option<(f64, f64, f64)> {
    use super::walker::Phase;
    let plan = w.plan;
    for ph in &plan.phases {
        match ph {
            Phase::Still(s) if t >= s.t0 && t <= s.t1 => return Some((s.en[0], s.en[1], s.up)),
            Phase::Walk { t0, t1, k0, k1 } if t >= *t0 && t <= *t1 => {
                let st = plan.steps[*k0..*k1].iter().find(|s| t <= s.t1)?;
                let u = ((t - st.t0) / (st.t1 - st.t0)).clamp(0.0, 1.0);
                let s = st.s0 + st.along(u);
                let mut seg = 0;
                let (en, _, _) = plan.path_at(s, &mut seg);
                return Some((en[0], en[1], st.up0 + st.climb(u)));
            }
            _ => {}
        }
    }
    None
}

pub(crate) fn steps_csv(steps: &[TruthStep]) -> String {
    let mut out = String::with_capacity(steps.len() * 96 + 120);
    out.push_str("timestamp_ns,step,east_m,north_m,up_m,floor,heading_deg,step_length_m,period_s,terrain\n");
    for (i, s) in steps.iter().enumerate() {
        push_i64(&mut out, s.timestamp_ns);
        out.push(',');
        push_i64(&mut out, i as i64 + 1);
        for (v, d) in [(s.east_m, 6), (s.north_m, 6), (s.up_m, 6)] {
            out.push(',');
            push_fixed(&mut out, v, d);
        }
        out.push(',');
        push_i64(&mut out, i64::from(s.floor));
        for (v, d) in [(s.heading_deg, 6), (s.step_length_m, 6), (s.period_s, 6)] {
            out.push(',');
            push_fixed(&mut out, v, d);
        }
        out.push(',');
        out.push_str(s.terrain.name());
        out.push('\n');
    }
    out
}

pub(crate) fn checkpoints_csv(cps: &[TruthCheckpoint]) -> String {
    let mut out = String::from("timestamp_ns,latitude,longitude,east_m,north_m,up_m,floor,label\n");
    for c in cps {
        push_i64(&mut out, c.timestamp_ns);
        out.push(',');
        push_fixed(&mut out, c.lat_deg, 9);
        out.push(',');
        push_fixed(&mut out, c.lon_deg, 9);
        out.push(',');
        push_fixed(&mut out, c.east_m, 4);
        out.push(',');
        push_fixed(&mut out, c.north_m, 4);
        out.push(',');
        push_fixed(&mut out, c.up_m, 3);
        out.push(',');
        push_i64(&mut out, i64::from(c.floor));
        out.push(',');
        out.push_str(&c.label);
        out.push('\n');
    }
    out
}

/// 10 Hz true pose: position (with sway and bob), walking direction, the device's true
/// attitude and the gyro's true bias.
pub(crate) fn pose_csv(w: &World) -> String {
    let bias = GyroBias::new(w);
    let n = (w.plan.t_end * 10.0) as usize + 1;
    let mut out = String::with_capacity(n * 120 + 160);
    out.push_str("timestamp_ns,east_m,north_m,up_m,floor,walking,heading_deg,device_azimuth_deg,pitch_deg,roll_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z\n");
    let mut cur = Cursor::default();
    for i in 0..n {
        let t = i as f64 * 0.1;
        let p = w.plan.pose(t, &mut cur);
        let b = bias.at(t);
        push_i64(&mut out, w.ns(t));
        for v in p.pos {
            out.push(',');
            push_fixed(&mut out, v, 4);
        }
        out.push(',');
        push_i64(&mut out, i64::from(w.plan.floor_of(p.pos[2])));
        out.push_str(if p.walking { ",1" } else { ",0" });
        for v in [p.heading.to_degrees().rem_euclid(360.0), p.yaw.to_degrees().rem_euclid(360.0), p.pitch.to_degrees(), p.roll.to_degrees()] {
            out.push(',');
            push_fixed(&mut out, v, 3);
        }
        for k in 0..3 {
            out.push(',');
            push_fixed(&mut out, b[k], 6);
        }
        out.push('\n');
    }
    out
}
