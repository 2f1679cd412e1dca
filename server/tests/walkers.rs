//! Walker profiles: updating one changes its sessions' tracks; deleting one leaves them.

mod common;
use common::{TestServer, ok_json};
use reqwest::Method;
use serde_json::json;

#[tokio::test]
async fn a_walkers_profile_sets_the_step_length_of_its_sessions() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let w = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "ana"})).await, 201).await;
    let wid = w["id"].as_str().unwrap().to_string();
    let sid = srv.session(&key, json!({"walker_id": wid})).await;
    let log = common::real("msft-indoor/site2/F8/path_data_files/5ddbb912c5b77e0006b17a4d.txt");
    srv.upload_gzip(&key, &sid, log).await;
    let before = walked(&srv, &key, &sid).await;
    // a 0.26 → 0.36: every step 0.1 m longer.
    let r = srv.req(Method::PATCH, &format!("/v1/walkers/{wid}"), Some(&key)).json(&json!({"step_a": 0.36})).send().await.unwrap();
    let w = ok_json(r, 200).await;
    assert_eq!((w["step_a"].as_f64(), w["step_b"].as_f64(), w["name"].as_str()), (Some(0.36), Some(0.22), Some("ana")));
    let after = walked(&srv, &key, &sid).await;
    let steps = ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await["evaluation"]["steps"].as_f64().unwrap();
    assert!((after - before - 0.1 * steps).abs() < 0.5, "{before} → {after} over {steps} steps");
    // Validation and tenancy.
    let p = ok_json(srv.req(Method::PATCH, &format!("/v1/walkers/{wid}"), Some(&key)).json(&json!({"step_b": 5.0})).send().await.unwrap(), 422).await;
    assert_eq!(p["field"], "step_b");
    let other = srv.tenant("other").await;
    assert_eq!(srv.req(Method::PATCH, &format!("/v1/walkers/{wid}"), Some(&other)).json(&json!({"name": "x"})).send().await.unwrap().status(), 404);
    assert_eq!(srv.req(Method::DELETE, &format!("/v1/walkers/{wid}"), Some(&other)).send().await.unwrap().status(), 404);
    // Deleted: the session stays, with the default profile again.
    assert_eq!(srv.req(Method::DELETE, &format!("/v1/walkers/{wid}"), Some(&key)).send().await.unwrap().status(), 204);
    assert_eq!(srv.get(&format!("/v1/walkers/{wid}"), &key).await.status(), 404);
    assert!((walked(&srv, &key, &sid).await - before).abs() < 1e-9);
}

async fn walked(srv: &TestServer, key: &str, sid: &str) -> f64 {
    ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), key).await, 200).await["evaluation"]["walked_m"].as_f64().unwrap()
}

