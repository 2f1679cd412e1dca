//! WGS84 geodesy: geodetic ↔ ECEF ↔ local ENU about an anchor, metre/degree helpers, and the
//! geomagnetic field (declination) from the World Magnetic Model.
//!
//! Small closed-form functions (no crate in the workspace does ECEF/ENU; `geo` works on the
//! ellipsoid surface only). ECEF → geodetic uses Bowring's start and Newton refinement, good
//! to well below a millimetre at any height a phone can be.

use time::Date;
use world_magnetic_model::GeomagneticField;
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::microtesla;

/// WGS84 semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 first eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// Why a geodetic computation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeodesyError {
    /// The World Magnetic Model rejected the query (date outside 2020–2029, height out of range, …).
    #[error("world magnetic model: {0}")]
    Wmm(#[from] world_magnetic_model::Error),
    /// Latitude/longitude/height not finite.
    #[error("coordinates must be finite")]
    NotFinite,
}

/// Prime-vertical radius of curvature N(φ), m.
fn prime_vertical(sin_lat: f64) -> f64 {
    WGS84_A / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt()
}

/// Geodetic (degrees, ellipsoidal height m) → ECEF (m).
pub fn geodetic_to_ecef(lat_deg: f64, lon_deg: f64, h_m: f64) -> [f64; 3] {
    let (sl, cl) = lat_deg.to_radians().sin_cos();
    let (so, co) = lon_deg.to_radians().sin_cos();
    let n = prime_vertical(sl);
    [(n + h_m) * cl * co, (n + h_m) * cl * so, (n * (1.0 - WGS84_E2) + h_m) * sl]
}

/// ECEF (m) → geodetic `(lat_deg, lon_deg, h_m)`. At the poles the longitude is 0.
pub fn ecef_to_geodetic(x: f64, y: f64, z: f64) -> (f64, f64, f64) {
    let p = x.hypot(y);
    let lon = y.atan2(x);
    if p < 1e-9 {
        // On the axis: latitude ±90°, height above the pole.
        let b = WGS84_A * (1.0 - WGS84_F);
        return (90f64.copysign(z), 0.0, z.abs() - b);
    }
    // Bowring's initial parametric latitude, then Newton on the latitude equation.
    let b = WGS84_A * (1.0 - WGS84_F);
    let ep2 = WGS84_E2 / (1.0 - WGS84_E2);
    let u = (z * WGS84_A).atan2(p * b);
    let (su, cu) = u.sin_cos();
    let mut lat = (z + ep2 * b * su * su * su).atan2(p - WGS84_E2 * WGS84_A * cu * cu * cu);
    for _ in 0..3 {
        let (sl, cl) = lat.sin_cos();
        let n = prime_vertical(sl);
        let h = p * cl + z * sl - WGS84_A * WGS84_A / n;
        lat = (z * (n + h)).atan2(p * (n * (1.0 - WGS84_E2) + h));
    }
    let (sl, cl) = lat.sin_cos();
    let n = prime_vertical(sl);
    // Height along the normal, stable at all latitudes.
    let h = p * cl + z * sl - WGS84_A * WGS84_A / n;
    (lat.to_degrees(), lon.to_degrees(), h)
}

/// A local East-North-Up frame tangent to the ellipsoid at an anchor point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuFrame {
    origin: [f64; 3],
    /// Rows: east, north, up unit vectors in ECEF.
    rot: [[f64; 3]; 3],
}

impl EnuFrame {
    /// Frame at anchor (degrees, ellipsoidal height m).
    pub fn new(lat_deg: f64, lon_deg: f64, h_m: f64) -> Result<Self, GeodesyError> {
        if !(lat_deg.is_finite() && lon_deg.is_finite() && h_m.is_finite()) {
            return Err(GeodesyError::NotFinite);
        }
        let (sl, cl) = lat_deg.to_radians().sin_cos();
        let (so, co) = lon_deg.to_radians().sin_cos();
        Ok(Self { origin: geodetic_to_ecef(lat_deg, lon_deg, h_m), rot: [[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]] })
    }

    /// ECEF → local ENU (m).
    pub fn ecef_to_enu(&self, ecef: [f64; 3]) -> [f64; 3] {
        let d = [ecef[0] - self.origin[0], ecef[1] - self.origin[1], ecef[2] - self.origin[2]];
        self.rot.map(|r| r[0] * d[0] + r[1] * d[1] + r[2] * d[2])
    }

    /// Local ENU (m) → ECEF.
    pub fn enu_to_ecef(&self, enu: [f64; 3]) -> [f64; 3] {
        let r = &self.rot;
        let mut out = self.origin;
        for (i, o) in out.iter_mut().enumerate() {
            *o += r[0][i] * enu[0] + r[1][i] * enu[1] + r[2][i] * enu[2];
        }
        out
    }

