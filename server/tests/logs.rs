//! Keys and push tokens never reach the logs, at any level: every span and event is
//! captured at TRACE while a phone pushes and a client sends a key in the query.

mod common;

use common::*;
use reqwest::Method;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tracing::field::{Field, Visit};
use tracing::span::{Attributes, Id, Record};
use tracing::{Event, Metadata, Subscriber};

/// Every field of every span and event, as text.
struct Capture {
    text: Arc<Mutex<String>>,
    next: AtomicU64,
}

struct Fields<'a>(&'a mut String);

impl Visit for Fields<'_> {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        let _ = write!(self.0, " {}={:?}", field.name(), value);
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        let _ = write!(self.0, " {}={}", field.name(), value);
    }
}

impl Capture {
    fn add(&self, meta: &Metadata<'_>, f: impl FnOnce(&mut Fields<'_>)) {
        if let Ok(mut t) = self.text.lock() {
            let _ = write!(t, "{} {}:", meta.level(), meta.target());
            f(&mut Fields(&mut t));
            t.push('\n');
        }
    }
}

impl Subscriber for Capture {
    fn enabled(&self, _: &Metadata<'_>) -> bool {
        true
    }
    fn new_span(&self, a: &Attributes<'_>) -> Id {
        self.add(a.metadata(), |v| a.record(v));
        Id::from_u64(self.next.fetch_add(1, Ordering::Relaxed))
    }
    fn record(&self, _: &Id, r: &Record<'_>) {
        if let Ok(mut t) = self.text.lock() {
            r.record(&mut Fields(&mut t));
            t.push('\n');
        }
    }
    fn record_follows_from(&self, _: &Id, _: &Id) {}
    fn event(&self, e: &Event<'_>) {
        self.add(e.metadata(), |v| e.record(v));
    }
    fn enter(&self, _: &Id) {}
    fn exit(&self, _: &Id) {}
}

#[tokio::test]
async fn push_tokens_and_keys_are_not_logged() {
    let text = Arc::new(Mutex::new(String::new()));
    tracing::subscriber::set_global_default(Capture { text: text.clone(), next: AtomicU64::new(1) }).expect("the only subscriber");
    let srv = TestServer::start().await;
    let key = srv.tenant("quiet").await;
    let t: Value = ok_json(srv.post_json("/v1/push-tokens", &key, json!({"device": "phone"})).await, 201).await;
    let token = t["token"].as_str().unwrap().to_string();
    ok_json(srv.req(Method::GET, &format!("/v1/push/osmand/{token}?id=d&lat=49.2&lon=16.6&timestamp=1700000000"), None).send().await.unwrap(), 200).await;
    let msg =
        json!({"messageId": 1, "sessionId": "s", "payload": [{"name": "compass", "time": 1_700_000_000_100_000_000i64, "values": {"magneticBearing": 4}}]});
    ok_json(srv.req(Method::POST, &format!("/v1/push/sensorlogger/{token}"), None).json(&msg).send().await.unwrap(), 200).await;
    // A wrong token, and a key in the query (not how keys are sent, but clients do).
    srv.req(Method::GET, &format!("/v1/push/osmand/{token}x?id=d&lat=1&lon=2"), None).send().await.unwrap();
    srv.req(Method::GET, &format!("/v1/walkers?api_key={key}&token={token}"), Some(&key)).send().await.unwrap();
    drop(srv);
    let logged = text.lock().unwrap().clone();
    // The capture works: the requests are there, with the secrets taken out.
    assert!(logged.contains("/v1/push/osmand/[redacted]?id=d&lat=49.2"), "{logged}");
    assert!(logged.contains("/v1/push/sensorlogger/[redacted]"), "{logged}");
    assert!(logged.contains("api_key=[redacted]&token=[redacted]"), "{logged}");
    let secret_tail = |s: &str| s.rsplit('_').next().unwrap().to_string();
    for secret in [token.as_str(), key.as_str(), ADMIN_KEY] {
        assert!(!logged.contains(&secret_tail(secret)), "{secret} logged:\n{logged}");
    }
}
