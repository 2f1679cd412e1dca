//! Correction strategies over the API: `?strategy=` on tracks and reports, GNSS verdicts in
//! the report, and strategies in batch evaluations.

mod common;
use common::{TestServer, ok_json};
use reqwest::Method;
use serde_json::json;

fn ipin() -> Vec<u8> {
    common::real("ipin2023/logs/IPIN2023_T3_TrainingTrial04_repetition03.txt")
}

#[tokio::test]
async fn strategies_change_the_track_and_the_report_lists_gnss_verdicts() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let sid = srv.session(&key, json!({"device": "phone"})).await;
    srv.upload_gzip(&key, &sid, ipin()).await;
    let report = |s: &'static str| {
        let srv = &srv;
        let key = key.clone();
        let sid = sid.clone();
        async move { ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy={s}"), &key).await, 200).await }
    };
    let pdr = report("pdr").await;
    let cps = report("checkpoints").await;
    let fused = report("fused").await;
    let both = report("fused%2Bcheckpoints").await;
    assert_eq!(cps["strategy"], "checkpoints");
    assert_eq!(both["strategy"], "fused+checkpoints");
    let med = |v: &serde_json::Value| v["evaluation"]["errors"]["median"].as_f64().unwrap();
    // Every checkpoint used: the track passes through them.
    assert!(med(&cps) < 0.5 && med(&cps) < med(&pdr), "checkpoints {} vs pdr {}", med(&cps), med(&pdr));
    // Every raw fix is listed with its verdict; IPIN logs each fix twice, so some are
    // rejected as duplicates.
    let fixes = fused["gnss_fixes"].as_array().unwrap();
    assert!(!fixes.is_empty());
    assert!(fixes.iter().any(|f| f["used"] == true));
    assert!(fixes.iter().any(|f| f["used"] == false && !f["reason"].is_null()), "{fixes:?}");
    // The `pdr` track is exactly the PDR track (CSV identical with and without the parameter).
    let a = srv.get(&format!("/v1/sessions/{sid}/track?format=csv"), &key).await.text().await.unwrap();
    let b = srv.get(&format!("/v1/sessions/{sid}/track?format=csv&strategy=pdr"), &key).await.text().await.unwrap();
    assert_eq!(a, b);
    let c = srv.get(&format!("/v1/sessions/{sid}/track?format=csv&strategy=gnss"), &key).await.text().await.unwrap();
    assert_ne!(a, c);
    // No radio maps on the server: wifi is refused with a reason; unknown strategies are 400.
    let p = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?strategy=wifi"), &key).await, 422).await;
    assert_eq!(p["field"], "strategy");
    assert_eq!(srv.get(&format!("/v1/sessions/{sid}/track?strategy=magic"), &key).await.status(), 400);
    // A batch evaluation over strategies.
    let job =
        ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [sid], "strategies": ["pdr", "gnss", "checkpoints"], "systems": ["b"]})).await, 202)
            .await;
    let v = srv.evaluation_finished(&key, job["id"].as_str().unwrap()).await;
    assert_eq!(v["status"], "done", "{v}");
    let names: Vec<&str> = v["groups"].as_array().unwrap().iter().map(|g| g["strategy"].as_str().unwrap()).collect();
    assert_eq!(names, ["pdr", "gnss", "checkpoints"]);
}

