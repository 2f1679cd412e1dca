//! The dashboard's server side: the embedded assets at `/`, the floor-plan API it draws
//! under tracks, and the session event stream it follows.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};

#[tokio::test]
async fn root_serves_the_dashboard_and_its_assets() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let r = srv.req(Method::GET, "/", None).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "text/html; charset=utf-8");
    let csp = r.headers()["content-security-policy"].to_str().unwrap().to_string();
    assert!(csp.contains("default-src 'self'"), "{csp}");
    let html = r.text().await.unwrap();
    assert!(html.contains(r#"<script type="module" src="/dashboard/app.js">"#), "{html}");
    assert!(html.contains(r#"href="/dashboard/style.css""#));
    // Nothing from another origin: the page must work offline.
    assert!(!html.contains("http://") && !html.contains("https://"), "external reference in index.html");

    for (path, ctype) in [
        ("/dashboard/app.js", "text/javascript; charset=utf-8"),
        ("/dashboard/api.js", "text/javascript; charset=utf-8"),
        ("/dashboard/draw.js", "text/javascript; charset=utf-8"),
        ("/dashboard/tiles.js", "text/javascript; charset=utf-8"),
        ("/dashboard/style.css", "text/css; charset=utf-8"),
    ] {
        let r = srv.req(Method::GET, path, None).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(r.headers()["content-type"], ctype, "{path}");
        let body = r.text().await.unwrap();
        assert!(body.len() > 500, "{path} is {} bytes", body.len());
        assert!(!body.contains("https://") || path.ends_with(".css"), "{path} refers to another origin");
    }
    // Unknown assets stay problem+json 404s.
    problem(srv.req(Method::GET, "/dashboard/nope.js", None).send().await.unwrap(), 404).await;
}

fn msft_plan() -> String {
    real_text("msft-indoor/site1/F1/geojson_map.json")
}

async fn put_plan(srv: &TestServer, key: Option<&str>, path: &str, ctype: &str, body: impl Into<reqwest::Body>) -> reqwest::Response {
    srv.req(Method::PUT, path, key).header("content-type", ctype).body(body).send().await.unwrap()
}

#[tokio::test]
async fn floor_plans_are_stored_per_tenant_and_validated() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let a = srv.tenant("a").await;
    let b = srv.tenant("b").await;
    let plan = msft_plan();
    let url = "/v1/sites/site1/floors/F1/plan?width_m=239.81749314504376&height_m=176.44116534000818";

    problem(put_plan(&srv, None, url, "application/geo+json", plan.clone()).await, 401).await;
    let r = put_plan(&srv, Some(&a), url, "application/geo+json", plan.clone()).await;
    assert_eq!(r.status(), 204, "{}", r.text().await.unwrap());

    let r = srv.get("/v1/sites/site1/floors/F1/plan", &a).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/geo+json");
    assert_eq!(r.text().await.unwrap(), plan, "the plan comes back as uploaded");

    let floors = ok_json(srv.get("/v1/sites/site1/floors", &a).await, 200).await;
    let items = floors["items"].as_array().unwrap();
    assert_eq!(items.len(), 1, "{floors}");
    assert_eq!(items[0]["floor"], "F1");
    assert_eq!(items[0]["width_m"], 239.81749314504376);
    assert_eq!(items[0]["size"], plan.len());
    // The extent of the MSFT plan is lon/lat around Hangzhou.
    let bbox: Vec<f64> = items[0]["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((bbox[0] - 120.07416).abs() < 1e-4 && (bbox[3] - 30.294052).abs() < 1e-4, "{bbox:?}");

    // Another tenant sees none of it.
    problem(srv.get("/v1/sites/site1/floors/F1/plan", &b).await, 404).await;
    assert_eq!(ok_json(srv.get("/v1/sites/site1/floors", &b).await, 200).await["items"], json!([]));
    problem(srv.req(Method::GET, "/v1/sites/site1/floors", None).send().await.unwrap(), 401).await;

    // Replacing keeps one plan per floor.
    let small = r#"{"type":"Polygon","coordinates":[[[0,0],[10,0],[10,5],[0,0]]]}"#;
    assert_eq!(put_plan(&srv, Some(&a), "/v1/sites/site1/floors/F1/plan", "application/json", small).await.status(), 204);
    assert_eq!(srv.get("/v1/sites/site1/floors/F1/plan", &a).await.text().await.unwrap(), small);
    let floors = ok_json(srv.get("/v1/sites/site1/floors", &a).await, 200).await;
    assert_eq!(floors["items"].as_array().unwrap().len(), 1);
    assert_eq!(floors["items"][0]["width_m"], Value::Null);

    // Too large, not GeoJSON, no coordinates, wrong type, bad sizes.
    let huge = format!(r#"{{"type":"FeatureCollection","features":[],"pad":"{}"}}"#, "x".repeat(5 << 20));
    let p = problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "application/geo+json", huge).await, 413).await;
    assert!(p["detail"].as_str().unwrap().contains("4 MiB"), "{p}");
    let p = problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "application/geo+json", r#"{"type":"Nope"}"#).await, 422).await;
    assert!(p["detail"].as_str().unwrap().contains("not GeoJSON"), "{p}");
    problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "application/geo+json", "not json").await, 422).await;
    problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "application/geo+json", r#"{"type":"Polygon","coordinates":[[0,0]]}"#).await, 422).await;
    problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "application/geo+json", r#"{"type":"FeatureCollection","features":[]}"#).await, 422).await;
    problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan", "text/plain", small).await, 415).await;
    problem(put_plan(&srv, Some(&a), "/v1/sites/s/floors/f/plan?width_m=-1", "application/geo+json", small).await, 400).await;
    problem(srv.get("/v1/sites/s/floors/f/plan", &a).await, 404).await;
}

