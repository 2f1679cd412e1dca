//! Relative height from the barometer (thesis 3.7) and floor changes from height steps.
//!
//! The thesis multiplies the pressure change by a flat 8 m/hPa; Krok uses the hypsometric
//! equation, whose metres per hPa grow as pressure falls and temperature rises
//! (8.4 m/hPa at 1013 hPa and 15 °C, 8.9 m/hPa at 976 hPa and 20 °C).

use crate::dsp::{self, FilterError};
use crate::session::ScalarSample;
use serde::{Deserialize, Serialize};

/// Dry-air gas constant, J/(kg·K).
const R_DRY: f64 = 287.05;
/// Standard gravity, m/s².
const G0: f64 = 9.80665;

/// How to turn pressure into height and height into floors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeightParams {
    /// Samples averaged for the reference pressure p0 (thesis: 15).
    pub reference_samples: usize,
    /// Air temperature for the hypsometric equation, °C (indoors, where stairs are).
    pub temperature_c: f64,
    /// Storey height used to count floors from height steps, metres.
    pub floor_height_m: f64,
    /// A floor change is declared once the height has stayed this fraction of a storey away
    /// from the current floor's level (hysteresis against pressure noise).
    pub floor_hysteresis: f64,
    /// Floors are judged on the height averaged over this centred window, seconds: a phone
    /// barometer's 0.1–0.2 hPa noise is ±1–2 m per reading, more than half the hysteresis.
    pub floor_window_s: f64,
}

impl Default for HeightParams {
    fn default() -> Self {
        HeightParams { reference_samples: 15, temperature_c: 20.0, floor_height_m: 3.5, floor_hysteresis: 0.6, floor_window_s: 8.0 }
    }
}

/// Height above the reference from pressure (hypsometric equation), metres.
pub fn hypsometric_height(p0_hpa: f64, p_hpa: f64, temperature_c: f64) -> f64 {
    R_DRY * (temperature_c + 273.15) / G0 * (p0_hpa / p_hpa).ln()
}

/// Pressure at height `h` above a level of pressure `p0` (inverse of [`hypsometric_height`]).
pub fn pressure_at_height(p0_hpa: f64, h_m: f64, temperature_c: f64) -> f64 {
    p0_hpa * (-h_m * G0 / (R_DRY * (temperature_c + 273.15))).exp()
}

/// A height series: `up_m[i]` at `t[i]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeightSeries {
    pub t: Vec<f64>,
    pub up_m: Vec<f64>,
}

impl HeightSeries {
    /// Height at time `t`, linear between samples and held at the ends; `None` if empty.
    pub fn at(&self, t: f64) -> Option<f64> {
        let (first, last) = (self.t.first()?, self.t.last()?);
        if t <= *first {
            return self.up_m.first().copied();
        }
        if t >= *last {
            return self.up_m.last().copied();
        }
        let i = self.t.partition_point(|&x| x <= t);
        let (t0, t1) = (self.t[i - 1], self.t[i]);
        let (h0, h1) = (self.up_m[i - 1], self.up_m[i]);
        Some(if t1 > t0 { h0 + (h1 - h0) * (t - t0) / (t1 - t0) } else { h1 })
    }
}

/// Height relative to the mean of the first `reference_samples` pressures, from a
/// (smoothed) pressure series. Empty when there is no pressure.
pub fn relative_height(pressure: &[ScalarSample], p: &HeightParams) -> HeightSeries {
    let n0 = p.reference_samples.clamp(1, pressure.len().max(1));
    if pressure.is_empty() {
        return HeightSeries::default();
    }
    let p0 = pressure[..n0].iter().map(|s| s.value).sum::<f64>() / n0 as f64;
    HeightSeries { t: pressure.iter().map(|s| s.t).collect(), up_m: pressure.iter().map(|s| hypsometric_height(p0, s.value, p.temperature_c)).collect() }
}

/// Floor index relative to the start floor at each sample of `h`: a floor change is a
/// height step of whole storeys, held with hysteresis so noise does not flip floors.
pub fn floors(h: &HeightSeries, p: &HeightParams) -> Vec<i32> {
    let mut floor = 0i32;
    let storey = p.floor_height_m.max(0.5);
    centred_mean(&h.t, &h.up_m, p.floor_window_s / 2.0)
        .into_iter()
        .map(|up| {
            let offset = up / storey - floor as f64;
            if offset.abs() > p.floor_hysteresis {
                floor = (up / storey).round() as i32;
            }
            floor
        })
        .collect()
}

/// Mean of `v` over `[t − half, t + half]` at every sample (prefix sums; `t` sorted).
fn centred_mean(t: &[f64], v: &[f64], half: f64) -> Vec<f64> {
    if half <= 0.0 || t.len() != v.len() {
        return v.to_vec();
    }
    let mut prefix = Vec::with_capacity(v.len() + 1);
    prefix.push(0.0);
    for x in v {
        prefix.push(prefix[prefix.len() - 1] + x);
    }
    t.iter()
        .map(|&ti| {
            let lo = t.partition_point(|&x| x < ti - half);
            let hi = t.partition_point(|&x| x <= ti + half);
            (prefix[hi] - prefix[lo]) / (hi - lo).max(1) as f64
        })
        .collect()
}

