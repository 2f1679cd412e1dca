//! Butterworth filters as cascaded second-order sections (SOS), matching SciPy.
//!
//! Design is delegated to `sci-rs` (`butter_dyn`, a port of `scipy.signal.butter` with
//! `zpk2sos` "nearest" pairing); the coefficients match SciPy to ~1e-12 (see the fixture
//! tests). Filtering is hand-written here because sci-rs's `sosfiltfilt` panics (asserts) on
//! short input, clones the sections for its state and goes through nalgebra matrices; the
//! Direct Form II transposed loop below is a few lines and allocation-free per sample.
//!
//! SOS matters for the step detector: a 0.1 Hz edge at 100–200 Hz puts the poles within
//! ~0.002–0.006 of z = 1, where an expanded polynomial loses its significant digits: SciPy's
//! `butter(6, [0.1, 3], 'bandpass')` in b/a form has roots outside the unit circle (|p| = 1.02
//! at 50 Hz, 1.07 at 200 Hz: unstable) and `butter(3, …)` b/a already misplaces the 0.1 Hz edge
//! at 200 Hz. Sections keep each pole pair in its own well-conditioned quadratic; the tests
//! check stability and the −3 dB edges of both orders at 50, 100 and 200 Hz.

use sci_rs::signal::filter::design::{DigitalFilter, FilterBandType, FilterOutputType, butter_dyn};

use super::FilterError;

/// Largest prototype order accepted (SciPy has no limit; beyond this Butterworth designs are
/// not useful for this project and the pole pairing gets fragile).
const MAX_ORDER: usize = 16;

/// Lower edge of the thesis's step band-pass, Hz (thesis 3.5.2).
pub const STEP_BAND_LOW_HZ: f64 = 0.1;
/// Upper edge of the thesis's step band-pass, Hz (thesis 3.5.2).
pub const STEP_BAND_HIGH_HZ: f64 = 3.0;
/// Prototype order N passed to [`butter_bandpass`] for the thesis's "6th-order" band-pass.
///
/// The thesis (3.5.2) says "IIR pásmová propust typu Butterworth 6. řádu" (a 6th-order
/// Butterworth band-pass IIR), 0.1–3 Hz, processed offline in MATLAB, where its other filter
/// (the 50th-order least-squares FIR) was designed in `fdatool`. In `fdatool`/`fdesign`, the
/// order of an IIR band-pass is the order of the whole transfer function (it must be even and
/// yields N/2 sections), and a "6th-order filter" in Czech/engineering usage names the
/// denominator degree. So the thesis filter is 6th order overall: SciPy/MATLAB
/// `butter(3, [0.1, 3], 'bandpass')`, 3 sections. `butter(6, …)` would be a 12th-order filter
/// (6 sections) with a much longer impulse response (ringing for seconds at the 0.1 Hz edge).
/// Both are available through [`butter_bandpass`]; this constant is the thesis's choice.
pub const STEP_BANDPASS_PROTOTYPE_ORDER: usize = 3;

/// One second-order section `H(z) = (b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)`.
///
/// `a[0]` is always 1 (sections are normalised on construction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    /// Numerator `[b0, b1, b2]`.
    pub b: [f64; 3],
    /// Denominator `[1, a1, a2]`.
    pub a: [f64; 3],
}

impl Biquad {
    /// A section from SciPy's row layout `[b0, b1, b2, a0, a1, a2]`, normalised so a0 = 1.
    /// Returns `None` when a0 is zero or a coefficient is not finite.
    pub fn from_scipy_row(row: [f64; 6]) -> Option<Self> {
        let a0 = row[3];
        if a0 == 0.0 || row.iter().any(|c| !c.is_finite()) {
            return None;
        }
        Some(Self { b: [row[0] / a0, row[1] / a0, row[2] / a0], a: [1.0, row[4] / a0, row[5] / a0] })
    }

    /// Steady-state DF-II-T state for a unit constant input (SciPy `lfilter_zi` of one section).
    fn unit_zi(&self) -> [f64; 2] {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        let den = 1.0 + a1 + a2;
        if den == 0.0 {
            // A pole at z = 1 has no steady state; start from rest.
            return [0.0, 0.0];
        }
        let z0 = ((b1 - a1 * b0) + (b2 - a2 * b0)) / den;
        [z0, (b2 - a2 * b0) - a2 * z0]
    }

