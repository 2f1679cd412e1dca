//! Two replicas on one PostgreSQL database (skipped without `KROK_TEST_POSTGRES`): keys,
//! live batches, uploads and evaluation jobs work across them; a revoked key stops working
//! on the other replica within the key cache's lifetime; a job whose replica is killed with
//! SIGKILL is finished by another process (`krok worker`), not by a `--no-jobs` replica.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

fn skipped() -> bool {
    if on_postgres() {
        return false;
    }
    eprintln!("skipped: two replicas need a shared database (set KROK_TEST_POSTGRES)");
    true
}

const T0: f64 = 1_700_000_000.0;

/// A minute's walk as `n` live batches (steps, compass, a checkpoint at each end so a job can
/// score it).
fn walk_batches(n: usize) -> Vec<Value> {
    let mut out: Vec<Value> = (0..n).map(|i| json!({"seq": i + 1, "steps": [], "azimuth": [], "checkpoints": []})).collect();
    let slot = |t: f64| (((t - T0) / 60.0 * n as f64).floor() as usize).min(n - 1);
    for k in 1..=110 {
        let t = T0 + k as f64 * 0.523;
        out[slot(t)]["steps"].as_array_mut().unwrap().push(json!({"t": t, "length_m": 0.7}));
    }
    for k in 0..1200 {
        let t = T0 + k as f64 * 0.05;
        let az = if k < 600 { 40.0 } else { 40.0 + (k - 600) as f64 * 0.15 };
        out[slot(t)]["azimuth"].as_array_mut().unwrap().push(json!({"t": t, "azimuth_deg": az}));
    }
    out[0]["checkpoints"].as_array_mut().unwrap().push(json!({"t": T0, "lat": 49.2, "lon": 16.6, "floor": 0}));
    out[n - 1]["checkpoints"].as_array_mut().unwrap().push(json!({"t": T0 + 58.0, "lat": 49.2003, "lon": 16.6006, "floor": 0}));
    out
}

async fn text(srv_base: &str, path: &str, key: &str) -> (u16, String) {
    let r = reqwest::Client::new().get(format!("{srv_base}{path}")).bearer_auth(key).send().await.unwrap();
    (r.status().as_u16(), r.text().await.unwrap())
}

