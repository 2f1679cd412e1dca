//! Radio maps through the API: built from sessions with checkpoints (or uploaded), used by
//! the wifi and fused strategies of the site's other sessions.

mod common;
use common::{TestServer, ok_json};
use reqwest::Method;
use serde_json::json;

#[tokio::test]
async fn a_map_built_from_other_sessions_drives_the_wifi_strategy() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let names = krok_testdata::logs_under(&common::data_dir(), "msft-indoor/site2/F8/path_data_files");
    let mut sids = Vec::new();
    for p in &names {
        let sid = srv.session(&key, json!({"device": "oppo", "site": "f8"})).await;
        let r = srv.req(Method::POST, &format!("/v1/sessions/{sid}/log"), Some(&key)).header("content-type", "application/gzip").body(krok_testdata::read_gzip(p)).send().await.unwrap();
        ok_json(r, 200).await;
        sids.push(sid);
    }
    // Held out: the first path (sorted by name), the one whose scans the others' map covers
    // (measured with `krok radiomap build` + `krok eval --strategy wifi`: 15 WiFi fixes, mean
    // error 3.30 → 2.43 m; three of the six F8 paths get no WiFi fix from the other five).
    let (test, others) = sids.split_first().unwrap();
    // No map yet: wifi is refused, naming the field.
    let p = ok_json(srv.get(&format!("/v1/sessions/{test}/report?strategy=wifi"), &key).await, 422).await;
    assert_eq!(p["field"], "strategy");
    assert_eq!(srv.get("/v1/sites/f8/radiomap", &key).await.status(), 404);
    // Built from the other five paths of the floor (leave one out).
    let info = ok_json(srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": others})).await, 200).await;
    assert!(info["fingerprints"].as_u64().unwrap() > 20, "{info}");
    assert_eq!(info["sessions"].as_array().unwrap().len(), 5);
    let wifi = ok_json(srv.get(&format!("/v1/sessions/{test}/report?strategy=wifi"), &key).await, 200).await;
    let pdr = ok_json(srv.get(&format!("/v1/sessions/{test}/report"), &key).await, 200).await;
    assert_eq!(wifi["strategy"], "wifi");
    let (w, p) = (wifi["evaluation"]["errors"]["mean"].as_f64().unwrap(), pdr["evaluation"]["errors"]["mean"].as_f64().unwrap());
    println!("held-out path: mean error pdr {p:.2} m, wifi {w:.2} m");
    assert!(w < 0.85 * p, "wifi {w:.2} m vs pdr {p:.2} m (measured 2.43 vs 3.30)");
    // The map reads back, and uploads as is to another site; junk is a 422.
    let map: serde_json::Value = srv.get("/v1/sites/f8/radiomap", &key).await.json().await.unwrap();
    assert_eq!(map["fingerprints"].as_array().unwrap().len() as u64, info["fingerprints"].as_u64().unwrap());
    let r = srv.req(Method::PUT, "/v1/sites/copy/radiomap", Some(&key)).json(&map).send().await.unwrap();
    assert_eq!(ok_json(r, 200).await["fingerprints"], info["fingerprints"]);
    let r = srv.req(Method::PUT, "/v1/sites/copy/radiomap", Some(&key)).json(&json!({"fingerprints": 3})).send().await.unwrap();
    assert_eq!(r.status(), 422);
    // Tenants do not share maps or sessions.
    let other = srv.tenant("other").await;
    assert_eq!(srv.get("/v1/sites/f8/radiomap", &other).await.status(), 404);
    assert_eq!(srv.post_json("/v1/sites/f8/radiomap/build", &other, json!({"sessions": others})).await.status(), 404);
    // A batch evaluation with wifi now runs.
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [test], "strategies": ["wifi", "fused"], "systems": ["b"]})).await, 202).await;
    let v = srv.evaluation_finished(&key, job["id"].as_str().unwrap()).await;
    assert_eq!(v["status"], "done", "{v}");
}
