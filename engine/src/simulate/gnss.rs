//! GNSS fixes at 1 Hz with correlated errors, indoor outages (or indoor fixes far off while
//! claiming a few metres) and optional multipath jumps.

use super::csv::{push_fixed, push_i64, push_u64};
use super::noise::{gauss, stream};
use super::walker::Cursor;
use super::world::World;
use rand::Rng;

/// How the simulated receiver behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssOptions {
    /// Fix interval, seconds.
    pub interval_s: f64,
    /// Slowly varying error per axis (Gauss–Markov): standard deviation (m) and time
    /// constant (s).
    pub bias_sd_m: f64,
    pub bias_tau_s: f64,
    /// White error per axis, metres.
    pub white_sd_m: f64,
    /// No fixes while indoors; after leaving a building the first fix comes only after a
    /// re-acquisition delay (uniform range, s).
    pub indoor_outages: bool,
    pub reacquire_s: [f64; 2],
    /// Multipath jumps the reported accuracy does not show.
    pub multipath: Option<Multipath>,
    /// Fixes indoors instead of an outage: far off while claiming a few metres.
    pub indoor_fixes: Option<IndoorFixes>,
}

/// What a phone's GNSS does inside a building with a view of some sky through windows:
/// fixes keep coming, tens of metres off (an offset that wanders slowly), with the accuracy
/// of an open sky.
#[derive(Debug, Clone, PartialEq)]
pub struct IndoorFixes {
    /// Size of the offset (uniform range, metres), drawn on entering, and how fast its
    /// direction wanders (random walk, degrees per √second).
    pub offset_m: [f64; 2],
    pub wander_deg_per_s: f64,
    /// The accuracy the fixes claim, metres.
    pub claimed_accuracy_m: f64,
}

impl Default for IndoorFixes {
    fn default() -> Self {
        IndoorFixes { offset_m: [20.0, 40.0], wander_deg_per_s: 2.0, claimed_accuracy_m: 8.0 }
    }
}

/// Occasional jumps of the fix (reflections in street canyons).
#[derive(Debug, Clone, PartialEq)]
pub struct Multipath {
    /// Mean time between jumps, seconds.
    pub mean_interval_s: f64,
    /// Jump size (uniform range, metres) and duration (uniform range, seconds).
    pub size_m: [f64; 2],
    pub duration_s: [f64; 2],
}

impl Default for GnssOptions {
    /// A phone outdoors in a street: a few metres of error.
    fn default() -> Self {
        GnssOptions {
            interval_s: 1.0,
            bias_sd_m: 2.5,
            bias_tau_s: 60.0,
            white_sd_m: 0.8,
            indoor_outages: true,
            reacquire_s: [5.0, 20.0],
            multipath: None,
            indoor_fixes: None,
        }
    }
}

impl Default for Multipath {
    fn default() -> Self {
        Multipath { mean_interval_s: 120.0, size_m: [8.0, 30.0], duration_s: [3.0, 15.0] }
    }
}

