//! Telling a GNSS receiver's jump from the walker's move. Indoors a receiver can jump to a
//! new offset and stay there (fixes 20–40 m off that still claim 8 m); in one fix that looks
//! like the walker having drifted, over time it does not: a walker's drift grows slowly, a
//! reflection in a street ends within seconds, a receiver indoors stays off for minutes.
//! Both filters (the EKF and the map matcher) watch each GNSS fix's offset from where they
//! predicted the walker, against the offset of the last fix they admitted.

use nalgebra::Vector2;

/// A GNSS fix lands this much farther from the predicted position than the last admitted
/// one did (plus a slow wander) when the receiver has jumped to a new offset, metres, m/s.
const JUMP_M: f64 = 10.0;
const JUMP_M_PER_S: f64 = 0.2;
/// After fixes came back before a jump held, the source flips rather than jumps: no holding
/// for this long, seconds.
const FLIP_MEMORY_S: f64 = 60.0;
/// The new offset is the receiver's once it has held this long, seconds.
const HOLD_S: f64 = 20.0;

/// What to do with a GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Look {
    /// As the gate decides.
    Gate,
    /// Apart from the last admitted fix, not for long: refuse it (a reflection ends soon).
    Hold,
    /// Apart for long enough: the new offset is the receiver's, if the gate would let the
    /// fix in ([`JumpWatch::taken`]); otherwise as the gate decides.
    Jumped,
}

/// The watch over one walk's GNSS fixes.
#[derive(Debug, Default)]
pub(super) struct JumpWatch {
    /// The last admitted fix: its time and offset (fix − prediction).
    last: Option<(f64, Vector2<f64>)>,
    /// The newest fix looked at.
    newest: Option<(f64, Vector2<f64>)>,
    /// Since when the fixes have been apart from the last admitted one.
    apart_since: Option<f64>,
    /// When they last came back before a jump held.
    returned_at: Option<f64>,
    /// Whether the receiver has jumped during the walk.
    jumped: bool,
}

impl JumpWatch {
    /// A GNSS fix at `t` lying `offset` from the predicted position.
    pub(super) fn look(&mut self, t: f64, offset: Vector2<f64>) -> Look {
        // Apart from the last admitted fix, or nearer the run of fixes apart from it.
        let apart = self.last.is_some_and(|(t0, o0)| {
            (offset - o0).norm() > JUMP_M + JUMP_M_PER_S * (t - t0).max(0.0)
                || self.apart_since.is_some() && self.newest.is_some_and(|(_, p)| (offset - p).norm() < (offset - o0).norm())
        });
        if !apart && self.apart_since.is_some() {
            // Back before the jump held: this source flips, and a flipping source's fixes
            // are left to the gate (and its scatter) for a while.
            self.returned_at = Some(t);
        }
        self.apart_since = if apart { self.apart_since.or(Some(t)) } else { None };
        self.newest = Some((t, offset));
        let flipping = self.returned_at.is_some_and(|r| t - r < FLIP_MEMORY_S);
        match self.apart_since {
            Some(s) if t - s >= HOLD_S => Look::Jumped,
            Some(_) if !flipping => Look::Hold,
            _ => Look::Gate,
        }
    }

    /// The filter took the jump in: the offset is the receiver's from now on. Returns the
    /// jump: the newest fix's offset less the last admitted one's.
    pub(super) fn taken(&mut self) -> Vector2<f64> {
        self.jumped = true;
        self.apart_since = None;
        match (self.newest, self.last) {
            (Some((_, o)), Some((_, o0))) => o - o0,
            _ => Vector2::zeros(),
        }
    }

    /// The filter admitted a GNSS fix at `t` lying `offset` from its prediction.
    pub(super) fn admitted(&mut self, t: f64, offset: Vector2<f64>) {
        self.last = Some((t, offset));
    }

    /// Whether the receiver has jumped during the walk.
    pub(super) fn jumped(&self) -> bool {
        self.jumped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch_over(offsets: impl Iterator<Item = (f64, Vector2<f64>)>) -> Vec<Look> {
        let mut w = JumpWatch::default();
        offsets
            .map(|(t, o)| {
                let l = w.look(t, o);
                match l {
                    Look::Jumped => {
                        w.taken();
                    }
                    Look::Gate => {}
                    Look::Hold => return l,
                }
                w.admitted(t, o);
                l
            })
            .collect()
    }

    #[test]
    fn a_jump_that_stays_is_held_then_taken() {
        // 1 Hz fixes on the track for 30 s, then 30 m east for good.
        let looks = watch_over((0..90).map(|i| (i as f64, Vector2::new(if i < 30 { 0.0 } else { 30.0 }, 0.0))));
        assert!(looks[..30].iter().all(|&l| l == Look::Gate));
        assert!(looks[30..50].iter().all(|&l| l == Look::Hold), "{:?}", &looks[30..52]);
        assert_eq!(looks[50], Look::Jumped);
        // The new level is the admitted one: the fixes after it agree with it.
        assert!(looks[51..].iter().all(|&l| l == Look::Gate));
    }

    #[test]
    fn a_reflection_that_ends_is_held_and_a_flipping_source_is_left_to_the_gate() {
        // 5 s of a 25 m reflection, back for 5 s, then flipping every 5 s.
        let off = |i: usize| if (10..15).contains(&i) || i >= 20 && (i / 5).is_multiple_of(2) { 25.0 } else { 0.0 };
        let looks = watch_over((0..60).map(|i| (i as f64, Vector2::new(0.0, off(i)))));
        assert!(looks[10..15].iter().all(|&l| l == Look::Hold), "{:?}", &looks[10..15]);
        // Once it came back, the flips are not held (and never held long enough to be taken).
        assert!(looks[15..].iter().all(|&l| l == Look::Gate), "{:?}", &looks[15..]);
    }

    #[test]
    fn a_slow_drift_is_not_a_jump() {
        // 0.1 m/s away from the prediction: the walker's drift, under the 0.2 m/s allowance.
        let looks = watch_over((0..300).map(|i| (i as f64, Vector2::new(0.1 * i as f64, 0.0))));
        assert!(looks.iter().all(|&l| l == Look::Gate));
    }
}
