//! Orientation: attitude helpers, the thesis's filters (System A complementary heading,
//! System B Madgwick MARG) and a Fusion-style AHRS with gyro-bias estimation.
//!
//! All filters use Android device axes and the ENU earth frame, and report the attitude as a
//! quaternion rotating device vectors into ENU (see [`quat`]). Updates are plain `f64` math
//! on stack values: no allocation per sample.

pub mod ahrs;
pub mod complementary;
pub mod gyro_bias;
pub mod madgwick;
pub mod quat;
pub mod rest;

pub use ahrs::{Ahrs, AhrsFlags, AhrsSettings, AhrsStates};
pub use complementary::{ComplementaryHeading, complementary_headings};
pub use gyro_bias::{GyroBias, GyroBiasSettings};
pub use madgwick::{Madgwick, MadgwickSettings};
pub use quat::Attitude;
pub use rest::{RestEstimate, RestSettings, rest_bias};
