//! Key management: listing and revoking (admin: all; a tenant: its own), expiry, the
//! bootstrap admin key retired by a new KROK_ADMIN_KEY, and failed authentications
//! rate-limited per client address.

mod common;

use common::*;
use krok_server::Config;
use reqwest::Method;
use serde_json::{Value, json};
use std::time::Duration;

async fn new_tenant(srv: &TestServer, name: &str) -> String {
    let t: Value = ok_json(srv.post_json("/v1/tenants", ADMIN_KEY, json!({"name": name})).await, 201).await;
    t["id"].as_str().unwrap().to_string()
}

async fn new_key(srv: &TestServer, body: Value) -> Value {
    ok_json(srv.post_json("/v1/keys", ADMIN_KEY, body).await, 201).await
}

async fn status(srv: &TestServer, m: Method, path: &str, key: &str) -> u16 {
    srv.req(m, path, Some(key)).send().await.unwrap().status().as_u16()
}

fn ids(list: &Value) -> Vec<String> {
    list["items"].as_array().unwrap().iter().map(|k| k["id"].as_str().unwrap().to_string()).collect()
}

#[tokio::test]
async fn keys_are_listed_and_revoked_within_their_tenant() {
    let srv = TestServer::start().await;
    let ta = new_tenant(&srv, "a").await;
    let tb = new_tenant(&srv, "b").await;
    let a1 = new_key(&srv, json!({"tenant_id": ta, "label": "phone"})).await;
    let a2 = new_key(&srv, json!({"tenant_id": ta})).await;
    let b1 = new_key(&srv, json!({"tenant_id": tb})).await;
    let (a1k, a2k, b1k) = (a1["key"].as_str().unwrap(), a2["key"].as_str().unwrap(), b1["key"].as_str().unwrap());

    // A tenant sees its own keys only, whatever it asks for; never a key itself.
    let mine = ok_json(srv.get("/v1/keys", a1k).await, 200).await;
    // Listed by creation time, then id: two keys made in the same millisecond come in id order.
    let (a1id, a2id) = (a1["id"].as_str().unwrap(), a2["id"].as_str().unwrap());
    let same_ms = a1["created_at"] == a2["created_at"];
    let want = if same_ms && a2id < a1id { vec![a2id, a1id] } else { vec![a1id, a2id] };
    assert_eq!(ids(&mine), want, "{mine}");
    let phone = mine["items"].as_array().unwrap().iter().find(|k| k["id"] == a1id).unwrap();
    assert!(phone.get("key").is_none() && phone.get("hash").is_none(), "{mine}");
    assert_eq!(phone["label"], "phone");
    assert_eq!(phone["expired"], false);
    let sneaky = ok_json(srv.get(&format!("/v1/keys?tenant_id={tb}"), a1k).await, 200).await;
    assert_eq!(ids(&sneaky), ids(&mine));
    // The admin sees every tenant's (the bootstrap key too), or one tenant's.
    let all = ok_json(srv.get("/v1/keys", ADMIN_KEY).await, 200).await;
    assert_eq!(all["items"].as_array().unwrap().len(), 4, "{all}");
    assert!(all["items"].as_array().unwrap().iter().any(|k| k["bootstrap"] == true && k["admin"] == true), "{all}");
    assert_eq!(ids(&ok_json(srv.get(&format!("/v1/keys?tenant_id={tb}"), ADMIN_KEY).await, 200).await), vec![b1["id"].as_str().unwrap()]);

    // Another tenant's key is not there for a tenant; its own is revoked at once (it was
    // just used, so cached).
    assert_eq!(status(&srv, Method::DELETE, &format!("/v1/keys/{}", b1["id"].as_str().unwrap()), a1k).await, 404);
    assert_eq!(status(&srv, Method::GET, "/v1/keys", b1k).await, 200);
    assert_eq!(status(&srv, Method::GET, "/v1/walkers", a2k).await, 200);
    assert_eq!(status(&srv, Method::DELETE, &format!("/v1/keys/{}", a2["id"].as_str().unwrap()), a1k).await, 204);
    let p = problem(srv.get("/v1/walkers", a2k).await, 401).await;
    assert!(p["detail"].as_str().unwrap().contains("unknown"), "{p}");
    assert_eq!(status(&srv, Method::DELETE, &format!("/v1/keys/{}", a2["id"].as_str().unwrap()), a1k).await, 404);
    // The admin revokes any tenant's.
    assert_eq!(status(&srv, Method::DELETE, &format!("/v1/keys/{}", b1["id"].as_str().unwrap()), ADMIN_KEY).await, 204);
    problem(srv.get("/v1/walkers", b1k).await, 401).await;
    assert_eq!(status(&srv, Method::GET, "/v1/walkers", a1k).await, 200);
    // Creating keys stays an admin's.
    problem(srv.post_json("/v1/keys", a1k, json!({"tenant_id": ta})).await, 403).await;
    // A non-admin key cannot revoke an admin key, even one of its own tenant.
    let admin_of_a = new_key(&srv, json!({"tenant_id": ta, "admin": true})).await;
    assert_eq!(status(&srv, Method::DELETE, &format!("/v1/keys/{}", admin_of_a["id"].as_str().unwrap()), a1k).await, 404);
    assert_eq!(status(&srv, Method::GET, "/v1/keys", admin_of_a["key"].as_str().unwrap()).await, 200);
}

