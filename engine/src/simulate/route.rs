//! The walked route: straight lines, arcs, stair flights, stops and checkpoint marks, in a
//! local ENU frame (metres east/north of the start, up from the start floor; true north).

use super::SimError;
use super::noise::wrap_pi;
use std::f64::consts::PI;

/// Which cadence a stretch is walked at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terrain {
    Flat,
    StairsUp,
    StairsDown,
}

impl Terrain {
    pub fn name(self) -> &'static str {
        match self {
            Terrain::Flat => "flat",
            Terrain::StairsUp => "up",
            Terrain::StairsDown => "down",
        }
    }
}

/// The geometry of one moving segment.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Line,
    /// Constant-radius turn; `turn` in radians, positive = clockwise (to the right).
    Arc {
        radius: f64,
        turn: f64,
    },
    /// A straight flight: one step per tread, `rise` metres per step (negative going down).
    Flight {
        steps: u32,
        tread: f64,
        rise: f64,
    },
}

/// One moving segment, placed.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub shape: Shape,
    /// Horizontal length, metres.
    pub len: f64,
    pub start_en: [f64; 2],
    /// Heading at the start: azimuth, radians clockwise from true north.
    pub az0: f64,
    pub up0: f64,
    /// Cadence class of steps on this segment.
    pub terrain: Terrain,
    /// Nominal step length here instead of the walker's flat-ground model (tight landings).
    pub step_hint_m: Option<f64>,
    pub indoor: bool,
}

impl Segment {
    /// Position (east, north) and heading at distance `x` (0..len) along the segment.
    pub fn at(&self, x: f64) -> ([f64; 2], f64) {
        let [e0, n0] = self.start_en;
        match self.shape {
            Shape::Line | Shape::Flight { .. } => {
                let (s, c) = self.az0.sin_cos();
                ([e0 + x * s, n0 + x * c], self.az0)
            }
            Shape::Arc { radius, turn } => {
                let sg = turn.signum();
                let (s0, c0) = self.az0.sin_cos();
                // Centre lies to the right of the heading for a right turn.
                let ce = e0 + sg * radius * c0;
                let cn = n0 - sg * radius * s0;
                let az = self.az0 + sg * x / radius;
                let (s, c) = az.sin_cos();
                ([ce - sg * radius * c, cn + sg * radius * s], az)
            }
        }
    }

    pub fn end(&self) -> ([f64; 2], f64) {
        self.at(self.len)
    }

    pub fn up_end(&self) -> f64 {
        match self.shape {
            Shape::Flight { steps, rise, .. } => self.up0 + f64::from(steps) * rise,
            _ => self.up0,
        }
    }
}

/// One item of a route.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    Move(Segment),
    /// Standing still; the walker turns in place from `az_from` to `az_to` (radians).
    Stop {
        secs: f64,
        az_from: f64,
        az_to: f64,
    },
    /// A ground-truth checkpoint at the current position.
    Mark {
        label: String,
    },
    /// Change of walking pace from here on (see [`Route::pace`]).
    Pace {
        period_factor: f64,
    },
}

/// A route under construction and, when done, the walker's plan.
#[derive(Debug, Clone)]
pub struct Route {
    pub items: Vec<Item>,
    pub floor0: i32,
    pub floor_height_m: f64,
    en: [f64; 2],
    az: f64,
    up: f64,
    indoor: bool,
}

/// Stair geometry for [`Route::stairs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Staircase {
    /// Risers per flight; a floor is two flights (a U-shaped staircase).
    pub risers_per_flight: u32,
    pub tread_m: f64,
    /// Radius of the 180° turn on each landing (half the distance between flight axes).
    pub landing_radius_m: f64,
    /// Nominal step length on the landings.
    pub landing_step_m: f64,
    /// Turn to the right on landings (else left).
    pub turn_right: bool,
}

impl Default for Staircase {
    /// A common office staircase: 11 risers per flight (3.6 m floors → 16.4 cm risers),
    /// 30 cm treads, 1.2 m between flight axes.
    fn default() -> Self {
        Staircase { risers_per_flight: 11, tread_m: 0.30, landing_radius_m: 0.6, landing_step_m: 0.63, turn_right: true }
    }
}

