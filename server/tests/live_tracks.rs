//! A live session's default track extended from its new batches only (issue 13): after each
//! round of batches the served track is the one computed whole from all of them, and the
//! metrics say which path made it.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};

const T0: f64 = 1_700_000_000.0;

/// Second `i` of a walk as a batch: two steps (none in a 3 s pause every 100 s), azimuth at
/// 20 Hz turning every minute, pressure at 5 Hz (a storey up at 200 s), a GNSS fix.
fn batch(i: usize) -> Value {
    let t = T0 + i as f64;
    let steps: Vec<Value> = if i % 100 >= 97 { vec![] } else { vec![json!({"t": t + 0.013}), json!({"t": t + 0.537})] };
    let azimuth: Vec<Value> = (0..20)
        .map(|k| json!({"t": t + k as f64 * 0.05 + 0.002, "azimuth_deg": 40.0 + 90.0 * ((i / 60) % 4) as f64 + ((i * 20 + k) % 11) as f64 * 0.7 - 3.0}))
        .collect();
    let pressure: Vec<Value> =
        (0..5).map(|k| json!({"t": t + k as f64 * 0.2, "hpa": 985.12 - if i >= 200 { 0.4 } else { 0.0 } + ((i * 5 + k) % 5) as f64 * 0.01})).collect();
    let gnss = vec![json!({"t": t + 0.12, "lat": 49.2 + i as f64 * 1e-5, "lon": 16.6 + i as f64 * 1e-5, "accuracy_m": 8.0, "provider": "gps"})];
    json!({"seq": i + 1, "steps": steps, "azimuth": azimuth, "pressure": pressure, "gnss": gnss})
}

async fn metric(srv: &TestServer, name: &str) -> u64 {
    let m = srv.req(Method::GET, "/metrics", None).send().await.expect("metrics").text().await.expect("body");
    m.lines()
        .find_map(|l| l.strip_prefix(name).and_then(|v| v.strip_prefix(' ')).and_then(|v| v.trim().parse().ok()))
        .unwrap_or_else(|| panic!("no {name} in {m}"))
}

async fn text(srv: &TestServer, path: &str, key: &str) -> String {
    let r = srv.get(path, key).await;
    assert_eq!(r.status(), 200, "{path}");
    r.text().await.expect("body")
}

/// The track of `batches` computed whole: posted to a session of their own on `Ref`, a
/// server that runs no background refresh, and asked for as `system=a` only (the pipeline run
/// on the session rebuilt from every batch, never the live path), as JSON and CSV.
struct Ref {
    srv: TestServer,
    key: String,
}

async fn whole(r: &Ref, batches: &[Value]) -> (String, String) {
    let (srv, key) = (&r.srv, r.key.as_str());
    let sid = srv.session(key, json!({"device": "ref", "start_lat": 49.2, "start_lon": 16.6})).await;
    for b in batches {
        ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), key, b.clone()).await, 200).await;
    }
    (
        text(srv, &format!("/v1/sessions/{sid}/track?format=json&system=a"), key).await,
        text(srv, &format!("/v1/sessions/{sid}/track?format=csv&system=a"), key).await,
    )
}

/// The default track of `sid` (extended where it can be) is the whole track of `batches`
/// (the same JSON and CSV); its CSV's lines.
async fn assert_track_is_whole(srv: &TestServer, key: &str, sid: &str, r: &Ref, batches: &[Value], what: &str) -> usize {
    let served = text(srv, &format!("/v1/sessions/{sid}/track?format=json"), key).await;
    let served_csv = text(srv, &format!("/v1/sessions/{sid}/track?format=csv"), key).await;
    let (json, csv) = whole(r, batches).await;
    assert_eq!(served, json, "{what}");
    assert_eq!(served_csv, csv, "{what}");
    served_csv.lines().count()
}