#[tokio::test]
async fn an_expired_key_gets_401() {
    let srv = TestServer::start().await;
    let t = new_tenant(&srv, "exp").await;
    let k = new_key(&srv, json!({"tenant_id": t, "expires_in_s": 1})).await;
    assert!(k["expires_at"].is_string(), "{k}");
    let key = k["key"].as_str().unwrap();
    assert_eq!(status(&srv, Method::GET, "/v1/walkers", key).await, 200);
    tokio::time::sleep(Duration::from_millis(1100)).await;
    let p = problem(srv.get("/v1/walkers", key).await, 401).await;
    assert!(p["detail"].as_str().unwrap().contains("expired"), "{p}");
    let listed = ok_json(srv.get(&format!("/v1/keys?tenant_id={t}"), ADMIN_KEY).await, 200).await;
    assert_eq!(listed["items"][0]["expired"], true, "{listed}");
    for bad in [json!(0), json!(400_000_000u64), json!(-1), json!("soon")] {
        let r = srv.post_json("/v1/keys", ADMIN_KEY, json!({"tenant_id": t, "expires_in_s": bad})).await;
        let s = r.status().as_u16();
        assert!(s == 422 || s == 400, "{bad}: {s}");
    }
    let p = problem(srv.post_json("/v1/keys", ADMIN_KEY, json!({"tenant_id": t, "expires_in_s": 0})).await, 422).await;
    assert_eq!(p["field"], "expires_in_s");
    // A key without expiry has none.
    let forever = new_key(&srv, json!({"tenant_id": t})).await;
    assert!(forever.get("expires_at").is_none(), "{forever}");
}

fn config_with(dir: &std::path::Path, admin_key: Option<&str>) -> Config {
    Config { admin_key: admin_key.map(str::to_string), ..config(dir) }
}