    /// DC gain `H(1)`.
    fn dc_gain(&self) -> f64 {
        (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[1] + self.a[2])
    }
}

/// One DF-II-T step of a section with state `z`.
#[inline(always)]
fn step(s: &Biquad, z: &mut [f64; 2], x: f64) -> f64 {
    let y = s.b[0] * x + z[0];
    z[0] = s.b[1] * x - s.a[1] * y + z[1];
    z[1] = s.b[2] * x - s.a[2] * y;
    y
}

fn check_fs(fs: f64) -> Result<(), FilterError> {
    if fs.is_finite() && fs > 0.0 { Ok(()) } else { Err(FilterError::BadSampleRate(fs)) }
}

fn check_order(order: usize) -> Result<(), FilterError> {
    if (1..=MAX_ORDER).contains(&order) { Ok(()) } else { Err(FilterError::BadOrder { order, max: MAX_ORDER }) }
}

fn check_edge(f: f64, fs: f64) -> bool {
    f.is_finite() && f > 0.0 && f < fs / 2.0
}

fn design(order: usize, wn: Vec<f64>, btype: FilterBandType, fs: f64) -> Result<Vec<Biquad>, FilterError> {
    // Inputs are validated by the callers, so sci-rs's panicking checks cannot fire.
    match butter_dyn(order, wn, Some(btype), Some(false), Some(FilterOutputType::Sos), Some(fs)) {
        DigitalFilter::Sos(s) => s
            .sos
            .iter()
            .map(|sec| Biquad::from_scipy_row([sec.b[0], sec.b[1], sec.b[2], sec.a[0], sec.a[1], sec.a[2]]))
            .collect::<Option<Vec<_>>>()
            .ok_or(FilterError::NonFinite),
        _ => Err(FilterError::NonFinite),
    }
}

/// Butterworth low-pass of order `order` (SciPy `butter(order, cutoff, 'lowpass', fs=fs, output='sos')`).
pub fn butter_lowpass(order: usize, cutoff_hz: f64, fs: f64) -> Result<Vec<Biquad>, FilterError> {
    check_order(order)?;
    check_fs(fs)?;
    if !check_edge(cutoff_hz, fs) {
        return Err(FilterError::BadBand { low: cutoff_hz, high: cutoff_hz, fs });
    }
    design(order, vec![cutoff_hz], FilterBandType::Lowpass, fs)
}

/// Butterworth high-pass of order `order` (SciPy `butter(order, cutoff, 'highpass', fs=fs, output='sos')`).
pub fn butter_highpass(order: usize, cutoff_hz: f64, fs: f64) -> Result<Vec<Biquad>, FilterError> {
    check_order(order)?;
    check_fs(fs)?;
    if !check_edge(cutoff_hz, fs) {
        return Err(FilterError::BadBand { low: cutoff_hz, high: cutoff_hz, fs });
    }
    design(order, vec![cutoff_hz], FilterBandType::Highpass, fs)
}

/// Butterworth band-pass from a prototype of order `order`, as SciPy/MATLAB `butter(order,
/// [low, high], 'bandpass')`: the result has overall order `2·order` in `order` sections.
/// Both edges are −3 dB points.
pub fn butter_bandpass(order: usize, low_hz: f64, high_hz: f64, fs: f64) -> Result<Vec<Biquad>, FilterError> {
    check_order(order)?;
    check_fs(fs)?;
    if !(check_edge(low_hz, fs) && check_edge(high_hz, fs) && low_hz < high_hz) {
        return Err(FilterError::BadBand { low: low_hz, high: high_hz, fs });
    }
    design(order, vec![low_hz, high_hz], FilterBandType::Bandpass, fs)
}

/// The thesis's step-detector band-pass (0.1–3 Hz, 6th order overall; see
/// [`STEP_BANDPASS_PROTOTYPE_ORDER`] for why 6th overall and not 12th).
pub fn step_bandpass(fs: f64) -> Result<Vec<Biquad>, FilterError> {
    butter_bandpass(STEP_BANDPASS_PROTOTYPE_ORDER, STEP_BAND_LOW_HZ, STEP_BAND_HIGH_HZ, fs)
}

