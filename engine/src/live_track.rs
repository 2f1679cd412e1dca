//! A live session's System A track (step events + compass azimuth) extended as batches
//! arrive instead of recomputed whole (issue 13), and still the whole computation's track
//! bit for bit.
//!
//! What appending data changes earlier in the whole pipeline (`prefix_stability` below):
//! * the compass smoother is zero-phase (a Butterworth run forwards then backwards over the
//!   whole walk), so new samples change the smoothed compass before them, fading over a few
//!   seconds, yet a few ulps apart for a random stretch longer than that (rounding; see
//!   [`SETTLE_S`]); and it is applied only while the compass has no gap, so one gap later
//!   leaves the whole walk unsmoothed;
//! * a step with no step before it within 1 s (the first, each one after a pause) is as long
//!   as the walk's median step period makes it, and the first step's heading window too;
//! * the barometric height (a centred 10 s FIR) and floors (a centred 8 s mean) near the end.
//!
//! So only the heading is kept incrementally: its causal parts (sample-and-hold compass,
//! the smoother's forward pass, the complementary filter) resume from their state at a
//! commit point [`SETTLE_S`] before the end, and the backward pass is rerun from the new end
//! down to it; where its state there equals the previous run's bit for bit (checked, never
//! assumed: it usually does, see [`SETTLE_S`]) the smoothed compass before it stands.
//! Everything else (height, floors, step lengths, dead reckoning, start altitude) is
//! recomputed from the steps, pressure and fixes kept here, which are small, with the
//! pipeline's own code ([`pipeline::walk`]).

use crate::align::{self, AlignError, EVENT_GRID_HZ, MAX_SPAN_S};
use crate::dsp::{self, Biquad, FiltFiltMark};
use crate::live::{Batch, to_session};
use crate::orientation::ComplementaryHeading;
use crate::orientation::quat::wrap_360;
use crate::pipeline::{self, Headings, PipelineError, TrackOptions, TrackOutput, Walked};
use crate::session::Session;
use crate::track::System;
use std::cell::Cell;
use std::collections::BTreeMap;

/// How far before the end the heading is committed, seconds. The compass smoother's
/// backward pass forgets the end within a second in exact arithmetic, but two runs ending
/// apart reach the same bits only after a random stretch (rounding keeps their states a few
/// ulps apart): 20 s back they still differed in a fifth to a quarter of the pairs probed,
/// 70 s at worst (`dsp::butterworth` tests). Where they have not merged by the commit point
/// the track is recomputed whole ([`Refused::NotSettled`]).
pub const SETTLE_S: f64 = 150.0;
/// Committed heading samples kept before the commit point: a step's window reaches at most
/// 1 s (50 samples) back.
const HISTORY: usize = 100;

