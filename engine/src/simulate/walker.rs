//! The walker: turns a route into timed steps and evaluates the true kinematics (position,
//! heading, phone attitude) at any instant.
//!
//! Steps: flat step length follows L = a + b·f (f = 1/period) with small per-step noise,
//! scaled so each stretch's steps sum to its exact length; stair steps are one tread each.
//! Within a step the distance along the path is a cubic Hermite (continuous speed across
//! steps, zero at the start and end of a walk) plus a forward surge; the body bobs vertically
//! once per step and sways sideways once per stride. The phone, held flat in front, follows
//! the walking direction with slow hand wander and small step-synchronous tilts.

use super::SimError;
use super::noise::{Wander, gauss, smooth};
use super::route::{Item, Route, Segment, Shape, Terrain};
use rand::Rng;
use rand::rngs::StdRng;
use std::f64::consts::{PI, TAU};

/// Per-walker constants (the ground truth a step-length calibration should recover).
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerParams {
    /// Step length model L = a + b·f on the flat: `a` in metres…
    pub a_m: f64,
    /// …and `b` in metres per hertz (m·s).
    pub b_m_s: f64,
    /// Mean step period on the flat, seconds.
    pub period_flat_s: f64,
    pub period_up_s: f64,
    pub period_down_s: f64,
    /// Relative standard deviation of each step's period.
    pub period_jitter: f64,
    /// Relative standard deviation of each step's length around the model.
    pub length_jitter: f64,
    /// Vertical bob amplitude on the flat (half peak-to-peak displacement), metres.
    pub bob_m: f64,
    /// Bob amplitude factors going up and down stairs.
    pub bob_up_factor: f64,
    pub bob_down_factor: f64,
    /// Lateral sway amplitude, metres.
    pub sway_m: f64,
    /// Forward surge amplitude as a fraction of the step length.
    pub surge_frac: f64,
    /// Turning in place, degrees per second.
    pub turn_rate_dps: f64,
    pub hand: HandParams,
}

/// How the phone moves in the hand (degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct HandParams {
    /// Mean tilt of the top edge up (rotation about device X).
    pub pitch0_deg: f64,
    /// Mean roll (rotation about device Y, right-handed).
    pub roll0_deg: f64,
    /// RMS of the slow yaw / pitch / roll wander of the hand.
    pub yaw_wander_deg: f64,
    pub tilt_wander_deg: f64,
    /// Step-synchronous pitch and stride-synchronous roll / yaw amplitudes while walking.
    pub step_pitch_deg: f64,
    pub stride_roll_deg: f64,
    pub stride_yaw_deg: f64,
}

impl Default for WalkerParams {
    /// The simulated thesis walker: 0.66 m steps at the FEL's 522 ms flat period.
    fn default() -> Self {
        WalkerParams {
            a_m: 0.3726,
            b_m_s: 0.15,
            period_flat_s: 0.48,
            period_up_s: 0.522,
            period_down_s: 0.388,
            period_jitter: 0.03,
            length_jitter: 0.025,
            bob_m: 0.0125,
            bob_up_factor: 1.3,
            bob_down_factor: 1.0,
            sway_m: 0.02,
            surge_frac: 0.015,
            turn_rate_dps: 90.0,
            hand: HandParams {
                pitch0_deg: 6.0,
                roll0_deg: 1.0,
                yaw_wander_deg: 2.0,
                tilt_wander_deg: 1.5,
                step_pitch_deg: 1.0,
                stride_roll_deg: 1.5,
                stride_yaw_deg: 1.2,
            },
        }
    }
}

impl WalkerParams {
    /// The model step length at step frequency `f_hz`.
    pub fn model_length(&self, f_hz: f64) -> f64 {
        self.a_m + self.b_m_s * f_hz
    }

    fn period(&self, t: Terrain) -> f64 {
        match t {
            Terrain::Flat => self.period_flat_s,
            Terrain::StairsUp => self.period_up_s,
            Terrain::StairsDown => self.period_down_s,
        }
    }
}