pub(crate) fn gnss(w: &World, o: &GnssOptions) -> String {
    let mut rng = stream(w.seed, "gnss");
    let interval = o.interval_s.max(0.05);
    let mut out = String::with_capacity((w.plan.t_end / interval) as usize * 120 + 160);
    out.push_str("timestamp_ns,latitude,longitude,provider,altitude_m,accuracy_m,speed_mps,bearing_deg,satellites_in_view,satellites_used,fix_time_ns\n");
    let phi = (-interval / o.bias_tau_s.max(1e-3)).exp();
    let innov = (1.0 - phi * phi).sqrt() * o.bias_sd_m;
    let mut bias = [gauss(&mut rng) * o.bias_sd_m, gauss(&mut rng) * o.bias_sd_m];
    let per_axis = o.bias_sd_m.hypot(o.white_sd_m);
    // Radius holding 68 % of a circular 2-D Gaussian: σ·√(−2 ln 0.32).
    let r68 = per_axis * (-2.0 * 0.32f64.ln()).sqrt();
    let mut cur = Cursor::default();
    let mut cur_prev = Cursor::default();
    let mut blocked_until = f64::NEG_INFINITY;
    let mut was_indoor = false;
    let mut jump: Option<(f64, [f64; 2])> = None;
    // Indoors with `indoor_fixes`: the offset's size and direction.
    let mut indoor_off: Option<(f64, f64)> = None;
    let mut in_view: i32 = rng.random_range(18..=26);
    let mut t = rng.random_range(0.0..interval);
    while t <= w.plan.t_end {
        let pose = w.plan.pose(t, &mut cur);
        for b in bias.iter_mut() {
            *b = phi * *b + innov * gauss(&mut rng);
        }
        let indoor_fix = match (&o.indoor_fixes, pose.indoor) {
            (Some(f), true) => {
                let (size, dir) = *indoor_off
                    .get_or_insert_with(|| (rng.random_range(f.offset_m[0]..=f.offset_m[1].max(f.offset_m[0])), rng.random_range(0.0..std::f64::consts::TAU)));
                let dir = dir + f.wander_deg_per_s.to_radians() * interval.sqrt() * gauss(&mut rng);
                indoor_off = Some((size, dir));
                Some(([size * dir.sin(), size * dir.cos()], f.claimed_accuracy_m))
            }
            _ => {
                indoor_off = None;
                None
            }
        };
        if o.indoor_outages && indoor_fix.is_none() {
            if pose.indoor {
                was_indoor = true;
                t += interval;
                continue;
            }
            if was_indoor {
                was_indoor = false;
                blocked_until = t + rng.random_range(o.reacquire_s[0]..=o.reacquire_s[1].max(o.reacquire_s[0]));
            }
            if t < blocked_until {
                t += interval;
                continue;
            }
        }
        let mut err = [bias[0] + o.white_sd_m * gauss(&mut rng), bias[1] + o.white_sd_m * gauss(&mut rng)];
        if let Some((off, _)) = indoor_fix {
            err[0] += off[0];
            err[1] += off[1];
        }
        if let Some(mp) = &o.multipath {
            match jump {
                Some((until, _)) if t > until => jump = None,
                None if rng.random_bool((interval / mp.mean_interval_s.max(interval)).min(1.0)) => {
                    let size = rng.random_range(mp.size_m[0]..=mp.size_m[1].max(mp.size_m[0]));
                    let dir = rng.random_range(0.0..std::f64::consts::TAU);
                    let dur = rng.random_range(mp.duration_s[0]..=mp.duration_s[1].max(mp.duration_s[0]));
                    jump = Some((t + dur, [size * dir.sin(), size * dir.cos()]));
                }
                _ => {}
            }
            if let Some((_, j)) = jump {
                err[0] += j[0];
                err[1] += j[1];
            }
        }
        let (lat, lon) = w.site.to_geodetic(pose.pos[0] + err[0], pose.pos[1] + err[1]);
        let before = w.plan.pose((t - 1.0).max(0.0), &mut cur_prev);
        let speed = (pose.pos[0] - before.pos[0]).hypot(pose.pos[1] - before.pos[1]) / t.clamp(1e-3, 1.0);
        let speed_meas = (speed + 0.15 * gauss(&mut rng)).max(0.0);
        in_view = (in_view + rng.random_range(-1..=1)).clamp(14, 30);
        let used = (in_view / 2 + rng.random_range(-2..=2)).clamp(4, in_view);
        let fix_time = t;
        let logged = t + rng.random_range(0.05..0.3);
        push_i64(&mut out, w.ns(logged));
        out.push(',');
        push_fixed(&mut out, lat, 8);
        out.push(',');
        push_fixed(&mut out, lon, 8);
        out.push_str(",gps,");
        push_fixed(&mut out, w.site.alt_m + pose.pos[2] + 4.0 * gauss(&mut rng), 1);
        out.push(',');
        let claimed = indoor_fix.map_or(r68, |(_, acc)| acc);
        push_fixed(&mut out, (claimed * (1.0 + 0.1 * gauss(&mut rng))).max(1.0), 1);
        out.push(',');
        push_fixed(&mut out, speed_meas, 2);
        out.push(',');
        if speed_meas > 0.5 {
            let bearing = (pose.heading.to_degrees() + 4.0 * gauss(&mut rng)).rem_euclid(360.0);
            push_fixed(&mut out, bearing, 1);
        }
        out.push(',');
        push_u64(&mut out, in_view as u64);
        out.push(',');
        push_u64(&mut out, used as u64);
        out.push(',');
        push_i64(&mut out, w.ns(fix_time));
        out.push('\n');
        t += interval;
    }
    out
}
