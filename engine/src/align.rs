//! Put the motion streams on one clock and one uniform time grid.
//!
//! Sensor timestamps of different sensors differ by a few ms, some phones log each gyro
//! sample twice (the thesis's Galaxy S4: 200 Hz, 99 % duplicates), and formats with two clocks
//! (IPIN: AppTimestamp when the app read the value, SensorTimestamp when the sensor took it)
//! must be mapped onto the session clock. The filters downstream want a uniform rate.

use crate::session::{Session, UncalSample, Vec3Sample};
use nalgebra::Vector3;

/// Accelerometer, gyroscope and magnetometer resampled onto `t` (uniform, `1/fs` apart).
#[derive(Debug, Clone, Default)]
pub struct ImuSeries {
    pub fs: f64,
    pub t: Vec<f64>,
    pub acc: Vec<Vector3<f64>>,
    /// Empty when the log has no gyroscope.
    pub gyro: Vec<Vector3<f64>>,
    /// Empty when the log has no magnetometer.
    pub mag: Vec<Vector3<f64>>,
}

/// What alignment changed, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AlignStats {
    /// Gyroscope samples dropped as repeats of the one before.
    pub repeated_gyro: usize,
    /// Offsets (session − sensor clock) applied, seconds.
    pub accel_offset_s: f64,
    pub gyro_offset_s: f64,
    pub mag_offset_s: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    #[error("the log has {0} accelerometer samples; at least 2 s of accelerometer data are needed")]
    TooShort(usize),
    /// A grid this long would not fit in memory (live batches can be any time apart).
    #[error("the data spans {0:.0} s; a track covers at most {MAX_SPAN_S} s (a day)")]
    TooLong(f64),
    /// A few scattered samples (GnssLogger logs that keep one IMU record a minute) hold no
    /// steps, and the step band-pass cannot be built below this rate.
    #[error("the accelerometer has one sample every {0:.2} s (median); steps need at least {MIN_RATE_HZ} Hz")]
    TooSparse(f64),
    /// A few samples far apart (a corrupt sensor time hours off the rest): the grid would
    /// be almost all interpolation across the gaps, meaningless and slow to walk.
    #[error("the accelerometer has {samples} samples over {span_s:.0} s: the log is mostly gaps (at most {MAX_GRID_PER_SAMPLE} grid points per sample)")]
    Gappy { samples: usize, span_s: f64 },
}

/// Most grid points per accelerometer sample (real logs: under 2; the grid never samples
/// faster than the sensor by much).
pub const MAX_GRID_PER_SAMPLE: f64 = 20.0;

/// Slowest accelerometer rate a walk is read from, Hz (the step band-pass reaches 3 Hz).
pub const MIN_RATE_HZ: f64 = 8.0;

/// Longest time a grid covers: a day of walking at 200 Hz is ~17 M samples.
pub const MAX_SPAN_S: f64 = 86_400.0;

/// Rates the grid snaps to, Hz (a 49.7 Hz median becomes 50).
const NOMINAL_RATES: [f64; 8] = [25.0, 50.0, 100.0, 200.0, 400.0, 16.0, 30.0, 60.0];
/// The grid rate never exceeds this: step detection and attitude need no more.
const MAX_RATE_HZ: f64 = 200.0;

/// Median of `t − sensor_t` over a stream: the best single offset from the sensor clock to
/// the session clock (the app's read delay varies; its median is robust).
fn clock_offset(ts: impl Iterator<Item = (f64, f64)>) -> f64 {
    let mut d: Vec<f64> = ts.map(|(t, s)| t - s).filter(|x| x.is_finite()).collect();
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    d[mid]
}

/// (time on the session clock, value), sorted by time.
fn remap(samples: &[Vec3Sample]) -> (Vec<(f64, Vector3<f64>)>, f64) {
    let off = clock_offset(samples.iter().map(|s| (s.t, s.sensor_t)));
    let mut v: Vec<_> = samples.iter().map(|s| (s.sensor_t + off, s.v)).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    (v, off)
}

fn calibrated(samples: &[UncalSample]) -> Vec<Vec3Sample> {
    samples.iter().map(|s| Vec3Sample { t: s.t, sensor_t: s.sensor_t, v: s.raw - s.bias }).collect()
}

/// Drop samples whose value repeats the previous one exactly (duplicated logging), and
/// samples at the same time as the previous one.
fn drop_repeats(v: &mut Vec<(f64, Vector3<f64>)>) -> usize {
    let before = v.len();
    v.dedup_by(|b, a| b.1 == a.1 || b.0 <= a.0);
    before - v.len()
}

/// Linear interpolation of a sorted series at sorted query times.
fn resample(src: &[(f64, Vector3<f64>)], grid: &[f64]) -> Vec<Vector3<f64>> {
    if src.is_empty() {
        return Vec::new();
    }
    let mut j = 0usize;
    grid.iter()
        .map(|&t| {
            while j + 1 < src.len() && src[j + 1].0 <= t {
                j += 1;
            }
            let (t0, v0) = src[j];
            match src.get(j + 1) {
                Some(&(t1, v1)) if t > t0 && t1 > t0 => v0 + (v1 - v0) * ((t - t0) / (t1 - t0)),
                _ => v0,
            }
        })
        .collect()
}