/// `plan` map-matches to the floor plan stored for the session's site and floor; without one
/// it is a 422 naming the field.
#[tokio::test]
async fn plan_strategy_uses_the_floor_plan_of_the_sessions_floor() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let dir = "msft-indoor/site2/F8";
    let sid = srv.session(&key, json!({"device": "oppo", "site": "site2", "floor": "F8"})).await;
    let log = common::real(&format!("{dir}/path_data_files/5dd5f976d48f840006f14b95.txt"));
    srv.upload_gzip(&key, &sid, log).await;
    let p = ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy=plan"), &key).await, 422).await;
    assert_eq!(p["field"], "strategy");
    let declination = |j: serde_json::Value| j["diagnostics"]["declination_deg"].as_f64();
    // Local metres and no plan: nothing says where on Earth this is, so magnetic headings.
    assert_eq!(declination(ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await), None);
    // floor_info.json: 236.71 × 219.75 m, so the plan is in the waypoints' frame.
    let url = "/v1/sites/site2/floors/F8/plan?width_m=236.71181213998395&height_m=219.74676479990106";
    let plan = common::real_text(&format!("{dir}/geojson_map.json"));
    let r = srv.req(Method::PUT, url, Some(&key)).header("content-type", "application/geo+json").body(plan).send().await.unwrap();
    assert_eq!(r.status(), 204);
    // The plan's coordinates place the site (Hangzhou): its declination, −5.7°, turns the headings.
    let d = declination(ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await);
    assert!(d.is_some_and(|d| (d + 5.7).abs() < 0.1), "declination {d:?}");
    let mean = |v: &serde_json::Value| v["evaluation"]["errors"]["mean"].as_f64().unwrap();
    let pdr = ok_json(srv.get(&format!("/v1/sessions/{sid}/report"), &key).await, 200).await;
    let plan = ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy=plan"), &key).await, 200).await;
    let fused = ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy=fused"), &key).await, 200).await;
    println!("mean error pdr {:.2} m, plan {:.2} m, fused {:.2} m", mean(&pdr), mean(&plan), mean(&fused));
    // Measured: pdr 9.41 m, plan 1.66 m (no radio map: fused = plan); with the plan stored
    // the headings take the declination at its site, −5.7° (before: pdr 7.77, plan 1.56 m:
    // this floor's field is turned ~9° west, which the declination no longer offsets).
    assert!(mean(&plan) < 2.1 && mean(&pdr) > 7.0, "pdr {} plan {}", mean(&pdr), mean(&plan));
    assert_eq!(mean(&fused), mean(&plan));
    // The report says what the walls did; a strategy without a plan has no such field.
    assert!(plan["walls"]["steps_constrained"].as_u64().unwrap() > 0, "{}", plan["walls"]);
    assert_eq!(plan["walls"]["steps_through_walls"], 0);
    // The walls do not shorten the walk (within 5 %).
    let (before, after) = (plan["walls"]["walked_before_m"].as_f64().unwrap(), plan["walls"]["walked_after_m"].as_f64().unwrap());
    assert!(before > 0.0 && (after / before - 1.0).abs() < 0.05, "{}", plan["walls"]);
    assert!(plan["walls"]["respreads"].is_u64(), "{}", plan["walls"]);
    // The floor's own plan: every step on it, and the walk agrees with it (full trust).
    let w = &plan["walls"];
    assert!(w["steps_on_plan"].as_u64().unwrap() > 0 && w["steps_contradicted"].as_u64().unwrap() < w["steps_on_plan"].as_u64().unwrap(), "{w}");
    assert_eq!(w["plan_trust"], 1.0, "{w}");
    assert!(pdr.get("walls").is_none());
    // Parsed plans are cached by version: a plan replaced (within the same millisecond or
    // not) is the one used next; a points-only plan has no walls to match against.
    let points = r#"{"type":"MultiPoint","coordinates":[[1,2],[3,4]]}"#;
    let put = |body: String| srv.req(Method::PUT, url, Some(&key)).header("content-type", "application/geo+json").body(body).send();
    assert_eq!(put(points.to_string()).await.unwrap().status(), 204);
    ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy=plan"), &key).await, 422).await;
    assert_eq!(put(common::real_text(&format!("{dir}/geojson_map.json"))).await.unwrap().status(), 204);
    let again = ok_json(srv.get(&format!("/v1/sessions/{sid}/report?strategy=plan"), &key).await, 200).await;
    assert_eq!(mean(&again), mean(&plan));
}