    /// Geodetic → local ENU (m).
    pub fn geodetic_to_enu(&self, lat_deg: f64, lon_deg: f64, h_m: f64) -> [f64; 3] {
        self.ecef_to_enu(geodetic_to_ecef(lat_deg, lon_deg, h_m))
    }

    /// Local ENU (m) → geodetic `(lat_deg, lon_deg, h_m)`.
    pub fn enu_to_geodetic(&self, enu: [f64; 3]) -> (f64, f64, f64) {
        let e = self.enu_to_ecef(enu);
        ecef_to_geodetic(e[0], e[1], e[2])
    }
}

/// Metres per degree of latitude and of longitude at a latitude (on the ellipsoid):
/// meridian radius M·π/180 and N·cos φ·π/180.
pub fn metres_per_degree(lat_deg: f64) -> (f64, f64) {
    let (sl, cl) = lat_deg.to_radians().sin_cos();
    let w2 = 1.0 - WGS84_E2 * sl * sl;
    let m = WGS84_A * (1.0 - WGS84_E2) / (w2 * w2.sqrt());
    let n = WGS84_A / w2.sqrt();
    (m.to_radians(), (n * cl).to_radians())
}

/// Small north/east displacements (m) at a latitude → `(dlat_deg, dlon_deg)`.
pub fn metres_to_degrees(lat_deg: f64, north_m: f64, east_m: f64) -> (f64, f64) {
    let (mlat, mlon) = metres_per_degree(lat_deg);
    (north_m / mlat, east_m / mlon)
}

/// A WGS84 position: degrees and ellipsoidal height (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub height_m: f64,
}

impl Geodetic {
    /// The local ENU frame tangent at this point.
    pub fn frame(&self) -> Result<EnuFrame, GeodesyError> {
        EnuFrame::new(self.lat_deg, self.lon_deg, self.height_m)
    }
}

/// Decimal year → date (for the magnetic model), clamped to the WMM's 2020–2029 validity:
/// declination changes ~0.1°/year, so an older log gets its model's nearest year rather than
/// no correction at all.
pub fn wmm_date(decimal_year: f64) -> Date {
    let y = decimal_year.clamp(2020.0, 2029.99);
    let year = y.floor() as i32;
    let day = ((y - y.floor()) * 365.0).floor() as u16 + 1;
    Date::from_ordinal_date(year, day.min(365)).unwrap_or(Date::MIN)
}

/// The geomagnetic field by the World Magnetic Model (WMM2020/WMM2025, chosen by date).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthField {
    /// Declination, degrees east of true north (magnetic azimuth + declination = true azimuth).
    pub declination_deg: f64,
    /// Inclination (dip), degrees, positive down.
    pub inclination_deg: f64,
    /// Total intensity, µT.
    pub total_ut: f64,
    /// Horizontal intensity, µT.
    pub horizontal_ut: f64,
}

/// WMM field at a point (degrees, ellipsoidal height m) on a date.
pub fn magnetic_field(lat_deg: f64, lon_deg: f64, height_m: f64, date: Date) -> Result<EarthField, GeodesyError> {
    if !(lat_deg.is_finite() && lon_deg.is_finite() && height_m.is_finite()) {
        return Err(GeodesyError::NotFinite);
    }
    // The crate takes longitudes in [−180, 180].
    let lon = (lon_deg + 180.0).rem_euclid(360.0) - 180.0;
    let f = GeomagneticField::new(Length::new::<meter>(height_m as f32), Angle::new::<degree>(lat_deg as f32), Angle::new::<degree>(lon as f32), date)?;
    Ok(EarthField {
        declination_deg: f.declination().get::<degree>() as f64,
        inclination_deg: f.inclination().get::<degree>() as f64,
        total_ut: f.f().get::<microtesla>() as f64,
        horizontal_ut: f.h().get::<microtesla>() as f64,
    })
}

