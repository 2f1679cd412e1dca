//! The simulated phone's sensors: rates, noise and biases (defaults: the thesis's Samsung
//! Galaxy S4, measured at rest in 3.3).

/// Sensor characteristics of the simulated phone.
#[derive(Debug, Clone, PartialEq)]
pub struct PhoneModel {
    /// Accelerometer sampling period: mean, standard deviation, minimum, maximum (seconds).
    pub accel_period_s: [f64; 4],
    /// Accelerometer white noise per axis, m/s².
    pub accel_noise: f64,
    /// What the accelerometer reads for 1 g at rest (a scale error), m/s².
    pub gravity_reading: f64,
    /// Gyroscope internal (unique-value) sampling period, as for the accelerometer.
    pub gyro_period_s: [f64; 4],
    /// Fraction of gyro values logged twice (the S4 logs 200 Hz rows of 100 Hz values).
    pub gyro_duplicate_fraction: f64,
    /// Constant gyro bias, device axes, rad/s.
    pub gyro_bias: [f64; 3],
    /// Scale factor of each gyro axis (1 = exact; 1.01 reads 1 % too much rotation).
    pub gyro_scale: [f64; 3],
    pub gyro_noise: f64,
    /// Slow drift of the Z bias after warm-up, expressed as the azimuth drift it causes
    /// (degrees per minute, compass convention: negative = azimuth decreasing).
    pub gyro_azimuth_drift_deg_per_min: f64,
    /// Time constant of that temperature-like warm-up ramp, seconds.
    pub gyro_drift_tau_s: f64,
    /// Bias random walk on every axis, rad/s per √s.
    pub gyro_bias_walk: f64,
    pub mag_period_s: [f64; 4],
    /// Magnetometer white noise on device X/Y and on Z, µT.
    pub mag_noise_xy: f64,
    pub mag_noise_z: f64,
    pub orientation_period_s: [f64; 4],
    /// Weight of each new sample in the compass's input low-pass (1 = none).
    pub compass_smoothing: f64,
    /// Barometer: logging period mean/sd (s), internal update period (s), noise (hPa).
    pub baro_period_s: [f64; 2],
    pub baro_update_s: f64,
    pub baro_noise_hpa: f64,
    /// Step detector: start delay after a walk begins (uniform range, s), steps missed at
    /// the start of each walk (inclusive range), event latency mean and sd (s).
    pub step_start_delay_s: [f64; 2],
    pub step_missed: [u32; 2],
    pub step_latency_s: [f64; 2],
}

impl Default for PhoneModel {
    fn default() -> Self {
        PhoneModel {
            accel_period_s: [0.01001, 0.00167, 0.004, 0.018],
            accel_noise: 0.011,
            gravity_reading: 9.855,
            gyro_period_s: [0.01001, 0.00100, 0.006, 0.016],
            gyro_duplicate_fraction: 0.99,
            gyro_bias: [0.0061, -0.0086, 0.0087],
            gyro_scale: [1.0; 3],
            gyro_noise: 0.005,
            gyro_azimuth_drift_deg_per_min: -2.5,
            gyro_drift_tau_s: 120.0,
            gyro_bias_walk: 1.2e-5,
            mag_period_s: [0.01001, 0.00167, 0.004, 0.018],
            mag_noise_xy: 0.18,
            mag_noise_z: 0.45,
            orientation_period_s: [0.01001, 0.00167, 0.004, 0.018],
            compass_smoothing: 0.7,
            baro_period_s: [0.18, 0.012],
            baro_update_s: 1.0,
            baro_noise_hpa: 0.17,
            step_start_delay_s: [2.0, 4.0],
            step_missed: [3, 8],
            step_latency_s: [0.15, 0.04],
        }
    }
}