/// One step: from heel strike `t0` to heel strike `t1`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Step {
    pub t0: f64,
    pub t1: f64,
    pub s0: f64,
    pub len: f64,
    pub up0: f64,
    pub rise: f64,
    pub terrain: Terrain,
    pub odd: bool,
    /// Boundary values at the start (index 0) and end (index 1) of the step.
    pub v: [f64; 2],
    /// Vertical speed at the boundaries (non-zero only inside a flight).
    pub vz: [f64; 2],
    pub bob: [f64; 2],
    pub sway: [f64; 2],
    pub surge: [f64; 2],
    pub osc: [f64; 2],
}

impl Step {
    /// Distance along the path at phase u ∈ [0, 1] (without surge) and its exactness: the
    /// Hermite cubic matching length and boundary speeds.
    pub(crate) fn along(&self, u: f64) -> f64 {
        let t = self.t1 - self.t0;
        let u2 = u * u;
        let u3 = u2 * u;
        let h01 = 3.0 * u2 - 2.0 * u3;
        let h10 = u3 - 2.0 * u2 + u;
        let h11 = u3 - u2;
        let surge = lerp_smooth(self.surge, u) * (1.0 - (TAU * u).cos());
        self.len * h01 + t * (self.v[0] * h10 + self.v[1] * h11) - surge
    }

    /// Height gained by phase u: a Hermite cubic between the boundary vertical speeds.
    pub(crate) fn climb(&self, u: f64) -> f64 {
        let t = self.t1 - self.t0;
        let u2 = u * u;
        let u3 = u2 * u;
        self.rise * (3.0 * u2 - 2.0 * u3) + t * (self.vz[0] * (u3 - 2.0 * u2 + u) + self.vz[1] * (u3 - u2))
    }
}

fn lerp_smooth(v: [f64; 2], u: f64) -> f64 {
    v[0] + (v[1] - v[0]) * smooth(u)
}

/// Standing still (with an optional turn in place).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Still {
    pub t0: f64,
    pub t1: f64,
    pub en: [f64; 2],
    pub up: f64,
    pub az_from: f64,
    pub az_to: f64,
    pub turn_t0: f64,
    pub turn_t1: f64,
    pub indoor: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Phase {
    Still(Still),
    /// Steps `k0..k1` of [`Plan::steps`].
    Walk {
        t0: f64,
        t1: f64,
        k0: usize,
        k1: usize,
    },
}

impl Phase {
    fn span(&self) -> (f64, f64) {
        match self {
            Phase::Still(s) => (s.t0, s.t1),
            Phase::Walk { t0, t1, .. } => (*t0, *t1),
        }
    }
}

/// A checkpoint as planned: label and time.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PlannedMark {
    pub label: String,
    pub t: f64,
}

/// The true motion of the walker.
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub segs: Vec<Segment>,
    seg_s0: Vec<f64>,
    pub steps: Vec<Step>,
    pub phases: Vec<Phase>,
    pub marks: Vec<PlannedMark>,
    pub t_end: f64,
    pub floor0: i32,
    pub floor_height_m: f64,
    wander: [Wander; 3],
    hand: HandParams,
    /// End of the initial still phase: the phone is held steady (calibration) until then.
    calm_until: f64,
}

/// The true state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    /// East, north, up (metres, up includes the body's bob).
    pub pos: [f64; 3],
    /// Walking direction (true azimuth, radians).
    pub heading: f64,
    /// Device +Y azimuth (true, radians clockwise from north).
    pub yaw: f64,
    /// Right-handed rotation about device X (top edge up positive), radians.
    pub pitch: f64,
    /// Right-handed rotation about device Y, radians.
    pub roll: f64,
    pub walking: bool,
    pub indoor: bool,
}

/// Where the last evaluation was, so time-ordered evaluations are O(1).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Cursor {
    phase: usize,
    step: usize,
    seg: usize,
}

enum Block {
    Still { secs: f64, az_from: f64, az_to: f64, marks: Vec<String> },
    Bout { segs: std::ops::Range<usize>, marks: Vec<(usize, String)>, paces: Vec<(usize, f64)> },
}

