//! Load generator: N simulated phones post live batches over loopback; then the latency of
//! GET track for a one-hour live session.
//!
//! cargo run --release -p krok-server --example krok-load -- [PHONES] [SECONDS]
//!
//! Starts its own server (temp database) in-process unless KROK_URL and KROK_KEY (an admin
//! key) point at a running one. KROK_URL may list several replicas of one database, comma
//! separated: the phones are spread over them in turn.

use reqwest::Client;
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::{Duration, Instant};

const ADMIN: &str = "krok_load_admin_key_000000000000000000000000000000000000000000";

fn batch(seq: u64, t0: f64) -> Value {
    // One second of a walk: 2 steps, 10 azimuth readings, 1 pressure, 1 GNSS fix.
    let t = t0 + seq as f64;
    json!({
        "seq": seq,
        "steps": [{"t": t + 0.1, "length_m": 0.7}, {"t": t + 0.6, "length_m": 0.7}],
        "azimuth": (0..10).map(|k| json!({"t": t + k as f64 * 0.1, "azimuth_deg": 40.0 + (seq % 90) as f64})).collect::<Vec<_>>(),
        "pressure": [{"t": t, "hpa": 985.12}],
        "gnss": [{"t": t, "lat": 49.2, "lon": 16.6, "accuracy_m": 5.0, "provider": "gps"}],
    })
}

fn pct(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p / 100.0).round() as usize]
}

async fn ok(r: reqwest::Response) -> Value {
    let s = r.status();
    let t = r.text().await.expect("body");
    assert!(s.is_success(), "{s}: {t}");
    serde_json::from_str(&t).expect("json")
}

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let phones: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(32);
    let secs: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10);

    let _dir;
    let (bases, admin): (Vec<String>, String) = match (std::env::var("KROK_URL"), std::env::var("KROK_KEY")) {
        (Ok(u), Ok(k)) => (u.split(',').map(|b| b.trim().to_string()).filter(|b| !b.is_empty()).collect(), k),
        _ => {
            let dir = tempfile::tempdir().expect("temp dir");
            let cfg = krok_server::Config {
                addr: "127.0.0.1:0".into(),
                database_url: format!("sqlite://{}", dir.path().join("load.db").display()),
                admin_key: Some(ADMIN.into()),
                ..Default::default()
            };
            let running = krok_server::start(cfg).await.expect("server");
            let base = format!("http://{}", running.addr);
            std::mem::forget(running); // runs until the process ends
            _dir = dir;
            (vec![base], ADMIN.to_string())
        }
    };
    let base = bases.first().expect("KROK_URL lists no server").clone();
    let http = Client::builder().pool_max_idle_per_host(phones * 2).build().expect("client");
    let t =
        ok(http.post(format!("{base}/v1/tenants")).bearer_auth(&admin).json(&json!({"name": format!("load-{}", std::process::id())})).send().await.unwrap())
            .await;
    let k = ok(http.post(format!("{base}/v1/keys")).bearer_auth(&admin).json(&json!({"tenant_id": t["id"]})).send().await.unwrap()).await;
    let key = Arc::new(k["key"].as_str().unwrap().to_string());

    let mut sessions = Vec::new();
    for i in 0..phones {
        let s = ok(http.post(format!("{base}/v1/sessions")).bearer_auth(&*key).json(&json!({"device": format!("phone-{i}")})).send().await.unwrap()).await;
        sessions.push(s["id"].as_str().unwrap().to_string());
    }

    println!("{phones} phones posting live batches for {secs} s to {}", bases.join(", "));
    let start = Instant::now();
    let deadline = start + Duration::from_secs(secs);
    let mut tasks = Vec::new();
    for (i, sid) in sessions.into_iter().enumerate() {
        let (http, base, key) = (http.clone(), bases[i % bases.len()].clone(), key.clone());
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut seq = 0u64;
            let url = format!("{base}/v1/sessions/{sid}/batches");
            while Instant::now() < deadline {
                let body = serde_json::to_vec(&batch(seq, 1_700_000_000.0)).unwrap();
                let t = Instant::now();
                let r = http.post(&url).bearer_auth(&*key).header("content-type", "application/json").body(body).send().await.expect("post");
                let status = r.status();
                let _ = r.bytes().await;
                assert_eq!(status, 200);
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                seq += 1;
            }
            lat
        }));
    }
    let mut lat: Vec<f64> = Vec::new();
    for t in tasks {
        lat.extend(t.await.unwrap());
    }
    let wall = start.elapsed().as_secs_f64();
    lat.sort_by(f64::total_cmp);
    println!(
        "batch POST: {} requests in {wall:.1} s = {:.0} req/s; latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        lat.len(),
        lat.len() as f64 / wall,
        pct(&lat, 50.0),
        pct(&lat, 99.0),
        pct(&lat, 100.0)
    );

    // One hour of live data (3600 one-second batches), then GET track.
    let s = ok(http
        .post(format!("{base}/v1/sessions"))
        .bearer_auth(&*key)
        .json(&json!({"device": "hour", "start_lat": 49.2, "start_lon": 16.6}))
        .send()
        .await
        .unwrap())
    .await;
    let sid = s["id"].as_str().unwrap().to_string();
    let url = format!("{base}/v1/sessions/{sid}/batches");
    let mut fill = Vec::new();
    for w in 0..8u64 {
        let (http, url, key) = (http.clone(), url.clone(), key.clone());
        fill.push(tokio::spawn(async move {
            for seq in (w..3600).step_by(8) {
                let r = http.post(&url).bearer_auth(&*key).json(&batch(seq, 1_700_000_000.0)).send().await.unwrap();
                assert_eq!(r.status(), 200);
            }
        }));
    }
    for f in fill {
        f.await.unwrap();
    }
    for format in ["geojson", "csv"] {
        let mut times = Vec::new();
        for _ in 0..5 {
            let t = Instant::now();
            let r = http.get(format!("{base}/v1/sessions/{sid}/track?format={format}")).bearer_auth(&*key).send().await.unwrap();
            assert_eq!(r.status(), 200);
            let n = r.bytes().await.unwrap().len();
            times.push((t.elapsed().as_secs_f64() * 1e3, n));
        }
        println!(
            "GET track ({format}) of a 1-hour live session (7200 steps): first {:.1} ms, cached {:.1} ms, {} bytes",
            times[0].0,
            times[1..].iter().map(|t| t.0).sum::<f64>() / 4.0,
            times[0].1
        );
    }
}
