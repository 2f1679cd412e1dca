//! Geodesy against pymap3d reference values (engine/tests/fixtures/gen_geodesy.py).

use krok_engine::geodesy::{EnuFrame, ecef_to_geodetic, geodetic_to_ecef};
use serde_json::Value;

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
}

#[test]
fn ecef_enu_match_pymap3d() {
    let path = format!("{}/tests/fixtures/geodesy.json", env!("CARGO_MANIFEST_DIR"));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for r in rows(&v["ecef"]) {
        let e = geodetic_to_ecef(r[0], r[1], r[2]);
        for i in 0..3 {
            assert!((e[i] - r[3 + i]).abs() < 1e-6, "ecef {r:?}: {e:?}");
        }
        // Inverse: back to the geodetic input (1e-9° ≈ 0.1 mm; 0.1 mm in height).
        let (lat, lon, h) = ecef_to_geodetic(e[0], e[1], e[2]);
        assert!((lat - r[0]).abs() < 1e-9 && (lon - r[1]).abs() < 1e-9 && (h - r[2]).abs() < 1e-4, "inverse {r:?}: {lat} {lon} {h}");
    }
    let a = rows(&Value::Array(vec![v["anchor"].clone()]))[0].clone();
    let frame = EnuFrame::new(a[0], a[1], a[2]).unwrap();
    for r in rows(&v["enu"]) {
        let enu = frame.geodetic_to_enu(r[0], r[1], r[2]);
        for i in 0..3 {
            assert!((enu[i] - r[3 + i]).abs() < 1e-6, "enu {r:?}: {enu:?}");
        }
        let (lat, lon, h) = frame.enu_to_geodetic(enu);
        assert!((lat - r[0]).abs() < 1e-9 && (lon - r[1]).abs() < 1e-9 && (h - r[2]).abs() < 1e-4);
    }
    assert!(EnuFrame::new(f64::NAN, 0.0, 0.0).is_err());
    // Pole: on the axis.
    let (lat, _, h) = ecef_to_geodetic(0.0, 0.0, 6_356_752.314_245 + 10.0);
    assert!((lat - 90.0).abs() < 1e-12 && (h - 10.0).abs() < 1e-6);
}
