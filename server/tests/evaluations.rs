//! Batch evaluations over the API: a background job with progress, tables and SVG plots,
//! tenant-scoped, surviving a restart.

mod common;
use common::{TestServer, ok_json};
use reqwest::Method;
use serde_json::json;

#[tokio::test]
async fn evaluation_job_gives_tables_and_plots() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let a = srv.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    let b = srv.uploaded_msft_f8(&key, "5ddbb8dac5b77e0006b17a3f.txt.gz").await;
    let r = srv.post_json("/v1/evaluations", &key, json!({"sessions": [a, b], "systems": ["a", "b"]})).await;
    let job = ok_json(r, 202).await;
    assert_eq!(job["total"], 4);
    let id = job["id"].as_str().unwrap().to_string();
    let v = srv.evaluation_finished(&key, &id).await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["done"], 4);
    // Two groups (pdr / A, pdr / B), each over two runs, with the thesis's rows.
    let groups = v["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2);
    assert_eq!(groups[0]["runs"], 2);
    assert!(v["markdown"].as_str().unwrap().contains("| end-point error (m) |"));
    assert_eq!(v["runs"].as_array().unwrap().len(), 4);
    // The same numbers as the session's own report.
    let rep = ok_json(srv.get(&format!("/v1/sessions/{a}/report?system=b"), &key).await, 200).await;
    let run = v["runs"].as_array().unwrap().iter().find(|r| r["log"] == a.as_str() && r["system"] == "b").unwrap();
    assert_eq!(run["eval"]["end_error_m"], rep["evaluation"]["end_error_m"]);
    // Plots are SVG.
    let plots = v["plots"].as_array().unwrap();
    assert!(plots.len() >= 4, "{plots:?}");
    for p in plots {
        let r = srv.get(p.as_str().unwrap(), &key).await;
        assert_eq!(r.status(), 200);
        assert_eq!(r.headers()["content-type"], "image/svg+xml");
        assert!(r.text().await.unwrap().starts_with("<svg"));
    }
    assert_eq!(srv.get(&format!("/v1/evaluations/{id}/plots/nope"), &key).await.status(), 404);
    let list = ok_json(srv.get("/v1/evaluations", &key).await, 200).await;
    assert_eq!(list.as_array().unwrap().len(), 1);
}

/// An evaluation against a baseline (an earlier one of the tenant, done) matches every
/// session × strategy × system with its run there: the same request gives the same scores.
/// A baseline of another tenant is a 404, one not done a 422 naming the field.
#[tokio::test]
async fn an_evaluation_compares_with_its_baseline() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let other = srv.tenant("other").await;
    let a = srv.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    let b = srv.uploaded_msft_f8(&key, "5ddbb8dac5b77e0006b17a3f.txt.gz").await;
    let first = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a, b], "systems": ["b"]})).await, 202).await;
    let first_id = first["id"].as_str().unwrap().to_string();
    let before = srv.evaluation_finished(&key, &first_id).await;
    assert_eq!(before["status"], "done", "{before}");
    assert!(before["baseline"].is_null(), "no baseline asked: {before}");
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a, b], "systems": ["b"], "baseline": first_id})).await, 202).await;
    assert_eq!(job["request"]["baseline"], first_id.as_str());
    let v = srv.evaluation_finished(&key, job["id"].as_str().unwrap()).await;
    assert_eq!(v["status"], "done", "{v}");
    let c = &v["baseline"];
    let g = &c["groups"][0];
    assert_eq!((g["strategy"].as_str(), g["system"].as_str(), g["runs"].as_u64()), (Some("pdr"), Some("b"), Some(2)), "{c}");
    assert_eq!((g["better"].as_u64(), g["worse"].as_u64(), c["only_now"].as_u64(), c["only_before"].as_u64()), (Some(0), Some(0), Some(0), Some(0)), "{c}");
    for r in c["runs"].as_array().unwrap() {
        let log = r["log"].as_str().unwrap();
        let earlier = before["runs"].as_array().unwrap().iter().find(|x| x["log"] == log).unwrap();
        assert_eq!(r["before"], earlier["eval"]["errors"]["mean"], "{r}");
        assert_eq!(r["before"], r["after"], "{r}");
        assert_eq!(r["metric"], "mean_m");
    }
    assert!(v["markdown"].as_str().unwrap().contains(&format!("## Against the baseline (evaluation {first_id})")), "{v}");
    // Another tenant's evaluation, or none, is a 404.
    assert_eq!(srv.post_json("/v1/evaluations", &other, json!({"sessions": [srv.session(&other, json!({})).await], "baseline": first_id})).await.status(), 404);
    assert_eq!(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a], "baseline": "nope"})).await.status(), 404);
    // One not done yet (no worker runs it here) has nothing to compare with.
    let idle = TestServer::start_with(tempfile::tempdir().expect("dir"), |c| krok_server::Config { evaluation_workers: 0, ..c }).await;
    let key = idle.tenant("lab").await;
    let a = idle.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    let queued = ok_json(idle.post_json("/v1/evaluations", &key, json!({"sessions": [a]})).await, 202).await;
    let p = ok_json(idle.post_json("/v1/evaluations", &key, json!({"sessions": [a], "baseline": queued["id"]})).await, 422).await;
    assert_eq!(p["field"], "baseline");
    assert!(p["detail"].as_str().unwrap().contains("queued, not done"), "{p}");
}

