//! Sensor Logger HTTP Push and OsmAnd/Traccar with per-device push tokens.

mod common;

use common::*;
use reqwest::Method;
use serde_json::json;

#[tokio::test]
async fn sensorlogger_push_and_osmand() {
    let srv = TestServer::start().await;
    let key = srv.tenant("push").await;
    let tok = ok_json(srv.post_json("/v1/push-tokens", &key, json!({"device": "iphone"})).await, 201).await;
    let token = tok["token"].as_str().unwrap().to_string();
    let url = format!("/v1/push/sensorlogger/{token}");
    let msg = json!({
    "messageId": 3, "sessionId": "abc", "deviceId": "dev",
    "payload": [
        {"name": "compass", "time": 1_700_000_000_100_000_000i64, "values": {"magneticBearing": 41.5}},
        {"name": "barometer", "time": 1_700_000_000_200_000_000i64, "values": {"pressure": 985.1, "relativeAltitude": 0}},
        {"name": "location", "time": 1_700_000_000_300_000_000i64, "values": {"latitude": 49.2, "longitude": 16.6, "horizontalAccuracy": 4, "altitude": 250, "speed": 1.2, "bearing": 40}},
        {"name": "accelerometer", "time": 1_700_000_000_300_000_000i64, "values": {"x": 0, "y": 0, "z": 9.8}}
    ]});
    let ack = ok_json(srv.req(Method::POST, &url, None).json(&msg).send().await.unwrap(), 200).await;
    assert_eq!(ack["seq"], 3);
    assert_eq!(ack["duplicate"], false);
    assert_eq!(ack["ignored"]["accelerometer"], 1);
    let sid = ack["session_id"].as_str().unwrap().to_string();
    // Replayed messageId: no-op, same session.
    let again = ok_json(srv.req(Method::POST, &url, None).json(&msg).send().await.unwrap(), 200).await;
    assert_eq!(again["duplicate"], true);
    assert_eq!(again["session_id"], sid.as_str());
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["device"], "iphone");
    assert_eq!(s["source"], "live");

    // OsmAnd: query parameters; the token can only push.
    let o = format!("/v1/push/osmand/{token}?id=dev1&lat=49.2&lon=16.6&timestamp=1700000000&accuracy=5&speed=2");
    let ack = ok_json(srv.req(Method::POST, &o, None).send().await.unwrap(), 200).await;
    assert_eq!(ack["seq"], 1_700_000_000_000u64);
    let again = ok_json(srv.req(Method::GET, &o, None).send().await.unwrap(), 200).await;
    assert_eq!(again["duplicate"], true);
    problem(srv.get("/v1/sessions", &token).await, 401).await;
    problem(srv.req(Method::POST, &format!("/v1/push/osmand/{token}?id=dev1&lat=99&lon=0"), None).send().await.unwrap(), 422).await;
    let p = problem(srv.req(Method::POST, &format!("/v1/push/osmand/{token}?id=dev1"), None).send().await.unwrap(), 422).await;
    assert_eq!(p["field"], "lat");
    problem(srv.req(Method::GET, &format!("/v1/push/osmand/{token}?id=dev1"), None).send().await.unwrap(), 400).await;
    // Traccar Client posts the same fields as a form body.
    let r = srv
        .req(Method::POST, &format!("/v1/push/osmand/{token}"), None)
        .header("content-type", "application/x-www-form-urlencoded")
        .body("id=dev1&lat=49.2001&lon=16.6&timestamp=1700000001&accuracy=4")
        .send()
        .await
        .unwrap();
    let ack = ok_json(r, 200).await;
    assert_eq!(ack["seq"], 1_700_000_001_000u64);
    assert_eq!(ack["duplicate"], false);

    // Revoked: gone.
    let r = srv.req(Method::DELETE, &format!("/v1/push-tokens/{}", tok["id"].as_str().unwrap()), Some(&key)).send().await.unwrap();
    assert_eq!(r.status(), 204);
    problem(srv.req(Method::POST, &url, None).json(&msg).send().await.unwrap(), 404).await;
}
