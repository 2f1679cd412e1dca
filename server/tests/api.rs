//! The REST API end to end: a real server, a temporary database, reqwest.

mod common;

use common::*;
use krok_engine::ingest::{self, IngestOptions, LogInput};
use krok_engine::output::{self, OutputFormat};
use krok_engine::pipeline::{self, TrackOptions};
use reqwest::Method;
use serde_json::{Value, json};

#[tokio::test]
async fn whole_flow_upload_track_report() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("acme").await;
    let w: Value = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "ana", "step_a": 0.26, "step_b": 0.22})).await, 201).await;
    let sid = srv.session(&key, json!({"walker_id": w["id"], "device": "pixel", "site": "site1"})).await;

    let bytes = msft_log();
    let report = srv.upload_gzip(&key, &sid, bytes.clone()).await;
    assert_eq!(report["format"], "msft");
    assert!(report["lines_read"].as_u64().unwrap() > 1000, "{report}");
    assert!(report["malformed"].is_u64());

    // CSV is exactly what the engine (and `krok track`) writes.
    let csv = srv.get(&format!("/v1/sessions/{sid}/track?format=csv&system=b"), &key).await;
    assert_eq!(csv.headers()["content-type"], "text/csv");
    let csv = csv.text().await.unwrap();
    let opts = IngestOptions { skip_uncalibrated: true, skip_radio: true, ..Default::default() };
    let ing = ingest::ingest(LogInput::single("log.txt.gz", bytes.clone()), &opts).unwrap();
    let out = pipeline::track(&ing.session, &TrackOptions::default()).unwrap();
    let mut want = Vec::new();
    output::write(&out.track, OutputFormat::Csv, &mut want).unwrap();
    assert_eq!(csv, String::from_utf8(want).unwrap());

    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert!(j["track"]["points"].as_array().unwrap().len() > 10);
    assert_eq!(j["diagnostics"]["step_source"], "krok adaptive detector");

    // MSFT checkpoints are local metres: GeoJSON/GPX need a start position.
    problem(srv.get(&format!("/v1/sessions/{sid}/track?format=gpx"), &key).await, 422).await;

    let rep = ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await;
    assert_eq!(rep["system"], "b");
    assert!(rep["evaluation"]["checkpoints"].as_array().unwrap().len() >= 2, "{rep}");
    assert!(rep["evaluation"]["end_error_m"].as_f64().unwrap() >= 0.0);

    // The stored log comes back byte for byte.
    let back = srv.get(&format!("/v1/sessions/{sid}/log"), &key).await;
    assert_eq!(back.status(), 200);
    assert_eq!(back.bytes().await.unwrap().as_ref(), &bytes[..]);

    // A second log into the same session is a conflict.
    let r = srv.req(Method::POST, &format!("/v1/sessions/{sid}/log"), Some(&key)).body(vec![1u8, 2, 3]).send().await.unwrap();
    problem(r, 409).await;

    // Listing, filters, pagination.
    srv.session(&key, json!({"device": "other"})).await;
    srv.session(&key, json!({"device": "pixel"})).await;
    let l = ok_json(srv.get("/v1/sessions?device=pixel&limit=1", &key).await, 200).await;
    assert_eq!(l["items"].as_array().unwrap().len(), 1);
    let cur = l["next_cursor"].as_str().unwrap().to_string();
    let l2 = ok_json(srv.get(&format!("/v1/sessions?device=pixel&limit=1&cursor={cur}"), &key).await, 200).await;
    assert_eq!(l2["items"].as_array().unwrap().len(), 1);
    assert_ne!(l2["items"][0]["id"], l["items"][0]["id"]);
    assert!(l2.get("next_cursor").is_none());
    let all = ok_json(srv.get("/v1/sessions?from=0&to=99999999999", &key).await, 200).await;
    assert_eq!(all["items"].as_array().unwrap().len(), 3);
    let none = ok_json(srv.get("/v1/sessions?to=1", &key).await, 200).await;
    assert_eq!(none["items"].as_array().unwrap().len(), 0);

    // Delete.
    let r = srv.req(Method::DELETE, &format!("/v1/sessions/{sid}"), Some(&key)).send().await.unwrap();
    assert_eq!(r.status(), 204);
    problem(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 404).await;
}

