//! Tracks stored in the database (issue 13): served from the table after a restart, made
//! stale by new data or another engine version and refreshed in the background, and queried
//! across sessions (place, walker, time, bbox, pages) and per walker at a time.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};
use std::time::Duration;

/// Unix time of the sessions' clocks' zero.
const O: f64 = 1_700_000_000.0;

/// `n` steps every 0.5 s from `t0` (session clock) heading 41.5°, with the compass to match.
fn batch(seq: u64, t0: f64, n: usize, offset: f64) -> Value {
    json!({"seq": seq, "clock_unix_offset_s": offset,
        "steps": (1..=n).map(|k| json!({"t": t0 + 0.5 * k as f64})).collect::<Vec<_>>(),
        "azimuth": (0..=(n * 5 / 2 + 1)).map(|k| json!({"t": t0 + 0.1 + 0.2 * k as f64, "azimuth_deg": 41.5})).collect::<Vec<_>>()})
}

/// A live session with one batch of 20 steps from t = 5 s; its id.
async fn live(srv: &TestServer, key: &str, fields: Value, offset: f64) -> String {
    let mut body = json!({"start_lat": 49.2, "start_lon": 16.6});
    for (k, v) in fields.as_object().expect("object") {
        body[k] = v.clone();
    }
    let sid = srv.session(key, body).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), key, batch(1, 5.0, 20, offset)).await, 200).await;
    sid
}

async fn metric(srv: &TestServer, name: &str) -> u64 {
    let m = srv.req(Method::GET, "/metrics", None).send().await.expect("metrics").text().await.expect("body");
    m.lines().find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse().ok())).unwrap_or_else(|| panic!("no {name} in {m}"))
}

/// Status and body.
async fn got(srv: &TestServer, path: &str, key: &str) -> (u16, String) {
    let r = srv.get(path, key).await;
    (r.status().as_u16(), r.text().await.expect("body"))
}

async fn text(srv: &TestServer, path: &str, key: &str) -> String {
    let r = srv.get(path, key).await;
    assert_eq!(r.status(), 200, "{path}");
    r.text().await.expect("body")
}