impl Route {
    /// A route starting at the origin heading `az_deg` (true azimuth) on `floor0`.
    pub fn new(az_deg: f64, floor0: i32, floor_height_m: f64) -> Self {
        Route { items: Vec::new(), floor0, floor_height_m, en: [0.0, 0.0], az: az_deg.to_radians(), up: 0.0, indoor: false }
    }

    pub fn position(&self) -> [f64; 2] {
        self.en
    }
    pub fn heading_deg(&self) -> f64 {
        self.az.to_degrees()
    }
    pub fn up(&self) -> f64 {
        self.up
    }

    /// Mark what follows as indoors (GNSS outages) or outdoors.
    pub fn set_indoor(&mut self, indoor: bool) -> &mut Self {
        self.indoor = indoor;
        self
    }

    fn push(&mut self, shape: Shape, len: f64, terrain: Terrain, hint: Option<f64>) {
        let seg = Segment { shape, len, start_en: self.en, az0: self.az, up0: self.up, terrain, step_hint_m: hint, indoor: self.indoor };
        let (en, az) = seg.end();
        self.en = en;
        self.az = az;
        self.up = seg.up_end();
        self.items.push(Item::Move(seg));
    }

    /// Walk straight on for `len` metres.
    pub fn line(&mut self, len: f64) -> &mut Self {
        if len > 1e-9 {
            self.push(Shape::Line, len, Terrain::Flat, None);
        }
        self
    }

    /// Turn while walking: `turn_deg` (positive = right) on a circle of `radius` metres.
    pub fn arc(&mut self, turn_deg: f64, radius: f64) -> &mut Self {
        let turn = turn_deg.to_radians();
        if turn.abs() > 1e-9 && radius > 0.0 {
            self.push(Shape::Arc { radius, turn }, radius * turn.abs(), Terrain::Flat, None);
        }
        self
    }

    /// Stand still for `secs`.
    pub fn stop(&mut self, secs: f64) -> &mut Self {
        self.items.push(Item::Stop { secs, az_from: self.az, az_to: self.az });
        self
    }

    /// Stand still for `secs`, turning in place to azimuth `az_deg` meanwhile.
    pub fn stop_turn(&mut self, secs: f64, az_deg: f64) -> &mut Self {
        let to = self.az + wrap_pi(az_deg.to_radians() - self.az);
        self.items.push(Item::Stop { secs, az_from: self.az, az_to: to });
        self.az = to;
        self
    }

    /// Walk the flat stretches that follow at `period_factor` × the walker's flat step
    /// period (slower > 1); step length follows through the walker's a + b·f model.
    pub fn pace(&mut self, period_factor: f64) -> &mut Self {
        self.items.push(Item::Pace { period_factor });
        self
    }

    /// A checkpoint here.
    pub fn mark(&mut self, label: &str) -> &mut Self {
        self.items.push(Item::Mark { label: label.to_string() });
        self
    }

    /// Walk to `(east, north)`: a turn of `radius` then a straight line that ends exactly
    /// there.
    pub fn walk_to(&mut self, east: f64, north: f64, radius: f64) -> Result<&mut Self, SimError> {
        let bearing = |from: [f64; 2]| (east - from[0]).atan2(north - from[1]);
        if (east - self.en[0]).hypot(north - self.en[1]) < 0.05 {
            return Err(SimError::Route(format!("already at ({east:.2}, {north:.2})")));
        }
        let mut turn = wrap_pi(bearing(self.en) - self.az);
        let mut end = self.en;
        if turn.abs() > 1e-9 {
            // Fixed point: the arc's end point moves as the turn changes.
            for _ in 0..50 {
                let arc = Segment {
                    shape: Shape::Arc { radius, turn },
                    len: radius * turn.abs(),
                    start_en: self.en,
                    az0: self.az,
                    up0: self.up,
                    terrain: Terrain::Flat,
                    step_hint_m: None,
                    indoor: self.indoor,
                };
                end = arc.end().0;
                let next = wrap_pi(bearing(end) - self.az);
                if (next - turn).abs() < 1e-12 {
                    break;
                }
                turn = next;
            }
        } else {
            turn = 0.0;
        }
        let dist = (east - end[0]).hypot(north - end[1]);
        let ahead = bearing(end) - (self.az + turn);
        if dist < 0.05 || wrap_pi(ahead).abs() > 1e-6 {
            return Err(SimError::Route(format!("cannot reach ({east:.2}, {north:.2}) from ({:.2}, {:.2}) with a {radius} m turn", self.en[0], self.en[1])));
        }
        if turn != 0.0 {
            self.arc(turn.to_degrees(), radius);
        }
        // Land exactly on the target despite rounding in the geometry.
        self.line(dist);
        self.en = [east, north];
        if let Some(Item::Move(seg)) = self.items.last_mut() {
            seg.az0 = bearing(seg.start_en);
            seg.len = (east - seg.start_en[0]).hypot(north - seg.start_en[1]);
            self.az = seg.az0;
        }
        Ok(self)
    }

