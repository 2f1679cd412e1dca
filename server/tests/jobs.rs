//! Evaluation jobs under load: tenants take turns, a tenant's queue has a cap, jobs can be
//! cancelled; and `/metrics` behind a key.

mod common;
use common::{ADMIN_KEY, TestServer, ok_json, problem};
use krok_server::store::{ClaimedJob, Store, StoreError};
use reqwest::Method;
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::Duration;

async fn status(srv: &TestServer, key: &str, id: &str) -> Value {
    ok_json(srv.get(&format!("/v1/evaluations/{id}"), key).await, 200).await
}

/// Poll until the job is `want` (10 s at most).
async fn wait_status(srv: &TestServer, key: &str, id: &str, want: &str) -> Value {
    for _ in 0..500 {
        let v = status(srv, key, id).await;
        if v["status"] == want {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("evaluation {id} never became {want}");
}

async fn delete(srv: &TestServer, key: &str, id: &str) -> reqwest::Response {
    srv.req(Method::DELETE, &format!("/v1/evaluations/{id}"), Some(key)).send().await.unwrap()
}

/// A job big enough to be still running while the test works on it (4,000 runs).
fn big_job(sid: &str) -> Value {
    json!({"sessions": vec![sid; 500], "strategies": ["pdr", "checkpoints", "fused", "fused+checkpoints"], "systems": ["a", "b"]})
}

async fn open_store(dir: &std::path::Path) -> Arc<dyn Store> {
    krok_server::store::open(&common::database_url(dir)).await.unwrap()
}

const LEASE: Duration = Duration::from_secs(30);

/// The claim numbers of `ids`, read from the database (claims are numbered in order).
async fn claim_seqs(dir: &std::path::Path, ids: &[&String]) -> Vec<i64> {
    let url = common::database_url(dir);
    let mut order = Vec::new();
    if common::on_postgres() {
        let pool = sqlx::PgPool::connect(&url).await.unwrap();
        for id in ids {
            order.push(sqlx::query_scalar::<_, i64>("SELECT claim_seq FROM evaluations WHERE id = $1").bind(id).fetch_one(&pool).await.unwrap());
        }
        pool.close().await;
    } else {
        let pool = sqlx::SqlitePool::connect(&url).await.unwrap();
        for id in ids {
            order.push(sqlx::query_scalar::<_, i64>("SELECT claim_seq FROM evaluations WHERE id = ?").bind(id).fetch_one(&pool).await.unwrap());
        }
        pool.close().await;
    }
    order
}

#[tokio::test]
async fn claims_take_turns_between_tenants() {
    let dir = tempfile::tempdir().unwrap();
    let _db = common::DbGuard::new(dir.path());
    let store = open_store(dir.path()).await;
    let [a, b, c] = [store.create_tenant("a").await.unwrap(), store.create_tenant("b").await.unwrap(), store.create_tenant("c").await.unwrap()];
    let job = |t: &str, n: i64| {
        let t = t.to_string();
        let store = &store;
        async move { store.create_evaluation(&t, "{}", n).await.unwrap().id }
    };
    let claims = std::sync::Mutex::new(std::collections::HashMap::<String, i64>::new());
    let claim = || async {
        store.claim_evaluation("test", LEASE).await.unwrap().map(|c: ClaimedJob| {
            claims.lock().unwrap().insert(c.job.id.clone(), c.claim_seq);
            c.job.id
        })
    };
    let seq = |id: &str| claims.lock().unwrap()[id];
    let finish = |id: String| {
        let store = &store;
        let s = seq(&id);
        async move { assert!(store.finish_evaluation(&id, s, Ok("{}")).await.unwrap(), "{id} was finished by its claim") }
    };
    // Tenant a queues three jobs before b and c queue one each.
    let a1 = job(&a.id, 8000).await;
    let a2 = job(&a.id, 8000).await;
    let a3 = job(&a.id, 8000).await;
    let b1 = job(&b.id, 1).await;
    let c1 = job(&c.id, 1).await;
    assert_eq!(store.queued_runs(&a.id).await.unwrap(), 24_000);
    // Each tenant's first job before any tenant's second; with nobody else waiting a's second
    // and third still run (no worker idles).
    assert_eq!(claim().await, Some(a1.clone()));
    assert_eq!(claim().await, Some(b1.clone()));
    assert_eq!(claim().await, Some(c1.clone()));
    assert_eq!(claim().await, Some(a2.clone()));
    // A tenant without a running job goes before one with two.
    let b2 = job(&b.id, 1).await;
    finish(b1.clone()).await;
    assert_eq!(claim().await, Some(b2.clone()));
    assert_eq!(claim().await, Some(a3.clone()));
    assert_eq!(claim().await, None);
    for id in [&a1, &a2, &a3, &b2, &c1] {
        finish(id.clone()).await;
    }
    // Among idle tenants the one served least recently goes first, even with a younger job.
    let b3 = job(&b.id, 1).await;
    let c2 = job(&c.id, 1).await;
    assert_eq!(claim().await, Some(c2.clone()));
    assert_eq!(claim().await, Some(b3.clone()));
    finish(b3.clone()).await;
    // Cancelled: a queued job is never claimed, a running one keeps `cancelled` through its
    // worker's progress and finish; a finished job cannot be cancelled; tenants are apart.
    let q = job(&a.id, 5).await;
    assert_eq!(store.cancel_evaluation(&a.id, &q).await.unwrap().status, "cancelled");
    assert!(store.evaluation_progress(&c2, seq(&c2), 1).await.unwrap(), "a running job is wanted");
    assert_eq!(store.cancel_evaluation(&c.id, &c2).await.unwrap().status, "cancelled");
    assert!(!store.evaluation_progress(&c2, seq(&c2), 1).await.unwrap(), "a cancelled job is no longer wanted");
    assert!(!store.renew_evaluation_lease(&c2, seq(&c2), LEASE).await.unwrap(), "nor is its lease renewed");
    assert!(!store.finish_evaluation(&c2, seq(&c2), Ok("{}")).await.unwrap());
    assert_eq!(store.get_evaluation(&c.id, &c2).await.unwrap().status, "cancelled");
    assert_eq!(claim().await, None);
    assert!(matches!(store.cancel_evaluation(&b.id, &b3).await, Err(StoreError::Conflict(_))));
    assert!(matches!(store.cancel_evaluation(&b.id, &q).await, Err(StoreError::NotFound(_))));
    assert_eq!(store.queued_runs(&a.id).await.unwrap(), 0);
    // A job another worker holds under a live lease stays its own at a (re)start; one whose
    // lease ran out (its worker crashed) is queued again; cancelled ones stay cancelled.
    let r = job(&a.id, 1).await;
    assert_eq!(claim().await, Some(r.clone()));
    assert!(store.renew_evaluation_lease(&r, seq(&r), LEASE).await.unwrap());
    assert_eq!(store.requeue_expired_evaluations().await.unwrap(), 0);
    assert_eq!(store.get_evaluation(&a.id, &r).await.unwrap().status, "running");
    assert!(store.renew_evaluation_lease(&r, seq(&r), Duration::from_millis(1)).await.unwrap());
    tokio::time::sleep(Duration::from_millis(10)).await;
    assert_eq!(store.requeue_expired_evaluations().await.unwrap(), 1);
    assert_eq!(store.get_evaluation(&a.id, &r).await.unwrap().status, "queued");
    assert_eq!(store.get_evaluation(&a.id, &q).await.unwrap().status, "cancelled");
    // Taken over: a claim whose lease ran out is claimable again (no restart needed), and
    // the old claim can no longer write progress, renew, or finish the job.
    let old = store.claim_evaluation("crashed", Duration::from_millis(1)).await.unwrap().unwrap();
    assert_eq!(old.job.id, r);
    tokio::time::sleep(Duration::from_millis(10)).await;
    let new = store.claim_evaluation("alive", LEASE).await.unwrap().unwrap();
    assert_eq!(new.job.id, r);
    assert!(new.claim_seq > old.claim_seq);
    assert!(!store.evaluation_progress(&r, old.claim_seq, 1).await.unwrap());
    assert!(!store.renew_evaluation_lease(&r, old.claim_seq, LEASE).await.unwrap());
    assert!(!store.finish_evaluation(&r, old.claim_seq, Err("the old claim")).await.unwrap());
    assert_eq!(store.get_evaluation(&a.id, &r).await.unwrap().status, "running");
    // A worker shutting down puts its job back at once.
    assert!(store.release_evaluation(&r, new.claim_seq).await.unwrap());
    assert_eq!(store.get_evaluation(&a.id, &r).await.unwrap().status, "queued");
    let again = store.claim_evaluation("alive", LEASE).await.unwrap().unwrap();
    assert!(store.finish_evaluation(&r, again.claim_seq, Ok("{}")).await.unwrap());
    assert_eq!(store.get_evaluation(&a.id, &r).await.unwrap().status, "done");
    store.close().await;
}

#[tokio::test]
async fn a_small_job_does_not_wait_behind_a_big_tenant() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key_a = srv.tenant("big").await;
    let key_b = srv.tenant("small").await;
    let sa = srv.uploaded_msft_f8(&key_a, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    let sb = srv.uploaded_msft_f8(&key_b, "5ddbb8dac5b77e0006b17a3f.txt.gz").await;
    // Queue the jobs with the server stopped, so the order they wait in is known: two of a's
    // before b's one; then run them on one worker.
    let mut srv = srv;
    srv.running.take().unwrap().stop().await.unwrap();
    let dir = srv.dir;
    let store = open_store(dir.path()).await;
    let a = store.tenant_by_name("big").await.unwrap().unwrap();
    let b = store.tenant_by_name("small").await.unwrap().unwrap();
    let big = json!({"sessions": vec![&sa; 20], "strategies": ["pdr"], "systems": ["a", "b"]}).to_string();
    let a1 = store.create_evaluation(&a.id, &big, 40).await.unwrap().id;
    let a2 = store.create_evaluation(&a.id, &big, 40).await.unwrap().id;
    let small = json!({"sessions": [sb], "strategies": ["pdr"], "systems": ["b"]}).to_string();
    let b1 = store.create_evaluation(&b.id, &small, 1).await.unwrap().id;
    store.close().await;
    let srv = TestServer::start_with(dir, |c| krok_server::Config { evaluation_workers: 1, ..c }).await;
    let vb = srv.evaluation_finished(&key_b, &b1).await;
    assert_eq!(vb["status"], "done", "{vb}");
    assert_eq!(srv.evaluation_finished(&key_a, &a1).await["status"], "done");
    assert_eq!(srv.evaluation_finished(&key_a, &a2).await["status"], "done");
    // b's job was claimed before a's second: first come first served would have run both of
    // a's first. The claim order is read from the database (a's cached runs finish too fast
    // for polling to tell).
    let mut srv = srv;
    srv.running.take().unwrap().stop().await.unwrap();
    let order = claim_seqs(srv.dir.path(), &[&a1, &a2, &b1]).await;
    assert!(order[0] < order[2] && order[2] < order[1], "claims a1, a2, b1 in the order {order:?}");
}

#[tokio::test]
async fn jobs_are_capped_and_cancelled() {
    krok_testdata::data_or_skip!();
    let dir = tempfile::tempdir().unwrap();
    // One worker: a job queued behind the big one stays queued while the big one runs.
    let srv = TestServer::start_with(dir, |c| krok_server::Config { evaluation_workers: 1, max_queued_runs_per_tenant: 4002, ..c }).await;
    let key = srv.tenant("lab").await;
    let other = srv.tenant("other").await;
    let sid = srv.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    let big = ok_json(srv.post_json("/v1/evaluations", &key, big_job(&sid)).await, 202).await;
    let big = big["id"].as_str().unwrap().to_string();
    wait_status(&srv, &key, &big, "running").await;
    let one = json!({"sessions": [sid], "strategies": ["pdr"], "systems": ["b"]});
    let queued = ok_json(srv.post_json("/v1/evaluations", &key, one.clone()).await, 202).await;
    let queued = queued["id"].as_str().unwrap().to_string();
    // 4,001 runs queued or running: two more would pass the cap of 4,002.
    let r = srv.post_json("/v1/evaluations", &key, json!({"sessions": [sid], "strategies": ["pdr"]})).await;
    assert_eq!(r.status(), 429);
    assert!(r.headers().get("retry-after").and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok()).is_some());
    let p = problem(r, 429).await;
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.contains("4001") && detail.contains("4002"), "{detail}");
    // A job bigger than the cap could never be queued: 422, not "retry later".
    let p = problem(
        srv.post_json(
            "/v1/evaluations",
            &key,
            json!({"sessions": vec![&sid; 500], "strategies": ["pdr", "checkpoints", "fused", "fused+checkpoints", "gnss"]}),
        )
        .await,
        422,
    )
    .await;
    assert_eq!(p["field"], "sessions");
    // Another tenant's job is not there to cancel.
    problem(delete(&srv, &other, &big).await, 404).await;
    problem(delete(&srv, &key, "evl_nope").await, 404).await;
    // Cancel the queued job, then the running one.
    let v = ok_json(delete(&srv, &key, &queued).await, 200).await;
    assert_eq!(v["status"], "cancelled");
    let v = ok_json(delete(&srv, &key, &big).await, 200).await;
    assert_eq!(v["status"], "cancelled");
    problem(delete(&srv, &key, &big).await, 409).await;
    // The next job runs on the one worker only once the cancelled one let go of it.
    let next = ok_json(srv.post_json("/v1/evaluations", &key, one).await, 202).await;
    let next = next["id"].as_str().unwrap().to_string();
    assert_eq!(srv.evaluation_finished(&key, &next).await["status"], "done");
    let b = status(&srv, &key, &big).await;
    assert_eq!(b["status"], "cancelled", "{b}");
    assert!(b["done"].as_i64().unwrap() < 4000, "{}", b["done"]);
    assert!(b["groups"].is_null() && b["plots"].is_null());
    let q = status(&srv, &key, &queued).await;
    assert_eq!((q["status"].as_str(), q["done"].as_i64()), (Some("cancelled"), Some(0)), "{q}");
    // A finished job cannot be cancelled.
    let p = problem(delete(&srv, &key, &next).await, 409).await;
    assert!(p["detail"].as_str().unwrap().contains("done"), "{p}");
    assert_eq!(status(&srv, &key, &next).await["status"], "done");
}

#[tokio::test]
async fn metrics_can_need_a_key() {
    let dir = tempfile::tempdir().unwrap();
    let srv = TestServer::start_with(dir, |c| krok_server::Config { metrics_key: Some("scrape-secret".into()), ..c }).await;
    problem(srv.req(Method::GET, "/metrics", None).send().await.unwrap(), 401).await;
    problem(srv.req(Method::GET, "/metrics", Some("wrong")).send().await.unwrap(), 401).await;
    // An API key, even an admin one, is not the metrics key.
    problem(srv.req(Method::GET, "/metrics", Some(ADMIN_KEY)).send().await.unwrap(), 401).await;
    let r = srv.req(Method::GET, "/metrics", Some("scrape-secret")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.text().await.unwrap().contains("krok_http_requests_total"));
    let r = srv.req(Method::GET, "/healthz", None).send().await.unwrap();
    assert_eq!(r.status(), 200);
    // Without a metrics key configured, /metrics stays public.
    let open = TestServer::start().await;
    assert_eq!(open.req(Method::GET, "/metrics", None).send().await.unwrap().status(), 200);
}