#[tokio::test]
async fn a_live_track_extended_round_by_round_is_the_whole_track() {
    let srv = TestServer::start().await;
    let key = srv.tenant("rounds").await;
    let refsrv = TestServer::start_with(tempfile::tempdir().expect("dir"), |c| krok_server::Config { evaluation_workers: 0, ..c }).await;
    let r = Ref { key: refsrv.tenant("whole").await, srv: refsrv };
    let sid = srv.session(&key, json!({"device": "p", "start_lat": 49.2, "start_lon": 16.6})).await;
    let url = format!("/v1/sessions/{sid}/batches");
    // What the session holds, in the order posted.
    let mut posted: Vec<Value> = Vec::new();
    let (ext0, whole0) = (metric(&srv, "krok_live_tracks_extended_total").await, metric(&srv, "krok_live_tracks_recomputed_total").await);
    assert_eq!((ext0, whole0), (0, 0));
    let mut at = 0;
    let mut lines = 0;
    for (round, n) in [60usize, 1, 10, 100, 3, 126].into_iter().enumerate() {
        for i in at..at + n {
            ok_json(srv.post_json(&url, &key, batch(i)).await, 200).await;
            posted.push(batch(i));
        }
        at += n;
        let now = assert_track_is_whole(&srv, &key, &sid, &r, &posted, &format!("round {round}, {at} batches")).await;
        assert!(now > lines, "round {round}: the track grew ({lines} -> {now} lines)");
        lines = now;
    }
    let extended = metric(&srv, "krok_live_tracks_extended_total").await;
    let recomputed = metric(&srv, "krok_live_tracks_recomputed_total").await;
    // The first round has no state to extend (the refresh loop may have raced the request
    // for it once); every later round extends it.
    assert!((1..=2).contains(&recomputed), "recomputed {recomputed}");
    assert!(extended >= 5, "extended {extended}");

    // A batch of a seq before the last (a phone catching up) is not extended from: computed whole.
    let late = {
        let mut b = batch(at + 1);
        b["seq"] = json!(at + 3);
        b
    };
    ok_json(srv.post_json(&url, &key, late.clone()).await, 200).await;
    posted.push(late);
    assert_track_is_whole(&srv, &key, &sid, &r, &posted, "before the late batch").await;
    let mut b = batch(at);
    b["seq"] = json!(at + 2);
    ok_json(srv.post_json(&url, &key, b.clone()).await, 200).await;
    posted.push(b);
    assert_track_is_whole(&srv, &key, &sid, &r, &posted, "after the late batch").await;
    assert!(metric(&srv, "krok_live_tracks_recomputed_total").await > recomputed, "the late batch made a whole recomputation");

    // A deleted batch too.
    let before = metric(&srv, "krok_live_tracks_recomputed_total").await;
    let deleted = srv.req(Method::DELETE, &format!("{url}/{}", at + 3), Some(&key)).send().await.expect("delete");
    assert!(deleted.status().is_success(), "{}", deleted.status());
    posted.retain(|b| b["seq"] != json!(at + 3));
    assert_track_is_whole(&srv, &key, &sid, &r, &posted, "after a deletion").await;
    assert!(metric(&srv, "krok_live_tracks_recomputed_total").await > before, "the deletion made a whole recomputation");

    // After a restart there is no state: the next round is computed whole, then extended again.
    let srv = srv.restart().await;
    for i in at + 3..at + 20 {
        ok_json(srv.post_json(&url, &key, batch(i)).await, 200).await;
        posted.push(batch(i));
    }
    assert_track_is_whole(&srv, &key, &sid, &r, &posted, "after a restart").await;
    let ext = metric(&srv, "krok_live_tracks_extended_total").await;
    for i in at + 20..at + 30 {
        ok_json(srv.post_json(&url, &key, batch(i)).await, 200).await;
        posted.push(batch(i));
    }
    assert_track_is_whole(&srv, &key, &sid, &r, &posted, "extended after a restart").await;
    assert!(metric(&srv, "krok_live_tracks_recomputed_total").await >= 1);
    assert!(metric(&srv, "krok_live_tracks_extended_total").await > ext);
}
