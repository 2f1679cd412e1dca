//! `krok serve --demo`: the seeded session serves a real track at once, and a second start
//! reuses it (with a fresh key; the old one keeps working).

mod common;
use common::{TestServer, ok_json};

#[tokio::test]
async fn demo_session_has_a_track_and_survives_a_second_seed() {
    let srv = TestServer::start().await;
    let state = srv.running.as_ref().unwrap().state.clone();
    let d = krok_server::demo::seed(&state).await.unwrap();
    assert!(d.created);
    let report = ok_json(srv.get(&format!("/v1/sessions/{}/report", d.session_id), &d.key).await, 200).await;
    // The simulated FEL course: ~316 steps, back at the start within a few metres.
    let ev = &report["evaluation"];
    let steps = ev["steps"].as_u64().unwrap();
    assert!((300..=330).contains(&steps), "{report}");
    assert!(ev["end_error_m"].as_f64().unwrap() < 5.0, "{report}");
    // Started at the first checkpoint, so its floor: every checkpoint's floor is right.
    for c in ev["checkpoints"].as_array().unwrap() {
        assert_eq!(c["floor_error"], 0, "{c}");
    }
    // The staircase segments (checkpoints 1.2 m apart at a U-shaped stair's foot and head)
    // are compared with the simulator's true walked length, not the straight line.
    let segs = ev["segments"].as_array().unwrap();
    let stairs: Vec<_> = segs.iter().filter(|g| g["straight_m"].as_f64().unwrap() < 2.0).collect();
    assert_eq!(stairs.len(), 2, "{report}");
    for g in &stairs {
        assert_eq!((g["straight"].as_bool(), g["distance_basis"].as_str()), (Some(false), Some("walked")), "{g}");
        let walked = g["truth_walked_m"].as_f64().unwrap();
        assert!((20.0..80.0).contains(&walked), "{g}");
        let pct = g["distance_error_pct"].as_f64().unwrap();
        assert!((pct - 100.0 * (g["measured_m"].as_f64().unwrap() - walked) / walked).abs() < 1e-9, "{g}");
        assert_eq!(g["truth_m"], g["straight_m"], "the old field keeps its meaning");
    }
    let geo = ok_json(srv.get(&format!("/v1/sessions/{}/track?format=geojson", d.session_id), &d.key).await, 200).await;
    assert_eq!(geo["type"], "FeatureCollection");

    // The listing shows the walk at a glance, computed at seeding (no track is made per list).
    let list = ok_json(srv.get("/v1/sessions", &d.key).await, 200).await;
    let sum = &list["items"][0]["summary"];
    assert_eq!(sum["steps"].as_u64(), Some(steps), "{list}");
    assert!((sum["distance_m"].as_f64().unwrap() - ev["walked_m"].as_f64().unwrap()).abs() < 1.0, "{list}");
    assert!((150.0..200.0).contains(&sum["duration_s"].as_f64().unwrap()), "{list}");
    assert_eq!(sum["walker"], "demo walker");
    assert_eq!(sum["checkpoints"], 4);
    assert!((sum["error_end_m"].as_f64().unwrap() - ev["end_error_m"].as_f64().unwrap()).abs() < 1e-9, "{list}");
    assert!((sum["error_median_m"].as_f64().unwrap() - ev["errors"]["median"].as_f64().unwrap()).abs() < 1e-9, "{list}");
    // The simulator's clock is Unix time: 2017-05-04, the session's file prefix.
    assert!(sum["start_utc"].as_str().unwrap().starts_with("2017-05-04T"), "{list}");
    assert_eq!(sum["rev"], list["items"][0]["rev"]);

    let again = krok_server::demo::seed(&state).await.unwrap();
    assert!(!again.created);
    assert_eq!(again.session_id, d.session_id);
    assert_ne!(again.key, d.key);
    ok_json(srv.get(&format!("/v1/sessions/{}", d.session_id), &d.key).await, 200).await;
    // The demo tenant's key sees nothing of other tenants: a fresh tenant's session is a 404.
    let other = srv.tenant("other").await;
    let sid = srv.session(&other, serde_json::json!({"device": "x"})).await;
    assert_eq!(srv.get(&format!("/v1/sessions/{sid}"), &d.key).await.status(), 404);
}