/// Magnetic declination (degrees east of true north) by the WMM.
pub fn declination_deg(lat_deg: f64, lon_deg: f64, height_m: f64, date: Date) -> Result<f64, GeodesyError> {
    Ok(magnetic_field(lat_deg, lon_deg, height_m, date)?.declination_deg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use time::Month;

    /// NOAA/NCEI WMM2025 test values (WMM2025 Technical Report, "test values" table; the
    /// same table ships as WMM2025_TEST_VALUES.txt with NOAA's software): date, height km,
    /// lat, lon, declination °, inclination °, F nT. Longitude 240 written as −120.
    const WMM2025_TEST_VALUES: [(f64, f64, f64, f64, f64, f64, f64); 12] = [
        (2025.0, 0.0, 80.0, 0.0, 1.28, 83.21, 55178.5),
        (2025.0, 0.0, 0.0, 120.0, -0.16, -14.93, 41064.3),
        (2025.0, 0.0, -80.0, -120.0, 68.78, -72.00, 54698.2),
        (2025.0, 100.0, 80.0, 0.0, 0.85, 83.26, 52964.9),
        (2025.0, 100.0, 0.0, 120.0, -0.15, -15.08, 39032.1),
        (2025.0, 100.0, -80.0, -120.0, 68.21, -72.19, 52035.0),
        (2027.5, 0.0, 80.0, 0.0, 2.59, 83.24, 55253.9),
        (2027.5, 0.0, 0.0, 120.0, -0.24, -14.65, 41036.9),
        (2027.5, 0.0, -80.0, -120.0, 68.49, -71.92, 54474.2),
        (2027.5, 100.0, 80.0, 0.0, 2.16, 83.29, 53034.3),
        (2027.5, 100.0, 0.0, 120.0, -0.23, -14.81, 39007.4),
        (2027.5, 100.0, -80.0, -120.0, 67.93, -72.10, 51825.7),
    ];

    #[test]
    fn wmm2025_official_test_values() {
        for &(year, h_km, lat, lon, d, i, f) in &WMM2025_TEST_VALUES {
            // 2025.0 = 1 January; 2027.5 = 2 July (day 183 of 365, 0.5 day from mid-year:
            // < 0.001° of secular change).
            let date = if year == 2025.0 {
                Date::from_calendar_date(2025, Month::January, 1).unwrap()
            } else {
                Date::from_calendar_date(2027, Month::July, 2).unwrap()
            };
            let field = magnetic_field(lat, lon, h_km * 1000.0, date).unwrap();
            // Table values are rounded to 0.01° / 0.1 nT; the crate computes in f32.
            assert!((field.declination_deg - d).abs() < 0.011, "D at {lat},{lon},{h_km}: {}", field.declination_deg);
            assert!((field.inclination_deg - i).abs() < 0.011, "I at {lat},{lon},{h_km}: {}", field.inclination_deg);
            assert!((field.total_ut * 1000.0 - f).abs() < 1.0, "F at {lat},{lon},{h_km}: {}", field.total_ut);
            // The NOAA table writes −120° as 240°: both spellings give the same value.
            let lon_east = if lon < 0.0 { lon + 360.0 } else { lon };
            assert_eq!(declination_deg(lat, lon_east, h_km * 1000.0, date).unwrap(), field.declination_deg);
        }
        let too_late = Date::from_calendar_date(2031, Month::January, 1).unwrap();
        assert!(matches!(declination_deg(50.0, 14.4, 0.0, too_late), Err(GeodesyError::Wmm(_))));
        assert!(matches!(declination_deg(f64::NAN, 14.4, 0.0, too_late), Err(GeodesyError::NotFinite)));
    }

    #[test]
    fn prague_declination_is_a_few_degrees_east() {
        let d = declination_deg(50.08, 14.42, 250.0, Date::from_calendar_date(2017, Month::June, 1).unwrap());
        // WMM2015 is not bundled: 2017 is out of range.
        assert!(d.is_err());
        let f = magnetic_field(50.08, 14.42, 250.0, Date::from_calendar_date(2025, Month::June, 1).unwrap()).unwrap();
        assert!((4.0..6.5).contains(&f.declination_deg), "{f:?}");
        assert!((65.0..68.0).contains(&f.inclination_deg) && (48.0..51.0).contains(&f.total_ut), "{f:?}");
    }

    #[test]
    fn metres_per_degree_at_equator_and_45() {
        let (mlat, mlon) = metres_per_degree(0.0);
        // Equator: M = a(1−e²), N = a.
        assert!((mlat - 110_574.3).abs() < 0.1, "{mlat}");
        assert!((mlon - 111_319.49).abs() < 0.01, "{mlon}");
        // 45°: M = a(1−e²)/(1 − e²/2)^1.5 = 6 367 383.8 m → 111 131.78 m/°;
        // N·cos 45° = a/√(1 − e²/2)·√½ = 4 517 590.9 m → 78 846.84 m/°.
        let (mlat45, mlon45) = metres_per_degree(45.0);
        assert!((mlat45 - 111_131.78).abs() < 0.05 && (mlon45 - 78_846.84).abs() < 0.05, "{mlat45} {mlon45}");
        let (dlat, dlon) = metres_to_degrees(45.0, mlat45, mlon45);
        assert!((dlat - 1.0).abs() < 1e-6 && (dlon - 1.0).abs() < 1e-6);
    }
}
