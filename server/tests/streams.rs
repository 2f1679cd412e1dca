//! Event streams are capped per tenant (each holds a connection and polls the store); the
//! cap is per tenant, the slot is freed when the client goes, and /healthz still answers.

mod common;

use common::*;
use krok_server::Config;
use reqwest::Method;
use serde_json::json;
use std::time::{Duration, Instant};

#[tokio::test]
async fn event_streams_are_capped_per_tenant() {
    let dir = tempfile::tempdir().unwrap();
    let running = krok_server::start(Config { max_event_streams_per_tenant: 2, ..config(dir.path()) }).await.unwrap();
    let srv = TestServer::over(running, dir);
    let a = srv.tenant("streams-a").await;
    let b = srv.tenant("streams-b").await;
    let sa = srv.session(&a, json!({"device": "d"})).await;
    let sb = srv.session(&b, json!({"device": "d"})).await;
    let open = |key: String, sid: String| {
        // A client of its own per stream, so dropping it closes the connection.
        let base = srv.base.clone();
        async move { reqwest::Client::new().get(format!("{base}/v1/sessions/{sid}/events")).bearer_auth(key).send().await.unwrap() }
    };
    let first = open(a.clone(), sa.clone()).await;
    let second = open(a.clone(), sa.clone()).await;
    assert_eq!((first.status().as_u16(), second.status().as_u16()), (200, 200));
    let third = open(a.clone(), sa.clone()).await;
    assert!(third.headers().get("retry-after").is_some());
    let p = problem(third, 503).await;
    assert!(p["detail"].as_str().unwrap().contains("event streams"), "{p}");
    // Another tenant is not affected, and the server answers everything else.
    let other = open(b.clone(), sb.clone()).await;
    assert_eq!(other.status().as_u16(), 200);
    assert_eq!(srv.req(Method::GET, "/healthz", None).send().await.unwrap().status().as_u16(), 200);
    assert_eq!(srv.get("/v1/walkers", &a).await.status().as_u16(), 200);
    // A client that goes frees its slot.
    drop(first);
    let t0 = Instant::now();
    loop {
        let r = open(a.clone(), sa.clone()).await;
        if r.status().as_u16() == 200 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "the slot was not freed");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    drop((second, other));
}

#[tokio::test]
async fn a_stalled_request_head_is_closed_after_the_header_read_timeout() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let _db = common::DbGuard::new(dir.path());
    let running = krok_server::start(Config { header_read_timeout: Duration::from_secs(1), ..config(dir.path()) }).await.unwrap();
    let base = format!("http://{}", running.addr);
    let addr = running.addr;
    // Half a header, then nothing: the server closes the connection.
    let stalled = tokio::task::spawn_blocking(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\nx-slow: ").unwrap();
        let t0 = Instant::now();
        let mut out = Vec::new();
        let r = s.read_to_end(&mut out);
        (t0.elapsed(), r.is_ok(), String::from_utf8_lossy(&out).to_string())
    });
    // Meanwhile other clients are served.
    let h = reqwest::Client::new().get(format!("{base}/healthz")).send().await.unwrap();
    assert_eq!(h.status().as_u16(), 200);
    let (took, closed, text) = stalled.await.unwrap();
    assert!(closed, "the server closed the connection (not the client's 10 s read timeout)");
    assert!(took >= Duration::from_millis(800) && took < Duration::from_secs(5), "{took:?}");
    // Whatever hyper answers on the way out is problem+json or nothing.
    assert!(text.is_empty() || (text.starts_with("HTTP/1.1 408") && text.contains("application/problem+json")), "{text}");
    running.stop().await.unwrap();
}
