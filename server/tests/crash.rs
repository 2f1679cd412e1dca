//! Crash safety: `krok serve` is killed with SIGKILL while phones stream batches; after a
//! restart on the same database every batch that got a 200 is there (and SQLite's file is
//! intact; on PostgreSQL the same test runs on its database). (A killed process, not a power
//! cut: what `synchronous=FULL` adds over NORMAL, the fsync of each commit, only matters when
//! the OS goes down too, which a test cannot do here.)

mod common;

use common::ADMIN_KEY;
use common::process::spawn_serve;
use reqwest::Client;
use serde_json::{Value, json};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

async fn ok(r: reqwest::Response) -> Value {
    let s = r.status();
    let t = r.text().await.unwrap();
    assert!(s.is_success(), "{s}: {t}");
    serde_json::from_str(&t).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_loses_no_acknowledged_batch() {
    let dir = tempfile::tempdir().unwrap();
    let db = common::database_url(dir.path());
    let _db = common::DbGuard::new(dir.path());
    let (mut child, base) = spawn_serve(&db, &[]);
    let http = Client::new();

    let t = ok(http.post(format!("{base}/v1/tenants")).bearer_auth(ADMIN_KEY).json(&json!({"name": "crash"})).send().await.unwrap()).await;
    let k = ok(http.post(format!("{base}/v1/keys")).bearer_auth(ADMIN_KEY).json(&json!({"tenant_id": t["id"]})).send().await.unwrap()).await;
    let key = k["key"].as_str().unwrap().to_string();
    let mut sessions = Vec::new();
    for i in 0..4 {
        let s = ok(http.post(format!("{base}/v1/sessions")).bearer_auth(&key).json(&json!({"device": format!("p{i}")})).send().await.unwrap()).await;
        sessions.push(s["id"].as_str().unwrap().to_string());
    }

    // 16 phones (four per session, interleaving seqs) post until the server dies: enough at
    // once that batches share group commits (many acknowledged per transaction).
    let acked: Arc<Mutex<Vec<(String, u64)>>> = Arc::default();
    let mut tasks = Vec::new();
    for p in 0..16u64 {
        let (http, base, key, acked) = (http.clone(), base.clone(), key.clone(), acked.clone());
        let sid = sessions[(p % 4) as usize].clone();
        tasks.push(tokio::spawn(async move {
            let deadline = Instant::now() + Duration::from_secs(10);
            let mut seq = p / 4;
            while Instant::now() < deadline {
                let t = 1_700_000_000.0 + seq as f64;
                let body = json!({"seq": seq, "steps": [{"t": t}, {"t": t + 0.5}], "azimuth": [{"t": t, "azimuth_deg": 90.0}]});
                match http.post(format!("{base}/v1/sessions/{sid}/batches")).bearer_auth(&key).json(&body).send().await {
                    Ok(r) if r.status() == 200 => acked.lock().unwrap().push((sid.clone(), seq)),
                    Ok(r) => panic!("unexpected status {}", r.status()),
                    Err(_) => break, // the server is gone
                }
                seq += 4;
            }
        }));
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    child.kill().expect("SIGKILL"); // std's kill is SIGKILL on Unix
    child.wait().unwrap();
    for t in tasks {
        t.await.unwrap();
    }
    let acked = acked.lock().unwrap().clone();
    assert!(acked.len() > 50, "only {} batches acknowledged before the kill", acked.len());

    let (mut child, base) = spawn_serve(&db, &[]);
    for (sid, seq) in &acked {
        let body = json!({"seq": seq});
        let r = ok(http.post(format!("{base}/v1/sessions/{sid}/batches")).bearer_auth(&key).json(&body).send().await.unwrap()).await;
        assert_eq!(r["duplicate"], true, "batch {seq} of {sid} was acknowledged but is missing");
    }
    for sid in &sessions {
        let s = ok(http.get(format!("{base}/v1/sessions/{sid}")).bearer_auth(&key).send().await.unwrap()).await;
        let n = acked.iter().filter(|(s, _)| s == sid).count() as i64;
        // Two steps per batch; a batch stored but whose 200 was lost in the kill counts too.
        assert!(s["steps_total"].as_i64().unwrap() >= 2 * n, "{s}");
    }
    if !common::on_postgres() {
        let store = krok_server::store::sqlite::SqliteStore::open(&db).await.unwrap();
        assert_eq!(store.integrity_check().await.unwrap(), "ok");
        krok_server::store::Store::close(&store).await;
    }
    child.kill().unwrap();
    child.wait().unwrap();
    eprintln!("{} acknowledged batches survived kill -9", acked.len());
}