/// Steady-state initial conditions per section for a unit step (SciPy `sosfilt_zi`): scale by
/// the first sample to start a filter "as if the input had always been x[0]".
pub fn sosfilt_zi(sos: &[Biquad]) -> Vec<[f64; 2]> {
    let mut scale = 1.0;
    sos.iter()
        .map(|s| {
            let z = s.unit_zi();
            let out = [scale * z[0], scale * z[1]];
            scale *= s.dc_gain();
            out
        })
        .collect()
}

/// Causal filtering from rest (zero state), SciPy `sosfilt(sos, x)`.
pub fn sosfilt(sos: &[Biquad], x: &[f64]) -> Vec<f64> {
    let mut f = SosFilter::new(sos.to_vec());
    x.iter().map(|&v| f.process(v)).collect()
}

/// Runs the cascade over `buf` in place with state `z` (one entry per section).
fn run_in_place<'a>(sos: &[Biquad], z: &mut [[f64; 2]], buf: impl Iterator<Item = &'a mut f64>) {
    for v in buf {
        let mut y = *v;
        for (s, zs) in sos.iter().zip(z.iter_mut()) {
            y = step(s, zs, y);
        }
        *v = y;
    }
}

/// Zero-phase forward–backward filtering, SciPy `sosfiltfilt(sos, x)` with its defaults:
/// odd extension of `padlen = 3·(2·n_sections + 1 − min(#(b2 = 0), #(a2 = 0)))` samples at
/// each end, each pass started from the steady state of its first sample. The magnitude
/// response is squared (edges at −6 dB) and the phase is zero.
pub fn sosfiltfilt(sos: &[Biquad], x: &[f64]) -> Result<Vec<f64>, FilterError> {
    let n = x.len();
    let edge = padlen(sos);
    if n <= edge {
        return Err(FilterError::TooShort { len: n, padlen: edge });
    }
    if sos.is_empty() {
        return Ok(x.to_vec());
    }
    let mut ext = Vec::with_capacity(n + 2 * edge);
    ext.extend(odd_head(x, edge));
    ext.extend_from_slice(x);
    ext.extend(odd_tail(x, edge));

    let zi = sosfilt_zi(sos);
    let mut z = steady(&zi, ext[0]);
    run_in_place(sos, &mut z, ext.iter_mut());
    z = steady(&zi, ext[ext.len() - 1]);
    run_in_place(sos, &mut z, ext.iter_mut().rev());
    ext.truncate(edge + n);
    ext.drain(..edge);
    Ok(ext)
}

/// Odd extension before `x`: `edge` samples mirrored about `x[0]`, so slope and value are
/// continuous.
fn odd_head(x: &[f64], edge: usize) -> impl Iterator<Item = f64> + '_ {
    let first = x[0];
    (1..=edge).rev().map(move |i| 2.0 * first - x[i])
}

/// Odd extension after `x`, mirrored about its last sample.
fn odd_tail(x: &[f64], edge: usize) -> impl Iterator<Item = f64> + '_ {
    let (n, last) = (x.len(), x[x.len() - 1]);
    (1..=edge).map(move |i| 2.0 * last - x[n - 1 - i])
}

/// The sections' steady state for a constant input `v` (`zi` from [`sosfilt_zi`]): where
/// each pass of [`sosfiltfilt`] starts.
fn steady(zi: &[[f64; 2]], v: f64) -> Vec<[f64; 2]> {
    zi.iter().map(|r| [r[0] * v, r[1] * v]).collect()
}

/// The odd-extension length [`sosfiltfilt`] pads each end with.
fn padlen(sos: &[Biquad]) -> usize {
    let bz = sos.iter().filter(|s| s.b[2] == 0.0).count();
    let az = sos.iter().filter(|s| s.a[2] == 0.0).count();
    3 * (2 * sos.len() + 1 - bz.min(az))
}

/// Where a [`sosfiltfilt`] run stood at one sample `k`: the forward pass's state before
/// `x[k]` and the backward pass's state after it (what the outputs before `k` depend on
/// besides the input).
#[derive(Debug, Clone, PartialEq)]
pub struct FiltFiltMark {
    pub fwd: Vec<[f64; 2]>,
    pub bwd: Vec<[f64; 2]>,
}

/// What [`sosfiltfilt_resume`] gives back.
#[derive(Debug, Clone)]
pub struct Resumed {
    /// `sosfiltfilt(x)[from..]`, bit for bit.
    pub y: Vec<f64>,
    /// The backward state after `x[from]`: the outputs before `from` of an earlier run
    /// stand exactly when it equals that run's mark there.
    pub bwd_at_from: Vec<[f64; 2]>,
    /// The mark at `from + mark`.
    pub mark: FiltFiltMark,
}

