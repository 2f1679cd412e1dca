//! The world around the walker: site, gravity, the Earth's magnetic field with local
//! disturbances, and the atmosphere.

use super::SimError;
use world_magnetic_model::GeomagneticField;
use world_magnetic_model::time::Date;
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::microtesla;

/// Where the session happens; the local ENU frame's origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Height of the start point above the WGS84 ellipsoid, metres.
    pub alt_m: f64,
    /// Local gravity, m/s².
    pub gravity_mps2: f64,
}

impl Site {
    /// FEL CTU, Technická 2, Praha-Dejvice (the thesis's building).
    pub fn fel_prague() -> Self {
        Site { lat_deg: 50.1029, lon_deg: 14.3925, alt_m: 265.0, gravity_mps2: 9.8105 }
    }

    /// WGS84 degrees of a local (east, north) point. The tangent-plane approximation is
    /// exact to millimetres over the few kilometres a walk covers.
    pub fn to_geodetic(&self, east_m: f64, north_m: f64) -> (f64, f64) {
        const A: f64 = 6_378_137.0;
        const E2: f64 = 6.694_379_990_14e-3;
        let phi = self.lat_deg.to_radians();
        let w = (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let n_radius = A / w;
        let m_radius = A * (1.0 - E2) / (w * w * w);
        let lat = self.lat_deg + (north_m / m_radius).to_degrees();
        let lon = self.lon_deg + (east_m / (n_radius * phi.cos())).to_degrees();
        (lat, lon)
    }
}

/// The undisturbed geomagnetic field at the site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthField {
    pub total_ut: f64,
    /// Dip below the horizontal, degrees (positive in the northern hemisphere).
    pub inclination_deg: f64,
    /// Magnetic north east of true north, degrees.
    pub declination_deg: f64,
}

impl EarthField {
    /// The thesis's values for Prague (3.3.3): 46 µT, inclination 63°, declination +3°.
    pub fn thesis_prague() -> Self {
        EarthField { total_ut: 46.0, inclination_deg: 63.0, declination_deg: 3.0 }
    }

    /// The World Magnetic Model's field at `site` on `date` (2020–2029).
    pub fn from_wmm(site: &Site, date: Date) -> Result<Self, SimError> {
        let f = GeomagneticField::new(
            Length::new::<meter>(site.alt_m as f32),
            Angle::new::<degree>(site.lat_deg as f32),
            Angle::new::<degree>(site.lon_deg as f32),
            date,
        )
        .map_err(|e| SimError::Field(format!("{e:?}")))?;
        Ok(EarthField {
            total_ut: f64::from(f.f().get::<microtesla>()),
            inclination_deg: f64::from(f.inclination().get::<degree>()),
            declination_deg: f64::from(f.declination().get::<degree>()),
        })
    }

    /// The field in ENU (east, north = true north, up), µT.
    pub fn enu(&self) -> [f64; 3] {
        let i = self.inclination_deg.to_radians();
        let d = self.declination_deg.to_radians();
        let h = self.total_ut * i.cos();
        [h * d.sin(), h * d.cos(), -self.total_ut * i.sin()]
    }
}

/// A local magnetic disturbance (building steel, a parked car): a field added with a
/// Gaussian fall-off around a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagPatch {
    /// Centre, local ENU metres (up relative to the start floor).
    pub center: [f64; 3],
    /// Gaussian radius (1 σ), metres.
    pub radius_m: f64,
    /// Added field at the centre, ENU µT.
    pub delta_ut: [f64; 3],
}

/// The disturbed field at an ENU point.
pub(crate) fn field_at(earth: &[f64; 3], patches: &[MagPatch], p: [f64; 3]) -> [f64; 3] {
    let mut b = *earth;
    for m in patches {
        let d2 = (p[0] - m.center[0]).powi(2) + (p[1] - m.center[1]).powi(2) + (p[2] - m.center[2]).powi(2);
        let r2 = m.radius_m * m.radius_m;
        if d2 < 25.0 * r2 {
            let g = (-0.5 * d2 / r2).exp();
            for (bk, dk) in b.iter_mut().zip(&m.delta_ut) {
                *bk += g * dk;
            }
        }
    }
    b
}

/// Pressure at the start floor and how it changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Atmosphere {
    /// Pressure at the start point at t = 0, hPa.
    pub base_hpa: f64,
    pub temperature_k: f64,
    /// Weather drift, hPa per hour.
    pub drift_hpa_per_h: f64,
}

impl Atmosphere {
    /// True pressure at height `up_m` above the start at time `t_s` (hypsometric formula,
    /// isothermal layer).
    pub fn pressure_hpa(&self, up_m: f64, t_s: f64) -> f64 {
        const RD: f64 = 287.05;
        const G: f64 = 9.80665;
        let scale_height = RD * self.temperature_k / G;
        self.base_hpa * (-up_m / scale_height).exp() + self.drift_hpa_per_h * t_s / 3600.0
    }
}
