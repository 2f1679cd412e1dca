//! Logs new users bring (Kaggle's MSFT copy, GnssLogger with fixes but no checkpoints,
//! HuMoLiRe folders) through the API, and the API's own words for what is missing.

mod common;

use common::*;
use krok_engine::simulate::{GnssLoggerLayout, SimOptions, simulate, to_gnsslogger_uncal};
use reqwest::Method;
use serde_json::{Value, json};
use std::io::Write;

async fn upload(srv: &TestServer, key: &str, sid: &str, name: &str, ctype: &str, body: Vec<u8>) -> Value {
    let r = srv.req(Method::POST, &format!("/v1/sessions/{sid}/log?name={name}"), Some(key)).header("content-type", ctype).body(body).send().await.unwrap();
    ok_json(r, 200).await
}

fn gnsslogger(with_fixes: bool) -> Vec<u8> {
    let sim = simulate("turns", &SimOptions { seed: 3, ..SimOptions::default() }).unwrap();
    let text = to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1).unwrap();
    text.lines().filter(|l| with_fixes || !l.starts_with("Fix,")).flat_map(|l| format!("{l}\n").into_bytes()).collect()
}

#[tokio::test]
async fn kaggle_msft_uploads_with_nothing_malformed_and_no_made_up_date() {
    let data = krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("kaggle").await;
    let path = krok_testdata::logs_under(&data, "msft-indoor").into_iter().find(|p| krok_testdata::stem(p) == "5dd9e7b7c5b77e0006b1732f").unwrap();
    let kaggle = krok_testdata::msft_as_kaggle(&String::from_utf8(krok_testdata::read_plain(&path)).unwrap());
    let sid = srv.session(&key, json!({"device": "oppo"})).await;
    let rep = upload(&srv, &key, &sid, "kaggle.txt", "text/plain", kaggle.into_bytes()).await;
    assert_eq!(rep["format"], "msft");
    // 410 hashed beacon lines and 4204 hashed WiFi readings: none malformed.
    assert_eq!(rep["malformed"], 0, "{rep}");
    assert_eq!(rep["streams"]["ble"], 410);
    assert!(rep["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("not Unix time")), "{rep}");
    let csv = srv.get(&format!("/v1/sessions/{sid}/track?format=csv"), &key).await.text().await.unwrap();
    let t0: f64 = csv.lines().nth(1).unwrap().split(',').next().unwrap().parse().unwrap();
    assert!(t0 < 10.0, "the log's own clock, not a date: {t0}");
    let report = ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await;
    assert_eq!(report["evaluation"]["checkpoints"].as_array().unwrap().len(), 4);
    // With a start position, GPX has points but no times (the log gives no date).
    let sid2 = srv.session(&key, json!({"start_lat": 30.25, "start_lon": 120.1})).await;
    let kaggle = krok_testdata::msft_as_kaggle(&String::from_utf8(krok_testdata::read_plain(&path)).unwrap());
    upload(&srv, &key, &sid2, "kaggle.txt", "text/plain", kaggle.into_bytes()).await;
    let gpx = srv.get(&format!("/v1/sessions/{sid2}/track?format=gpx"), &key).await.text().await.unwrap();
    assert!(gpx.contains("<trkpt") && !gpx.contains("<time>"));
}

#[tokio::test]
async fn a_log_with_fixes_starts_at_its_first_good_fix() {
    let srv = TestServer::start().await;
    let key = srv.tenant("gnss").await;
    let sid = srv.session(&key, json!({"device": "pixel"})).await;
    let rep = upload(&srv, &key, &sid, "gnss_log.txt", "text/plain", gnsslogger(true)).await;
    assert_eq!(rep["format"], "gnsslogger");
    assert_eq!(rep["malformed"], 0, "{rep}");
    // No start_lat/start_lon: GeoJSON anyway, anchored at the first fix.
    let geo = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=geojson"), &key).await, 200).await;
    assert_eq!(geo["type"], "FeatureCollection");
    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert_eq!(j["diagnostics"]["start_source"], "first good GNSS fix");
    assert!(j["track"]["points"].as_array().unwrap().len() > 90);
}

#[tokio::test]
async fn a_missing_start_is_asked_for_by_the_api_fields_not_the_cli_flag() {
    let srv = TestServer::start().await;
    let key = srv.tenant("nostart").await;
    let sid = srv.session(&key, json!({"device": "pixel"})).await;
    upload(&srv, &key, &sid, "gnss_log.txt", "text/plain", gnsslogger(false)).await;
    for format in ["csv", "geojson", "json"] {
        let p = problem(srv.get(&format!("/v1/sessions/{sid}/track?format={format}"), &key).await, 422).await;
        let d = p["detail"].as_str().unwrap();
        assert!(d.contains("start_lat and start_lon") && !d.contains("--start"), "{p}");
        assert_eq!(p["field"], "start_lat");
    }
    let p = problem(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 422).await;
    assert!(!p["detail"].as_str().unwrap().contains("--start"), "{p}");
    // Given one, the same log walks.
    let sid = srv.session(&key, json!({"start_lat": 50.1029, "start_lon": 14.3925})).await;
    upload(&srv, &key, &sid, "gnss_log.txt", "text/plain", gnsslogger(false)).await;
    ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=geojson"), &key).await, 200).await;
}

#[tokio::test]
async fn humolire_zip_is_a_log_scored_at_every_keypoint() {
    let data = krok_testdata::data_or_skip!();
    let root = data.join("humolire/data");
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        let opts = zip::write::SimpleFileOptions::default();
        for e in std::fs::read_dir(root.join("imus/1/forward")).unwrap().flatten() {
            z.start_file(format!("1/forward/{}", e.file_name().to_string_lossy()), opts).unwrap();
            z.write_all(&std::fs::read(e.path()).unwrap()).unwrap();
        }
        z.start_file("participant.txt", opts).unwrap();
        z.write_all(&std::fs::read(root.join("participant.txt")).unwrap()).unwrap();
        z.finish().unwrap();
    }
    let srv = TestServer::start().await;
    let key = srv.tenant("humolire").await;
    let sid = srv.session(&key, json!({"device": "oneplus"})).await;
    let rep = upload(&srv, &key, &sid, "forward.zip", "application/zip", buf.into_inner()).await;
    assert_eq!(rep["format"], "humolire");
    assert_eq!((rep["malformed"].as_u64(), rep["streams"]["checkpoints"].as_u64()), (Some(0), Some(17)), "{rep}");
    let report = ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await;
    assert_eq!(report["evaluation"]["checkpoints"].as_array().unwrap().len(), 16, "every keypoint scored");
    // Local metres only: GPX needs a start position, asked for by the API's fields.
    let p = problem(srv.get(&format!("/v1/sessions/{sid}/track?format=gpx"), &key).await, 422).await;
    let d = p["detail"].as_str().unwrap();
    assert!(d.contains("start_lat and start_lon") && !d.contains("--start"), "{p}");
}
