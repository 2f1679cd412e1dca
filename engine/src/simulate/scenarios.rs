//! The built-in scenarios: routes, walkers and surroundings.

use super::environment::{Atmosphere, EarthField, MagPatch, Site};
use super::gnss::GnssOptions;
use super::noise::stream;
use super::phone::PhoneModel;
use super::route::{Route, Staircase};
use super::walker::WalkerParams;
use super::{SimError, SimOptions};
use rand::Rng;

/// A scenario's name and what it walks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScenarioInfo {
    pub name: &'static str,
    pub summary: &'static str,
    /// What `--duration` does to it.
    pub duration: &'static str,
}

pub const SCENARIOS: &[ScenarioInfo] = &[
    ScenarioInfo { name: "straight", summary: "one 50 m straight walk outdoors (azimuth 60°), GNSS on", duration: "lengthens the walk to fill the duration" },
    ScenarioInfo { name: "turns", summary: "a 20 m × 12 m rectangle walked clockwise, 90° turns while walking, GNSS on", duration: "repeats the loop" },
    ScenarioInfo { name: "rest", summary: "25 m walk east, stand 20 s, 25 m more, GNSS on", duration: "lengthens the rest" },
    ScenarioInfo { name: "stairs", summary: "indoors: 15 m, three floors up a U-shaped staircase (10.8 m), 15 m back", duration: "rejected (fixed building)" },
    ScenarioInfo {
        name: "fel",
        summary: "the thesis's FEL course, checkpoints 1-2-3-4-1: 39 m at 40°, three floors up, 39 m at 220°, three floors down by the other staircase",
        duration: "repeats the course (the thesis walked it five times)",
    },
    ScenarioInfo {
        name: "walk",
        summary: "a long outdoor walk for benchmarks: loops of a ~540 m route with varied turns, pace changes and occasional rests, GNSS on",
        duration: "sets its length (default 600 s)",
    },
];

/// Everything one simulation needs.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: &'static str,
    pub route: Route,
    pub walker: WalkerParams,
    pub phone: PhoneModel,
    pub site: Site,
    pub field: EarthField,
    pub patches: Vec<MagPatch>,
    pub atmosphere: Atmosphere,
    /// `None`: no GNSS file.
    pub gnss: Option<GnssOptions>,
    /// Standing still before the first step (the thesis's initial still phase, 1–5 s).
    pub still_s: f64,
    pub end_still_s: f64,
}

/// Walking speed on the flat at `pace` (m/s), for sizing routes to a duration.
fn flat_speed(w: &WalkerParams, pace: f64) -> f64 {
    let t = w.period_flat_s * pace;
    w.model_length(1.0 / t) / t
}

/// A turn radius giving the walker's turn rate at walking speed.
fn turn_radius(w: &WalkerParams) -> f64 {
    flat_speed(w, 1.0) / w.turn_rate_dps.to_radians()
}