/// `/v1/tracks?{q}` until `done` holds of it (10 s at most).
async fn tracks_until(srv: &TestServer, key: &str, q: &str, done: impl Fn(&Value) -> bool) -> Value {
    for _ in 0..100 {
        let v = ok_json(srv.get(&format!("/v1/tracks?{q}"), key).await, 200).await;
        if done(&v) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("/v1/tracks?{q} never got there");
}

fn ids(v: &Value) -> Vec<String> {
    v["items"].as_array().expect("items").iter().map(|i| i["session_id"].as_str().expect("id").to_string()).collect()
}

#[tokio::test]
async fn a_served_track_after_a_restart_comes_from_the_table() {
    let srv = TestServer::start().await;
    let key = srv.tenant("restart").await;
    let sid = live(&srv, &key, json!({"device": "p"}), O).await;
    // An uploaded log too (its track is stored at upload).
    let up = srv.session(&key, json!({"device": "p", "start_lat": 52.0, "start_lon": 4.0})).await;
    let zip = native_zip("walk", 1_700_000_000_000_000_000, 30, 80, &[]);
    ok_json(srv.upload_log(&key, &up, "application/zip", zip).await, 200).await;
    let paths = [
        format!("/v1/sessions/{sid}/track?format=json"),
        format!("/v1/sessions/{sid}/track?format=gpx"),
        format!("/v1/sessions/{sid}/track?format=geojson&strategy=gnss"),
        // No checkpoints: the stored report says it cannot be scored (422).
        format!("/v1/sessions/{sid}/report"),
        format!("/v1/sessions/{up}/track?format=csv"),
        format!("/v1/sessions/{up}/track?format=gpx&system=a"),
    ];
    let mut before = Vec::new();
    for p in &paths {
        before.push(got(&srv, p, &key).await);
    }
    assert!(
        before.iter().filter(|b| b.0 == 200).count() == 5 && before[3].0 == 422,
        "{:?}",
        before.iter().map(|b| (b.0, b.1.chars().take(200).collect::<String>())).collect::<Vec<_>>()
    );
    // Three rows: the live default (json, gpx and the report share it) and its gnss track,
    // the upload's default (system a).
    assert!(metric(&srv, "krok_tracks_stored_total").await >= 3);

    let srv = srv.restart().await;
    for (p, b) in paths.iter().zip(&before) {
        assert_eq!(&got(&srv, p, &key).await, b, "{p} differs after the restart");
    }
    // Nothing was recomputed: every track came from the table (or the memory in front of it,
    // for a second format of the same row).
    assert_eq!(metric(&srv, "krok_tracks_computed_total").await, 0);
    assert_eq!(metric(&srv, "krok_tracks_stored_total").await, 0);
    assert!(metric(&srv, "krok_tracks_from_table_total").await >= 3);
}

#[tokio::test]
async fn new_batches_make_the_row_stale_and_it_is_refreshed_in_the_background() {
    let srv = TestServer::start().await;
    let key = srv.tenant("stale").await;
    let sid = live(&srv, &key, json!({"site": "hq"}), O).await;
    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert_eq!(j["track"]["points"].as_array().expect("points").len(), 21);
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(2, 15.0, 10, O)).await, 200).await;
    // `/v1/tracks` only reads the table: the longer track there was made by the refresh loop.
    let v = tracks_until(&srv, &key, "site=hq", |v| v["items"][0]["points_total"] == 31).await;
    let it = &v["items"][0];
    assert_eq!((it["stale"].clone(), it["rev"].clone()), (json!(false), it["session_rev"].clone()), "{it}");
    assert_eq!(it["t_end"], json!(O + 20.0));
    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert_eq!(j["track"]["points"].as_array().expect("points").len(), 31);
    // A deleted batch too.
    let r = srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/2"), Some(&key)).send().await.expect("delete");
    assert_eq!(r.status(), 204);
    tracks_until(&srv, &key, "site=hq", |v| v["items"][0]["points_total"] == 21 && v["items"][0]["stale"] == false).await;
    // A floor plan of the site: its sessions' rows are stale and recomputed.
    let stored = metric(&srv, "krok_tracks_stored_total").await;
    let plan = r#"{"type":"Polygon","coordinates":[[[0,0],[10,0],[10,5],[0,0]]]}"#;
    let r =
        srv.req(Method::PUT, "/v1/sites/hq/floors/F1/plan", Some(&key)).header("content-type", "application/geo+json").body(plan).send().await.expect("plan");
    assert_eq!(r.status(), 204);
    for _ in 0..100 {
        if metric(&srv, "krok_tracks_stored_total").await > stored {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(metric(&srv, "krok_tracks_stored_total").await > stored, "recomputed after the plan changed");
    tracks_until(&srv, &key, "site=hq", |v| v["items"][0]["stale"] == false).await;
    // A deleted session's rows go with it.
    let r = srv.req(Method::DELETE, &format!("/v1/sessions/{sid}"), Some(&key)).send().await.expect("delete");
    assert_eq!(r.status(), 204);
    assert!(ids(&ok_json(srv.get("/v1/tracks", &key).await, 200).await).is_empty());
}

#[tokio::test]
async fn a_growing_live_session_is_refreshed_in_the_background_at_most_every_interval() {
    let dir = tempfile::tempdir().expect("dir");
    let srv = TestServer::start_with(dir, |c| krok_server::Config { live_track_refresh: Duration::from_secs(3600), ..c }).await;
    let key = srv.tenant("interval").await;
    let sid = live(&srv, &key, json!({"site": "hq"}), O).await;
    // The first row is made at once (no row yet is not "growing").
    tracks_until(&srv, &key, "site=hq", |v| v["items"][0]["points_total"] == 21).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(2, 15.0, 10, O)).await, 200).await;
    // Past the debounce, the loop has looked and left the row as it was: stale, one rev behind.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let v = ok_json(srv.get("/v1/tracks?site=hq", &key).await, 200).await;
    let it = &v["items"][0];
    assert_eq!((it["points_total"].clone(), it["stale"].clone()), (json!(21), json!(true)), "{it}");
    // A request for the track is always up to date, and stores what it computed.
    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert_eq!(j["track"]["points"].as_array().expect("points").len(), 31);
    let v = ok_json(srv.get("/v1/tracks?site=hq", &key).await, 200).await;
    assert_eq!((v["items"][0]["points_total"].clone(), v["items"][0]["stale"].clone()), (json!(31), json!(false)));
}

