//! Least-squares linear-phase FIR low-pass (SciPy `firls` equivalent) and its application.
//!
//! The thesis smooths the compass azimuth (System A) and the barometric pressure with a
//! "Lowpass FIR 50th order Least-squares Filter" designed in MATLAB `fdatool` (3.3.4, 3.7):
//! 51 taps. It never states the band edges. `fdatool` opens with Fs = 48 kHz, Fpass = 9.6 kHz,
//! Fstop = 12 kHz (0.4 and 0.5 of Nyquist) and order 50 for its default FIR design, and the
//! thesis's order is exactly that default, so the most likely reconstruction is those
//! normalised edges with unit weights: [`thesis_smoother`]. That is a gentle filter (at
//! 100 Hz it passes everything below 20 Hz), consistent with the thesis's remark that at
//! rest the filtered compass is only "a few thousandths of a degree" steadier; it mainly
//! removes sample-to-sample noise. Where a physically chosen cut-off is wanted, use
//! [`firls_lowpass`] with explicit edges.

use nalgebra::{DMatrix, DVector};

use super::FilterError;

/// Taps of the thesis's 50th-order FIR.
pub const THESIS_FIR_NUMTAPS: usize = 51;
/// Pass-band edge of [`thesis_smoother`] as a fraction of Nyquist (fdatool default 9.6/24 kHz).
pub const THESIS_FIR_PASS_NYQ: f64 = 0.4;
/// Stop-band edge of [`thesis_smoother`] as a fraction of Nyquist (fdatool default 12/24 kHz).
pub const THESIS_FIR_STOP_NYQ: f64 = 0.5;

/// `sinc(x) = sin(πx)/(πx)` as NumPy defines it.
fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        let px = std::f64::consts::PI * x;
        px.sin() / px
    }
}

/// Least-squares low-pass: SciPy `firls(numtaps, [0, pass, stop, fs/2], [1, 1, 0, 0], fs=fs)`.
///
/// `numtaps` must be odd (type I, linear phase, delay `(numtaps − 1)/2` samples); the taps sum
/// to ≈ 1 (unit DC gain).
pub fn firls_lowpass(numtaps: usize, pass_hz: f64, stop_hz: f64, fs: f64) -> Result<Vec<f64>, FilterError> {
    if numtaps < 3 || numtaps.is_multiple_of(2) {
        return Err(FilterError::BadTaps(numtaps));
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(FilterError::BadSampleRate(fs));
    }
    let nyq = fs / 2.0;
    if !(pass_hz.is_finite() && stop_hz.is_finite() && 0.0 < pass_hz && pass_hz < stop_hz && stop_hz < nyq) {
        return Err(FilterError::BadBand { low: pass_hz, high: stop_hz, fs });
    }
    // Bands in units of Nyquist, desired response linear within each band (here constant).
    let bands = [[0.0, pass_hz / nyq], [stop_hz / nyq, 1.0]];
    let desired = [[1.0, 1.0], [0.0, 0.0]];
    let m = (numtaps - 1) / 2;

    // q(n) = Σ_bands W·[f·sinc(f·n)] from f1 to f2, n = 0..numtaps-1 (SciPy's derivation).
    let q: Vec<f64> = (0..numtaps)
        .map(|n| {
            let n = n as f64;
            bands.iter().map(|[f1, f2]| f2 * sinc(f2 * n) - f1 * sinc(f1 * n)).sum()
        })
        .collect();
    // Q = toeplitz(q[0..=m]) + hankel(q[0..=m], q[m..]).
    let qm = DMatrix::from_fn(m + 1, m + 1, |i, j| q[i.abs_diff(j)] + q[i + j]);

    // b(n) = Σ_bands W·∫ (k f + c) cos(π n f) df, closed form with L'Hôpital at n = 0.
    let pi = std::f64::consts::PI;
    let bvec = DVector::from_fn(m + 1, |n, _| {
        let nf = n as f64;
        bands
            .iter()
            .zip(&desired)
            .map(|(&[f1, f2], &[d1, d2])| {
                let k = (d2 - d1) / (f2 - f1);
                let c = d1 - f1 * k;
                let prim = |f: f64| {
                    let mut v = f * (k * f + c) * sinc(f * nf);
                    if n == 0 {
                        v -= k * f * f / 2.0;
                    } else {
                        v += k * (nf * pi * f).cos() / (pi * nf).powi(2);
                    }
                    v
                };
                prim(f2) - prim(f1)
            })
            .sum::<f64>()
    });

    // Q is symmetric positive definite for a sensible band layout; fall back to a
    // least-squares solve like SciPy does when it is not.
    let a = match qm.clone().cholesky() {
        Some(ch) => ch.solve(&bvec),
        None => qm.svd(true, true).solve(&bvec, 1e-12).map_err(|_| FilterError::NonFinite)?,
    };
    let mut taps = Vec::with_capacity(numtaps);
    taps.extend((1..=m).rev().map(|i| a[i]));
    taps.push(2.0 * a[0]);
    taps.extend((1..=m).map(|i| a[i]));
    if taps.iter().any(|t| !t.is_finite()) {
        return Err(FilterError::NonFinite);
    }
    Ok(taps)
}