/// Build the named scenario.
pub fn scenario(name: &str, opts: &SimOptions) -> Result<Scenario, SimError> {
    let info = SCENARIOS.iter().find(|s| s.name.eq_ignore_ascii_case(name)).ok_or_else(|| SimError::UnknownScenario(name.to_string()))?;
    if let Some(d) = opts.duration_s
        && (!d.is_finite() || d <= 0.0)
    {
        return Err(SimError::Duration(format!("--duration must be a positive number of seconds, got {d}")));
    }
    let mut rng = stream(opts.seed, "scenario");
    // Drawn even when overridden, so the rest of the scenario's random stream is unchanged.
    let drawn_still_s = rng.random_range(1.0..=5.0);
    let still_s = match opts.still_s {
        Some(s) if !(s.is_finite() && (0.0..=600.0).contains(&s)) => {
            return Err(SimError::Phone(format!("--still must be between 0 and 600 s, got {s}")));
        }
        Some(s) => s,
        None => drawn_still_s,
    };
    let mut walker = WalkerParams::default();
    let mut sc = Scenario {
        name: info.name,
        route: Route::new(0.0, 0, 3.0),
        walker: walker.clone(),
        phone: PhoneModel::default(),
        site: Site::fel_prague(),
        field: EarthField::thesis_prague(),
        patches: Vec::new(),
        atmosphere: Atmosphere { base_hpa: 985.0, temperature_k: 285.15, drift_hpa_per_h: if rng.random_bool(0.5) { 0.4 } else { -0.4 } },
        gnss: Some(GnssOptions::default()),
        still_s,
        end_still_s: 2.0,
    };
    // Time the fixed parts take, to size what --duration stretches.
    let fixed = still_s + sc.end_still_s;
    let too_short = |need: f64| SimError::Duration(format!("{} needs --duration of at least {need:.0} s", info.name));
    match info.name {
        "straight" => {
            let len = match opts.duration_s {
                Some(d) => {
                    let len = (d - fixed - 1.0) * flat_speed(&walker, 1.0);
                    if len < 3.0 {
                        return Err(too_short(fixed + 4.0));
                    }
                    len
                }
                None => 50.0,
            };
            let r = &mut sc.route;
            *r = Route::new(60.0, 0, 3.0);
            r.mark("A").line(len).stop(1.0).mark("B");
        }
        "turns" => {
            let (w, h) = (12.0, 20.0);
            let radius = turn_radius(&walker);
            let loop_s = 2.0 * (w + h) / flat_speed(&walker, 1.0);
            let loops = match opts.duration_s {
                Some(d) if d < fixed + loop_s * 0.75 => return Err(too_short(fixed + loop_s * 0.75)),
                Some(d) => ((d - fixed) / loop_s).round().max(1.0) as usize,
                None => 1,
            };
            let r = &mut sc.route;
            *r = Route::new(0.0, 0, 3.0);
            r.mark("A");
            for _ in 0..loops {
                r.walk_to(0.0, h, radius)?.mark("B");
                r.walk_to(w, h, radius)?.mark("C");
                r.walk_to(w, 0.0, radius)?.mark("D");
                r.walk_to(0.0, 0.0, radius)?.mark("A");
            }
            r.stop(1.0);
        }
        "rest" => {
            let walk_s = 50.0 / flat_speed(&walker, 1.0) + 2.0;
            let rest = match opts.duration_s {
                Some(d) if d - fixed - walk_s < 1.0 => return Err(too_short(fixed + walk_s + 1.0)),
                Some(d) => d - fixed - walk_s,
                None => 20.0,
            };
            let r = &mut sc.route;
            *r = Route::new(90.0, 0, 3.0);
            r.mark("A").line(25.0).stop(rest).mark("B").line(25.0).stop(1.0).mark("C");
        }
        "stairs" => {
            if opts.duration_s.is_some() {
                return Err(SimError::Duration("stairs is one fixed climb and cannot be stretched; use fel or walk for longer runs".into()));
            }
            sc.gnss = None;
            let r = &mut sc.route;
            *r = Route::new(0.0, 1, 3.6);
            r.set_indoor(true);
            r.mark("A").line(15.0).mark("B").stairs(3, &Staircase::default()).mark("C").line(15.0).stop(1.0).mark("D");
            // Steel in the stairwell.
            sc.patches = vec![MagPatch { center: [0.6, 16.6, 5.4], radius_m: 2.0, delta_ut: [25.0, -15.0, 20.0] }];
        }
        "fel" => {
            sc.gnss = None;
            walker.period_flat_s = 0.522;
            sc.walker = walker.clone();
            let st = Staircase::default();
            let radius = turn_radius(&walker);
            // One course, to size repetitions.
            let course_s = 78.0 / flat_speed(&walker, 1.0) + 2.0 * 81.0 * 0.45 + 25.0 / flat_speed(&walker, 1.0) + 4.0 * 8.0;
            let runs = match opts.duration_s {
                Some(d) if d < fixed + course_s * 0.75 => return Err(too_short(fixed + course_s * 0.75)),
                Some(d) => ((d - fixed) / course_s).round().max(1.0) as usize,
                None => 1,
            };
            let r = &mut sc.route;
            *r = Route::new(40.0, 4, 3.6);
            r.set_indoor(true);
            r.mark("1");
            for run in 0..runs {
                if run > 0 {
                    r.stop_turn(6.0, 40.0);
                }
                r.line(39.0).stop(8.0).mark("2");
                // Up the side staircase at the end of the corridor: six flights leave the
                // walker heading back along it (220°) one stair width to the side.
                r.stairs(3, &st).stop(8.0).mark("3");
                r.line(39.0).stop_turn(8.0, 130.0).mark("4");
                // Out of the department to the main staircase, down, and back in to 1.
                r.line(10.0).stairs(-3, &st);
                r.walk_to(0.0, 0.0, radius)?.stop(6.0).mark("1");
            }
            sc.patches = vec![
                // Reinforced pillar halfway along the 4th-floor corridor.
                MagPatch { center: [12.5, 15.0, 0.0], radius_m: 1.5, delta_ut: [6.0, -8.0, 5.0] },
                // Steel at the foot of the main staircase (the thesis saw 113 µT indoors).
                MagPatch { center: [9.0, -8.5, 0.5], radius_m: 1.8, delta_ut: [40.0, 50.0, -40.0] },
                // Mild disturbance on the 7th floor corridor.
                MagPatch { center: [13.0, 16.0, 10.8], radius_m: 3.0, delta_ut: [-8.0, 6.0, 5.0] },
            ];
        }
        "walk" => {
            let target = opts.duration_s.unwrap_or(600.0);
            if target < fixed + 20.0 {
                return Err(too_short(fixed + 20.0));
            }
            sc.route = city_walk(&walker, target - fixed, &mut rng)?;
            sc.patches = vec![
                MagPatch { center: [60.0, 8.5, 0.0], radius_m: 1.5, delta_ut: [6.0, -5.0, 8.0] },
                MagPatch { center: [140.0, 5.0, 0.0], radius_m: 2.0, delta_ut: [-10.0, 4.0, -6.0] },
                MagPatch { center: [10.0, 95.0, 0.0], radius_m: 1.5, delta_ut: [5.0, 9.0, 4.0] },
            ];
        }
        _ => return Err(SimError::UnknownScenario(name.to_string())),
    }
    if let Some(g) = &opts.gnss {
        sc.gnss = g.clone();
    }
    if let Some(f) = opts.field {
        sc.field = f;
    }
    if let Some(b) = opts.gyro_bias_z_dps {
        if !(b.is_finite() && b.abs() <= 30.0) {
            return Err(SimError::Phone(format!("--gyro-bias-dps must be within ±30 °/s, got {b}")));
        }
        sc.phone.gyro_bias[2] = b.to_radians();
    }
    if let Some(k) = opts.gyro_scale {
        if !(k.is_finite() && (0.5..=1.5).contains(&k)) {
            return Err(SimError::Phone(format!("--gyro-scale must be between 0.5 and 1.5, got {k}")));
        }
        sc.phone.gyro_scale = [k; 3];
    }
    Ok(sc)
}