#[tokio::test]
async fn rows_of_another_engine_version_are_recomputed() {
    let srv = TestServer::start().await;
    let key = srv.tenant("engine").await;
    let sid = live(&srv, &key, json!({"site": "hq"}), O).await;
    let before = text(&srv, &format!("/v1/sessions/{sid}/track?format=csv"), &key).await;
    let dir = srv.dir.path().to_path_buf();
    let srv = srv.restart().await;
    // As if an older server had written the row (the same SQL on either backend).
    let url = common::database_url(&dir);
    let (set, get) = ("UPDATE tracks SET engine_version = '0.0.1-old'", "SELECT engine_version FROM tracks");
    let n = if common::on_postgres() {
        let pool = sqlx::PgPool::connect(&url).await.expect("db");
        sqlx::query(set).execute(&pool).await.expect("update").rows_affected()
    } else {
        let pool = sqlx::SqlitePool::connect(&url).await.expect("db");
        sqlx::query(set).execute(&pool).await.expect("update").rows_affected()
    };
    assert_eq!(n, 1);
    let v = ok_json(srv.get("/v1/tracks?site=hq", &key).await, 200).await;
    assert_eq!(ids(&v), vec![sid.clone()]);
    tracks_until(&srv, &key, "site=hq", |v| v["items"][0]["stale"] == false).await;
    let version: String = if common::on_postgres() {
        sqlx::query_scalar(get).fetch_one(&sqlx::PgPool::connect(&url).await.expect("db")).await.expect("row")
    } else {
        sqlx::query_scalar(get).fetch_one(&sqlx::SqlitePool::connect(&url).await.expect("db")).await.expect("row")
    };
    assert_ne!(version, "0.0.1-old");
    assert!(metric(&srv, "krok_tracks_computed_total").await >= 1, "the row was recomputed");
    assert_eq!(text(&srv, &format!("/v1/sessions/{sid}/track?format=csv"), &key).await, before);
}

#[tokio::test]
async fn tracks_are_queried_across_sessions_by_place_walker_time_and_bbox() {
    let srv = TestServer::start().await;
    let key = srv.tenant("query").await;
    let other = srv.tenant("query-other").await;
    let w1: Value = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "ann"})).await, 201).await;
    let w2: Value = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "bob"})).await, 201).await;
    let (w1, w2) = (w1["id"].as_str().expect("id").to_string(), w2["id"].as_str().expect("id").to_string());
    let s1 = live(&srv, &key, json!({"walker_id": w1, "site": "hq", "floor": "2", "device": "p1"}), O).await;
    let s2 = live(&srv, &key, json!({"walker_id": w2, "site": "hq", "floor": "3", "device": "p2"}), O + 1000.0).await;
    let s3 = live(&srv, &key, json!({"walker_id": w1, "site": "lab", "floor": "2", "start_lat": 10.0, "start_lon": 10.0}), O + 2000.0).await;
    let theirs = live(&srv, &other, json!({"site": "hq", "floor": "2"}), O).await;
    // Stored by the refresh loop (nothing asked for the tracks).
    tracks_until(&srv, &key, "", |v| v["items"].as_array().is_some_and(|a| a.len() == 3)).await;
    tracks_until(&srv, &other, "", |v| v["items"].as_array().is_some_and(|a| a.len() == 1)).await;

    let q = |q: &str| {
        let q = q.to_string();
        let (srv, key) = (&srv, &key);
        async move { ok_json(srv.get(&format!("/v1/tracks?{q}"), key).await, 200).await }
    };
    assert_eq!(ids(&q("site=hq").await), vec![s1.clone(), s2.clone()]);
    assert_eq!(ids(&q("site=hq&floor=2").await), vec![s1.clone()]);
    assert_eq!(ids(&q(&format!("walker={w1}")).await), vec![s1.clone(), s3.clone()]);
    assert_eq!(ids(&q("device=p2").await), vec![s2.clone()]);
    // Another tenant's session at the same place never shows, and it sees only its own.
    let v = ok_json(srv.get("/v1/tracks?site=hq&floor=2", &other).await, 200).await;
    assert_eq!(ids(&v), vec![theirs.clone()]);

    // A time window: s2's walk (O+1005 … O+1015), clipped to 1008–1010.
    let v = q(&format!("from={}&to={}", O + 1008.0, O + 1010.0)).await;
    assert_eq!(ids(&v), vec![s2.clone()]);
    let pts = v["items"][0]["points"].as_array().expect("points");
    assert_eq!(pts.len(), 5, "steps at 1008, 1008.5 … 1010: {pts:?}");
    assert!(pts.iter().all(|p| p["unix"].as_f64().is_some_and(|u| (O + 1008.0..=O + 1010.0).contains(&u))));
    assert_eq!(v["items"][0]["points_total"], 21);
    // RFC 3339 works as well: 2023-11-14T22:13:20Z is O.
    assert_eq!(ids(&q("from=2023-11-14T22:13:20Z&to=2023-11-14T22:13:30Z").await), vec![s1.clone()]);
    // A bbox around s3's start (10°N 10°E), and one where nothing walked.
    assert_eq!(ids(&q("bbox=9.99,9.99,10.01,10.01").await), vec![s3.clone()]);
    assert!(ids(&q("bbox=0,0,1,1").await).is_empty());
    // A straight walk simplifies to its ends.
    let v = q("site=lab&simplify=0.5").await;
    assert_eq!(v["items"][0]["points"].as_array().expect("points").len(), 2, "{v}");
    assert_eq!(q("site=lab").await["items"][0]["points"].as_array().expect("points").len(), 21);

    // Pages.
    let p1 = q("limit=2").await;
    assert_eq!(ids(&p1), vec![s1.clone(), s2.clone()]);
    let cursor = p1["next_cursor"].as_str().expect("a next page").to_string();
    let p2 = q(&format!("limit=2&cursor={cursor}")).await;
    assert_eq!(ids(&p2), vec![s3.clone()]);
    assert!(p2.get("next_cursor").is_none(), "{p2}");

    // Where was a walker at T.
    let p = ok_json(srv.get(&format!("/v1/walkers/{w1}/position?t={}", O + 10.25), &key).await, 200).await;
    assert_eq!(p["session_id"], json!(s1));
    assert_eq!((p["site"].clone(), p["floor"].clone()), (json!("hq"), json!("2")));
    let (lat, lon) = (p["position"]["lat"].as_f64().expect("lat"), p["position"]["lon"].as_f64().expect("lon"));
    assert!(lat > 49.2 && lon > 16.6 && lat < 49.201, "walking north-east from the start: {p}");
    // Halfway between the steps at 10 and 10.5 s.
    let v = q(&format!("walker={w1}&from={}&to={}", O + 10.0, O + 10.5)).await;
    let pts = v["items"][0]["points"].as_array().expect("points");
    let mid = (pts[0]["east_m"].as_f64().expect("e") + pts[1]["east_m"].as_f64().expect("e")) / 2.0;
    assert!((p["position"]["east_m"].as_f64().expect("e") - mid).abs() < 1e-9, "{p} vs {pts:?}");
    let p = ok_json(srv.get(&format!("/v1/walkers/{w1}/position?t={}", O + 2010.0), &key).await, 200).await;
    assert_eq!(p["session_id"], json!(s3));
    // Nobody's track covers T, another tenant's walker, no or a bad `t`.
    problem(srv.get(&format!("/v1/walkers/{w1}/position?t={}", O + 1010.0), &key).await, 404).await;
    problem(srv.get(&format!("/v1/walkers/{w2}/position?t={}", O + 1010.0), &other).await, 404).await;
    assert_eq!(problem(srv.get(&format!("/v1/walkers/{w1}/position"), &key).await, 400).await["field"], "t");
    assert_eq!(problem(srv.get(&format!("/v1/walkers/{w1}/position?t=soon"), &key).await, 400).await["field"], "t");
}