fn median_period(src: &[(f64, Vector3<f64>)]) -> Option<f64> {
    let mut d: Vec<f64> = src.windows(2).map(|w| w[1].0 - w[0].0).filter(|d| *d > 0.0).collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(d[mid])
}

/// Choose the grid rate from the accelerometer's median period, snapped to a nominal rate.
fn grid_rate(period: f64) -> f64 {
    let raw = 1.0 / period;
    let snapped = NOMINAL_RATES.iter().copied().find(|r| (raw - r).abs() / r < 0.08).unwrap_or(raw.round().max(10.0));
    snapped.min(MAX_RATE_HZ)
}

/// Align and resample the motion streams of `session`.
pub fn align(session: &Session) -> Result<(ImuSeries, AlignStats), AlignError> {
    let mut stats = AlignStats::default();
    let accel_src = if session.accel.is_empty() { calibrated(&session.accel_uncal) } else { session.accel.clone() };
    let gyro_src = if session.gyro.is_empty() { calibrated(&session.gyro_uncal) } else { session.gyro.clone() };
    let mag_src = if session.mag.is_empty() { calibrated(&session.mag_uncal) } else { session.mag.clone() };

    let (mut acc, off_a) = remap(&accel_src);
    let (mut gyro, off_g) = remap(&gyro_src);
    let (mut mag, off_m) = remap(&mag_src);
    stats.accel_offset_s = off_a;
    stats.gyro_offset_s = off_g;
    stats.mag_offset_s = off_m;
    acc.dedup_by(|b, a| b.0 <= a.0);
    stats.repeated_gyro = drop_repeats(&mut gyro);
    mag.dedup_by(|b, a| b.0 <= a.0);

    let (Some(&(t0, _)), Some(&(t1, _))) = (acc.first(), acc.last()) else {
        return Err(AlignError::TooShort(acc.len()));
    };
    let period = median_period(&acc).ok_or(AlignError::TooShort(acc.len()))?;
    if t1 - t0 < 2.0 {
        return Err(AlignError::TooShort(acc.len()));
    }
    if period > 1.0 / MIN_RATE_HZ {
        return Err(AlignError::TooSparse(period));
    }
    if t1 - t0 > MAX_SPAN_S {
        return Err(AlignError::TooLong(t1 - t0));
    }
    let fs = grid_rate(period);
    let n = ((t1 - t0) * fs).floor() as usize + 1;
    if n as f64 > MAX_GRID_PER_SAMPLE * acc.len() as f64 {
        return Err(AlignError::Gappy { samples: acc.len(), span_s: t1 - t0 });
    }
    let t: Vec<f64> = (0..n).map(|k| t0 + k as f64 / fs).collect();
    let series = ImuSeries {
        fs,
        acc: resample(&acc, &t),
        gyro: if gyro.len() >= 2 { resample(&gyro, &t) } else { Vec::new() },
        mag: if mag.len() >= 2 { resample(&mag, &t) } else { Vec::new() },
        t,
    };
    Ok((series, stats))
}

/// Grid rate for sessions without an accelerometer (live step events + azimuth), Hz.
pub const EVENT_GRID_HZ: f64 = 50.0;

/// Whether a session can only be walked on step events and the phone's azimuth: no
/// accelerometer, but step events and orientation (what live batches carry).
pub fn events_only(session: &Session) -> bool {
    session.accel.len() < 2 && session.accel_uncal.len() < 2 && !session.step_events.is_empty() && !session.orientation.is_empty()
}