impl Plan {
    /// Time the route: `still_s` of standing at the start, `end_still_s` at the end.
    pub(crate) fn new(route: &Route, w: &WalkerParams, still_s: f64, end_still_s: f64, rng: &mut StdRng) -> Result<Plan, SimError> {
        let segs: Vec<Segment> = route.items.iter().filter_map(|i| if let Item::Move(s) = i { Some(s.clone()) } else { None }).collect();
        if segs.is_empty() {
            return Err(SimError::Route("the route has no walking".into()));
        }
        let mut seg_s0 = Vec::with_capacity(segs.len());
        let mut acc = 0.0;
        for s in &segs {
            seg_s0.push(acc);
            acc += s.len;
        }

        // Group items into alternating still and walking blocks.
        let mut blocks: Vec<Block> = Vec::new();
        let mut seg_i = 0usize;
        let first_az = segs[0].az0;
        blocks.push(Block::Still { secs: still_s, az_from: first_az, az_to: first_az, marks: Vec::new() });
        let mut pace_pending: Option<f64> = None;
        for item in &route.items {
            match item {
                Item::Move(_) => {
                    if !matches!(blocks.last(), Some(Block::Bout { .. })) {
                        let paces = pace_pending.take().map(|p| vec![(seg_i, p)]).unwrap_or_default();
                        blocks.push(Block::Bout { segs: seg_i..seg_i, marks: Vec::new(), paces });
                    }
                    if let Some(Block::Bout { segs, .. }) = blocks.last_mut() {
                        segs.end = seg_i + 1;
                    }
                    seg_i += 1;
                }
                Item::Stop { secs, az_from, az_to } => match blocks.last_mut() {
                    Some(Block::Still { secs: s, az_to: to, .. }) => {
                        *s += secs;
                        *to = *az_to;
                    }
                    _ => blocks.push(Block::Still { secs: *secs, az_from: *az_from, az_to: *az_to, marks: Vec::new() }),
                },
                Item::Mark { label } => match blocks.last_mut() {
                    Some(Block::Still { marks, .. }) => marks.push(label.clone()),
                    Some(Block::Bout { marks, .. }) => marks.push((seg_i, label.clone())),
                    None => {}
                },
                Item::Pace { period_factor } => match blocks.last_mut() {
                    Some(Block::Bout { paces, .. }) => paces.push((seg_i, *period_factor)),
                    _ => pace_pending = Some(*period_factor),
                },
            }
        }
        if let Some(Block::Still { secs, .. }) = blocks.last_mut() {
            *secs += end_still_s;
        } else {
            let az = segs.last().map(|s| s.end().1).unwrap_or(0.0);
            blocks.push(Block::Still { secs: end_still_s, az_from: az, az_to: az, marks: Vec::new() });
        }

        let mut plan = Plan {
            segs,
            seg_s0,
            steps: Vec::new(),
            phases: Vec::new(),
            marks: Vec::new(),
            t_end: 0.0,
            floor0: route.floor0,
            floor_height_m: route.floor_height_m,
            wander: [Wander::zero(), Wander::zero(), Wander::zero()],
            hand: w.hand.clone(),
            calm_until: still_s,
        };
        let mut t = 0.0;
        let mut pace = 1.0;
        let mut moving_marks: Vec<(f64, String)> = Vec::new();
        let mut last_seg = 0usize;
        for block in blocks {
            match block {
                Block::Still { secs, az_from, az_to, marks } => {
                    let (en, up, indoor) = if plan.steps.is_empty() {
                        (plan.segs[0].start_en, plan.segs[0].up0, plan.segs[0].indoor)
                    } else {
                        let s = &plan.segs[last_seg];
                        (s.end().0, s.up_end(), s.indoor)
                    };
                    let secs = secs.max(0.0);
                    let turn = (az_to - az_from).abs();
                    let dur = (turn.to_degrees() / w.turn_rate_dps).max(0.8).min(secs * 0.8);
                    let mid = t + secs / 2.0;
                    let still = Still { t0: t, t1: t + secs, en, up, az_from, az_to, turn_t0: mid - dur / 2.0, turn_t1: mid + dur / 2.0, indoor };
                    for label in marks {
                        plan.marks.push(PlannedMark { label, t: mid });
                    }
                    plan.phases.push(Phase::Still(still));
                    t += secs;
                }
                Block::Bout { segs, marks, paces } => {
                    let k0 = plan.steps.len();
                    let t0 = t;
                    t = plan.walk_bout(segs.clone(), &paces, &mut pace, w, t, rng);
                    for (seg, label) in marks {
                        let s = plan.seg_s0.get(seg).copied().unwrap_or(plan.seg_s0[segs.end - 1] + plan.segs[segs.end - 1].len);
                        moving_marks.push((s, label));
                    }
                    plan.phases.push(Phase::Walk { t0, t1: t, k0, k1: plan.steps.len() });
                    last_seg = segs.end - 1;
                }
            }
        }
        plan.t_end = t;
        for (s, label) in moving_marks {
            let t = plan.time_at_distance(s);
            plan.marks.push(PlannedMark { label, t });
        }
        plan.marks.sort_by(|a, b| a.t.total_cmp(&b.t));
        let h = &w.hand;
        plan.wander = [
            Wander::new(rng, h.yaw_wander_deg.to_radians(), 6.0, 40.0, 4),
            Wander::new(rng, h.tilt_wander_deg.to_radians(), 5.0, 30.0, 3),
            Wander::new(rng, h.tilt_wander_deg.to_radians(), 5.0, 30.0, 3),
        ];
        Ok(plan)
    }

