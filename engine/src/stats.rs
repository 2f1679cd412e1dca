//! Small descriptive statistics over error lists (percentiles as NumPy's default, linear).

use serde::Serialize;

/// Percentile `p` (0–100) by linear interpolation between order statistics, like
/// `numpy.percentile(x, p)` with its default method. `None` for an empty slice.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = (p.clamp(0.0, 100.0) / 100.0) * (v.len() - 1) as f64;
    let lo = rank.floor() as usize;
    let hi = rank.ceil() as usize;
    Some(v[lo] + (v[hi] - v[lo]) * (rank - lo as f64))
}

pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Sample standard deviation (n − 1); `None` below two values.
pub fn std_dev(values: &[f64]) -> Option<f64> {
    let m = mean(values)?;
    (values.len() >= 2).then(|| (values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64).sqrt())
}

pub fn rmse(values: &[f64]) -> Option<f64> {
    mean(&values.iter().map(|x| x * x).collect::<Vec<_>>()).map(f64::sqrt)
}

/// Mean, median, P75, P95, RMSE and max of a list of errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub median: f64,
    pub p75: f64,
    pub p95: f64,
    pub rmse: f64,
    pub max: f64,
}

impl Summary {
    pub fn of(values: &[f64]) -> Option<Summary> {
        Some(Summary {
            n: values.len(),
            mean: mean(values)?,
            median: percentile(values, 50.0)?,
            p75: percentile(values, 75.0)?,
            p95: percentile(values, 95.0)?,
            rmse: rmse(values)?,
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_match_numpy_linear() {
        // numpy.percentile([1, 2, 3, 4], [50, 75, 95]) = [2.5, 3.25, 3.85]
        let v = [4.0, 1.0, 3.0, 2.0];
        assert!((percentile(&v, 50.0).unwrap() - 2.5).abs() < 1e-12);
        assert!((percentile(&v, 75.0).unwrap() - 3.25).abs() < 1e-12);
        assert!((percentile(&v, 95.0).unwrap() - 3.85).abs() < 1e-12);
        assert_eq!(percentile(&[], 50.0), None);
        assert_eq!(percentile(&[7.0], 95.0), Some(7.0));
    }

    #[test]
    fn summary_of_hand_computed_errors() {
        // errors 3, 4, 12: mean 19/3, rmse sqrt((9+16+144)/3) = sqrt(169/3)
        let s = Summary::of(&[3.0, 4.0, 12.0]).unwrap();
        assert!((s.mean - 19.0 / 3.0).abs() < 1e-12);
        assert!((s.median - 4.0).abs() < 1e-12);
        assert!((s.rmse - (169.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.max, 12.0);
        assert!((std_dev(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap() - 2.138089935299395).abs() < 1e-12);
    }
}