#[tokio::test]
async fn geojson_and_gpx_with_a_known_start() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("geo").await;
    let sid = srv.session(&key, json!({"start_lat": 49.2, "start_lon": 16.6})).await;
    let r = srv.req(Method::POST, &format!("/v1/sessions/{sid}/log"), Some(&key)).body(msft_log()).send().await.unwrap();
    ok_json(r, 200).await;
    let g = srv.get(&format!("/v1/sessions/{sid}/track?format=geojson"), &key).await;
    assert_eq!(g.headers()["content-type"], "application/geo+json");
    let g: Value = serde_json::from_str(&g.text().await.unwrap()).unwrap();
    assert_eq!(g["type"], "FeatureCollection");
    assert_eq!(g["features"][0]["geometry"]["type"], "LineString");
    let step = &g["features"][1]["properties"];
    assert!(step["t"].is_f64() && step["heading_deg"].is_f64(), "{step}");
    let gpx = srv.get(&format!("/v1/sessions/{sid}/track?format=gpx"), &key).await;
    assert_eq!(gpx.headers()["content-type"], "application/gpx+xml");
    assert!(gpx.text().await.unwrap().contains("<gpx"));
}

#[tokio::test]
async fn auth_and_tenancy() {
    let srv = TestServer::start().await;
    let a = srv.tenant("a").await;
    let b = srv.tenant("b").await;
    let sid = srv.session(&a, json!({})).await;

    problem(srv.req(Method::GET, "/v1/sessions", None).send().await.unwrap(), 401).await;
    problem(srv.get("/v1/sessions", "krok_not_a_key").await, 401).await;
    problem(srv.req(Method::GET, "/v1/sessions", None).header("authorization", "Basic x").send().await.unwrap(), 401).await;
    // Another tenant's session does not exist for b.
    problem(srv.get(&format!("/v1/sessions/{sid}"), &b).await, 404).await;
    problem(srv.get(&format!("/v1/sessions/{sid}/track"), &b).await, 404).await;
    problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &b, json!({"seq": 1})).await, 404).await;
    let r = srv.req(Method::DELETE, &format!("/v1/sessions/{sid}"), Some(&b)).send().await.unwrap();
    problem(r, 404).await;
    ok_json(srv.get(&format!("/v1/sessions/{sid}"), &a).await, 200).await;
    // Tenant keys cannot administer.
    problem(srv.post_json("/v1/tenants", &a, json!({"name": "x"})).await, 403).await;
    problem(srv.post_json("/v1/tenants", ADMIN_KEY, json!({"name": "a"})).await, 409).await;
    // Open endpoints.
    assert_eq!(srv.req(Method::GET, "/healthz", None).send().await.unwrap().status(), 200);
    assert_eq!(srv.req(Method::GET, "/openapi.json", None).send().await.unwrap().status(), 200);
    assert_eq!(srv.req(Method::GET, "/docs/", None).send().await.unwrap().status(), 200);
    let m = srv.req(Method::GET, "/metrics", None).send().await.unwrap().text().await.unwrap();
    assert!(m.contains("krok_http_requests_total{class=\"4xx\"}"), "{m}");
}