    /// Lay out the steps of one walking bout over segments `segs`, starting at time `t`;
    /// returns the end time.
    fn walk_bout(&mut self, segs: std::ops::Range<usize>, paces: &[(usize, f64)], pace: &mut f64, w: &WalkerParams, t: f64, rng: &mut StdRng) -> f64 {
        // Sections: a flight alone, or a run of flat segments with one cadence and hint.
        let mut sections: Vec<(std::ops::Range<usize>, f64)> = Vec::new();
        for i in segs.clone() {
            for &(at, p) in paces {
                if at == i {
                    *pace = p;
                }
            }
            let seg = &self.segs[i];
            let joinable = |prev: &Segment| {
                !matches!(prev.shape, Shape::Flight { .. })
                    && !matches!(seg.shape, Shape::Flight { .. })
                    && prev.terrain == seg.terrain
                    && prev.step_hint_m == seg.step_hint_m
            };
            match sections.last_mut() {
                Some((r, p)) if joinable(&self.segs[r.end - 1]) && *p == *pace => r.end = i + 1,
                _ => sections.push((i..i + 1, *pace)),
            }
        }
        let n_sec = sections.len();
        let k_first = self.steps.len();
        let mut t = t;
        for (si, (r, pace)) in sections.into_iter().enumerate() {
            let first = &self.segs[r.start];
            let terrain = first.terrain;
            let period = w.period(terrain) * if terrain == Terrain::Flat { pace } else { 1.0 };
            let s_start = self.seg_s0[r.start];
            let draw_period = |rng: &mut StdRng| period * (1.0 + w.period_jitter * gauss(rng)).clamp(0.85, 1.15);
            if let Shape::Flight { steps, tread, rise } = first.shape {
                let up0 = first.up0;
                for j in 0..steps {
                    let p = draw_period(rng);
                    self.push_step(t, p, s_start + f64::from(j) * tread, tread, up0 + f64::from(j) * rise, rise, terrain);
                    t += p;
                }
                continue;
            }
            let d: f64 = r.clone().map(|i| self.segs[i].len).sum();
            let at_start = si == 0;
            let at_end = si + 1 == n_sec;
            let nominal = first.step_hint_m.unwrap_or_else(|| w.model_length(1.0 / period));
            let half = 0.5 * (f64::from(u8::from(at_start)) + f64::from(u8::from(at_end)));
            let n = ((d / nominal + half).round() as usize).max(1);
            let periods: Vec<f64> = (0..n).map(|_| draw_period(rng)).collect();
            let mut weights: Vec<f64> = periods
                .iter()
                .map(|&p| {
                    let model = if first.step_hint_m.is_some() { nominal } else { w.model_length(1.0 / p) };
                    model * (1.0 + w.length_jitter * gauss(rng)).clamp(0.9, 1.1)
                })
                .collect();
            // Starting and stopping steps are about half a step.
            if n > 1 {
                if at_start {
                    weights[0] *= 0.5;
                }
                if at_end {
                    weights[n - 1] *= 0.5;
                }
            }
            let total: f64 = weights.iter().sum();
            let mut s = s_start;
            let up0 = first.up0;
            for (p, wgt) in periods.into_iter().zip(weights) {
                let len = d * wgt / total;
                self.push_step(t, p, s, len, up0, 0.0, terrain);
                s += len;
                t += p;
            }
        }
        self.finish_bout(k_first, w, rng);
        t
    }