/// [`sosfiltfilt`] of a growing series from sample `from` on, for live data: `tail` is
/// `x[from..]` and `fwd` the forward state before `x[from]` from an earlier run (`None` when
/// `from` is 0: the start's odd extension is made from `tail`). The forward pass is causal,
/// so its part before `from` is that run's; the backward pass is recomputed over the tail,
/// and where its state at `from` equals the earlier run's, the earlier outputs stand. `n`
/// is the whole series' length (too short for the padding is [`FilterError::TooShort`], as
/// for [`sosfiltfilt`]); the tail must be longer than the padding when `from` > 0.
pub fn sosfiltfilt_resume(sos: &[Biquad], tail: &[f64], n: usize, fwd: Option<&[[f64; 2]]>, mark: usize) -> Result<Resumed, FilterError> {
    let edge = padlen(sos);
    if n <= edge || tail.len() <= edge || mark >= tail.len() || sos.is_empty() {
        return Err(FilterError::TooShort { len: n.min(tail.len()), padlen: edge });
    }
    let m = tail.len();
    // The same buffer as `sosfiltfilt` from the tail on: [start padding], tail, end padding.
    let head_pad = if fwd.is_none() { edge } else { 0 };
    let mut ext = Vec::with_capacity(m + head_pad + edge);
    if fwd.is_none() {
        ext.extend(odd_head(tail, edge));
    }
    ext.extend_from_slice(tail);
    ext.extend(odd_tail(tail, edge));
    let zi = sosfilt_zi(sos);
    let mut z = match fwd {
        Some(f) => f.to_vec(),
        None => steady(&zi, ext[0]),
    };
    let mut fwd_mark = Vec::new();
    for (i, v) in ext.iter_mut().enumerate() {
        if i == head_pad + mark {
            fwd_mark = z.clone();
        }
        let mut y = *v;
        for (s, zs) in sos.iter().zip(z.iter_mut()) {
            y = step(s, zs, y);
        }
        *v = y;
    }
    z = steady(&zi, ext[ext.len() - 1]);
    let (mut bwd_mark, mut bwd_at_from) = (Vec::new(), Vec::new());
    // Down to the tail's first sample: what lies before it is not recomputed.
    for i in (head_pad..ext.len()).rev() {
        let mut y = ext[i];
        for (s, zs) in sos.iter().zip(z.iter_mut()) {
            y = step(s, zs, y);
        }
        ext[i] = y;
        if i == head_pad + mark {
            bwd_mark = z.clone();
        }
        if i == head_pad {
            bwd_at_from = z.clone();
        }
    }
    ext.truncate(head_pad + m);
    ext.drain(..head_pad);
    Ok(Resumed { y: ext, bwd_at_from, mark: FiltFiltMark { fwd: fwd_mark, bwd: bwd_mark } })
}

/// A streaming SOS filter (Direct Form II transposed), one state pair per section.
#[derive(Debug, Clone)]
pub struct SosFilter {
    sos: Vec<Biquad>,
    zi: Vec<[f64; 2]>,
    z: Vec<[f64; 2]>,
}

impl SosFilter {
    /// A filter at rest (zero state).
    pub fn new(sos: Vec<Biquad>) -> Self {
        let zi = sosfilt_zi(&sos);
        let z = vec![[0.0; 2]; sos.len()];
        Self { sos, zi, z }
    }

    /// The sections.
    pub fn sections(&self) -> &[Biquad] {
        &self.sos
    }

    /// Filters one sample.
    #[inline]
    pub fn process(&mut self, x: f64) -> f64 {
        let mut y = x;
        for (s, zs) in self.sos.iter().zip(self.z.iter_mut()) {
            y = step(s, zs, y);
        }
        y
    }

    /// Filters `buf` in place.
    pub fn process_in_place(&mut self, buf: &mut [f64]) {
        run_in_place(&self.sos, &mut self.z, buf.iter_mut());
    }

    /// Back to rest (zero state).
    pub fn reset(&mut self) {
        self.z.iter_mut().for_each(|z| *z = [0.0; 2]);
    }