#[tokio::test]
async fn a_new_admin_key_at_start_retires_the_previous_bootstrap_key() {
    let dir = tempfile::tempdir().unwrap();
    let _db = common::DbGuard::new(dir.path());
    let http = reqwest::Client::new();
    let get = |base: String, key: String| {
        let http = http.clone();
        async move { http.get(format!("{base}/v1/keys")).bearer_auth(key).send().await.unwrap().status().as_u16() }
    };
    // First start without a key: one is generated.
    let r = krok_server::start(config_with(dir.path(), None)).await.unwrap();
    let generated = r.generated_admin_key.clone().expect("a generated admin key");
    let base = format!("http://{}", r.addr);
    // An admin key made through the API, and a tenant's.
    let admin_t: Value = http.get(format!("{base}/v1/keys")).bearer_auth(&generated).send().await.unwrap().json().await.unwrap();
    let admin_tenant = admin_t["items"][0]["tenant_id"].as_str().unwrap().to_string();
    let made: Value = http
        .post(format!("{base}/v1/keys"))
        .bearer_auth(&generated)
        .json(&json!({"tenant_id": admin_tenant, "admin": true}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let made = made["key"].as_str().unwrap().to_string();
    r.stop().await.unwrap();

    // KROK_ADMIN_KEY set: the generated key goes, the API-made key stays.
    let r = krok_server::start(config_with(dir.path(), Some("krok_first_admin_key_00000000000000000000000000000000000"))).await.unwrap();
    assert!(r.generated_admin_key.is_none());
    let base = format!("http://{}", r.addr);
    assert_eq!(get(base.clone(), generated.clone()).await, 401);
    assert_eq!(get(base.clone(), "krok_first_admin_key_00000000000000000000000000000000000".into()).await, 200);
    assert_eq!(get(base.clone(), made.clone()).await, 200);
    r.stop().await.unwrap();

    // The same key again changes nothing; a new one retires it.
    let r = krok_server::start(config_with(dir.path(), Some("krok_first_admin_key_00000000000000000000000000000000000"))).await.unwrap();
    assert_eq!(get(format!("http://{}", r.addr), "krok_first_admin_key_00000000000000000000000000000000000".into()).await, 200);
    r.stop().await.unwrap();
    let r = krok_server::start(config_with(dir.path(), Some("krok_second_admin_key_0000000000000000000000000000000000"))).await.unwrap();
    let base = format!("http://{}", r.addr);
    assert_eq!(get(base.clone(), "krok_first_admin_key_00000000000000000000000000000000000".into()).await, 401);
    assert_eq!(get(base.clone(), "krok_second_admin_key_0000000000000000000000000000000000".into()).await, 200);
    assert_eq!(get(base.clone(), made.clone()).await, 200);
    let all: Value = http.get(format!("{base}/v1/keys")).bearer_auth(&made).send().await.unwrap().json().await.unwrap();
    let bootstrap = all["items"].as_array().unwrap().iter().filter(|k| k["bootstrap"] == true).count();
    assert_eq!(bootstrap, 1, "{all}");
    r.stop().await.unwrap();
}

#[tokio::test]
async fn failed_authentications_are_rate_limited_per_address() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = Config { auth_fail_burst: 5, auth_fail_per_s: 0.5, ..config(dir.path()) };
    let running = krok_server::start(cfg).await.unwrap();
    let srv = TestServer::over(running, dir);
    let key = srv.tenant("limited").await;
    // Used once, so it is known (cached) before the guessing starts.
    assert_eq!(status(&srv, Method::GET, "/v1/walkers", &key).await, 200);
    // No key at all costs nothing and is not counted.
    for _ in 0..10 {
        problem(srv.req(Method::GET, "/v1/walkers", None).send().await.unwrap(), 401).await;
    }
    for i in 0..5 {
        let p = problem(srv.get("/v1/walkers", &format!("krok_wrong_{i}")).await, 401).await;
        assert!(p["detail"].as_str().unwrap().contains("unknown"), "{p}");
    }
    let r = srv.get("/v1/walkers", "krok_wrong_6").await;
    let retry: u64 = r.headers().get("retry-after").expect("Retry-After").to_str().unwrap().parse().unwrap();
    assert!((1..=2).contains(&retry), "{retry}");
    problem(r, 429).await;
    // Push token guesses count too.
    let r = srv.req(Method::GET, "/v1/push/osmand/push_wrong?id=d&lat=1&lon=2&timestamp=1700000000", None).send().await.unwrap();
    problem(r, 429).await;
    // A key already known still works from the throttled address.
    assert_eq!(status(&srv, Method::GET, "/v1/walkers", &key).await, 200);
    // Two seconds later one more guess is allowed (and fails), then it waits again.
    tokio::time::sleep(Duration::from_millis(2100)).await;
    problem(srv.get("/v1/walkers", "krok_wrong_7").await, 401).await;
    problem(srv.get("/v1/walkers", "krok_wrong_8").await, 429).await;
}
