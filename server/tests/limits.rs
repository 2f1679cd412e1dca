//! Memory and connections bounded by configuration, not by what a client sends: archives
//! that expand past the limit are refused before any of it is held, parsing waits for the
//! global memory budget (then 503), stalled bodies are cut off, connections past the cap
//! still get /healthz, event streams are capped over all tenants.

mod common;

use common::*;
use krok_server::Config;
use reqwest::Method;
use serde_json::json;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

async fn start(c: Config, dir: tempfile::TempDir) -> TestServer {
    let running = krok_server::start(c).await.unwrap();
    TestServer::over(running, dir)
}

fn gz(data: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}

/// A native folder (zip) of step events and compass: a small valid log.
fn native_zip() -> Vec<u8> {
    common::native_zip("w", 1_700_000_000_000_000_000, 20, 52, &[])
}

#[tokio::test]
async fn archives_expanding_past_the_limit_are_refused_and_nothing_is_stored() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { max_expanded: 8 << 20, ..config(dir.path()) }, dir).await;
    let key = srv.tenant("bombs").await;
    // 64 MiB of zeros as a 64 kB gzip; 25 M-style repeated valid lines; a zip entry of zeros.
    let zeros = gz(&vec![0u8; 64 << 20]);
    let lines = gz(format!("timestamp_ns,value\n{}", "1700000000000000000,1.0\n".repeat(500_000)).as_bytes());
    let zip_bomb = {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut z = zip::ZipWriter::new(&mut buf);
        z.start_file("w/2023-11-14--22-13-20-accelerometer.csv", zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(&vec![b'0'; 32 << 20]).unwrap();
        z.finish().unwrap();
        buf.into_inner()
    };
    for (what, ctype, body) in
        [("gzip of zeros", "application/gzip", zeros), ("repeated lines", "application/gzip", lines), ("zip", "application/zip", zip_bomb)]
    {
        let sid = srv.session(&key, json!({"device": "d"})).await;
        let p = problem(srv.upload_log(&key, &sid, ctype, body).await, 413).await;
        let d = p["detail"].as_str().unwrap();
        assert!(d.contains("expands past 8 MiB"), "{what}: {p}");
        // The session is as it was, and a good log can still go in.
        let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
        assert_eq!(s["source"], "none", "{what}: {s}");
        ok_json(srv.upload_log(&key, &sid, "application/zip", native_zip()).await, 200).await;
    }
    assert_eq!(released(&srv.running.as_ref().unwrap().state).await, 0, "every hold was released");
}

/// Bytes the memory budget still holds once nothing is left to release them: an upload's
/// response comes before the refresh loop has read the new log back to store its track
/// (under the budget too), so the count is read again for up to 10 s until it is 0.
async fn released(state: &krok_server::state::AppState) -> u64 {
    for _ in 0..100 {
        if state.memory.in_use() == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    state.memory.in_use()
}

#[tokio::test]
async fn parsing_waits_for_the_memory_budget_then_answers_503() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { memory_budget: 4 << 20, memory_wait: Duration::from_millis(300), ..config(dir.path()) }, dir).await;
    let key = srv.tenant("budget").await;
    let state = srv.running.as_ref().unwrap().state.clone();
    let sid = srv.session(&key, json!({"device": "d", "start_lat": 49.2, "start_lon": 16.6})).await;
    // Someone else holds the whole budget: the upload waits, then is told to come back.
    let held = state.memory.hold(4 << 20, "test").await.unwrap();
    let r = srv.upload_log(&key, &sid, "application/zip", native_zip()).await;
    assert_eq!(r.headers().get("retry-after").map(|v| v.to_str().unwrap().to_string()).as_deref(), Some("5"));
    let p = problem(r, 503).await;
    assert!(p["detail"].as_str().unwrap().contains("memory budget for parsing logs (4 MiB) is in use"), "{p}");
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["source"], "none", "nothing was stored: {s}");
    // Freed: the upload goes through; it waits while the budget is briefly taken.
    drop(held);
    let again = state.memory.hold(4 << 20, "test").await.unwrap();
    let release = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(100)).await;
        drop(again);
    });
    ok_json(srv.upload_log(&key, &sid, "application/zip", native_zip()).await, 200).await;
    release.await.unwrap();
    // A stored log read back (not cached) waits for the budget too. The default track is
    // stored (by this first request, if the refresh loop has not yet: an upload leaves it to
    // the loop) and then served from the tracks table without reading the log; a strategy
    // not yet stored reads the log back.
    ok_json(srv.get(&format!("/v1/sessions/{sid}/track"), &key).await, 200).await;
    state.sessions.clear();
    state.tracks.clear();
    let held = state.memory.hold(4 << 20, "test").await.unwrap();
    ok_json(srv.get(&format!("/v1/sessions/{sid}/track"), &key).await, 200).await;
    problem(srv.get(&format!("/v1/sessions/{sid}/track?strategy=gnss"), &key).await, 503).await;
    drop(held);
    ok_json(srv.get(&format!("/v1/sessions/{sid}/track?strategy=gnss"), &key).await, 200).await;
    // The download is the stored bytes, streamed.
    let r = srv.get(&format!("/v1/sessions/{sid}/log"), &key).await;
    assert_eq!(r.headers()["content-length"].to_str().unwrap(), native_zip().len().to_string());
    assert_eq!(r.bytes().await.unwrap().as_ref(), &native_zip()[..]);
    assert_eq!(released(&state).await, 0);
    // What the budget and caches hold is on /metrics.
    let m = srv.req(Method::GET, "/metrics", None).send().await.unwrap().text().await.unwrap();
    assert!(m.contains("\nkrok_parse_memory_bytes 0\n"), "{m}");
    let cached: u64 = m.lines().find_map(|l| l.strip_prefix("krok_session_cache_bytes ")).unwrap().parse().unwrap();
    assert!(cached > 0, "the session read back is cached: {m}");
    let open: u64 = m.lines().find_map(|l| l.strip_prefix("krok_connections_open ")).unwrap().parse().unwrap();
    assert!(open >= 1, "{m}");
}

