//! Implausible times (before 2000, more than a day ahead, a session stretched past the
//! maximum span) are refused with the field named, or skipped and counted in a log's parse
//! report; they never poison a session. Batches can be deleted.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};

const T0: f64 = 1_700_000_000.0;

/// Ten seconds of a walk from `t0`: 20 step events, the compass at 5 Hz (to `t0` + 10.2 s)
/// and two checkpoints.
fn walk_batch(seq: u64, t0: f64) -> Value {
    let steps: Vec<Value> = (1..=20).map(|k| json!({"t": t0 + k as f64 * 0.5})).collect();
    let azimuth: Vec<Value> = (0..52).map(|k| json!({"t": t0 + k as f64 * 0.2, "azimuth_deg": 41.5})).collect();
    let checkpoints = json!([{"t": t0, "lat": 49.2, "lon": 16.6}, {"t": t0 + 10.0, "lat": 49.20005, "lon": 16.60007}]);
    json!({"seq": seq, "steps": steps, "azimuth": azimuth, "checkpoints": checkpoints})
}

async fn live_session(srv: &TestServer, key: &str) -> String {
    srv.session(key, json!({"device": "pixel", "start_lat": 49.2, "start_lon": 16.6})).await
}

async fn steps_total(srv: &TestServer, key: &str, sid: &str) -> i64 {
    ok_json(srv.get(&format!("/v1/sessions/{sid}"), key).await, 200).await["steps_total"].as_i64().unwrap()
}

async fn track_points(srv: &TestServer, key: &str, sid: &str) -> usize {
    let r = srv.get(&format!("/v1/sessions/{sid}/track?format=csv"), key).await;
    let status = r.status().as_u16();
    let text = r.text().await.unwrap();
    assert_eq!(status, 200, "{text}");
    text.lines().count() - 1
}

#[tokio::test]
async fn a_step_far_in_the_future_is_refused_and_the_session_stays_usable() {
    let srv = TestServer::start().await;
    let key = srv.tenant("future").await;
    let sid = live_session(&srv, &key).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(1, T0)).await, 200).await;
    let bad = json!({"seq": 2, "steps": [{"t": T0 + 11.0}, {"t": 8_999_999_999.0}]});
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, bad).await, 422).await;
    assert_eq!(p["field"], "steps[1].t", "{p}");
    assert!(p["detail"].as_str().unwrap().contains("future"), "{p}");
    // Nothing of the refused batch was kept: 20 steps, a track of 21 points.
    assert_eq!(steps_total(&srv, &key, &sid).await, 20);
    assert_eq!(track_points(&srv, &key, &sid).await, 21);
    ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await;
}

#[tokio::test]
async fn unix_times_before_2000_are_refused_relative_clocks_are_not() {
    let srv = TestServer::start().await;
    let key = srv.tenant("past").await;
    // With a clock offset every t + offset is Unix time: 1e8 + t is 1973.
    let sid = live_session(&srv, &key).await;
    let mut b = walk_batch(1, 0.0);
    b["clock_unix_offset_s"] = json!(1.0e8);
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, b).await, 422).await;
    assert_eq!(p["field"], "steps[0].t", "{p}");
    assert!(p["detail"].as_str().unwrap().contains("before 2000"), "{p}");
    // A clock from boot without an offset is fine (judged by its span only) ...
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(1, 0.0)).await, 200).await;
    assert_eq!(track_points(&srv, &key, &sid).await, 21);
    // ... and so is a plausible offset.
    let sid2 = live_session(&srv, &key).await;
    let mut b = walk_batch(1, 0.0);
    b["clock_unix_offset_s"] = json!(T0);
    ok_json(srv.post_json(&format!("/v1/sessions/{sid2}/batches"), &key, b).await, 200).await;
}