#[tokio::test]
async fn bad_track_query_parameters_are_named() {
    let srv = TestServer::start().await;
    let key = srv.tenant("bad").await;
    for (q, field) in [
        ("limit=0", "limit"),
        ("limit=many", "limit"),
        ("cursor=-1", "cursor"),
        ("from=yesterday", "from"),
        ("to=NaN", "to"),
        ("from=1700000100&to=1700000000", "to"),
        ("bbox=1,2,3", "bbox"),
        ("bbox=10,0,1,1", "bbox"),
        ("bbox=0,-91,1,1", "bbox"),
        ("simplify=-1", "simplify"),
    ] {
        let p = problem(srv.get(&format!("/v1/tracks?{q}"), &key).await, 400).await;
        assert_eq!(p["field"], field, "{q}: {p}");
    }
    problem(srv.req(Method::GET, "/v1/tracks", None).send().await.expect("request"), 401).await;
}

#[tokio::test]
async fn a_walker_profile_change_recomputes_its_sessions_tracks() {
    let srv = TestServer::start().await;
    let key = srv.tenant("profile").await;
    let w: Value = ok_json(srv.post_json("/v1/walkers", &key, json!({"name": "cy", "height_m": 1.6})).await, 201).await;
    let wid = w["id"].as_str().expect("id").to_string();
    live(&srv, &key, json!({"walker_id": wid}), O).await;
    let q = format!("walker={wid}");
    let east = |v: &Value| v["items"][0]["points"].as_array().and_then(|p| p.last()).and_then(|p| p["east_m"].as_f64());
    let v = tracks_until(&srv, &key, &q, |v| east(v).is_some()).await;
    let before = east(&v).expect("a point");
    let r = srv.req(Method::PATCH, &format!("/v1/walkers/{wid}"), Some(&key)).json(&json!({"height_m": 2.0})).send().await.expect("patch");
    assert_eq!(r.status(), 200);
    // Taller: longer steps, in the table without anyone asking for the track.
    let v = tracks_until(&srv, &key, &q, |v| east(v).is_some_and(|e| e > before * 1.1) && v["items"][0]["stale"] == false).await;
    assert!(east(&v).expect("a point") > before, "{v}");
}

