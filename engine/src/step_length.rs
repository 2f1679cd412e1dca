//! Step length: the thesis's linear model in step frequency (eq. 34), and Weinberg's.

use serde::{Deserialize, Serialize};

/// The default linear model's constants (m, m·s).
pub const DEFAULT_A: f64 = 0.26;
pub const DEFAULT_B: f64 = 0.22;

/// How long each step is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum StepLengthModel {
    /// `L = a + b·f`, f = 1 / (time since the previous step), thesis eq. 34.
    Linear { a: f64, b: f64 },
    /// `L = k · (a_max − a_min)^¼` over the step's vertical acceleration (Weinberg 2002).
    Weinberg { k: f64 },
}

impl StepLengthModel {
    /// Krok's default, fitted on the vendored real logs (README, "Step length").
    pub const DEFAULT_LINEAR: StepLengthModel = StepLengthModel::Linear { a: DEFAULT_A, b: DEFAULT_B };
    pub const DEFAULT_WEINBERG: StepLengthModel = StepLengthModel::Weinberg { k: 0.48 };
}

impl Default for StepLengthModel {
    fn default() -> Self {
        Self::DEFAULT_LINEAR
    }
}

/// What a model needs to know about one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFeatures {
    /// Seconds since the previous step (the first step of a walk uses the walk's typical
    /// period, since there is no previous one).
    pub period_s: f64,
    /// Peak-to-valley of the step's vertical (earth-frame) acceleration, m/s².
    pub accel_range: f64,
}

/// Step frequencies outside this band are clamped: a pause between two steps is not a
/// 0.2 Hz step, and a double detection is not a 10 Hz one.
pub const FREQ_RANGE_HZ: (f64, f64) = (1.0, 3.0);
/// No model may return a step outside this range (metres).
pub const LENGTH_RANGE_M: (f64, f64) = (0.2, 1.4);

impl StepLengthModel {
    pub fn length(&self, s: &StepFeatures) -> f64 {
        let l = match *self {
            StepLengthModel::Linear { a, b } => {
                let f = if s.period_s > 0.0 { 1.0 / s.period_s } else { FREQ_RANGE_HZ.1 };
                a + b * f.clamp(FREQ_RANGE_HZ.0, FREQ_RANGE_HZ.1)
            }
            StepLengthModel::Weinberg { k } => k * s.accel_range.max(0.0).powf(0.25),
        };
        l.clamp(LENGTH_RANGE_M.0, LENGTH_RANGE_M.1)
    }
}

/// The stature the model's constants are for (an adult of unknown height). Step length
/// grows with leg length, i.e. with stature (at a given cadence, ≈ 0.41–0.45 × height in
/// gait studies), so a walker of known height `h` gets the model's lengths × h / 1.75.
pub const REFERENCE_HEIGHT_M: f64 = 1.75;
/// Heights outside this range (m) are taken for a mistake and ignored.
pub const PLAUSIBLE_HEIGHT_M: (f64, f64) = (1.0, 2.3);

/// The factor a walker's height puts on the model's step lengths (1 when unknown).
pub fn height_scale(height_m: Option<f64>) -> f64 {
    height_m.filter(|h| (PLAUSIBLE_HEIGHT_M.0..=PLAUSIBLE_HEIGHT_M.1).contains(h)).map_or(1.0, |h| h / REFERENCE_HEIGHT_M)
}

/// Least-squares fit of `L = a + b·f` to (frequency, length) pairs, as the thesis did per
/// walker. `None` with fewer than two distinct frequencies.
pub fn fit_linear(samples: &[(f64, f64)]) -> Option<StepLengthModel> {
    let n = samples.len() as f64;
    if samples.len() < 2 {
        return None;
    }
    let mf = samples.iter().map(|s| s.0).sum::<f64>() / n;
    let ml = samples.iter().map(|s| s.1).sum::<f64>() / n;
    let sff: f64 = samples.iter().map(|s| (s.0 - mf).powi(2)).sum();
    let sfl: f64 = samples.iter().map(|s| (s.0 - mf) * (s.1 - ml)).sum();
    if sff <= 1e-12 {
        return None;
    }
    let b = sfl / sff;
    Some(StepLengthModel::Linear { a: ml - b * mf, b })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_model_uses_frequency_and_clamps() {
        let m = StepLengthModel::Linear { a: 0.3, b: 0.2 };
        let at = |p| m.length(&StepFeatures { period_s: p, accel_range: 0.0 });
        assert!((at(0.5) - 0.7).abs() < 1e-12); // 2 Hz
        assert!((at(5.0) - 0.5).abs() < 1e-12); // a pause counts as 1 Hz
        assert!((at(0.1) - 0.9).abs() < 1e-12); // 10 Hz clamps to 3 Hz
    }

    #[test]
    fn weinberg_is_fourth_root_of_range() {
        let m = StepLengthModel::Weinberg { k: 0.5 };
        let l = m.length(&StepFeatures { period_s: 0.5, accel_range: 16.0 });
        assert!((l - 1.0).abs() < 1e-12);
    }

    #[test]
    fn height_scales_relative_to_the_reference_and_ignores_nonsense() {
        assert_eq!(height_scale(None), 1.0);
        assert!((height_scale(Some(1.86)) - 1.86 / 1.75).abs() < 1e-12);
        assert_eq!(height_scale(Some(186.0)), 1.0, "centimetres are not metres");
        assert_eq!(height_scale(Some(0.0)), 1.0);
    }

    #[test]
    fn fit_recovers_a_known_line() {
        let pts: Vec<_> = [1.6, 1.8, 2.0, 2.2].iter().map(|&f| (f, 0.25 + 0.23 * f)).collect();
        match fit_linear(&pts).unwrap() {
            StepLengthModel::Linear { a, b } => {
                assert!((a - 0.25).abs() < 1e-9 && (b - 0.23).abs() < 1e-9);
            }
            m => panic!("unexpected {m:?}"),
        }
        assert!(fit_linear(&[(2.0, 0.7), (2.0, 0.8)]).is_none());
    }
}