/// Rate of the uniform grid pressure is smoothed on, Hz (phones log 1–10 Hz; the value of a
/// Galaxy S4 changes at 1 Hz).
const PRESSURE_GRID_HZ: f64 = 5.0;
/// The thesis's 50th-order least-squares FIR low-pass (51 taps = 10 s at 5 Hz), with edges
/// that keep a stair climb (~0.1 Hz) and remove the 1 Hz quantisation steps.
const PRESSURE_PASS_HZ: f64 = 0.2;
const PRESSURE_STOP_HZ: f64 = 0.5;

/// Pressure resampled onto a uniform 5 Hz grid and smoothed by the thesis's 50th-order
/// least-squares FIR (zero-phase). Fewer than two samples are returned as they are.
pub fn smooth_pressure(p: &[ScalarSample]) -> Result<Vec<ScalarSample>, FilterError> {
    let (Some(first), Some(last)) = (p.first(), p.last()) else { return Ok(Vec::new()) };
    if p.len() < 2 || last.t <= first.t {
        return Ok(p.to_vec());
    }
    let n = ((last.t - first.t) * PRESSURE_GRID_HZ).floor() as usize + 1;
    let mut j = 0usize;
    let (t, x): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|k| {
            let t = first.t + k as f64 / PRESSURE_GRID_HZ;
            while j + 1 < p.len() && p[j + 1].t <= t {
                j += 1;
            }
            let v = match p.get(j + 1) {
                Some(b) if b.t > p[j].t => p[j].value + (b.value - p[j].value) * ((t - p[j].t) / (b.t - p[j].t)).clamp(0.0, 1.0),
                _ => p[j].value,
            };
            (t, v)
        })
        .unzip();
    let mut taps = dsp::firls_lowpass(51, PRESSURE_PASS_HZ, PRESSURE_STOP_HZ, PRESSURE_GRID_HZ)?;
    // Least squares leaves the DC gain ~1e-3 off 1: on ~1000 hPa that is an offset of a hPa.
    let dc: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= dc);
    let y = dsp::fir_centred(&taps, &x)?;
    Ok(t.into_iter().zip(y).map(|(t, value)| ScalarSample { t, sensor_t: t, value }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hypsometric_matches_standard_atmosphere_near_sea_level() {
        // ISA: 1013.25 hPa at 0 m, 1001.29 hPa at 100 m (15 °C): ~100 m (isothermal approx.).
        let h = hypsometric_height(1013.25, 1001.29, 15.0);
        assert!((h - 100.0).abs() < 1.0, "{h}");
        // Metres per hPa at 976 hPa, 20 °C: R·T/(g·p) = 287.05·293.15/9.80665/976 = 8.79.
        let dh = hypsometric_height(976.0, 975.0, 20.0);
        assert!((dh - 8.79).abs() < 0.02, "{dh}");
        let p = pressure_at_height(980.0, 10.8, 20.0);
        assert!((hypsometric_height(980.0, p, 20.0) - 10.8).abs() < 1e-9);
    }

    #[test]
    fn height_is_relative_to_the_first_samples_and_floors_step_with_hysteresis() {
        let params = HeightParams::default();
        let mut ps = Vec::new();
        // 20 s at ground, climb 7.2 m over 20 s, hold; 1 Hz.
        for i in 0..60 {
            let t = i as f64;
            let h = if t < 20.0 {
                0.0
            } else if t < 40.0 {
                (t - 20.0) / 20.0 * 7.2
            } else {
                7.2
            };
            let noise = if i % 2 == 0 { 0.02 } else { -0.02 };
            ps.push(ScalarSample { t, sensor_t: t, value: pressure_at_height(980.0, h, 20.0) + noise });
        }
        let hs = relative_height(&ps, &params);
        assert!(hs.up_m[..15].iter().all(|h| h.abs() < 0.5));
        assert!((hs.at(59.0).unwrap() - 7.2).abs() < 0.3);
        let fl = floors(&hs, &params);
        assert_eq!(fl[10], 0);
        assert_eq!(fl[59], 2);
        // No flapping: floors only ever rise on a monotonic climb.
        assert!(fl.windows(2).all(|w| w[1] >= w[0]));
        assert!(relative_height(&[], &params).at(1.0).is_none());
    }

    #[test]
    fn smoothing_removes_quantisation_noise_and_keeps_the_climb() {
        // 5.5 Hz samples of a 1 Hz-updated barometer with ±0.15 hPa alternating noise, a
        // 10.8 m climb between 60 s and 100 s.
        let mut ps = Vec::new();
        for i in 0..(200.0 * 5.5) as usize {
            let t = i as f64 / 5.5;
            let tq = t.floor();
            let h = ((tq - 60.0) / 40.0).clamp(0.0, 1.0) * 10.8;
            let noise = if (tq as i64) % 2 == 0 { 0.15 } else { -0.15 };
            ps.push(ScalarSample { t, sensor_t: t, value: pressure_at_height(980.0, h, 20.0) + noise });
        }
        let sm = smooth_pressure(&ps).unwrap();
        let hs = relative_height(&sm, &HeightParams::default());
        let at = |t| hs.at(t).unwrap();
        // Flat parts: raw noise is ±1.3 m; smoothed well under half a metre.
        for t in [20.0, 40.0, 140.0, 180.0] {
            let truth = if t < 100.0 { 0.0 } else { 10.8 };
            assert!((at(t) - truth).abs() < 0.4, "t={t}: {}", at(t));
        }
        assert!((at(80.0) - 5.4).abs() < 0.6, "{}", at(80.0));
    }
}