#[tokio::test]
async fn a_stalled_body_is_cut_off_with_408_and_its_spool_file_removed() {
    let dir = tempfile::tempdir().unwrap();
    let spool = dir.path().to_path_buf();
    let srv = start(Config { body_read_timeout: Duration::from_secs(1), ..config(dir.path()) }, dir).await;
    let key = srv.tenant("slow").await;
    let sid = srv.session(&key, json!({"device": "d"})).await;
    let addr = srv.running.as_ref().unwrap().addr;
    let k = key.clone();
    let (took, text) = tokio::task::spawn_blocking(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
        let head = format!(
            "POST /v1/sessions/{sid}/log HTTP/1.1\r\nhost: x\r\nauthorization: Bearer {k}\r\ncontent-type: text/plain\r\ncontent-length: 100000\r\n\r\n"
        );
        s.write_all(head.as_bytes()).unwrap();
        s.write_all(b"0123456789").unwrap();
        let t0 = Instant::now();
        let mut out = vec![0u8; 4096];
        let n = s.read(&mut out).unwrap_or(0);
        (t0.elapsed(), String::from_utf8_lossy(&out[..n]).to_string())
    })
    .await
    .unwrap();
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("application/problem+json") && text.contains("body stopped arriving"), "{text}");
    assert!(took < Duration::from_secs(5), "{took:?}");
    let left: Vec<_> = std::fs::read_dir(&spool).unwrap().flatten().filter(|e| e.file_name().to_string_lossy().starts_with("krok-spool")).collect();
    assert!(left.is_empty(), "spool files left: {left:?}");
}

/// A connection that sent half a request head and waits.
fn stalled(addr: std::net::SocketAddr) -> std::net::TcpStream {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(b"GET /v1/walkers HTTP/1.1\r\nhost: x\r\nx-slow: ").unwrap();
    s
}

/// One request on a connection of its own; the status line and the body.
fn raw_get(addr: std::net::SocketAddr, path: &str, key: Option<&str>) -> String {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let auth = key.map(|k| format!("authorization: Bearer {k}\r\n")).unwrap_or_default();
    s.write_all(format!("GET {path} HTTP/1.1\r\nhost: x\r\n{auth}connection: close\r\n\r\n").as_bytes()).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).to_string()
}

#[tokio::test]
async fn past_the_connection_cap_healthz_is_still_answered() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { max_connections: Some(8), ..config(dir.path()) }, dir).await;
    let key = srv.tenant("conns").await;
    let addr = srv.running.as_ref().unwrap().addr;
    let k = key.clone();
    tokio::task::spawn_blocking(move || {
        // The cap, its 32 health-only places and then some, all stalled mid-head.
        let idle: Vec<_> = (0..8 + 32 + 20).map(|_| stalled(addr)).collect();
        std::thread::sleep(Duration::from_millis(300));
        for _ in 0..3 {
            let t0 = Instant::now();
            let h = raw_get(addr, "/healthz", None);
            assert!(h.starts_with("HTTP/1.1 200"), "{h}");
            assert!(t0.elapsed() < Duration::from_secs(1), "{:?}", t0.elapsed());
            let m = raw_get(addr, "/metrics", None);
            assert!(m.starts_with("HTTP/1.1 200"), "{m}");
        }
        // Anything else is told to come back, as problem+json.
        let w = raw_get(addr, "/v1/walkers", Some(&k));
        assert!(w.starts_with("HTTP/1.1 503"), "{w}");
        assert!(w.to_ascii_lowercase().contains("retry-after: 1") && w.contains("application/problem+json"), "{w}");
        drop(idle);
        // The stalled ones gone, the API is served again.
        let t0 = Instant::now();
        loop {
            let w = raw_get(addr, "/v1/walkers", Some(&k));
            if w.starts_with("HTTP/1.1 200") {
                break;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "{w}");
            std::thread::sleep(Duration::from_millis(100));
        }
    })
    .await
    .unwrap();
}