#[tokio::test]
async fn a_batch_stretching_the_session_past_the_maximum_span_is_refused() {
    let srv = TestServer::start().await;
    let key = srv.tenant("span").await;
    let sid = live_session(&srv, &key).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(1, T0)).await, 200).await;
    // Eight days later: each time is plausible alone, the session would span 8 days > 7.
    let later = walk_batch(2, T0 + 8.0 * 86_400.0);
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, later).await, 422).await;
    assert_eq!(p["field"], "azimuth[51].t", "the latest record stretches it: {p}");
    assert!(p["detail"].as_str().unwrap().contains("span"), "{p}");
    // Eight days earlier: the earliest record is named.
    let earlier = walk_batch(3, T0 - 8.0 * 86_400.0);
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, earlier).await, 422).await;
    assert_eq!(p["field"], "azimuth[0].t", "{p}");
    // One batch alone spanning too long.
    let sid2 = live_session(&srv, &key).await;
    let wide = json!({"seq": 1, "steps": [{"t": 1000.0}, {"t": 1000.0 + 8.0 * 86_400.0}]});
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid2}/batches"), &key, wide).await, 422).await;
    assert_eq!(p["field"], "steps[1].t", "{p}");
    // Six days later is within the span.
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(4, T0 + 6.0 * 86_400.0)).await, 200).await;
    assert_eq!(steps_total(&srv, &key, &sid).await, 40);
    // A replayed seq is still a no-op, not a span error.
    let ack = ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(1, T0)).await, 200).await;
    assert_eq!(ack["duplicate"], true);
}

#[tokio::test]
async fn pushes_with_implausible_times_are_refused() {
    let srv = TestServer::start().await;
    let key = srv.tenant("push-times").await;
    let t: Value = ok_json(srv.post_json("/v1/push-tokens", &key, json!({"device": "phone"})).await, 201).await;
    let token = t["token"].as_str().unwrap();
    for ts in ["8.99e12", "8999999999", "100"] {
        let r = srv.req(Method::GET, &format!("/v1/push/osmand/{token}?id=d&lat=49.2&lon=16.6&timestamp={ts}"), None).send().await.unwrap();
        let p = problem(r, 422).await;
        assert_eq!(p["field"], "timestamp", "{ts}: {p}");
    }
    ok_json(srv.req(Method::GET, &format!("/v1/push/osmand/{token}?id=d&lat=49.2&lon=16.6&timestamp=1700000000"), None).send().await.unwrap(), 200).await;
    let msg = json!({"messageId": 1, "sessionId": "s1", "payload": [
        {"name": "compass", "time": 1_700_000_000_100_000_000i64, "values": {"magneticBearing": 41.5}},
        {"name": "barometer", "time": 8_999_999_999_000_000_000i64, "values": {"pressure": 985.1}},
    ]});
    let r = srv.req(Method::POST, &format!("/v1/push/sensorlogger/{token}"), None).json(&msg).send().await.unwrap();
    let p = problem(r, 422).await;
    assert_eq!(p["field"], "payload[1].time", "{p}");
}

#[tokio::test]
async fn a_batch_can_be_deleted_by_its_own_tenant_only() {
    let srv = TestServer::start().await;
    let key = srv.tenant("del-a").await;
    let other = srv.tenant("del-b").await;
    let sid = live_session(&srv, &key).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(1, T0)).await, 200).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(2, T0 + 10.0)).await, 200).await;
    assert_eq!(track_points(&srv, &key, &sid).await, 41);
    let rev0 = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await["rev"].as_i64().unwrap();

    // Another tenant sees no such session, and its attempt changes nothing.
    problem(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/2"), Some(&other)).send().await.unwrap(), 404).await;
    problem(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/2"), None).send().await.unwrap(), 401).await;
    assert_eq!(steps_total(&srv, &key, &sid).await, 40);

    let r = srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/2"), Some(&key)).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 204);
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["steps_total"], 20);
    assert!(s["rev"].as_i64().unwrap() > rev0, "{s}");
    assert_eq!(track_points(&srv, &key, &sid).await, 21);
    problem(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/2"), Some(&key)).send().await.unwrap(), 404).await;
    problem(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/x"), Some(&key)).send().await.unwrap(), 400).await;

    // The session's span comes from the batches left: with batch 1 gone a batch 8 days
    // after it is fine.
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(3, T0 + 6.0 * 86_400.0)).await, 200).await;
    assert_eq!(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/1"), Some(&key)).send().await.unwrap().status().as_u16(), 204);
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, walk_batch(4, T0 + 12.0 * 86_400.0)).await, 200).await;

    // The last batch gone: the session has no data again.
    for seq in [3, 4] {
        assert_eq!(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/{seq}"), Some(&key)).send().await.unwrap().status().as_u16(), 204);
    }
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["source"], "none", "{s}");
    assert_eq!(s["steps_total"], 0);
}

