//! DSP against SciPy reference values (engine/tests/fixtures/gen_dsp.py, generated once).

use krok_engine::dsp::{
    Biquad, SosFilter, butter_bandpass, butter_highpass, butter_lowpass, fir_causal, fir_centred, firls_lowpass, sosfilt, sosfilt_zi, sosfiltfilt,
};
use serde_json::Value;

/// Relative tolerance against SciPy: |a − e| ≤ REL · max(|e|, scale of the series).
const REL: f64 = 1e-9;

fn load(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

fn vec_f64(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn assert_close(label: &str, actual: &[f64], expected: &[f64]) {
    assert_eq!(actual.len(), expected.len(), "{label}: length");
    let scale = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0f64;
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        let err = (a - e).abs() / e.abs().max(scale);
        worst = worst.max(err);
        assert!(err <= REL, "{label}[{i}]: {a} vs {e} (rel {err:e})");
    }
    eprintln!("{label}: worst relative error {worst:e}");
}

#[test]
fn butterworth_matches_scipy() {
    let fx = load("dsp_butter.json");
    for case in fx["cases"].as_array().unwrap() {
        let order = case["order"].as_u64().unwrap() as usize;
        let fs = case["fs"].as_f64().unwrap();
        let edges = vec_f64(&case["edges_hz"]);
        let btype = case["btype"].as_str().unwrap();
        let label = format!("{btype} N={order} {edges:?} fs={fs}");
        let sos = match btype {
            "bandpass" => butter_bandpass(order, edges[0], edges[1], fs),
            "lowpass" => butter_lowpass(order, edges[0], fs),
            "highpass" => butter_highpass(order, edges[0], fs),
            other => panic!("unknown btype {other}"),
        }
        .unwrap();

        let expected: Vec<Biquad> = case["sos"]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                let r = vec_f64(row);
                Biquad::from_scipy_row([r[0], r[1], r[2], r[3], r[4], r[5]]).unwrap()
            })
            .collect();
        assert_eq!(sos.len(), expected.len(), "{label}: sections");
        let flat = |s: &[Biquad]| s.iter().flat_map(|q| q.b.into_iter().chain(q.a)).collect::<Vec<_>>();
        assert_close(&format!("{label} sos"), &flat(&sos), &flat(&expected));

        let zi: Vec<f64> = sosfilt_zi(&sos).into_iter().flatten().collect();
        let zi_expected: Vec<f64> = case["zi"].as_array().unwrap().iter().flat_map(vec_f64).collect();
        assert_close(&format!("{label} zi"), &zi, &zi_expected);

        let x = vec_f64(&case["x"]);
        assert_close(&format!("{label} sosfilt"), &sosfilt(&sos, &x), &vec_f64(&case["sosfilt_zero_state"]));

        let mut f = SosFilter::new(sos.clone());
        f.reset_steady(x[0]);
        let ss: Vec<f64> = x.iter().map(|&v| f.process(v)).collect();
        assert_close(&format!("{label} steady"), &ss, &vec_f64(&case["sosfilt_steady_state"]));

        assert_close(&format!("{label} filtfilt"), &sosfiltfilt(&sos, &x).unwrap(), &vec_f64(&case["sosfiltfilt"]));
    }
}

#[test]
fn firls_matches_scipy() {
    let fx = load("dsp_firls.json");
    for case in fx["cases"].as_array().unwrap() {
        let numtaps = case["numtaps"].as_u64().unwrap() as usize;
        let (fp, fst, fs) = (case["pass_hz"].as_f64().unwrap(), case["stop_hz"].as_f64().unwrap(), case["fs"].as_f64().unwrap());
        let label = format!("firls {numtaps} {fp}/{fst} fs={fs}");
        let h = firls_lowpass(numtaps, fp, fst, fs).unwrap();
        assert_close(&format!("{label} taps"), &h, &vec_f64(&case["taps"]));
        let x = vec_f64(&case["x"]);
        assert_close(&format!("{label} causal"), &fir_causal(&h, &x), &vec_f64(&case["causal"]));
        assert_close(&format!("{label} centred"), &fir_centred(&h, &x).unwrap(), &vec_f64(&case["centred"]));
    }
}
