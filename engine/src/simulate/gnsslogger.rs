//! A simulated walk written as a Google GnssLogger log whose motion streams are only the
//! uncalibrated ones (`UncalAccel`, `UncalGyro`, `UncalMag`), with `Fix` records from the
//! simulated receiver: what some phones log, and a fixture with known truth for it.
//!
//! The header lines are GnssLogger v3.0.6's (as in real logs); [`GnssLoggerLayout::V3_1`]
//! adds the trailing `CalibrationAccuracy` column GnssLogger v3.1 writes after the bias
//! columns. Each uncalibrated value is the simulated reading plus a known bias, and the bias
//! columns hold that bias, so calibrated = raw − bias gives the simulated reading back: the
//! accelerometer and magnetometer get fixed offsets ([`ACCEL_BIAS`], [`MAG_BIAS`], a hard
//! iron like the MSFT phone's), the gyroscope's drift columns hold the simulator's true
//! (drifting) bias, which its raw readings already contain.

use super::{SimError, Simulation};

/// Which columns the uncalibrated records carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GnssLoggerLayout {
    /// `…,BiasX,BiasY,BiasZ` (GnssLogger up to v3.0).
    V3_0,
    /// `…,BiasX,BiasY,BiasZ,CalibrationAccuracy` (GnssLogger v3.1).
    V3_1,
}

/// Bias added to the raw accelerometer, m/s².
pub const ACCEL_BIAS: [f64; 3] = [0.12, -0.08, 0.25];
/// Hard-iron offset added to the raw magnetometer, µT.
pub const MAG_BIAS: [f64; 3] = [25.0, -40.0, -280.0];
/// `elapsedRealtimeNanos` counts from a boot this long before the walk.
const BOOT_BEFORE_NS: i64 = 3_600_000_000_000;

fn rows<'a>(sim: &'a Simulation, sensor: &str) -> Result<impl Iterator<Item = Vec<&'a str>> + 'a, SimError> {
    let text = sim.file(sensor).ok_or_else(|| SimError::Route(format!("the simulation wrote no {sensor} file")))?;
    Ok(text.lines().skip(1).filter(|l| !l.is_empty()).map(|l| l.split(',').collect()))
}

fn num(s: &str) -> f64 {
    s.parse().unwrap_or(f64::NAN)
}

fn ns(s: &str) -> i64 {
    s.parse().unwrap_or(0)
}

/// The GnssLogger text of a simulated walk (records in time order).
pub fn to_gnsslogger_uncal(sim: &Simulation, layout: GnssLoggerLayout) -> Result<String, SimError> {
    let acc_col = if layout == GnssLoggerLayout::V3_1 { ",CalibrationAccuracy" } else { "" };
    let acc_val = if layout == GnssLoggerLayout::V3_1 { ",3" } else { "" };
    let version = if layout == GnssLoggerLayout::V3_1 { "v3.1" } else { "v3.0.6.4" };
    let mut out = format!(
        "# \n# Header Description:\n# \n# Version: {version} Platform: 14 Manufacturer: Krok Model: Simulator\n# \n\
# UncalAccel,utcTimeMillis,elapsedRealtimeNanos,UncalAccelXMps2,UncalAccelYMps2,UncalAccelZMps2,BiasXMps2,BiasYMps2,BiasZMps2{acc_col}\n# \n\
# UncalGyro,utcTimeMillis,elapsedRealtimeNanos,UncalGyroXRadPerSec,UncalGyroYRadPerSec,UncalGyroZRadPerSec,DriftXRadPerSec,DriftYRadPerSec,DriftZRadPerSec{acc_col}\n# \n\
# UncalMag,utcTimeMillis,elapsedRealtimeNanos,UncalMagXMicroT,UncalMagYMicroT,UncalMagZMicroT,BiasXMicroT,BiasYMicroT,BiasZMicroT{acc_col}\n# \n\
# Fix,Provider,LatitudeDegrees,LongitudeDegrees,AltitudeMeters,SpeedMps,AccuracyMeters,BearingDegrees,UnixTimeMillis,SpeedAccuracyMps,BearingAccuracyDegrees,elapsedRealtimeNanos,VerticalAccuracyMeters,MockLocation,NumberOfUsedSignals,VerticalSpeedAccuracyMps,SolutionType\n# \n"
    );
    let boot = sim.truth.start_unix_ns - BOOT_BEFORE_NS;
    let mut recs: Vec<(i64, String)> = Vec::new();
    let mut imu = |ty: &str, t: i64, raw: [f64; 3], bias: [f64; 3]| {
        let line = format!(
            "{ty},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}{acc_val}",
            (t as f64 / 1e6).round() as i64,
            t - boot,
            raw[0],
            raw[1],
            raw[2],
            bias[0],
            bias[1],
            bias[2]
        );
        recs.push((t, line));
    };
    for r in rows(sim, "accelerometer")? {
        let v = [num(r[1]), num(r[2]), num(r[3])];
        imu("UncalAccel", ns(r[0]), [v[0] + ACCEL_BIAS[0], v[1] + ACCEL_BIAS[1], v[2] + ACCEL_BIAS[2]], ACCEL_BIAS);
    }
    for r in rows(sim, "magnetometer")? {
        let v = [num(r[1]), num(r[2]), num(r[3])];
        imu("UncalMag", ns(r[0]), [v[0] + MAG_BIAS[0], v[1] + MAG_BIAS[1], v[2] + MAG_BIAS[2]], MAG_BIAS);
    }
    // The gyro's true bias, 10 Hz in the pose truth, held between its samples.
    let pose: Vec<(i64, [f64; 3])> = rows(sim, "truthpose")?.map(|r| (ns(r[0]), [num(r[10]), num(r[11]), num(r[12])])).collect();
    let mut j = 0;
    for r in rows(sim, "gyroscope")? {
        let t = ns(r[0]);
        while j + 1 < pose.len() && pose[j + 1].0 <= t {
            j += 1;
        }
        let bias = pose.get(j).map_or([0.0; 3], |p| p.1);
        imu("UncalGyro", t, [num(r[1]), num(r[2]), num(r[3])], bias);
    }
    if let Some(text) = sim.file("gnss") {
        // timestamp_ns,latitude,longitude,provider,altitude_m,accuracy_m,speed_mps,bearing_deg,
        // satellites_in_view,satellites_used,fix_time_ns
        for r in text.lines().skip(1).filter(|l| !l.is_empty()).map(|l| l.split(',').collect::<Vec<_>>()) {
            let t = ns(r[0]);
            let fix_ms = (ns(r[10]) as f64 / 1e6).round() as i64;
            let line = format!("Fix,{},{},{},{},{},{},{},{fix_ms},,,{},,0,{},,", r[3], r[1], r[2], r[4], r[6], r[5], r[7], t - boot, r[9]);
            recs.push((t, line));
        }
    }
    recs.sort_by_key(|r| r.0);
    for (_, l) in recs {
        out.push_str(&l);
        out.push('\n');
    }
    Ok(out)
}
