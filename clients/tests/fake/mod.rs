//! A tiny in-test stand-in for the Krok server's `/v1` API: it stores batches by seq (a
//! replayed seq is a duplicate, as the contract says) and misbehaves on request: the first N
//! batch requests fail with 503, one request has its connection dropped after the batch was
//! stored (so the client never sees the ack), and one seq can be refused once with a 400.

#![allow(dead_code)]

use axum::Router;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use krok_client::batches::Batch;
use serde_json::json;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

pub const KEY: &str = "test-key";

/// One upload: session id, content type, body.
pub type Upload = (String, Option<String>, Vec<u8>);

#[derive(Default)]
pub struct Fake {
    /// Batch requests still to fail with 503 (before anything is stored).
    pub fail_next: AtomicUsize,
    /// Answer the next batch request with 429 and `Retry-After: 1`.
    pub throttle_once: AtomicBool,
    /// Drop the connection of the first request for this seq, after storing it.
    pub drop_at_seq: AtomicU64,
    dropped: AtomicBool,
    /// Refuse this seq once with a permanent 400 (a client "crash" mid-replay).
    pub refuse_seq_once: AtomicU64,
    refused: AtomicBool,
    /// Stored batches by seq: what the server ends up with.
    pub stored: Mutex<BTreeMap<u64, Batch>>,
    /// Every seq that reached the handler with a valid body, in arrival order.
    pub attempts: Mutex<Vec<u64>>,
    pub sessions_created: AtomicUsize,
    pub uploads: Mutex<Vec<Upload>>,
}

fn problem(status: StatusCode, detail: &str) -> Response {
    let body = json!({"type": "about:blank", "title": status.canonical_reason(), "status": status.as_u16(), "detail": detail});
    (status, [(header::CONTENT_TYPE, "application/problem+json")], body.to_string()).into_response()
}

fn authorized(h: &HeaderMap) -> bool {
    h.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()) == Some(&format!("Bearer {KEY}"))
}

async fn create(State(f): State<Arc<Fake>>, h: HeaderMap, body: String) -> Response {
    if !authorized(&h) {
        return problem(StatusCode::UNAUTHORIZED, "bad key");
    }
    let v: serde_json::Value = match serde_json::from_str(&body) {
        Ok(v) => v,
        Err(e) => return problem(StatusCode::BAD_REQUEST, &e.to_string()),
    };
    if !v.get("device").is_some_and(|d| d.is_string()) {
        return problem(StatusCode::UNPROCESSABLE_ENTITY, "device is required");
    }
    let n = f.sessions_created.fetch_add(1, Ordering::SeqCst) + 1;
    (StatusCode::CREATED, axum::Json(json!({"id": format!("s{n}"), "device": v["device"]}))).into_response()
}

async fn batch(State(f): State<Arc<Fake>>, Path(id): Path<String>, h: HeaderMap, body: String) -> Response {
    if !authorized(&h) {
        return problem(StatusCode::UNAUTHORIZED, "bad key");
    }
    if f.fail_next.load(Ordering::SeqCst) > 0 {
        f.fail_next.fetch_sub(1, Ordering::SeqCst);
        return problem(StatusCode::SERVICE_UNAVAILABLE, "warming up");
    }
    if f.throttle_once.swap(false, Ordering::SeqCst) {
        let mut r = problem(StatusCode::TOO_MANY_REQUESTS, "slow down");
        r.headers_mut().insert(header::RETRY_AFTER, axum::http::HeaderValue::from_static("1"));
        return r;
    }
    let b: Batch = match serde_json::from_str(&body) {
        Ok(b) => b,
        Err(e) => return problem(StatusCode::BAD_REQUEST, &e.to_string()),
    };
    if !id.starts_with('s') {
        return problem(StatusCode::NOT_FOUND, "no such session");
    }
    f.attempts.lock().unwrap().push(b.seq);
    if f.refuse_seq_once.load(Ordering::SeqCst) == b.seq && !f.refused.swap(true, Ordering::SeqCst) {
        return problem(StatusCode::BAD_REQUEST, "refused once on purpose");
    }
    let seq = b.seq;
    let duplicate = match f.stored.lock().unwrap().entry(seq) {
        std::collections::btree_map::Entry::Occupied(_) => true,
        std::collections::btree_map::Entry::Vacant(v) => {
            v.insert(b);
            false
        }
    };
    if f.drop_at_seq.load(Ordering::SeqCst) == seq && !f.dropped.swap(true, Ordering::SeqCst) {
        // Stored, but the client never hears so: the panic ends this connection's task and
        // the socket closes without a response, like a server crashing mid-request.
        panic!("fake server: dropping the connection of batch {seq} on purpose");
    }
    axum::Json(json!({"seq": seq, "duplicate": duplicate})).into_response()
}

async fn upload(State(f): State<Arc<Fake>>, Path(id): Path<String>, h: HeaderMap, body: axum::body::Bytes) -> Response {
    if !authorized(&h) {
        return problem(StatusCode::UNAUTHORIZED, "bad key");
    }
    let ct = h.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).map(str::to_owned);
    let n = body.len();
    f.uploads.lock().unwrap().push((id, ct, body.to_vec()));
    axum::Json(json!({"bytes": n, "format": "msft"})).into_response()
}

async fn track(State(f): State<Arc<Fake>>, Path(id): Path<String>, axum::extract::RawQuery(q): axum::extract::RawQuery, h: HeaderMap) -> Response {
    if !authorized(&h) {
        return problem(StatusCode::UNAUTHORIZED, "bad key");
    }
    let _ = f;
    let body = format!("track of {id} ({})", q.unwrap_or_default());
    ([(header::CONTENT_TYPE, "text/plain")], body).into_response()
}

async fn report(State(f): State<Arc<Fake>>, Path(id): Path<String>, h: HeaderMap) -> Response {
    if !authorized(&h) {
        return problem(StatusCode::UNAUTHORIZED, "bad key");
    }
    if id == "missing" {
        return problem(StatusCode::NOT_FOUND, "no session missing");
    }
    let n = f.stored.lock().unwrap().len();
    axum::Json(json!({"id": id, "batches": n})).into_response()
}

/// Serve `fake` on 127.0.0.1 at a free port; the server lives until the test's runtime ends.
pub async fn serve(fake: Arc<Fake>) -> SocketAddr {
    let app = Router::new()
        .route("/v1/sessions", post(create))
        .route("/v1/sessions/{id}/batches", post(batch))
        .route("/v1/sessions/{id}/log", post(upload))
        .route("/v1/sessions/{id}/track", axum::routing::get(track))
        .route("/v1/sessions/{id}/report", axum::routing::get(report))
        .with_state(fake);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind 127.0.0.1:0");
    let addr = listener.local_addr().expect("local addr");
    tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    addr
}
