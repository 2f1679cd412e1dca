//! Live batches: idempotent by seq, any order, and the same track as uploading the same data
//! as one native-format log.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};
use std::io::Write;

const T0_NS: i64 = 1_700_000_000_000_000_000;

/// Seconds exactly as the native reader makes them from nanoseconds.
fn secs(ns: i64) -> f64 {
    ns.div_euclid(1_000_000_000) as f64 + ns.rem_euclid(1_000_000_000) as f64 * 1e-9
}

struct Walk {
    steps: Vec<i64>,
    azimuth: Vec<(i64, f64)>,
    pressure: Vec<(i64, f64)>,
    gnss: Vec<(i64, f64, f64)>,
    checkpoints: Vec<(i64, f64, f64, i32)>,
}

/// A minute's walk: north-east, then a turn to south-east, one floor up at the end.
fn walk() -> Walk {
    let steps: Vec<i64> = (1..=110).map(|k| T0_NS + k * 523_000_000 + (k % 3) * 7_000_000).collect();
    let azimuth = (0..1250)
        .map(|k| {
            let t = T0_NS + k * 50_000_000 + 3_000_000;
            let s = k as f64 / 1250.0;
            (t, if s < 0.5 { 40.0 + (k % 7) as f64 * 0.3 } else { 40.0 + (s - 0.5) * 180.0 })
        })
        .collect();
    let pressure = (0..310).map(|k| (T0_NS + k * 200_000_000, 985.12 - if k > 250 { 0.35 } else { 0.0 } + (k % 5) as f64 * 0.01)).collect();
    let gnss = (0..60).map(|k| (T0_NS + k * 1_000_000_000 + 120_000_000, 49.2 + k as f64 * 2e-5, 16.6 + k as f64 * 2e-5)).collect();
    let checkpoints = vec![(T0_NS, 49.2, 16.6, 0), (T0_NS + 58_000_000_000, 49.2003, 16.6006, 1)];
    Walk { steps, azimuth, pressure, gnss, checkpoints }
}

fn native_zip(w: &Walk) -> Vec<u8> {
    let mut files: Vec<(&str, String)> = Vec::new();
    let mut s = String::from("timestamp_ns,value\n");
    w.steps.iter().for_each(|t| s.push_str(&format!("{t},1.0\n")));
    files.push(("stepdetector", s));
    let mut s = String::from("timestamp_ns,azimuth_deg\n");
    w.azimuth.iter().for_each(|(t, a)| s.push_str(&format!("{t},{a}\n")));
    files.push(("orientation", s));
    let mut s = String::from("timestamp_ns,pressure_hpa\n");
    w.pressure.iter().for_each(|(t, p)| s.push_str(&format!("{t},{p}\n")));
    files.push(("pressure", s));
    let mut s = String::from("timestamp_ns,latitude,longitude,provider,accuracy_m\n");
    w.gnss.iter().for_each(|(t, la, lo)| s.push_str(&format!("{t},{la},{lo},gps,5\n")));
    files.push(("gnss", s));
    let mut s = String::from("timestamp_ns,latitude,longitude,floor\n");
    w.checkpoints.iter().for_each(|(t, la, lo, f)| s.push_str(&format!("{t},{la},{lo},{f}\n")));
    files.push(("checkpoints", s));
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut z = zip::ZipWriter::new(&mut buf);
    for (sensor, text) in files {
        z.start_file(format!("walk/2023-11-14--22-13-20-{sensor}.csv"), zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(text.as_bytes()).unwrap();
    }
    z.finish().unwrap();
    buf.into_inner()
}

/// The walk as `n` batches split by time (each stream's records in time order).
fn batches(w: &Walk, n: usize) -> Vec<Value> {
    let t_end = T0_NS + 65_000_000_000;
    let slot = |t: i64| (((t - T0_NS) as f64 / (t_end - T0_NS) as f64) * n as f64).floor().clamp(0.0, n as f64 - 1.0) as usize;
    let mut out: Vec<Value> = (0..n).map(|i| json!({"seq": i + 1, "steps": [], "azimuth": [], "pressure": [], "gnss": [], "checkpoints": []})).collect();
    let push = |out: &mut Vec<Value>, t: i64, k: &str, v: Value| out[slot(t)][k].as_array_mut().unwrap().push(v);
    for &t in &w.steps {
        push(&mut out, t, "steps", json!({"t": secs(t), "length_m": 0.7}));
    }
    for &(t, a) in &w.azimuth {
        push(&mut out, t, "azimuth", json!({"t": secs(t), "azimuth_deg": a}));
    }
    for &(t, p) in &w.pressure {
        push(&mut out, t, "pressure", json!({"t": secs(t), "hpa": p}));
    }
    for &(t, la, lo) in &w.gnss {
        push(&mut out, t, "gnss", json!({"t": secs(t), "lat": la, "lon": lo, "accuracy_m": 5.0, "provider": "gps"}));
    }
    for &(t, la, lo, f) in &w.checkpoints {
        push(&mut out, t, "checkpoints", json!({"t": secs(t), "lat": la, "lon": lo, "floor": f}));
    }
    out
}

#[tokio::test]
async fn batches_are_idempotent_and_order_free() {
    let srv = TestServer::start().await;
    let key = srv.tenant("live").await;
    let sid = srv.session(&key, json!({"device": "phone-1"})).await;
    let url = format!("/v1/sessions/{sid}/batches");
    let bs = batches(&walk(), 8);
    let per: Vec<u64> = bs.iter().map(|b| b["steps"].as_array().unwrap().len() as u64).collect();
    // Late batches first, then the rest, with replays in between.
    let order = [7usize, 2, 2, 0, 5, 1, 7, 3, 4, 6, 0];
    let mut seen = std::collections::HashSet::new();
    let mut total = 0;
    for &i in &order {
        let ack = ok_json(srv.post_json(&url, &key, bs[i].clone()).await, 200).await;
        let fresh = seen.insert(i);
        if fresh {
            total += per[i];
        }
        assert_eq!(ack["seq"], i as u64 + 1);
        assert_eq!(ack["duplicate"], !fresh);
        assert_eq!(ack["steps_total"], total);
    }
    assert_eq!(total, 110);
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["source"], "live");
    // The track follows late batches.
    let j = ok_json(srv.get(&format!("/v1/sessions/{sid}/track?format=json"), &key).await, 200).await;
    assert_eq!(j["track"]["points"].as_array().unwrap().len(), 111);
    assert_eq!(j["diagnostics"]["step_source"], "android step detector");
    // A live session takes no upload.
    let r = srv.req(Method::POST, &format!("/v1/sessions/{sid}/log"), Some(&key)).body(native_zip(&walk())).send().await.unwrap();
    problem(r, 409).await;
}