#[tokio::test]
async fn sessions_keep_their_floor() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("acme").await;
    let sid = srv.session(&key, json!({"device": "pixel", "site": "site1", "floor": "F1"})).await;
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["floor"], "F1");
    assert_eq!(s["site"], "site1");
    let p = problem(srv.post_json("/v1/sessions", &key, json!({"floor": "x".repeat(201)})).await, 422).await;
    assert_eq!(p["field"], "floor");

    // An MSFT log names its site and floor: they fill what the session left unset.
    let log = msft_log();
    for (body, site) in [(json!({"device": "oppo"}), "5dd3d7732a57a34356595932"), (json!({"site": "site1"}), "site1")] {
        let sid = srv.session(&key, body).await;
        srv.upload_gzip(&key, &sid, log.clone()).await;
        let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
        assert_eq!((s["site"].as_str(), s["floor"].as_str()), (Some(site), Some("F1")), "{s}");
    }
}

/// Read the stream until `n` events have arrived; returns their raw text.
async fn read_events(resp: &mut reqwest::Response, n: usize) -> String {
    let mut text = String::new();
    while text.matches("\n\n").count() < n {
        let chunk = tokio::time::timeout(std::time::Duration::from_secs(10), resp.chunk()).await.expect("an event in time").unwrap();
        text.push_str(&String::from_utf8_lossy(&chunk.expect("stream open")));
    }
    text
}

#[tokio::test]
async fn session_events_follow_the_revision() {
    let srv = TestServer::start().await;
    let key = srv.tenant("acme").await;
    let other = srv.tenant("other").await;
    let sid = srv.session(&key, json!({"device": "pixel"})).await;
    let path = format!("/v1/sessions/{sid}/events");

    problem(srv.req(Method::GET, &path, None).send().await.unwrap(), 401).await;
    problem(srv.get(&path, &other).await, 404).await;

    let mut r = srv.get(&path, &key).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "text/event-stream");
    let first = read_events(&mut r, 1).await;
    assert!(first.contains("event: rev") && first.contains(r#""rev":0"#), "{first}");

    let t0 = 1_700_000_000.0;
    // Told by the store, not found by the 10 s fallback poll: each within 250 ms of its POST.
    for seq in 1..=3 {
        let batch = json!({"seq": seq, "steps": (1..=4).map(|i| json!({"t": t0 + (seq * 10 + i) as f64 * 0.5})).collect::<Vec<_>>()});
        let posted = std::time::Instant::now();
        ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch).await, 200).await;
        let next = read_events(&mut r, 1).await;
        let took = posted.elapsed();
        assert!(next.contains(&format!(r#""rev":{seq}"#)) && next.contains(&format!(r#""steps_total":{}"#, 4 * seq)), "{next}");
        assert!(took < std::time::Duration::from_millis(250), "event {took:?} after the POST");
    }

    assert_eq!(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}"), Some(&key)).send().await.unwrap().status(), 204);
    let gone = read_events(&mut r, 1).await;
    assert!(gone.contains("event: deleted"), "{gone}");
}

#[tokio::test]
async fn tile_url_reaches_the_page_and_its_csp() {
    let srv = TestServer::start().await;
    let c = ok_json(srv.req(Method::GET, "/dashboard/config.json", None).send().await.unwrap(), 200).await;
    assert_eq!(c["tile_url"], Value::Null);

    let dir = tempfile::tempdir().unwrap();
    let _db = common::DbGuard::new(dir.path());
    let mut cfg = config(dir.path());
    cfg.tile_url = Some("https://tiles.example.org/{z}/{x}/{y}.png".into());
    let running = krok_server::start(cfg).await.expect("starts");
    let base = format!("http://{}", running.addr);
    let c: Value = reqwest::get(format!("{base}/dashboard/config.json")).await.unwrap().json().await.unwrap();
    assert_eq!(c["tile_url"], "https://tiles.example.org/{z}/{x}/{y}.png");
    let r = reqwest::get(format!("{base}/")).await.unwrap();
    let csp = r.headers()["content-security-policy"].to_str().unwrap();
    assert!(csp.contains("img-src 'self' data: blob: https://tiles.example.org;"), "{csp}");
    running.stop().await.unwrap();

    let mut bad = config(dir.path());
    bad.tile_url = Some("https://tiles.example.org/no-placeholders.png".into());
    assert!(matches!(krok_server::start(bad).await, Err(krok_server::ServerError::Config(_))));
}

#[tokio::test]
async fn shutdown_ends_open_event_streams() {
    let mut srv = TestServer::start().await;
    let key = srv.tenant("acme").await;
    let sid = srv.session(&key, json!({"device": "pixel"})).await;
    let mut r = srv.get(&format!("/v1/sessions/{sid}/events"), &key).await;
    read_events(&mut r, 1).await;
    let running = srv.running.take().unwrap();
    tokio::time::timeout(std::time::Duration::from_secs(5), running.stop()).await.expect("stops with a stream open").unwrap();
}