    /// Sets the state to the steady state of a constant input `x0`, so a signal that starts at
    /// `x0` (e.g. gravity on the vertical axis) produces no start-up transient.
    pub fn reset_steady(&mut self, x0: f64) {
        for (z, r) in self.z.iter_mut().zip(&self.zi) {
            *z = [r[0] * x0, r[1] * x0];
        }
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_resumed_filtfilt_is_the_whole_one_bit_for_bit() {
        let sos = butter_lowpass(2, 1.0, 50.0).unwrap();
        let x: Vec<f64> = (0..6000).map(|i| ((i as f64) * 0.013).sin() + ((i * 7919) % 101) as f64 * 0.004).collect();
        // From the start it is sosfiltfilt; then 1000 more samples, resumed 20 s back.
        let a = sosfiltfilt_resume(&sos, &x[..5000], 5000, None, 4000).unwrap();
        assert_eq!(a.y, sosfiltfilt(&sos, &x[..5000]).unwrap());
        let b = sosfiltfilt_resume(&sos, &x[4000..], 6000, Some(&a.mark.fwd), 500).unwrap();
        let whole = sosfiltfilt(&sos, &x).unwrap();
        assert_eq!(b.y, whole[4000..]);
        // The backward pass forgot the new end by sample 4000: the first run's outputs there stand.
        assert_eq!(b.bwd_at_from, a.mark.bwd);
        assert_eq!(&a.y[..4000], &whole[..4000]);
    }
    use super::*;
    use std::f64::consts::PI;

    /// |H(e^{jω})| of the cascade at frequency f.
    fn magnitude(sos: &[Biquad], f: f64, fs: f64) -> f64 {
        let w = 2.0 * PI * f / fs;
        let (c1, s1, c2, s2) = (w.cos(), w.sin(), (2.0 * w).cos(), (2.0 * w).sin());
        sos.iter()
            .map(|s| {
                let nr = s.b[0] + s.b[1] * c1 + s.b[2] * c2;
                let ni = -(s.b[1] * s1 + s.b[2] * s2);
                let dr = 1.0 + s.a[1] * c1 + s.a[2] * c2;
                let di = -(s.a[1] * s1 + s.a[2] * s2);
                ((nr * nr + ni * ni) / (dr * dr + di * di)).sqrt()
            })
            .product()
    }

    #[test]
    fn step_bandpass_is_stable_and_has_butterworth_edges_at_low_edge_and_high_rates() {
        for fs in [50.0, 100.0, 200.0] {
            for order in [3, 6] {
                let sos = butter_bandpass(order, 0.1, 3.0, fs).unwrap();
                assert_eq!(sos.len(), order);
                for s in &sos {
                    // Biquad stability triangle: |a2| < 1 and |a1| < 1 + a2.
                    assert!(s.a[2].abs() < 1.0 && s.a[1].abs() < 1.0 + s.a[2], "unstable at fs {fs}");
                }
                let g = std::f64::consts::FRAC_1_SQRT_2;
                assert!((magnitude(&sos, 0.1, fs) - g).abs() < 1e-6, "low edge at fs {fs}");
                assert!((magnitude(&sos, 3.0, fs) - g).abs() < 1e-6, "high edge at fs {fs}");
                assert!((magnitude(&sos, (0.1f64 * 3.0).sqrt(), fs) - 1.0).abs() < 1e-6);
                assert!(magnitude(&sos, 0.0, fs) < 1e-9);
                assert!(magnitude(&sos, 20.0, fs) < 0.01);
            }
        }
    }

    #[test]
    fn steady_state_start_removes_gravity_transient() {
        let sos = step_bandpass(100.0).unwrap();
        let mut warm = SosFilter::new(sos.clone());
        warm.reset_steady(9.81);
        let mut cold = SosFilter::new(sos);
        let mut max_warm: f64 = 0.0;
        let mut max_cold: f64 = 0.0;
        for _ in 0..500 {
            max_warm = max_warm.max(warm.process(9.81).abs());
            max_cold = max_cold.max(cold.process(9.81).abs());
        }
        assert!(max_warm < 1e-9, "warm start rang: {max_warm}");
        assert!(max_cold > 1.0, "cold start should ring on a 9.81 step, got {max_cold}");
    }

    #[test]
    fn lowpass_steady_state_passes_constant_exactly() {
        let sos = butter_lowpass(4, 5.0, 100.0).unwrap();
        let mut f = SosFilter::new(sos);
        f.reset_steady(-3.25);
        for _ in 0..100 {
            assert!((f.process(-3.25) + 3.25).abs() < 1e-12);
        }
        f.reset();
        assert!(f.process(-3.25).abs() < 0.01);
    }

    #[test]
    fn streaming_matches_batch_and_in_place() {
        let sos = butter_highpass(2, 0.5, 100.0).unwrap();
        let x: Vec<f64> = (0..300).map(|i| ((i * 37 % 101) as f64 - 50.0) / 10.0).collect();
        let batch = sosfilt(&sos, &x);
        let mut f = SosFilter::new(sos);
        let mut buf = x.clone();
        f.process_in_place(&mut buf);
        assert_eq!(batch, buf);
    }

    #[test]
    fn rejects_bad_designs_and_short_inputs() {
        assert!(matches!(butter_lowpass(0, 1.0, 100.0), Err(FilterError::BadOrder { .. })));
        assert!(matches!(butter_lowpass(2, 50.0, 100.0), Err(FilterError::BadBand { .. })));
        assert!(matches!(butter_bandpass(2, 3.0, 0.1, 100.0), Err(FilterError::BadBand { .. })));
        assert!(matches!(butter_bandpass(2, 0.1, 3.0, f64::NAN), Err(FilterError::BadSampleRate(_))));
        let sos = step_bandpass(100.0).unwrap();
        // 3 sections: padlen = 3·7 = 21, so 21 samples are too few and 22 are enough.
        assert!(matches!(sosfiltfilt(&sos, &[0.0; 21]), Err(FilterError::TooShort { len: 21, padlen: 21 })));
        assert_eq!(sosfiltfilt(&sos, &[0.0; 22]).unwrap().len(), 22);
    }
}
#[cfg(test)]
mod merge_tests {
    use super::*;
    /// Backward states (after each sample) of sosfiltfilt over x[..end].
    fn bwd_states(sos: &[Biquad], x: &[f64]) -> Vec<Vec<[f64; 2]>> {
        let n = x.len();
        let edge = padlen(sos);
        let mut ext: Vec<f64> = odd_head(x, edge).collect();
        ext.extend_from_slice(x);
        ext.extend(odd_tail(x, edge));
        let zi = sosfilt_zi(sos);
        let mut z = steady(&zi, ext[0]);
        run_in_place(sos, &mut z, ext.iter_mut());
        z = steady(&zi, ext[ext.len() - 1]);
        let mut out = vec![Vec::new(); n];
        for i in (0..ext.len()).rev() {
            let mut y = ext[i];
            for (s, zs) in sos.iter().zip(z.iter_mut()) {
                y = step(s, zs, y);
            }
            ext[i] = y;
            if i >= edge && i < edge + n {
                out[i - edge] = z.clone();
            }
        }
        out
    }
    /// Why a live track commits its heading long before the end: two runs ending apart reach
    /// the same backward state only after a stretch that is random (rounding keeps them a few
    /// ulps apart for a while), not after the filter's ~0.2 s memory.
    #[test]
    fn backward_states_of_runs_ending_apart_merge_only_after_a_random_stretch() {
        let sos = butter_lowpass(2, 1.0, 50.0).unwrap();
        let x: Vec<f64> = (0..40000)
            .map(|j| {
                let (i, k) = (j / 50, (j % 50) / 2 + (j % 2));
                (40.0 + 90.0 * ((i / 60) % 4) as f64 + ((i * 20 + k) % 11) as f64 * 0.7 - 3.0f64).to_radians().sin()
            })
            .collect();
        let (mut backs, mut never) = (Vec::new(), 0);
        for end in (3000..39000).step_by(2997) {
            let a = bwd_states(&sos, &x[..end]);
            for d in [1usize, 7, 15, 50, 150, 500] {
                let b = bwd_states(&sos, &x[..end + d]);
                match (0..end).rev().find(|&k| a[k] == b[k]) {
                    Some(k) => backs.push(end - k),
                    None => never += 1,
                }
            }
        }
        backs.sort();
        eprintln!("merged {} samples back at the median, {} at worst, of {} pairs; never {never}", backs[backs.len() / 2], backs[backs.len() - 1], backs.len());
        assert_eq!(never, 0);
        // 1000 samples (20 s) is not always enough; the live track's window is.
        assert!(backs.iter().any(|&b| b > 1000));
        assert!(backs.iter().all(|&b| b < (crate::live_track::SETTLE_S * 50.0) as usize));
    }
}