/// Why a live track was not extended: the caller recomputes it whole ([`LiveTrack::start`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refused {
    #[error("batch seq {seq} is not after the last one folded in ({last})")]
    LateSeq { seq: u64, last: u64 },
    #[error("a record at t = {t} is not after the last one folded in (t = {last})")]
    LateTime { t: f64, last: f64 },
    #[error("the compass has a gap: the whole walk's heading is no longer smoothed")]
    CompassGap,
    #[error("the smoothed heading more than {SETTLE_S} s before the end changed")]
    NotSettled,
    #[error("not extendable: {0}")]
    Unsupported(&'static str),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// The state a live System A track is extended from.
#[derive(Debug, Clone)]
pub struct LiveTrack {
    opts: TrackOptions,
    /// The session without its compass readings (folded into the heading) and WiFi.
    slim: Session,
    max_seq: u64,
    /// Latest time of any record folded in.
    t_last: f64,
    att_source: String,
    sos: Option<Vec<Biquad>>,
    t0: f64,
    fs: f64,
    /// Grid samples so far.
    n: usize,
    /// Compass readings folded in, and the latest (time, azimuth).
    readings: usize,
    last_reading: (f64, f64),
    /// No compass gap so far (the smoother applies).
    no_gap: bool,
    /// Commit point: heading samples before it are final.
    r: usize,
    marks: Option<(FiltFiltMark, FiltFiltMark)>,
    filter: ComplementaryHeading,
    first: Option<f64>,
    /// Raw compass from `r` on (NaN: no reading within a second).
    raw_tail: Vec<f64>,
    /// Heading samples `r - hist.len() .. r`.
    hist: Vec<f64>,
    /// Heading samples kept for good: the first step's window and the start's sample.
    kept: BTreeMap<usize, f64>,
    /// Mean heading of each step whose window lies before `r` (index 0 unused: the first
    /// step's window depends on the walk's median period).
    step_heads: Vec<f64>,
}

impl LiveTrack {
    /// The track of `batches` (valid, any order) computed whole, and the state to extend it.
    /// `Unsupported` where the live path does not apply (not System A on step events and
    /// azimuth, or a start from GNSS, which looks ahead): use [`pipeline::track`] then.
    pub fn start(batches: &[Batch], opts: &TrackOptions) -> Result<(LiveTrack, TrackOutput), Refused> {
        if opts.system != System::A {
            return Err(Refused::Unsupported("only System A"));
        }
        let mut s = to_session(batches);
        if !align::events_only(&s) {
            return Err(Refused::Unsupported("needs step events and azimuth only"));
        }
        let grid = align::event_grid(&s).map_err(PipelineError::from)?;
        // In the pipeline's order, so a session that makes no track fails as it does there.
        let span = (grid.t[0], grid.t[grid.t.len() - 1]);
        if pipeline::origin(&s, &opts.start, span)?.source == "first good GNSS fix" {
            return Err(Refused::Unsupported("a start from GNSS fixes looks ahead"));
        }
        let att = crate::attitude::estimate_with(&grid, opts.attitude, &opts.rest).map_err(|e| PipelineError::Filter(e.to_string()))?;
        let orientation = std::mem::take(&mut s.orientation);
        s.wifi.clear();
        let t_last = last_time(&s).max(orientation.last().map_or(f64::NEG_INFINITY, |o| o.t));
        let alpha = opts.heading.system_a_tau_s / (opts.heading.system_a_tau_s + 1.0 / grid.fs);
        let mut st = LiveTrack {
            opts: opts.clone(),
            slim: s,
            max_seq: batches.iter().map(|b| b.seq).max().unwrap_or(0),
            t_last,
            att_source: att.source,
            sos: dsp::butter_lowpass(2, crate::heading::COMPASS_CUTOFF_HZ, grid.fs).ok(),
            t0: grid.t[0],
            fs: grid.fs,
            n: 0,
            readings: 0,
            last_reading: (f64::NAN, f64::NAN),
            no_gap: true,
            r: 0,
            marks: None,
            filter: ComplementaryHeading::new(alpha, 5.0),
            first: None,
            raw_tail: Vec::new(),
            hist: Vec::new(),
            kept: BTreeMap::new(),
            step_heads: Vec::new(),
        };
        debug_assert_eq!(st.fs, EVENT_GRID_HZ);
        let out = st.advance(&orientation.iter().map(|o| (o.t, o.azimuth_deg)).collect::<Vec<_>>())?;
        Ok((st, out))
    }

    /// Fold in `batches` (all of seq and time after what is folded in already) and give the
    /// whole track. A refusal leaves the state as it was.
    pub fn extend(&mut self, batches: &[Batch]) -> Result<TrackOutput, Refused> {
        if let Some(b) = batches.iter().find(|b| b.seq <= self.max_seq) {
            return Err(Refused::LateSeq { seq: b.seq, last: self.max_seq });
        }
        let new = to_session(batches);
        let first_t = [
            new.step_events.first().copied(),
            new.orientation.first().map(|o| o.t),
            new.pressure.first().map(|p| p.t),
            new.gnss.first().map(|g| g.t),
            new.checkpoints.first().map(|c| c.t),
        ]
        .into_iter()
        .flatten()
        .reduce(f64::min);
        if let Some(t) = first_t.filter(|t| *t <= self.t_last) {
            return Err(Refused::LateTime { t, last: self.t_last });
        }
        let mut next = self.clone();
        next.max_seq = batches.iter().map(|b| b.seq).max().unwrap_or(self.max_seq).max(self.max_seq);
        next.t_last = last_time(&new).max(new.orientation.last().map_or(f64::NEG_INFINITY, |o| o.t)).max(self.t_last);
        // Later records only, each stream sorted and de-duplicated: the whole session's order.
        next.slim.step_events.extend_from_slice(&new.step_events);
        next.slim.pressure.extend_from_slice(&new.pressure);
        next.slim.gnss.extend_from_slice(&new.gnss);
        next.slim.checkpoints.extend_from_slice(&new.checkpoints);
        if next.slim.meta.clock_unix_offset_s.is_none() {
            next.slim.meta.clock_unix_offset_s = new.meta.clock_unix_offset_s;
            next.slim.meta.clock_source = new.meta.clock_source;
        }
        let out = next.advance(&new.orientation.iter().map(|o| (o.t, o.azimuth_deg)).collect::<Vec<_>>())?;
        *self = next;
        Ok(out)
    }

    /// The session as far as the track needs it besides the compass (steps, pressure, fixes,
    /// checkpoints, clock): what a PDR correction or an evaluation of the track reads.
    pub fn session(&self) -> &Session {
        &self.slim
    }

    /// The highest batch seq folded in.
    pub fn max_seq(&self) -> u64 {
        self.max_seq
    }

    /// Roughly the memory the state holds.
    pub fn approx_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.slim.approx_bytes() + 8 * (self.raw_tail.len() + self.hist.len() + self.step_heads.len() + 2 * self.kept.len())
    }

    /// Grid time of sample `k`, as [`align::event_grid`] makes it.
    fn grid_t(&self, k: usize) -> f64 {
        self.t0 + k as f64 / self.fs
    }

    /// `partition_point(|x| x < t)` over the first `n` grid times.
    fn grid_pp(&self, n: usize, t: f64) -> usize {
        let (mut lo, mut hi) = (0, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.grid_t(mid) < t {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Grow the grid over the new compass readings (time, azimuth) and steps already in
    /// `slim`, recompute the heading from the commit point, make the track, move the commit
    /// point on.
    fn advance(&mut self, readings: &[(f64, f64)]) -> Result<TrackOutput, Refused> {
        let t1 = self.slim.step_events.last().copied().unwrap_or(f64::NEG_INFINITY).max(readings.last().map_or(self.last_reading.0, |r| r.0));
        let t1 = if t1.is_nan() { self.t0 } else { t1 };
        if t1 - self.t0 > MAX_SPAN_S {
            return Err(PipelineError::from(AlignError::TooLong(t1 - self.t0)).into());
        }
        let n = ((t1 - self.t0) * self.fs).floor() as usize + 1;
        // Sample-and-hold compass of the new grid samples (`heading::orientation_compass`):
        // the latest reading folded in, then the new ones.
        let old = (self.readings > 0).then_some(self.last_reading);
        let list: Vec<(f64, f64)> = old.into_iter().chain(readings.iter().copied()).collect();
        if list.is_empty() {
            return Err(Refused::Unsupported("no compass reading"));
        }
        let base = self.readings.saturating_sub(1);
        let mut j = 0;
        let mut raw_new = Vec::with_capacity(n.saturating_sub(self.n));
        for k in self.n..n {
            let t = self.grid_t(k);
            if old.is_some_and(|o| o.0 > t) {
                // The whole grid would hold an older reading here (a rounding edge): start over.
                return Err(Refused::LateTime { t, last: self.last_reading.0 });
            }
            while j + 1 < list.len() && list[j + 1].0 <= t {
                j += 1;
            }
            let s = list[j];
            raw_new.push(if (s.0 <= t || base + j == 0) && (t - s.0).abs() <= 1.0 { s.1 } else { f64::NAN });
        }
        self.readings += readings.len();
        if let Some(l) = readings.last() {
            self.last_reading = *l;
        }
        let smoothing_before = self.no_gap && self.marks.is_some();
        if raw_new.iter().any(|c| !c.is_finite()) {
            if smoothing_before {
                return Err(Refused::CompassGap);
            }
            self.no_gap = false;
        }
        self.raw_tail.extend_from_slice(&raw_new);
        self.n = n;
        let r = self.r;
        let new_r = n.saturating_sub((SETTLE_S * self.fs) as usize);

        // The compass from `r` on, smoothed where the whole walk would be.
        let mut mark = None;
        let comp: Vec<f64> = match (&self.sos, self.no_gap) {
            (Some(sos), true) if n > 0 => {
                let sin: Vec<f64> = self.raw_tail.iter().map(|c| c.to_radians().sin()).collect();
                let cos: Vec<f64> = self.raw_tail.iter().map(|c| c.to_radians().cos()).collect();
                let at = new_r.saturating_sub(r).min(self.raw_tail.len().saturating_sub(1));
                let fwd = self.marks.as_ref().map(|m| (&m.0.fwd[..], &m.1.fwd[..]));
                match (dsp::sosfiltfilt_resume(sos, &sin, n, fwd.map(|f| f.0), at), dsp::sosfiltfilt_resume(sos, &cos, n, fwd.map(|f| f.1), at)) {
                    (Ok(s), Ok(c)) => {
                        if let Some(m) = &self.marks
                            && !(same_bits(&s.bwd_at_from, &m.0.bwd) && same_bits(&c.bwd_at_from, &m.1.bwd))
                        {
                            return Err(Refused::NotSettled);
                        }
                        mark = Some((s.mark, c.mark));
                        s.y.iter().zip(&c.y).map(|(s, c)| wrap_360(s.atan2(*c).to_degrees())).collect()
                    }
                    // Too short to smooth, as the whole walk is (nothing committed yet).
                    _ if self.marks.is_none() => self.raw_tail.clone(),
                    _ => return Err(Refused::Unsupported("the smoother failed on the tail")),
                }
            }
            _ => self.raw_tail.clone(),
        };

        // The complementary filter (no gyro: rate 0) from its state at `r`.
        let dt = 1.0 / self.fs;
        let mut filter = self.filter.clone();
        let mut filter_at_new_r = None;
        let mut out = Vec::with_capacity(comp.len());
        for (i, c) in comp.iter().enumerate() {
            if r + i == new_r {
                filter_at_new_r = Some(filter.clone());
            }
            out.push(filter.update(0.0, *c, dt));
        }
        let first = self.first.or_else(|| out.iter().flatten().next().copied());
        // No compass output at all: the pipeline falls back to the (zero) gyro's yaw.
        let tail: Vec<f64> = out
            .iter()
            .map(|h| match first {
                Some(f) => h.unwrap_or(f),
                None => 0.0,
            })
            .collect();

        let missing = Cell::new(false);
        let hist0 = r - self.hist.len();
        let get = |k: usize| -> f64 {
            if k >= r {
                tail.get(k - r).copied().unwrap_or_else(|| {
                    missing.set(true);
                    f64::NAN
                })
            } else if k >= hist0 {
                self.hist[k - hist0]
            } else if let Some(v) = self.kept.get(&k) {
                *v
            } else {
                missing.set(true);
                f64::NAN
            }
        };
        let idx_at = |t: f64| self.grid_pp(n, t).min(n.saturating_sub(1));
        let step_heads = &self.step_heads;
        let mean = |i: usize, lo: usize, hi: usize| -> f64 {
            match step_heads.get(i) {
                Some(h) if i > 0 => *h,
                _ => pipeline::mean_heading_by(n, get, lo, hi),
            }
        };
        let heading = Headings { idx_at: &idx_at, mean: &mean, at: &get };
        let span = (self.t0, self.grid_t(n - 1));
        let org = pipeline::origin(&self.slim, &self.opts.start, span)?;
        let decl = pipeline::declination(&self.opts.declination, org.anchor.as_ref(), self.opts.site_location.as_ref(), &self.slim);
        let steps = self.slim.step_events.clone();
        let walked = Walked {
            ranges: vec![f64::NAN; steps.len()],
            step_times: steps,
            step_source: "android step detector",
            heading_source: format!("complementary filter (compass + gyro); {}", self.att_source),
            warnings: Vec::new(),
            step_warnings: Vec::new(),
            grid_hz: self.fs,
            repeated_gyro: 0,
            t_first: self.t0,
        };
        let track = pipeline::walk(&self.slim, &self.opts, &org, decl, walked, &heading)?;
        if missing.get() {
            return Err(Refused::Unsupported("a step's heading window reaches past the history kept"));
        }

        // Move the commit point on once the heading has started and the smoother (if it
        // applies) has a state there.
        let can_commit = new_r > r && first.is_some() && (!self.no_gap || self.sos.is_none() || mark.is_some());
        if can_commit {
            let st = &self.slim.step_events;
            // Steps whose window lies wholly before the new commit point.
            let mut heads = Vec::new();
            for i in self.step_heads.len()..st.len() {
                let t = st[i];
                let hi = self.grid_pp(n, t) + 1;
                if hi > new_r {
                    break;
                }
                heads.push(if i == 0 { f64::NAN } else { pipeline::mean_heading_by(n, get, idx_at(st[i - 1].max(t - 1.0)), hi) });
            }
            // Heading samples needed for good: the first step's window, the start's sample.
            let mut keep: Vec<usize> = Vec::new();
            if let Some(&s0) = st.first() {
                keep.extend(self.grid_pp(n, s0 - 1.0)..=self.grid_pp(n, s0));
            }
            keep.push(self.grid_pp(n, org.t));
            let kept: Vec<(usize, f64)> = keep.into_iter().filter(|&k| k < new_r && !self.kept.contains_key(&k)).map(|k| (k, get(k))).collect();
            let hist: Vec<f64> = (new_r.saturating_sub(HISTORY)..new_r).map(get).collect();
            if missing.get() {
                return Err(Refused::Unsupported("a step's heading window reaches past the history kept"));
            }
            self.step_heads.extend(heads);
            self.kept.extend(kept);
            self.hist = hist;
            self.raw_tail.drain(..new_r - r);
            self.filter = filter_at_new_r.unwrap_or(filter);
            self.first = first;
            self.marks = mark;
            self.r = new_r;
        }
        Ok(track)
    }
}

/// Latest time of the streams kept in the slim session.
fn last_time(s: &Session) -> f64 {
    [s.step_events.last().copied(), s.pressure.last().map(|p| p.t), s.gnss.last().map(|g| g.t), s.checkpoints.last().map(|c| c.t)]
        .into_iter()
        .flatten()
        .fold(f64::NEG_INFINITY, f64::max)
}

fn same_bits(a: &[[f64; 2]], b: &[[f64; 2]]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x[0].to_bits() == y[0].to_bits() && x[1].to_bits() == y[1].to_bits())
}

#[cfg(test)]
#[path = "live_track_tests.rs"]
mod tests;