/// Loops of a varied outdoor route sized to walk for about `walk_s` seconds.
fn city_walk(w: &WalkerParams, walk_s: f64, rng: &mut rand::rngs::StdRng) -> Result<Route, SimError> {
    const VERTICES: [[f64; 2]; 9] =
        [[85.0, 12.0], [128.0, -25.0], [160.0, 30.0], [118.0, 88.0], [70.0, 70.0], [35.0, 115.0], [-30.0, 72.0], [-12.0, 20.0], [0.0, 0.0]];
    let radius = turn_radius(w);
    let first = VERTICES[0];
    let mut r = Route::new(first[0].atan2(first[1]).to_degrees(), 0, 3.0);
    r.mark("V0");
    let mut t = 0.0;
    let mut lap = 0usize;
    'outer: loop {
        lap += 1;
        let pace = rng.random_range(0.96..=1.08);
        r.pace(pace);
        let speed = flat_speed(w, pace);
        for (i, v) in VERTICES.iter().enumerate() {
            let here = r.position();
            let dist = (v[0] - here[0]).hypot(v[1] - here[1]);
            let leg_s = dist / speed + 0.6;
            if t + leg_s >= walk_s {
                // Stop part-way along this leg.
                let frac = ((walk_s - t) / leg_s).clamp(0.0, 1.0);
                if frac * dist > 2.0 {
                    r.walk_to(here[0] + (v[0] - here[0]) * frac, here[1] + (v[1] - here[1]) * frac, radius)?;
                }
                break 'outer;
            }
            r.walk_to(v[0], v[1], radius)?;
            t += leg_s;
            r.mark(&format!("V{}", (i + 1) % VERTICES.len()));
            // Occasional rests (a crossing, a shop window), facing the next leg.
            if rng.random_bool(0.15) && t + 40.0 < walk_s {
                let secs = rng.random_range(5.0..=30.0);
                let next = VERTICES[(i + 1) % VERTICES.len()];
                let p = r.position();
                r.stop_turn(secs, (next[0] - p[0]).atan2(next[1] - p[1]).to_degrees());
                t += secs;
            }
        }
        if lap > 10_000 {
            break;
        }
    }
    r.stop(1.0);
    Ok(r)
}