/// The thesis's 51-tap least-squares smoother at sample rate `fs` (edges 0.4/0.5 of Nyquist,
/// see the module docs for why these edges).
pub fn thesis_smoother(fs: f64) -> Result<Vec<f64>, FilterError> {
    let nyq = fs / 2.0;
    firls_lowpass(THESIS_FIR_NUMTAPS, THESIS_FIR_PASS_NYQ * nyq, THESIS_FIR_STOP_NYQ * nyq, fs)
}

/// Causal FIR filtering `y[n] = Σ h[k]·x[n−k]` with the history before the first sample
/// taken as `x[0]` (SciPy `lfilter(h, 1, x, zi=lfilter_zi(h, 1)·x[0])`), so a signal that
/// starts at a non-zero level does not ramp up from zero. Output is delayed by
/// `(len(h) − 1)/2` samples for a linear-phase design.
pub fn fir_causal(taps: &[f64], x: &[f64]) -> Vec<f64> {
    let Some(&x0) = x.first() else {
        return Vec::new();
    };
    (0..x.len()).map(|n| taps.iter().enumerate().map(|(k, &h)| h * if k <= n { x[n - k] } else { x0 }).sum()).collect()
}

/// Zero-phase (centred) FIR filtering of a symmetric, odd-length filter: the causal output
/// advanced by the group delay `m = (len(h) − 1)/2`, with the input extended by `m` copies of
/// its first and last samples so a constant stays constant up to the ends.
pub fn fir_centred(taps: &[f64], x: &[f64]) -> Result<Vec<f64>, FilterError> {
    if taps.len().is_multiple_of(2) || taps.is_empty() {
        return Err(FilterError::BadTaps(taps.len()));
    }
    let (Some(&first), Some(&last)) = (x.first(), x.last()) else {
        return Ok(Vec::new());
    };
    let m = (taps.len() - 1) / 2;
    let n = x.len() as isize;
    let at = |i: isize| -> f64 {
        if i < 0 {
            first
        } else if i >= n {
            last
        } else {
            x[i as usize]
        }
    };
    let out = (0..n).map(|i| taps.iter().enumerate().map(|(k, &h)| h * at(i + m as isize - k as isize)).sum()).collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response(taps: &[f64], f: f64, fs: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f / fs;
        let (re, im) = taps.iter().enumerate().fold((0.0, 0.0), |(r, i), (k, &h)| (r + h * (w * k as f64).cos(), i - h * (w * k as f64).sin()));
        (re * re + im * im).sqrt()
    }

    #[test]
    fn thesis_smoother_is_symmetric_lowpass() {
        let h = thesis_smoother(100.0).unwrap();
        assert_eq!(h.len(), 51);
        for i in 0..25 {
            assert_eq!(h[i], h[50 - i]);
        }
        assert!((h.iter().sum::<f64>() - 1.0).abs() < 0.01);
        assert!((response(&h, 5.0, 100.0) - 1.0).abs() < 0.02);
        assert!(response(&h, 35.0, 100.0) < 0.02);
    }

    #[test]
    fn centred_keeps_constants_and_removes_delay() {
        let h = firls_lowpass(51, 2.0, 5.0, 100.0).unwrap();
        let c = fir_centred(&h, &[4.0; 80]).unwrap();
        let dc: f64 = h.iter().sum();
        assert!(c.iter().all(|v| (v - 4.0 * dc).abs() < 1e-12));
        // A slow ramp is passed without lag by the centred filter and with 25 samples of lag
        // by the causal one.
        let ramp: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let cen = fir_centred(&h, &ramp).unwrap();
        let cau = fir_causal(&h, &ramp);
        assert!((cen[100] - ramp[100] * dc).abs() < 1e-3);
        assert!((cau[100] - ramp[75] * dc).abs() < 1e-3);
    }

    #[test]
    fn rejects_bad_specs() {
        assert!(matches!(firls_lowpass(50, 2.0, 5.0, 100.0), Err(FilterError::BadTaps(50))));
        assert!(matches!(firls_lowpass(51, 5.0, 2.0, 100.0), Err(FilterError::BadBand { .. })));
        assert!(matches!(firls_lowpass(51, 2.0, 60.0, 100.0), Err(FilterError::BadBand { .. })));
        assert!(fir_causal(&[1.0], &[]).is_empty());
    }
}