/// Upload the small native walk to a new session at site `site`; its id.
async fn upload_walk(srv: &TestServer, key: &str, site: &str) -> String {
    let up = srv.session(key, json!({"device": "p", "site": site, "start_lat": 52.0, "start_lon": 4.0})).await;
    let zip = native_zip("walk", 1_700_000_000_000_000_000, 30, 80, &[]);
    ok_json(srv.upload_log(key, &up, "application/zip", zip).await, 200).await;
    up
}

#[tokio::test]
async fn an_upload_is_answered_before_its_track_is_made_and_a_worker_stores_it() {
    // No jobs here: nothing but a request would compute the track.
    let srv = TestServer::start_with(tempfile::tempdir().expect("dir"), |c| krok_server::Config { evaluation_workers: 0, ..c }).await;
    let key = srv.tenant("queued").await;
    let up = upload_walk(&srv, &key, "lab").await;
    // Longer than the refresh loop's debounce: had anything here computed it, it would have.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(metric(&srv, "krok_tracks_computed_total").await, 0);
    assert_eq!(metric(&srv, "krok_tracks_stored_total").await, 0);
    let s = ok_json(srv.get(&format!("/v1/sessions/{up}"), &key).await, 200).await;
    assert!(s.get("summary").is_none() && s["rev"] == 1, "{s}");
    assert_eq!(ids(&ok_json(srv.get("/v1/tracks?site=lab", &key).await, 200).await), Vec::<String>::new());

    // A worker on the same database computes and stores it.
    let dir = srv.dir.path().to_path_buf();
    let worker = krok_server::start_worker(krok_server::Config { evaluation_workers: 1, worker_metrics_addr: Some("127.0.0.1:0".into()), ..config(&dir) })
        .await
        .expect("worker starts");
    let v = tracks_until(&srv, &key, "site=lab", |v| ids(v) == [up.clone()]).await;
    assert_eq!((v["items"][0]["points_total"].as_i64(), v["items"][0]["rev"].as_i64()), (Some(31), Some(1)), "{v}");
    let s = ok_json(srv.get(&format!("/v1/sessions/{up}"), &key).await, 200).await;
    assert_eq!((s["summary"]["rev"].as_i64(), s["summary"]["steps"].as_i64()), (Some(1), Some(30)), "{s}");
    // The worker says so on its own /metrics; its /healthz answers.
    let base = format!("http://{}", worker.metrics_addr.expect("metrics address"));
    let m = reqwest::get(format!("{base}/metrics")).await.expect("worker metrics").text().await.expect("body");
    let count =
        |name: &str| m.lines().find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse::<u64>().ok())).unwrap_or_else(|| panic!("no {name} in {m}"));
    assert!(count("krok_tracks_computed_total") >= 1 && count("krok_tracks_stored_total") >= 1, "{m}");
    assert_eq!(reqwest::get(format!("{base}/healthz")).await.expect("healthz").text().await.expect("body"), "ok\n");
    // This server serves the worker's row, computing nothing.
    let (status, _) = got(&srv, &format!("/v1/sessions/{up}/track?format=json"), &key).await;
    assert_eq!(status, 200);
    assert_eq!(metric(&srv, "krok_tracks_computed_total").await, 0);
    assert_eq!(metric(&srv, "krok_tracks_from_table_total").await, 1);
    worker.stop().await;
}

#[tokio::test]
async fn where_jobs_run_a_fresh_uploads_track_is_stored_within_a_moment() {
    let srv = TestServer::start().await;
    let key = srv.tenant("fresh").await;
    let up = upload_walk(&srv, &key, "hall").await;
    let answered = std::time::Instant::now();
    tracks_until(&srv, &key, "site=hall", |v| ids(v) == [up.clone()]).await;
    let took = answered.elapsed();
    eprintln!("upload answered → its track in the table after {took:?}");
    // The refresh loop's idle pass is every 5 s: within that is the upload waking it.
    assert!(took < Duration::from_secs(3), "{took:?}");
    // A request meanwhile would have computed it on demand; none came.
    assert_eq!(metric(&srv, "krok_tracks_from_table_total").await, 0);
}