/// A uniform grid over the step events and orientation readings of an accelerometer-free
/// session, with the accelerometer standing in as gravity along device +Z: the pipeline's
/// System A path needs only the grid (for compass smoothing) and a constant "up".
pub fn event_grid(session: &Session) -> Result<ImuSeries, AlignError> {
    let times = session.step_events.iter().copied().chain(session.orientation.iter().map(|o| o.t));
    let (t0, t1) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| (lo.min(t), hi.max(t)));
    if t1 - t0 > MAX_SPAN_S {
        return Err(AlignError::TooLong(t1 - t0));
    }
    let fs = EVENT_GRID_HZ;
    let n = if t1 >= t0 { ((t1 - t0) * fs).floor() as usize + 1 } else { 0 };
    let t: Vec<f64> = (0..n).map(|k| t0 + k as f64 / fs).collect();
    Ok(ImuSeries { fs, acc: vec![Vector3::new(0.0, 0.0, 9.80665); n], gyro: Vec::new(), mag: Vec::new(), t })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: f64, sensor_t: f64, x: f64) -> Vec3Sample {
        Vec3Sample { t, sensor_t, v: Vector3::new(x, 0.0, 0.0) }
    }

    #[test]
    fn sensor_clock_is_mapped_to_the_session_clock_by_the_median_offset() {
        // Sensor clock 1000 s behind; the app reads 5–9 ms late with one 300 ms hiccup.
        let delays = [0.005, 0.006, 0.3, 0.007, 0.009, 0.006, 0.005];
        let acc: Vec<_> = (0..300)
            .map(|i| {
                let st = 1000.0 + i as f64 * 0.02;
                s(st - 1000.0 + delays[i % delays.len()], st, i as f64)
            })
            .collect();
        let ses = Session { accel: acc, ..Default::default() };
        let (imu, stats) = align(&ses).unwrap();
        assert_eq!(imu.fs, 50.0);
        assert!((stats.accel_offset_s - (-1000.0 + 0.006)).abs() < 1e-9);
        // Value i was taken at sensor time 1000 + 0.02 i, i.e. session time 0.02 i + 0.006.
        let k = 100;
        let expect = (imu.t[k] - 0.006) / 0.02;
        assert!((imu.acc[k].x - expect).abs() < 1e-6, "{} vs {expect}", imu.acc[k].x);
    }

    #[test]
    fn a_few_samples_hours_apart_are_refused_not_gridded() {
        // Fuzz finding: 22 GnssLogger samples, one with a sensor time 5 h off, made a
        // 3.6 M-point grid and a track taking seconds; now a clear error.
        let mut acc: Vec<_> = (0..22).map(|i| s(i as f64 * 0.005, i as f64 * 0.005, 9.8)).collect();
        acc[0].sensor_t -= 18_000.0;
        let e = align(&Session { accel: acc, ..Default::default() }).unwrap_err();
        assert!(matches!(e, AlignError::Gappy { samples: 22, .. }), "{e}");
        assert!(e.to_string().contains("mostly gaps"), "{e}");
    }

    #[test]
    fn duplicated_gyro_samples_are_dropped_and_the_grid_is_uniform() {
        // 200 Hz logging of a 100 Hz gyro: every value twice.
        let gyro: Vec<_> = (0..800).map(|i| s(i as f64 * 0.005, i as f64 * 0.005, (i / 2) as f64)).collect();
        let acc: Vec<_> = (0..400).map(|i| s(i as f64 * 0.01, i as f64 * 0.01, 1.0)).collect();
        let ses = Session { accel: acc, gyro, ..Default::default() };
        let (imu, stats) = align(&ses).unwrap();
        assert_eq!(stats.repeated_gyro, 400);
        assert_eq!(imu.fs, 100.0);
        assert!(imu.t.windows(2).all(|w| ((w[1] - w[0]) - 0.01).abs() < 1e-9));
        assert_eq!(imu.gyro.len(), imu.t.len());
        assert!(imu.mag.is_empty());
    }

    #[test]
    fn event_grid_spans_steps_and_azimuth() {
        use crate::session::OrientationSample;
        let o = |t| OrientationSample { t, sensor_t: t, azimuth_deg: 0.0, pitch_deg: None, roll_deg: None, quat: None };
        let ses = Session { step_events: vec![1.0, 3.0], orientation: vec![o(0.5), o(2.5)], ..Default::default() };
        assert!(events_only(&ses));
        let g = event_grid(&ses).unwrap();
        assert_eq!(g.t.len(), 126);
        assert_eq!(g.t[0], 0.5);
        assert!(g.gyro.is_empty() && g.acc.len() == g.t.len());
    }

    #[test]
    fn event_grid_refuses_a_span_that_would_not_fit_in_memory() {
        use crate::session::OrientationSample;
        // Live batches are validated one by one, so two can be centuries apart.
        let o = |t| OrientationSample { t, sensor_t: t, azimuth_deg: 0.0, pitch_deg: None, roll_deg: None, quat: None };
        let ses = Session { step_events: vec![1.0, 1.36e10], orientation: vec![o(0.5)], ..Default::default() };
        assert!(matches!(event_grid(&ses), Err(AlignError::TooLong(_))));
    }

    #[test]
    fn scattered_samples_are_too_sparse_for_steps() {
        // One sample a minute for ten minutes (what some GnssLogger logs keep).
        let acc: Vec<_> = (0..10).map(|i| s(i as f64 * 56.5, i as f64 * 56.5, 1.0)).collect();
        assert!(matches!(align(&Session { accel: acc, ..Default::default() }), Err(AlignError::TooSparse(p)) if (p - 56.5).abs() < 1e-9));
        // 10 Hz (Sensor Logger's slow setting) is enough.
        let acc: Vec<_> = (0..100).map(|i| s(i as f64 * 0.1, i as f64 * 0.1, 1.0)).collect();
        assert!(align(&Session { accel: acc, ..Default::default() }).is_ok());
    }

    #[test]
    fn too_short_is_an_error() {
        let acc: Vec<_> = (0..10).map(|i| s(i as f64 * 0.01, i as f64 * 0.01, 1.0)).collect();
        assert!(matches!(align(&Session { accel: acc, ..Default::default() }), Err(AlignError::TooShort(10))));
    }
}
