//! `krok backup` (SqliteStore::backup): a consistent copy taken while the server runs.

mod common;

use common::{TestServer, ok_json};
use krok_server::store::sqlite::SqliteStore;
use serde_json::json;

#[tokio::test]
async fn a_backup_taken_while_serving_opens_as_the_same_data() {
    if common::on_postgres() {
        println!("krok backup copies SQLite files (PostgreSQL: pg_dump): skipped on PostgreSQL");
        return;
    }
    let srv = TestServer::start().await;
    let key = srv.tenant("lab").await;
    let sid = srv.session(&key, json!({"device": "pixel", "site": "fel"})).await;
    let copy = tempfile::tempdir().unwrap();
    let to = copy.path().join("krok.db");
    let url = common::config(srv.dir.path()).database_url;
    SqliteStore::backup(&url, &to).await.expect("backup");
    // It never overwrites.
    assert!(SqliteStore::backup(&url, &to).await.is_err());
    // The copy serves what the original had, with the same keys.
    let restored = TestServer::start_in(copy).await;
    let s = ok_json(restored.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
    assert_eq!(s["device"], "pixel");
    // The original is untouched and still serving.
    ok_json(srv.get(&format!("/v1/sessions/{sid}"), &key).await, 200).await;
}