    /// Climb (`floors` > 0) or descend a U-shaped staircase, starting along the current
    /// heading; each floor is two flights with a 180° landing turn between flights.
    pub fn stairs(&mut self, floors: i32, st: &Staircase) -> &mut Self {
        let flights = 2 * floors.unsigned_abs();
        let risers = st.risers_per_flight.max(1);
        let rise = self.floor_height_m / f64::from(2 * risers) * f64::from(floors.signum());
        let terrain = if floors > 0 { Terrain::StairsUp } else { Terrain::StairsDown };
        let turn = if st.turn_right { PI } else { -PI };
        for i in 0..flights {
            if i > 0 {
                let len = st.landing_radius_m * PI;
                self.push(Shape::Arc { radius: st.landing_radius_m, turn }, len, terrain, Some(st.landing_step_m));
            }
            let len = f64::from(risers) * st.tread_m;
            self.push(Shape::Flight { steps: risers, tread: st.tread_m, rise }, len, terrain, None);
        }
        self
    }

    /// Total horizontal length of the moving segments.
    pub fn length_m(&self) -> f64 {
        self.items.iter().map(|i| if let Item::Move(s) = i { s.len } else { 0.0 }).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_turns_and_lands_where_geometry_says() {
        let mut r = Route::new(0.0, 0, 3.0);
        r.arc(90.0, 2.0);
        let p = r.position();
        assert!((p[0] - 2.0).abs() < 1e-12 && (p[1] - 2.0).abs() < 1e-12, "{p:?}");
        assert!((r.heading_deg() - 90.0).abs() < 1e-9);
        r.arc(-180.0, 1.0);
        let p = r.position();
        assert!((p[0] - 2.0).abs() < 1e-12 && (p[1] - 4.0).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn walk_to_reaches_the_target_exactly() {
        let mut r = Route::new(10.0, 0, 3.0);
        r.line(5.0);
        r.walk_to(30.0, -7.0, 0.9).unwrap();
        assert_eq!(r.position(), [30.0, -7.0]);
        // The last line points at the target and starts where the arc ended.
        let segs: Vec<_> = r.items.iter().filter_map(|i| if let Item::Move(s) = i { Some(s) } else { None }).collect();
        let arc_end = segs[1].end().0;
        assert!((segs[2].start_en[0] - arc_end[0]).abs() < 1e-9 && (segs[2].start_en[1] - arc_end[1]).abs() < 1e-9);
        assert!((segs[2].az0 - segs[1].end().1).abs() < 1e-9);
        assert!(r.walk_to(30.0, -7.0, 0.9).is_err());
    }

    #[test]
    fn u_staircase_rises_floors_and_reverses_every_flight() {
        let mut r = Route::new(40.0, 4, 3.6);
        r.stairs(3, &Staircase::default());
        assert!((r.up() - 10.8).abs() < 1e-9);
        // Six flights: ends heading back, one flight-axis spacing to the side.
        assert!((r.heading_deg().rem_euclid(360.0) - 220.0).abs() < 1e-9);
        let p = r.position();
        assert!((p[0].hypot(p[1]) - 1.2).abs() < 1e-9, "{p:?}");
    }
}
