//! Signal-processing building blocks: Butterworth IIR filters as second-order sections and the
//! thesis's least-squares FIR smoother. Pure functions over slices; no I/O.

pub mod butterworth;
pub mod fir;

pub use butterworth::{
    Biquad, FiltFiltMark, Resumed, SosFilter, butter_bandpass, butter_highpass, butter_lowpass, sosfilt, sosfilt_zi, sosfiltfilt, sosfiltfilt_resume,
    step_bandpass,
};
pub use fir::{fir_causal, fir_centred, firls_lowpass, thesis_smoother};

/// Why a filter could not be designed or applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// The requested order is zero or unreasonably large.
    #[error("filter order {order} is outside 1..={max}")]
    BadOrder {
        /// Requested order.
        order: usize,
        /// Largest accepted order.
        max: usize,
    },
    /// The sample rate is not a positive finite number.
    #[error("sample rate {0} Hz is not positive and finite")]
    BadSampleRate(f64),
    /// Band edges must satisfy 0 < low < high < fs/2.
    #[error("band edges {low} Hz / {high} Hz are invalid for fs = {fs} Hz (need 0 < low < high < fs/2)")]
    BadBand {
        /// Lower edge (Hz), or the single cut-off.
        low: f64,
        /// Upper edge (Hz), or the single cut-off.
        high: f64,
        /// Sample rate (Hz).
        fs: f64,
    },
    /// The FIR length must be odd (type I, linear phase) and at least 3.
    #[error("FIR length {0} must be odd and at least 3")]
    BadTaps(usize),
    /// Zero-phase filtering pads each end; the input must be longer than the pad.
    #[error("input of {len} samples is too short for zero-phase filtering (needs more than {padlen})")]
    TooShort {
        /// Input length.
        len: usize,
        /// Pad length used at each end.
        padlen: usize,
    },
    /// The design produced non-finite coefficients (numerically hopeless request).
    #[error("filter design produced non-finite coefficients")]
    NonFinite,
}