#[tokio::test]
async fn live_track_equals_uploaded_native_log() {
    let srv = TestServer::start().await;
    let key = srv.tenant("same").await;
    let w = walk();

    let up = srv.session(&key, json!({"device": "p"})).await;
    let r = srv
        .req(Method::POST, &format!("/v1/sessions/{up}/log?name=walk.zip"), Some(&key))
        .header("content-type", "application/zip")
        .body(native_zip(&w))
        .send()
        .await
        .unwrap();
    let rep = ok_json(r, 200).await;
    assert_eq!(rep["format"], "native", "{rep}");
    assert_eq!(rep["streams"]["step_events"], 110, "{rep}");

    let live = srv.session(&key, json!({"device": "p"})).await;
    let mut bs = batches(&w, 12);
    bs.reverse(); // arrival order must not matter
    for b in &bs {
        ok_json(srv.post_json(&format!("/v1/sessions/{live}/batches"), &key, b.clone()).await, 200).await;
    }

    for format in ["csv", "geojson", "gpx", "json"] {
        let a = srv.get(&format!("/v1/sessions/{up}/track?format={format}&system=a"), &key).await;
        assert_eq!(a.status(), 200, "{format}");
        let a = a.text().await.unwrap();
        let b = srv.get(&format!("/v1/sessions/{live}/track?format={format}&system=a"), &key).await.text().await.unwrap();
        assert_eq!(a, b, "{format} differs");
    }
    // Default system for step-only sessions is A, for both.
    let a = srv.get(&format!("/v1/sessions/{up}/track?format=csv"), &key).await.text().await.unwrap();
    let b = srv.get(&format!("/v1/sessions/{live}/track?format=csv"), &key).await.text().await.unwrap();
    assert_eq!(a, b);
    assert!(a.lines().count() == 112, "{a}");
    let ra = ok_json(srv.get(&format!("/v1/sessions/{up}/report"), &key).await, 200).await;
    let rb = ok_json(srv.get(&format!("/v1/sessions/{live}/report"), &key).await, 200).await;
    assert_eq!(ra["evaluation"], rb["evaluation"]);
}