/// Two replicas in this process on one database, each running `workers` jobs at once (A holds
/// the database's guard).
async fn two_replicas(workers: usize) -> (TestServer, TestServer) {
    let a = TestServer::start_with(tempfile::tempdir().unwrap(), |c| krok_server::Config { evaluation_workers: workers, ..c }).await;
    let b_running = krok_server::start(krok_server::Config { evaluation_workers: workers, ..config(a.dir.path()) }).await.unwrap();
    let b_base = format!("http://{}", b_running.addr);
    let b = TestServer { running: Some(b_running), base: b_base, dir: tempfile::tempdir().unwrap(), http: reqwest::Client::new(), db: None };
    (a, b)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_replicas_share_keys_sessions_uploads_and_jobs() {
    if skipped() {
        return;
    }
    let (a, b) = two_replicas(1).await;

    // A key made on A works on B.
    let key = a.tenant("shared").await;
    ok_json(b.get("/v1/walkers", &key).await, 200).await;

    // Batches posted alternately to A and B make one session, replays are no-ops on either,
    // and both give the same track.
    let sid = a.session(&key, json!({"device": "phone"})).await;
    let url = format!("/v1/sessions/{sid}/batches");
    let bs = walk_batches(10);
    for (i, batch) in bs.iter().enumerate() {
        let (here, there) = if i % 2 == 0 { (&a, &b) } else { (&b, &a) };
        let ack = ok_json(here.post_json(&url, &key, batch.clone()).await, 200).await;
        assert_eq!(ack["duplicate"], false, "{ack}");
        let replay = ok_json(there.post_json(&url, &key, batch.clone()).await, 200).await;
        assert_eq!(replay["duplicate"], true, "{replay}");
    }
    let sa = ok_json(a.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!((sa["steps_total"].as_i64(), sa["source"].as_str()), (Some(110), Some("live")), "{sa}");
    let ta = text(&a.base, &format!("/v1/sessions/{sid}/track?format=json"), &key).await;
    let tb = text(&b.base, &format!("/v1/sessions/{sid}/track?format=json"), &key).await;
    assert_eq!(ta.0, 200, "{}", ta.1);
    assert_eq!(ta, tb, "the track differs between the replicas");

    // An upload to A is read back on B, byte for byte, with the same track.
    let up = a.session(&key, json!({"device": "pixel", "start_lat": 49.2, "start_lon": 16.6})).await;
    let log = native_zip("w", 1_700_000_000_000_000_000, 40, 120, &[]);
    ok_json(a.upload_log(&key, &up, "application/zip", log.clone()).await, 200).await;
    let r = b.get(&format!("/v1/sessions/{up}/log"), &key).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.bytes().await.unwrap().to_vec(), log);
    let ta = text(&a.base, &format!("/v1/sessions/{up}/track?format=json"), &key).await;
    let tb = text(&b.base, &format!("/v1/sessions/{up}/track?format=json"), &key).await;
    assert_eq!(ta.0, 200, "{}", ta.1);
    assert_eq!(ta, tb);

    // An evaluation queued on A is run once, by one of the two, and seen done on both.
    let job = ok_json(a.post_json("/v1/evaluations", &key, json!({"sessions": [sid], "strategies": ["pdr"], "systems": ["a"]})).await, 202).await;
    let id = job["id"].as_str().unwrap();
    let v = b.evaluation_finished(&key, id).await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(a.evaluation_finished(&key, id).await, v);
    let ran = |s: &TestServer| s.running.as_ref().unwrap().state.metrics.evaluations_finished.load(Relaxed);
    assert_eq!(ran(&a) + ran(&b), 1, "the job ran once over both replicas");

    // A key revoked on A stops working on B within the key cache's lifetime (B has it
    // cached: it was just used there).
    let t: Value = ok_json(a.get("/v1/keys", ADMIN_KEY).await, 200).await;
    let tenant_id = t["items"].as_array().unwrap().iter().find(|k| !k["admin"].as_bool().unwrap()).unwrap()["tenant_id"].clone();
    let k2: Value = ok_json(a.post_json("/v1/keys", ADMIN_KEY, json!({"tenant_id": tenant_id})).await, 201).await;
    let (k2_id, k2) = (k2["id"].as_str().unwrap().to_string(), k2["key"].as_str().unwrap().to_string());
    ok_json(b.get("/v1/walkers", &k2).await, 200).await;
    let r = a.req(Method::DELETE, &format!("/v1/keys/{k2_id}"), Some(ADMIN_KEY)).send().await.unwrap();
    assert!(r.status().is_success(), "{}", r.status());
    let revoked = Instant::now();
    problem(a.get("/v1/walkers", &k2).await, 401).await;
    loop {
        let s = b.get("/v1/walkers", &k2).await.status().as_u16();
        if s == 401 {
            break;
        }
        assert_eq!(s, 200);
        assert!(revoked.elapsed() < krok_server::state::KEY_CACHE_TTL + Duration::from_secs(1), "B still takes the revoked key after {:?}", revoked.elapsed());
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    eprintln!("the revoked key stopped working on B after {:?}", revoked.elapsed());
    // The other key is untouched.
    ok_json(b.get("/v1/walkers", &key).await, 200).await;
}

async fn status(base: &str, key: &str, id: &str) -> Value {
    let r = reqwest::Client::new().get(format!("{base}/v1/evaluations/{id}")).bearer_auth(key).send().await.unwrap();
    ok_json(r, 200).await
}

async fn metric(base: &str, name: &str) -> u64 {
    let t = reqwest::get(format!("{base}/metrics")).await.unwrap().text().await.unwrap();
    t.lines().find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse().ok())).unwrap_or_else(|| panic!("{name} not in /metrics"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_of_a_killed_replica_finishes_on_the_other() {
    if skipped() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let db = database_url(dir.path());
    let _db = DbGuard::new(dir.path());
    // A runs jobs, C serves HTTP only (--no-jobs); short leases, so a job is taken over
    // within seconds.
    let lease = ["--evaluation-lease-s", "2", "--evaluation-workers", "1"];
    let (a, a_base) = process::spawn_serve(&db, &lease);
    let mut a = process::KillOnDrop(a);
    let (c, c_base) = process::spawn_serve(&db, &["--no-jobs"]);
    let _c = process::KillOnDrop(c);
    let http = reqwest::Client::new();
    let post = |base: &str, path: &str, key: &str, body: Value| http.post(format!("{base}{path}")).bearer_auth(key.to_string()).json(&body).send();
    let t = ok_json(post(&a_base, "/v1/tenants", ADMIN_KEY, json!({"name": "lab"})).await.unwrap(), 201).await;
    let k = ok_json(post(&a_base, "/v1/keys", ADMIN_KEY, json!({"tenant_id": t["id"]})).await.unwrap(), 201).await;
    let key = k["key"].as_str().unwrap().to_string();
    let s = ok_json(post(&a_base, "/v1/sessions", &key, json!({"device": "phone"})).await.unwrap(), 201).await;
    let sid = s["id"].as_str().unwrap().to_string();
    for b in walk_batches(4) {
        ok_json(post(&a_base, &format!("/v1/sessions/{sid}/batches"), &key, b).await.unwrap(), 200).await;
    }
    // A job long enough to be killed in the middle of (the session over and over), posted
    // to C: only A runs jobs.
    let strategies = ["pdr", "checkpoints"];
    let n = 500 * strategies.len();
    let job =
        ok_json(post(&c_base, "/v1/evaluations", &key, json!({"sessions": vec![&sid; 500], "strategies": strategies, "systems": ["a"]})).await.unwrap(), 202)
            .await;
    let id = job["id"].as_str().unwrap().to_string();
    let started = Instant::now();
    loop {
        let v = status(&c_base, &key, &id).await;
        if v["status"] == "running" && v["done"].as_i64().unwrap() > 0 {
            break;
        }
        assert!(v["status"] == "queued" || v["status"] == "running", "{v}");
        assert!(started.elapsed() < Duration::from_secs(30), "the job never ran on A: {v}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    a.0.kill().expect("SIGKILL");
    a.0.wait().unwrap();
    let killed = Instant::now();
    let at_kill = status(&c_base, &key, &id).await;
    assert_eq!(at_kill["status"], "running", "A was killed in the middle of the job: {at_kill}");
    assert!(at_kill["done"].as_i64().unwrap() < n as i64);
    eprintln!("A killed at {} of {n} runs ({:?} into the job)", at_kill["done"], started.elapsed());
    // Past A's lease the job waits: C runs none.
    tokio::time::sleep(Duration::from_secs(3)).await;
    let waiting = status(&c_base, &key, &id).await;
    assert!(waiting["status"] == "running" || waiting["status"] == "queued", "{waiting}");
    assert_eq!(metric(&c_base, "krok_evaluations_finished_total").await, 0);
    // A `krok worker` on the same database takes the job over and finishes it.
    let _b = process::KillOnDrop(process::spawn_worker(&db, &lease));
    let v = loop {
        let v = status(&c_base, &key, &id).await;
        if v["status"] != "running" && v["status"] != "queued" {
            break v;
        }
        assert!(killed.elapsed() < Duration::from_secs(120), "the job did not finish on the worker: {v}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["done"].as_i64(), Some(n as i64));
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(n), "every run is in the result");
    assert_eq!(metric(&c_base, "krok_evaluations_finished_total").await, 0, "C ran no job");
    eprintln!("the worker finished the job {:?} after the kill", killed.elapsed());
}

/// Read the stream until one more event has arrived; its raw text.
async fn next_event(resp: &mut reqwest::Response) -> String {
    let mut text = String::new();
    while !text.contains("\n\n") {
        let chunk = tokio::time::timeout(Duration::from_secs(15), resp.chunk()).await.expect("an event in time").unwrap();
        text.push_str(&String::from_utf8_lossy(&chunk.expect("stream open")));
    }
    text
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_on_one_replica_hears_a_batch_posted_to_the_other_at_once() {
    if skipped() {
        return;
    }
    let (a, b) = two_replicas(0).await;
    let key = a.tenant("events").await;
    let sid = a.session(&key, json!({"device": "phone"})).await;
    let mut stream = b.get(&format!("/v1/sessions/{sid}/events"), &key).await;
    assert_eq!(stream.status(), 200);
    assert!(next_event(&mut stream).await.contains(r#""rev":0"#));
    let url = format!("/v1/sessions/{sid}/batches");
    let (mut took, mut after_answer) = (Vec::new(), Vec::new());
    for (i, batch) in walk_batches(10).into_iter().enumerate() {
        let posted = Instant::now();
        ok_json(a.post_json(&url, &key, batch).await, 200).await;
        let answered = Instant::now();
        let ev = next_event(&mut stream).await;
        // From the POST's start: its own commit and answer are in it.
        took.push(posted.elapsed());
        after_answer.push(answered.elapsed());
        assert!(ev.contains(&format!(r#""rev":{}"#, i + 1)), "{ev}");
    }
    // Deleted on A: B's stream says so as quickly.
    let posted = Instant::now();
    assert_eq!(a.req(Method::DELETE, &format!("/v1/sessions/{sid}"), Some(&key)).send().await.unwrap().status(), 204);
    assert!(next_event(&mut stream).await.contains("event: deleted"));
    let deleted = posted.elapsed();
    took.sort();
    after_answer.sort();
    eprintln!(
        "batch POST on A → event on B: median {:?}, max {:?} over {} batches (from A's answer: median {:?}, max {:?}); delete → event {deleted:?}",
        took[took.len() / 2],
        took[took.len() - 1],
        took.len(),
        after_answer[after_answer.len() / 2],
        after_answer[after_answer.len() - 1]
    );
    // The fallback poll is 10 s (the old poll was 1 s, a median near 500 ms): anything like
    // that is the notification not arriving.
    assert!(took[took.len() / 2] < Duration::from_millis(250), "{took:?}");
    assert!(took[took.len() - 1] < Duration::from_secs(1) && deleted < Duration::from_secs(1), "{took:?} {deleted:?}");
}