    #[allow(clippy::too_many_arguments)]
    fn push_step(&mut self, t0: f64, period: f64, s0: f64, len: f64, up0: f64, rise: f64, terrain: Terrain) {
        let odd = self.steps.len() % 2 == 1;
        self.steps.push(Step {
            t0,
            t1: t0 + period,
            s0,
            len,
            up0,
            rise,
            terrain,
            odd,
            v: [0.0; 2],
            vz: [0.0; 2],
            bob: [0.0; 2],
            sway: [0.0; 2],
            surge: [0.0; 2],
            osc: [0.0; 2],
        });
    }

    /// Boundary speeds and oscillation amplitudes of the bout's steps: zero at its ends, so
    /// the walker starts and stops smoothly.
    fn finish_bout(&mut self, k0: usize, w: &WalkerParams, rng: &mut StdRng) {
        let steps = &mut self.steps[k0..];
        let n = steps.len();
        let speed = |s: &Step| s.len / (s.t1 - s.t0);
        let bob_of = |s: &Step| {
            w.bob_m
                * match s.terrain {
                    Terrain::Flat => 1.0,
                    Terrain::StairsUp => w.bob_up_factor,
                    Terrain::StairsDown => w.bob_down_factor,
                }
        };
        for j in 0..=n {
            let (v, vz, bob, sway, surge, osc) = if j == 0 || j == n {
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            } else {
                let (a, b) = (&steps[j - 1], &steps[j]);
                let v = 0.5 * (speed(a) + speed(b));
                let v = v.min(2.0 * speed(a).min(speed(b)));
                // Inside a flight the body climbs steadily; it levels off at its ends.
                let vz = if a.rise * b.rise > 0.0 { 0.5 * (a.rise / (a.t1 - a.t0) + b.rise / (b.t1 - b.t0)) } else { 0.0 };
                let r = 1.0 + 0.12 * gauss(rng);
                let bob = 0.5 * (bob_of(a) + bob_of(b)) * r;
                let surge = w.surge_frac * 0.5 * (a.len + b.len);
                (v, vz, bob, w.sway_m * r, surge, r)
            };
            if j > 0 {
                let s = &mut steps[j - 1];
                s.v[1] = v;
                s.vz[1] = vz;
                s.bob[1] = bob;
                s.sway[1] = sway;
                s.surge[1] = surge;
                s.osc[1] = osc;
            }
            if j < n {
                let s = &mut steps[j];
                s.v[0] = v;
                s.vz[0] = vz;
                s.bob[0] = bob;
                s.sway[0] = sway;
                s.surge[0] = surge;
                s.osc[0] = osc;
            }
        }
        // The phase of the stride (which foot) is random per bout.
        if rng.random_bool(0.5) {
            for s in steps.iter_mut() {
                s.odd = !s.odd;
            }
        }
    }

    /// Total path length, metres.
    pub(crate) fn length_m(&self) -> f64 {
        self.segs.iter().map(|s| s.len).sum()
    }

