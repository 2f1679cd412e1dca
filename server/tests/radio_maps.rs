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
        srv.upload_gzip(&key, &sid, krok_testdata::read_gzip(p)).await;
        sids.push(sid);
    }
    // Held out: the first path (sorted by name), the one whose scans the others' map covers
    // (measured here: mean error pdr 2.83 m, wifi 1.78 m; three of the six F8 paths get no
    // WiFi fix from the other five).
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
    assert!(w < 0.85 * p, "wifi {w:.2} m vs pdr {p:.2} m (measured 1.78 vs 2.83)");
    // The report says what WiFi gave: fixes located and used, and the σ they got (at least
    // the 6 m base).
    let aid = &wifi["aids"][0];
    assert_eq!(aid["aid"], "wifi", "{}", wifi["aids"]);
    assert!(aid["used"].as_u64().unwrap() > 0 && aid["used"].as_u64() <= aid["offered"].as_u64(), "{aid}");
    assert!(aid["median_sd_m"].as_f64().unwrap() >= 6.0, "{aid}");
    assert_eq!(pdr["aids"], json!([]), "pdr uses no aid");
    // Each of those fixes is in the report with its verdict: used with the σ it was given
    // (at least its claim), or refused and why.
    let fixes = wifi["wifi_fixes"].as_array().unwrap();
    assert_eq!(fixes.len() as u64, aid["offered"].as_u64().unwrap());
    let used: Vec<_> = fixes.iter().filter(|f| f["used"] == true).collect();
    assert_eq!(used.len() as u64, aid["used"].as_u64().unwrap());
    for f in fixes {
        if f["used"] == true {
            assert!(f["effective_sd_m"].as_f64().unwrap() >= f["sd_m"].as_f64().unwrap() && f.get("reason").is_none(), "{f}");
        } else {
            assert_eq!(f["reason"], "innovation", "{f}");
        }
    }
    assert_eq!(pdr["wifi_fixes"], json!([]));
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

/// A site's map grows from a session nobody surveyed: `extend` adds to the stored map,
/// `from_fused` places a session without checkpoints on its fused track where it is sure.
/// Options are checked, naming the field.
#[tokio::test]
async fn a_map_grows_from_a_session_without_checkpoints() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let names = krok_testdata::logs_under(&common::data_dir(), "msft-indoor/site2/F8/path_data_files");
    let upload = |body: Vec<u8>, ctype: &'static str| {
        let (srv, key) = (&srv, &key);
        async move {
            let sid = srv.session(key, json!({"device": "oppo", "site": "f8"})).await;
            ok_json(srv.upload_log(key, &sid, ctype, body).await, 200).await;
            sid
        }
    };
    let seed = upload(krok_testdata::read_gzip(&names[1]), "application/gzip").await;
    // The first path with its first waypoint only: a walk with a start and no truth.
    let text = String::from_utf8(krok_testdata::read_plain(&names[0])).unwrap();
    let mut first = true;
    let stripped: String = text
        .lines()
        .filter(|l| {
            let wp = l.contains("TYPE_WAYPOINT");
            let keep = !wp || first;
            first &= !wp;
            keep
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let crowd = upload(stripped.into_bytes(), "text/plain").await;
    let built = ok_json(srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": [seed]})).await, 200).await;
    let n_seed = built["fingerprints"].as_u64().unwrap();
    assert_eq!(built["sessions"][0]["placed_by"], "checkpoints", "{built}");
    // Without from_fused the unsurveyed session is skipped, saying why.
    let p = ok_json(srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": [crowd]})).await, 422).await;
    assert!(p["detail"].as_str().unwrap().contains("checkpoint"), "{p}");
    let grown = ok_json(
        srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": [crowd], "extend": true, "from_fused": true, "max_pos_sd_m": 10})).await,
        200,
    )
    .await;
    let added = grown["sessions"][0]["fingerprints"].as_u64().unwrap();
    println!("seed {n_seed} fingerprints, the unsurveyed session added {added}: {grown}");
    assert_eq!(grown["sessions"][0]["placed_by"], "fused", "{grown}");
    assert!(added > 0 && grown["fingerprints"].as_u64().unwrap() == n_seed + added, "{grown}");
    assert_eq!(grown["retired_aps"], 0);
    // The stored map is the grown one.
    let map: serde_json::Value = srv.get("/v1/sites/f8/radiomap", &key).await.json().await.unwrap();
    assert_eq!(map["fingerprints"].as_array().unwrap().len() as u64, n_seed + added);
    // Built again, the session replaces its fingerprints (placed without them): same map.
    let again = ok_json(
        srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": [crowd], "extend": true, "from_fused": true, "max_pos_sd_m": 10})).await,
        200,
    )
    .await;
    assert_eq!(again["fingerprints"], grown["fingerprints"], "{again}");
    let map: serde_json::Value = srv.get("/v1/sites/f8/radiomap", &key).await.json().await.unwrap();
    for (field, bad) in [("max_pos_sd_m", json!(-1)), ("retire_after_days", json!(-3)), ("retire_radius_m", json!(0))] {
        let p = ok_json(srv.post_json("/v1/sites/f8/radiomap/build", &key, json!({"sessions": [seed], field: bad})).await, 422).await;
        assert_eq!(p["field"], field, "{p}");
    }
    // A failed build changed nothing.
    let again: serde_json::Value = srv.get("/v1/sites/f8/radiomap", &key).await.json().await.unwrap();
    assert_eq!(again, map);
}