#[tokio::test]
async fn evaluations_are_tenant_scoped_and_validated() {
    krok_testdata::data_or_skip!();
    let srv = TestServer::start().await;
    let key = srv.tenant("one").await;
    let other = srv.tenant("two").await;
    let a = srv.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    // Another tenant's session is a 404, as is its evaluation.
    assert_eq!(srv.post_json("/v1/evaluations", &other, json!({"sessions": [a]})).await.status(), 404);
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a]})).await, 202).await;
    let id = job["id"].as_str().unwrap();
    assert_eq!(srv.get(&format!("/v1/evaluations/{id}"), &other).await.status(), 404);
    // Bad requests name the field.
    let r = srv.post_json("/v1/evaluations", &key, json!({"sessions": [a], "strategies": ["magic"]})).await;
    let p = ok_json(r, 422).await;
    assert_eq!(p["field"], "strategies[0]");
    let p = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a], "systems": ["c"]})).await, 422).await;
    assert_eq!(p["field"], "systems[0]");
    assert_eq!(srv.post_json("/v1/evaluations", &key, json!({"sessions": []})).await.status(), 422);
    assert_eq!(srv.req(Method::GET, "/v1/evaluations", None).send().await.unwrap().status(), 401);
    // A session without checkpoints' worth of data is skipped with its reason, not a failure
    // of the whole job; a job of only such sessions fails with the reasons.
    let empty = srv.session(&key, json!({"device": "x"})).await;
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [a, empty]})).await, 202).await;
    let v = srv.evaluation_finished(&key, job["id"].as_str().unwrap()).await;
    assert_eq!(v["status"], "done");
    assert_eq!(v["skipped"][0]["session_id"], empty.as_str());
    let job = ok_json(srv.post_json("/v1/evaluations", &key, json!({"sessions": [empty]})).await, 202).await;
    let v = srv.evaluation_finished(&key, job["id"].as_str().unwrap()).await;
    assert_eq!(v["status"], "failed");
    assert!(v["error"].as_str().unwrap().contains("no data"), "{v}");
}

#[tokio::test]
async fn a_job_interrupted_by_a_crash_runs_after_restart() {
    krok_testdata::data_or_skip!();
    let mut srv = TestServer::start().await;
    let key = srv.tenant("crash").await;
    let a = srv.uploaded_msft_f8(&key, "5ddbb912c5b77e0006b17a4d.txt.gz").await;
    // Stop the server, then leave a job `running` in its database with its lease run out,
    // as a server killed in the middle of the job would.
    srv.running.take().unwrap().stop().await.unwrap();
    let store = krok_server::store::open(&common::database_url(srv.dir.path())).await.unwrap();
    let tenant = store.tenant_by_name("crash").await.unwrap().unwrap();
    let req = json!({"sessions": [a], "strategies": ["pdr"], "systems": ["b"]}).to_string();
    let rec = store.create_evaluation(&tenant.id, &req, 1).await.unwrap();
    let claimed = store.claim_evaluation("killed", std::time::Duration::from_millis(1)).await.unwrap().unwrap();
    assert_eq!((claimed.job.id.as_str(), claimed.job.status.as_str()), (rec.id.as_str(), "running"));
    store.close().await;
    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    let srv = TestServer::start_in(srv.dir).await;
    let v = srv.evaluation_finished(&key, &rec.id).await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["done"], 1);
}
