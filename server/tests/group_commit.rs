//! Group commit: batches posted at once share transactions, yet each gets its own answer —
//! a refused batch (session full, no such session) or a replay leaves the others stored,
//! the counters add up, and everything acknowledged is still there after a restart.

mod common;

use common::*;
use futures_util::FutureExt;
use futures_util::future::join_all;
use reqwest::Method;
use serde_json::{Value, json};

fn batch(seq: u64) -> Value {
    let t = 1_700_000_000.0 + seq as f64;
    json!({"seq": seq, "steps": [{"t": t}, {"t": t + 0.5}], "azimuth": [{"t": t, "azimuth_deg": 90.0}]})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_batches_each_get_their_own_answer() {
    let dir = tempfile::tempdir().unwrap();
    // 40 steps per session: the 21st two-step batch is refused.
    let srv = TestServer::start_with(dir, |c| krok_server::Config { max_session_steps: 40, ..c }).await;
    let key = srv.tenant("group").await;
    let full = srv.session(&key, json!({"device": "full"})).await;
    let twice = srv.session(&key, json!({"device": "twice"})).await;

    let mut posts = Vec::new();
    // 40 distinct batches to a session that takes 20,
    for seq in 0..40u64 {
        posts.push(("full", seq, post(&srv, &key, &full, seq)));
    }
    // each of 20 batches twice to another,
    for seq in 0..20u64 {
        for _ in 0..2 {
            posts.push(("twice", seq, post(&srv, &key, &twice, seq)));
        }
    }
    // and 10 to a session that does not exist, all at once.
    for seq in 0..10u64 {
        posts.push(("none", seq, post(&srv, &key, "ses_000000000000000000000000", seq)));
    }
    let (what, futs): (Vec<_>, Vec<_>) = posts.into_iter().map(|(w, s, f)| ((w, s), f)).unzip();
    let answers: Vec<_> = join_all(futs).await.into_iter().map(|r| r.expect("request")).collect();

    let (mut full_ok, mut full_refused, mut fresh, mut replays, mut missing) = (0, 0, vec![0; 20], 0, 0);
    for ((w, seq), r) in what.into_iter().zip(answers) {
        let status = r.status().as_u16();
        let body: Value = r.json().await.unwrap();
        match (w, status) {
            ("full", 200) => full_ok += 1,
            ("full", 422) => {
                assert!(body["detail"].as_str().unwrap().contains("steps"), "{body}");
                full_refused += 1
            }
            ("twice", 200) if body["duplicate"] == false => fresh[seq as usize] += 1,
            ("twice", 200) => replays += 1,
            ("none", 404) => missing += 1,
            _ => panic!("{w} seq {seq}: {status} {body}"),
        }
    }
    assert_eq!((full_ok, full_refused, replays, missing), (20, 20, 20, 10));
    assert!(fresh.iter().all(|&n| n == 1), "each seq stored once: {fresh:?}");

    check(&srv, &key, &full, &twice).await;
    let srv = srv.restart().await;
    check(&srv, &key, &full, &twice).await;
}

fn post(srv: &TestServer, key: &str, session: &str, seq: u64) -> impl std::future::Future<Output = reqwest::Result<reqwest::Response>> + use<> {
    srv.req(Method::POST, &format!("/v1/sessions/{session}/batches"), Some(key)).json(&batch(seq)).send()
}

async fn check(srv: &TestServer, key: &str, full: &str, twice: &str) {
    let f: Value = ok_json(srv.get(&format!("/v1/sessions/{full}"), key).await, 200).await;
    let t: Value = ok_json(srv.get(&format!("/v1/sessions/{twice}"), key).await, 200).await;
    // One revision per stored batch, none for a replay or a refusal.
    assert_eq!((f["steps_total"].as_i64(), f["rev"].as_i64()), (Some(40), Some(20)), "{f}");
    assert_eq!((t["steps_total"].as_i64(), t["rev"].as_i64()), (Some(40), Some(20)), "{t}");
}

/// Batches and the pool's writes at once (new sessions, batches deleted): the batch writer
/// and the pool's writer are two SQLite connections taking the database's write lock in
/// turn; every write is answered with success and the counters add up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batches_and_other_writes_at_once() {
    let srv = TestServer::start().await;
    let key = srv.tenant("mixed").await;
    let mut sessions = Vec::new();
    for i in 0..4 {
        sessions.push(srv.session(&key, json!({"device": format!("p{i}")})).await);
    }
    for seq in 0..10u64 {
        ok_json(post(&srv, &key, &sessions[0], seq).await.unwrap(), 200).await;
    }
    let mut writes = Vec::new();
    for (i, s) in sessions.iter().enumerate() {
        for seq in 10..40u64 {
            writes.push(("batch", post(&srv, &key, s, seq + i as u64 * 100).boxed()));
        }
    }
    for seq in 0..10u64 {
        writes.push(("delete", srv.req(Method::DELETE, &format!("/v1/sessions/{}/batches/{seq}", sessions[0]), Some(&key)).send().boxed()));
    }
    for i in 0..20 {
        writes.push(("session", srv.req(Method::POST, "/v1/sessions", Some(&key)).json(&json!({"device": format!("new{i}")})).send().boxed()));
    }
    let (what, futs): (Vec<_>, Vec<_>) = writes.into_iter().unzip();
    for (w, r) in what.into_iter().zip(join_all(futs).await) {
        let r = r.expect("request");
        let status = r.status();
        assert!(status.is_success(), "{w}: {status} {}", r.text().await.unwrap());
    }
    for s in &sessions {
        let v: Value = ok_json(srv.get(&format!("/v1/sessions/{s}"), &key).await, 200).await;
        // 30 two-step batches each; the first session's 10 earlier ones deleted.
        assert_eq!(v["steps_total"].as_i64(), Some(60), "{v}");
    }
}