#[tokio::test]
async fn event_streams_are_capped_over_all_tenants() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { max_event_streams: 2, ..config(dir.path()) }, dir).await;
    let (a, b) = (srv.tenant("sse-a").await, srv.tenant("sse-b").await);
    let (sa, sb) = (srv.session(&a, json!({"device": "d"})).await, srv.session(&b, json!({"device": "d"})).await);
    let open = |key: String, sid: String| {
        let base = srv.base.clone();
        async move { reqwest::Client::new().get(format!("{base}/v1/sessions/{sid}/events")).bearer_auth(key).send().await.unwrap() }
    };
    let one = open(a.clone(), sa.clone()).await;
    let two = open(b.clone(), sb.clone()).await;
    assert_eq!((one.status().as_u16(), two.status().as_u16()), (200, 200));
    let p = problem(open(b.clone(), sb.clone()).await, 503).await;
    assert!(p["detail"].as_str().unwrap().contains("the server has 2 event streams open"), "{p}");
    drop((one, two));
}

#[tokio::test]
async fn a_live_session_is_capped_by_steps_and_batch_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { max_session_steps: 50, max_live_session_bytes: 8 << 10, ..config(dir.path()) }, dir).await;
    let key = srv.tenant("full").await;
    let batch = |seq: u64, n: usize, pad: usize| {
        let t0 = 1_700_000_000.0 + seq as f64 * 100.0;
        let steps: Vec<_> = (0..n).map(|k| json!({"t": t0 + k as f64 * 0.5})).collect();
        let az: Vec<_> = (0..pad).map(|k| json!({"t": t0 + k as f64 * 0.01, "azimuth_deg": 40.0})).collect();
        json!({"seq": seq, "steps": steps, "azimuth": az})
    };
    let sid = srv.session(&key, json!({"device": "d"})).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(1, 30, 1)).await, 200).await;
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(2, 30, 1)).await, 422).await;
    assert_eq!(p["field"], "steps", "{p}");
    assert!(p["detail"].as_str().unwrap().contains("60 steps, more than the 50 allowed"), "{p}");
    // Removing a batch makes room again.
    assert_eq!(srv.req(Method::DELETE, &format!("/v1/sessions/{sid}/batches/1"), Some(&key)).send().await.unwrap().status().as_u16(), 204);
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(2, 30, 1)).await, 200).await;
    // Bytes: compass readings add up past 8 KiB.
    let sid = srv.session(&key, json!({"device": "d"})).await;
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(1, 2, 150)).await, 200).await;
    let p = problem(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, batch(2, 2, 150)).await, 422).await;
    assert!(p["detail"].as_str().unwrap().contains("bytes of batches, more than the 8192 allowed"), "{p}");
    let s = ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["steps_total"], 2, "the refused batch changed nothing: {s}");
}

#[tokio::test]
async fn an_evaluation_waits_for_memory_instead_of_skipping_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start(Config { memory_budget: 4 << 20, memory_wait: Duration::from_millis(100), ..config(dir.path()) }, dir).await;
    let key = srv.tenant("patient").await;
    let state = srv.running.as_ref().unwrap().state.clone();
    let sid = srv.session(&key, json!({"device": "d", "start_lat": 49.2, "start_lon": 16.6})).await;
    let t0 = 1_700_000_000.0;
    let steps: Vec<_> = (1..=20).map(|k| json!({"t": t0 + k as f64 * 0.5})).collect();
    let az: Vec<_> = (0..52).map(|k| json!({"t": t0 + k as f64 * 0.2, "azimuth_deg": 41.5})).collect();
    let cps = json!([{"t": t0, "lat": 49.2, "lon": 16.6}, {"t": t0 + 10.0, "lat": 49.20005, "lon": 16.60007}]);
    ok_json(srv.post_json(&format!("/v1/sessions/{sid}/batches"), &key, json!({"seq": 1, "steps": steps, "azimuth": az, "checkpoints": cps})).await, 200).await;
    state.sessions.clear();
    state.tracks.clear();
    let held = state.memory.hold(4 << 20, "test").await.unwrap();
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [sid], "strategies": ["pdr"], "systems": ["a"]})).await, 202).await;
    let id = job["id"].as_str().unwrap().to_string();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let v = ok_json(srv.get(&format!("/v1/evaluations/{id}"), &key).await, 200).await;
    assert_eq!(v["status"], "running", "the job waits for memory: {v}");
    drop(held);
    let v = srv.evaluation_finished(&key, &id).await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["skipped"].as_array().map_or(0, Vec::len), 0, "no session skipped: {v}");
}