    /// Position (east, north), heading and indoor flag at path distance `s`.
    pub(crate) fn path_at(&self, s: f64, seg: &mut usize) -> ([f64; 2], f64, bool) {
        let n = self.segs.len();
        let s = s.clamp(0.0, self.length_m());
        let mut i = (*seg).min(n - 1);
        while i + 1 < n && s >= self.seg_s0[i + 1] {
            i += 1;
        }
        while i > 0 && s < self.seg_s0[i] {
            i -= 1;
        }
        *seg = i;
        let sg = &self.segs[i];
        let (en, az) = sg.at((s - self.seg_s0[i]).clamp(0.0, sg.len));
        (en, az, sg.indoor)
    }

    /// The time the walker passes path distance `s` (for checkpoints passed while walking).
    fn time_at_distance(&self, s: f64) -> f64 {
        let Some(k) = self.steps.iter().position(|st| s <= st.s0 + st.len + 1e-9) else {
            return self.t_end;
        };
        let st = &self.steps[k];
        let target = s - st.s0;
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if st.along(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        st.t0 + 0.5 * (lo + hi) * (st.t1 - st.t0)
    }

    /// The true state at time `t`. Evaluations close in time reuse `cur`.
    pub(crate) fn pose(&self, t: f64, cur: &mut Cursor) -> Pose {
        let np = self.phases.len();
        let mut p = cur.phase.min(np - 1);
        while p + 1 < np && t >= self.phases[p].span().1 {
            p += 1;
        }
        while p > 0 && t < self.phases[p].span().0 {
            p -= 1;
        }
        cur.phase = p;
        // During the initial still phase the user holds the phone steady (the thesis's
        // calibration phase); the hand starts wandering over the first two seconds of walking.
        let calm = 0.01 + 0.99 * smooth((t - self.calm_until) / 2.0);
        let wy = calm * self.wander[0].at(t);
        let wp = calm * self.wander[1].at(t);
        let wr = calm * self.wander[2].at(t);
        let pitch0 = self.hand.pitch0_deg.to_radians();
        let roll0 = self.hand.roll0_deg.to_radians();
        match &self.phases[p] {
            Phase::Still(st) => {
                let u = if st.turn_t1 > st.turn_t0 { (t - st.turn_t0) / (st.turn_t1 - st.turn_t0) } else { 1.0 };
                let heading = st.az_from + (st.az_to - st.az_from) * smooth(u);
                Pose { pos: [st.en[0], st.en[1], st.up], heading, yaw: heading + wy, pitch: pitch0 + wp, roll: roll0 + wr, walking: false, indoor: st.indoor }
            }
            Phase::Walk { k0, k1, .. } => {
                let mut k = cur.step.clamp(*k0, k1 - 1);
                while k + 1 < *k1 && t >= self.steps[k].t1 {
                    k += 1;
                }
                while k > *k0 && t < self.steps[k].t0 {
                    k -= 1;
                }
                cur.step = k;
                let st = &self.steps[k];
                let u = ((t - st.t0) / (st.t1 - st.t0)).clamp(0.0, 1.0);
                let s = st.s0 + st.along(u);
                let (en, heading, indoor) = self.path_at(s, &mut cur.seg);
                let side = if st.odd { -1.0 } else { 1.0 };
                let stride = side * (PI * u).sin();
                let lat = lerp_smooth(st.sway, u) * stride;
                let (sh, ch) = heading.sin_cos();
                let bob = -lerp_smooth(st.bob, u) * (TAU * u).cos();
                let up = st.up0 + st.climb(u) + bob;
                let osc = lerp_smooth(st.osc, u);
                let h = &self.hand;
                Pose {
                    pos: [en[0] + lat * ch, en[1] - lat * sh, up],
                    heading,
                    yaw: heading + wy + osc * h.stride_yaw_deg.to_radians() * stride,
                    pitch: pitch0 + wp + osc * h.step_pitch_deg.to_radians() * (TAU * u).cos(),
                    roll: roll0 + wr + osc * h.stride_roll_deg.to_radians() * stride,
                    walking: true,
                    indoor,
                }
            }
        }
    }

    /// Floor number of a height above the start floor: the nearest floor level, a
    /// mid-landing counting as the lower floor.
    pub(crate) fn floor_of(&self, up: f64) -> i32 {
        self.floor0 + (up / self.floor_height_m - 1e-6).round() as i32
    }
}