/// A native folder (zip) of step events and compass on the clock `t0_ns + k·…`, plus
/// `extra` step lines (nanoseconds) appended.
fn native_zip(t0_ns: i64, extra: &[i64]) -> Vec<u8> {
    common::native_zip("walk", t0_ns, 40, 105, extra)
}

async fn upload(srv: &TestServer, key: &str, sid: &str, query: &str, body: Vec<u8>) -> reqwest::Response {
    srv.req(Method::POST, &format!("/v1/sessions/{sid}/log?name=walk.zip{query}"), Some(key))
        .header("content-type", "application/zip")
        .body(body)
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn log_lines_at_implausible_times_are_skipped_and_counted() {
    let srv = TestServer::start().await;
    let key = srv.tenant("logs").await;
    let t0_ns = 1_700_000_000_000_000_000i64;
    // One step in year 2255, one in 1970 (5 s): a Unix clock says both are wrong.
    let sid = live_session(&srv, &key).await;
    let rep = ok_json(upload(&srv, &key, &sid, "", native_zip(t0_ns, &[8_999_999_999_000_000_000, 5_000_000_000])).await, 200).await;
    assert_eq!(rep["malformed"], 2, "{rep}");
    assert_eq!(rep["streams"]["step_events"], 40, "{rep}");
    let reasons = rep["issues"].as_array().unwrap().iter().map(|i| i["reason"].as_str().unwrap().to_string()).collect::<Vec<_>>().join("; ");
    assert!(reasons.contains("before 2000"), "the first one skipped: {rep}");
    assert!(rep["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("implausible times")), "{rep}");
    // The session is not poisoned: a track of 40 steps, a report.
    assert_eq!(track_points(&srv, &key, &sid).await, 41);

    // In strict mode the same log is refused, naming the file.
    let sid = live_session(&srv, &key).await;
    let p = problem(upload(&srv, &key, &sid, "&strict=true", native_zip(t0_ns, &[8_999_999_999_000_000_000])).await, 422).await;
    assert!(p["file"].is_string() && p["detail"].as_str().unwrap().contains("future"), "{p}");

    // A clock from 0 (IPIN, Kaggle's test traces) is no Unix time and is kept whole ...
    let sid = live_session(&srv, &key).await;
    let rep = ok_json(upload(&srv, &key, &sid, "", native_zip(0, &[])).await, 200).await;
    assert_eq!(rep["malformed"], 0, "{rep}");
    assert_eq!(track_points(&srv, &key, &sid).await, 41);
    // ... but a line far beyond its span is still skipped.
    let sid = live_session(&srv, &key).await;
    let rep = ok_json(upload(&srv, &key, &sid, "", native_zip(0, &[8_999_999_999_000_000_000])).await, 200).await;
    assert_eq!(rep["malformed"], 1, "{rep}");
    assert!(rep["issues"][0]["reason"].as_str().unwrap().contains("span"), "{rep}");
    assert_eq!(track_points(&srv, &key, &sid).await, 41);
}