#[tokio::test]
async fn uploads_calibrate_their_walker_and_only_the_other_sessions_use_it() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let long = json!({"name": "long", "step_a": 0.5, "step_b": 0.3});
    // A profile that overestimates every step by ~40 %; a second one, the same, as control.
    let wid = ok_json(srv.post_json("/v1/walkers", &key, long.clone()).await, 201).await["id"].as_str().unwrap().to_string();
    let control = ok_json(srv.post_json("/v1/walkers", &key, long).await, 201).await["id"].as_str().unwrap().to_string();
    let first = upload(&srv, &key, &wid, "IPIN2023_T3_TrainingTrial04_repetition03.txt.gz").await;
    // The upload's checkpoints calibrated the walker…
    let w = ok_json(srv.get(&format!("/v1/walkers/{wid}"), &key).await, 200).await;
    assert_eq!(w["calibration"]["sessions"], 1, "{w}");
    let k = w["calibration"]["scale"].as_f64().unwrap();
    assert!(k < 0.9, "{w}");
    // …but not the session's own track, which sees only its first checkpoint.
    let same_log_control = upload(&srv, &key, &control, "IPIN2023_T3_TrainingTrial04_repetition03.txt.gz").await;
    assert!((walked(&srv, &key, &first).await - walked(&srv, &key, &same_log_control).await).abs() < 1e-9);
    // The walker's next session uses it: trial 22 with the calibrated walker against the
    // control walker, whose only other session is the same trial-04 log (so the control's
    // trial-22 track uses that one too; compare with a third, fresh walker instead).
    let fresh = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "fresh", "step_a": 0.5, "step_b": 0.3})).await, 201).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let later = upload(&srv, &key, &wid, "IPIN2023_T3_TrainingTrial22_repetition02.txt.gz").await;
    let uncalibrated = upload(&srv, &key, &fresh, "IPIN2023_T3_TrainingTrial22_repetition02.txt.gz").await;
    let (before, after) = (mean_error(&srv, &key, &uncalibrated).await, mean_error(&srv, &key, &later).await);
    println!("trial 22 mean error {before:.2} m with the overlong profile, {after:.2} m calibrated on trial 04's upload");
    assert!(after < 0.8 * before, "{before} → {after}");
    // Now two sessions back the walker's scale.
    let w = ok_json(srv.get(&format!("/v1/walkers/{wid}"), &key).await, 200).await;
    assert_eq!(w["calibration"]["sessions"], 2, "{w}");

    // An explicit calibration folds the evidence into a and b (and so drops the rows).
    let cal = ok_json(srv.post_json(&format!("/v1/walkers/{wid}/calibrate"), &key, json!({"session_id": first})).await, 200).await;
    assert_eq!(cal["source"], "checkpoints");
    let w = &cal["walker"];
    assert!(w["step_a"].as_f64().unwrap() < 0.5, "{w}");
    assert_eq!(w["calibration"]["sessions"], 0, "{w}");
    assert!(mean_error(&srv, &key, &later).await < 0.8 * before);
    // A session with no data cannot calibrate.
    let empty = srv.session(&key, json!({})).await;
    assert_eq!(srv.post_json(&format!("/v1/walkers/{wid}/calibrate"), &key, json!({"session_id": empty})).await.status(), 409);
}

#[tokio::test]
async fn a_walkers_height_scales_its_step_lengths() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let tall = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "tall", "height_m": 1.96})).await, 201).await;
    assert_eq!(tall["height_m"], 1.96);
    let plain = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "plain"})).await, 201).await;
    assert!(plain["height_m"].is_null());
    let log = common::real("msft-indoor/site2/F8/path_data_files/5ddbb912c5b77e0006b17a4d.txt");
    let mut walked_by = Vec::new();
    for w in [&tall, &plain] {
        // MSFT logs have waypoints: each upload calibrates its own walker, which its own
        // track does not use, so the two differ by the height factor alone.
        let sid = srv.session(&key, json!({"walker_id": w["id"]})).await;
        srv.upload_gzip(&key, &sid, log.clone()).await;
        walked_by.push(walked(&srv, &key, &sid).await);
    }
    assert!((walked_by[0] / walked_by[1] - 1.96 / 1.75).abs() < 1e-6, "{walked_by:?}");
    // Nonsense heights name the field; `null` clears it.
    let p = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "cm", "height_m": 186})).await, 422).await;
    assert_eq!(p["field"], "height_m");
    let id = tall["id"].as_str().unwrap();
    let w = ok_json(srv.req(Method::PATCH, &format!("/v1/walkers/{id}"), Some(&key)).json(&json!({"name": "tall"})).send().await.unwrap(), 200).await;
    assert_eq!(w["height_m"], 1.96, "absent keeps it");
    let w = ok_json(srv.req(Method::PATCH, &format!("/v1/walkers/{id}"), Some(&key)).json(&json!({"height_m": null})).send().await.unwrap(), 200).await;
    assert!(w["height_m"].is_null(), "{w}");
}

async fn upload(srv: &TestServer, key: &str, wid: &str, name: &str) -> String {
    let sid = srv.session(key, json!({"walker_id": wid})).await;
    srv.upload_gzip(key, &sid, common::real(&format!("ipin2023/logs/{name}"))).await;
    // The upload is answered before its track is made: the background loop calibrates the
    // walker, then stores the track (so the row's being there means the calibration is too).
    for _ in 0..300 {
        let v = ok_json(srv.get(&format!("/v1/tracks?walker={wid}"), key).await, 200).await;
        if v["items"].as_array().unwrap().iter().any(|i| i["session_id"] == sid.as_str()) {
            return sid;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    panic!("the upload's track was not stored within 30 s");
}

async fn mean_error(srv: &TestServer, key: &str, sid: &str) -> f64 {
    ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), key).await, 200).await["evaluation"]["errors"]["mean"].as_f64().unwrap()
}