#[tokio::test]
async fn bad_input_is_problem_json() {
    let srv = TestServer::start().await;
    let key = srv.tenant("bad").await;
    let sid = srv.session(&key, json!({})).await;
    let log = format!("/v1/sessions/{sid}/log");

    // 415: not a log content type.
    let r = srv.req(Method::POST, &log, Some(&key)).header("content-type", "image/png").body("x").send().await.unwrap();
    problem(r, 415).await;
    // 413: over the upload limit (32 MiB in tests).
    let r = srv.req(Method::POST, &log, Some(&key)).body(vec![b'a'; 33 << 20]).send().await.unwrap();
    problem(r, 413).await;
    // 413: JSON over 1 MiB.
    let big = json!({"seq": 1, "steps": vec![json!({"t": 1.0}); 150_000]});
    problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, big).await, 413).await;
    // 422: not a log.
    let r = srv.req(Method::POST, &log, Some(&key)).body("hello\nworld\n").send().await.unwrap();
    problem(r, 422).await;
    // 422 with the line: a malformed native-format line in strict mode.
    let text = "timestamp_ns,x,y,z\n1000000000,0,0,9.8\n2000000000,zz,0,9.8\n";
    let r = srv
        .req(Method::POST, &format!("{log}?strict=true&format=msft"), Some(&key))
        .header("content-type", "text/plain")
        .body(msft_with_bad_line())
        .send()
        .await
        .unwrap();
    let p = problem(r, 422).await;
    assert_eq!(p["line"], 3, "{p}");
    let _ = text;
    // Nothing was stored by the failures: the session is still empty.
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["source"], "none");
    // 400: malformed JSON, bad query, unknown route 404, wrong method 405 — all problem+json.
    let r = srv.req(Method::POST, "/v1/sessions", Some(&key)).header("content-type", "application/json").body("{").send().await.unwrap();
    problem(r, 400).await;
    let r = srv.req(Method::POST, "/v1/sessions", Some(&key)).body("{}").send().await.unwrap();
    problem(r, 415).await;
    problem(srv.post_json("/v1/sessions", &key, json!({"start_lat": 100.0, "start_lon": 0.0})).await, 422).await;
    problem(srv.post_json("/v1/sessions", &key, json!({"nope": 1})).await, 422).await;
    problem(srv.get("/v1/sessions?limit=abc", &key).await, 400).await;
    problem(srv.get(&format!("/v1/sessions/{sid}/track?format=pdf"), &key).await, 400).await;
    problem(srv.get(&format!("/v1/sessions/{sid}/track"), &key).await, 409).await;
    problem(srv.get("/v1/nothing", &key).await, 404).await;
    problem(srv.req(Method::PUT, "/v1/sessions", Some(&key)).send().await.unwrap(), 405).await;
    // A batch with a bad field names it.
    let p =
        problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, json!({"seq": 1, "gnss": [{"t": 1.0, "lat": 91.0, "lon": 0.0}]})).await, 422).await;
    assert_eq!(p["field"], "gnss[0].lat");
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, json!({"seq": 1, "steps": [{"t": "x"}]})).await, 422).await;
    assert_eq!(p["field"], "steps[0].t", "{p}");
}

/// A tiny MSFT path file whose third line is malformed.
fn msft_with_bad_line() -> String {
    let mut s = String::from("#\tSiteID:x\tSiteName:y\tFloorId:z\tFloorName:F1\n#\tstartTime:1574559495000\n");
    s.push_str("1574559495100\tTYPE_ACCELEROMETER\tnot-a-number\t0.2\t9.8\t3\n");
    for i in 0..300 {
        s.push_str(&format!("{}\tTYPE_ACCELEROMETER\t0.1\t0.2\t9.8\t3\n", 1574559495200u64 + i * 20));
    }
    s
}

#[tokio::test]
async fn restart_keeps_data() {
    let srv = TestServer::start().await;
    let key = srv.tenant("keep").await;
    let sid = srv.session(&key, json!({"device": "d"})).await;
    let b = json!({"seq": 1, "steps": [{"t": 1700000000.5}], "azimuth": [{"t": 1700000000.0, "azimuth_deg": 10.0}]});
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, b.clone()).await, 200).await;
    let srv = srv.restart().await;
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["steps_total"], 1);
    let ack = ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, b).await, 200).await;
    assert_eq!(ack["duplicate"], true);
}