/// A phone timing from app start sends `clock_unix_offset_s`, and a session created with
/// `start_alt_m` has absolute elevation: the GPX has both, the rest relative in extensions.
#[tokio::test]
async fn a_client_clock_offset_and_a_start_altitude_reach_the_exports() {
    let srv = TestServer::start().await;
    let key = srv.tenant("utc").await;
    let bad = srv.post_json("/v1/sessions", &key, json!({"device": "p", "start_alt_m": 1e9})).await;
    assert_eq!(problem(bad, 422).await["field"], "start_alt_m");
    let sid = srv.session(&key, json!({"device": "p", "start_lat": 49.2, "start_lon": 16.6, "start_alt_m": 250.0})).await;
    // Ten seconds from t = 5 s after app start, the pressure falling 0.12 hPa (~1 m up).
    let batch = json!({"seq": 1, "clock_unix_offset_s": 1_686_729_677.25,
        "steps": (1..=20).map(|k| json!({"t": 5.0 + 0.5 * k as f64})).collect::<Vec<_>>(),
        "azimuth": (0..52).map(|k| json!({"t": 5.0 + 0.2 * k as f64, "azimuth_deg": 41.5})).collect::<Vec<_>>(),
        "pressure": (0..=10).map(|k| json!({"t": 5.0 + k as f64, "hpa": 1000.0 - 0.012 * k as f64})).collect::<Vec<_>>()});
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch).await, 200).await;
    let gpx = srv.get(&format!("/v1/sessions/{sid}/track?format=gpx"), &key).await.text().await.unwrap();
    assert_eq!(gpx.matches("<trkpt").count(), 21, "{gpx}");
    assert_eq!(gpx.matches("<time>").count(), 22, "metadata and every point");
    // The start is the first azimuth sample (t = 5), 08:01:17.250 + 5 s.
    assert!(gpx.contains("<time>2023-06-14T08:01:22.250Z</time>"), "{gpx}");
    assert!(gpx.contains("<krok:time_source>client</krok:time_source>") && gpx.contains("<krok:ele_source>given</krok:ele_source>"));
    let first_ele: f64 = gpx.split("<ele>").nth(1).unwrap().split('<').next().unwrap().parse().unwrap();
    let last_ele: f64 = gpx.rsplit("<ele>").next().unwrap().split('<').next().unwrap().parse().unwrap();
    assert!((first_ele - 250.0).abs() < 0.05 && (0.5..1.5).contains(&(last_ele - first_ele)), "{first_ele} → {last_ele}");
    let g: Value = serde_json::from_str(&srv.get(&format!("/v1/sessions/{sid}/track?format=geojson"), &key).await.text().await.unwrap()).unwrap();
    let p = &g["features"][0]["properties"];
    assert_eq!(p["start_time"], "2023-06-14T08:01:22.250Z");
    assert_eq!(p["coordTimes"].as_array().unwrap().len(), 21);
    assert_eq!(g["features"][0]["geometry"]["coordinates"][0].as_array().unwrap().len(), 3, "lon, lat, ele");
}

/// The batch route stores the body as sent (not serialised again): pretty-printed, with a
/// field Krok does not know, under a `+json` content type, the batches make the same track as
/// the same batches sent compactly; a body that is not JSON is refused as before.
#[tokio::test]
async fn a_batch_stored_as_sent_reads_back_as_the_same_batch() {
    let srv = TestServer::start().await;
    let key = srv.tenant("as-sent").await;
    let (plain, sent) = (srv.session(&key, json!({"device": "a"})).await, srv.session(&key, json!({"device": "b"})).await);
    for b in batches(&walk(), 8) {
        ok_json(srv.post_json(&format!("/v1/sessions/{plain}/batches"), &key, b.clone()).await, 200).await;
        let mut extra = b.clone();
        extra["phone_note"] = json!({"battery": 0.8, "text": "é ✓"});
        let body = serde_json::to_string_pretty(&extra).unwrap();
        let r = srv
            .req(Method::POST, &format!("/v1/sessions/{sent}/batches"), Some(&key))
            .header("content-type", "application/vnd.krok+json")
            .body(body)
            .send()
            .await
            .unwrap();
        ok_json(r, 200).await;
    }
    let a = ok_json(srv.get(&format!("/v1/sessions/{plain}/track?format=json"), &key).await, 200).await;
    let b = ok_json(srv.get(&format!("/v1/sessions/{sent}/track?format=json"), &key).await, 200).await;
    assert_eq!(a["track"], b["track"]);
    assert_eq!(a["track"]["points"].as_array().unwrap().len(), 111);
    let url = format!("/v1/sessions/{sent}/batches");
    let r = srv.req(Method::POST, &url, Some(&key)).header("content-type", "text/plain").body(r#"{"seq": 99}"#).send().await.unwrap();
    problem(r, 415).await;
    let r = srv.req(Method::POST, &url, Some(&key)).header("content-type", "application/json").body("{").send().await.unwrap();
    problem(r, 400).await;
    let r =
        srv.req(Method::POST, &url, Some(&key)).header("content-type", "application/json").body(r#"{"seq": 99, "steps": [{"t": "x"}]}"#).send().await.unwrap();
    assert_eq!(problem(r, 422).await["field"], "steps[0].t");
    let s = ok_json(srv.get(&format!("/v1/sessions/{sent}"), &key).await, 200).await;
    assert_eq!(s["steps_total"], 110, "the refused bodies stored nothing: {s}");
}
