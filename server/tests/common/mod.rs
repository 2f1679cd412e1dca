//! Test support: a real server on 127.0.0.1:0 over a temporary database, and a client.
//! The database is SQLite in the test's temp dir, or, with `KROK_TEST_POSTGRES` set to a
//! PostgreSQL URL (a role that may create databases), a fresh PostgreSQL database named
//! after the temp dir, so a restart on the same dir finds the same data.
#![allow(dead_code)]

pub mod database;
pub mod process;

#[allow(unused_imports)]
pub use database::{DbGuard, database_url, on_postgres};

use krok_server::{Config, Running};
use reqwest::{Client, Method, RequestBuilder, Response};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

pub const ADMIN_KEY: &str = "krok_test_admin_key_0123456789abcdef0123456789abcdef";

pub struct TestServer {
    pub running: Option<Running>,
    pub base: String,
    pub dir: tempfile::TempDir,
    pub http: Client,
    /// Drops the PostgreSQL database at the end (the first server on the dir holds it).
    pub db: Option<DbGuard>,
}

pub fn config(dir: &Path) -> Config {
    Config {
        addr: "127.0.0.1:0".into(),
        database_url: database_url(dir),
        admin_key: Some(ADMIN_KEY.into()),
        upload_limit: 32 << 20,
        spool_dir: Some(dir.to_path_buf()),
        demo: false,
        tile_url: None,
        // Tests watch the background refresh follow every batch.
        live_track_refresh: std::time::Duration::ZERO,
        ..Config::default()
    }
}

impl TestServer {
    pub async fn start() -> TestServer {
        let dir = tempfile::tempdir().expect("temp dir");
        Self::start_in(dir).await
    }

    pub async fn start_in(dir: tempfile::TempDir) -> TestServer {
        Self::start_with(dir, |c| c).await
    }

    /// Start on `dir` with the test config changed by `f`.
    pub async fn start_with(dir: tempfile::TempDir, f: impl FnOnce(Config) -> Config) -> TestServer {
        let running = krok_server::start(f(config(dir.path()))).await.expect("server starts");
        Self::over(running, dir)
    }

    /// A TestServer over a server started by the test itself on `dir`'s database.
    pub fn over(running: Running, dir: tempfile::TempDir) -> TestServer {
        let base = format!("http://{}", running.addr);
        let db = DbGuard::new(dir.path());
        TestServer { running: Some(running), base, dir, http: Client::new(), db }
    }

    /// Stop gracefully and start again on the same database.
    pub async fn restart(mut self) -> TestServer {
        if let Some(r) = self.running.take() {
            r.stop().await.expect("stops");
        }
        let db = self.db.take();
        let mut s = Self::start_in(self.dir).await;
        s.db = s.db.take().or(db);
        s
    }

    pub fn req(&self, m: Method, path: &str, key: Option<&str>) -> RequestBuilder {
        let r = self.http.request(m, format!("{}{path}", self.base));
        match key {
            Some(k) => r.bearer_auth(k),
            None => r,
        }
    }

    pub async fn post_json(&self, path: &str, key: &str, body: Value) -> Response {
        self.req(Method::POST, path, Some(key)).json(&body).send().await.expect("request")
    }

    pub async fn get(&self, path: &str, key: &str) -> Response {
        self.req(Method::GET, path, Some(key)).send().await.expect("request")
    }

    /// A new tenant and a key of it.
    pub async fn tenant(&self, name: &str) -> String {
        let t: Value = ok_json(self.post_json("/v1/tenants", ADMIN_KEY, json!({"name": name})).await, 201).await;
        let k: Value = ok_json(self.post_json("/v1/keys", ADMIN_KEY, json!({"tenant_id": t["id"]})).await, 201).await;
        k["key"].as_str().expect("key").to_string()
    }

    pub async fn session(&self, key: &str, body: Value) -> String {
        let s: Value = ok_json(self.post_json("/v1/sessions", key, body).await, 201).await;
        s["id"].as_str().expect("id").to_string()
    }

    /// A new session with the MSFT site2/F8 path `name` (gzip) uploaded; its id.
    pub async fn uploaded_msft_f8(&self, key: &str, name: &str) -> String {
        let sid = self.session(key, json!({"device": "pixel"})).await;
        self.upload_gzip(key, &sid, real(&format!("msft-indoor/site2/F8/path_data_files/{name}"))).await;
        sid
    }

    /// Post `body` as session `sid`'s log with content type `ctype`.
    pub async fn upload_log(&self, key: &str, sid: &str, ctype: &str, body: Vec<u8>) -> Response {
        self.req(Method::POST, &format!("/v1/sessions/{sid}/log"), Some(key)).header("content-type", ctype).body(body).send().await.expect("request")
    }

    /// Post a gzip log to session `sid`, assert it was taken; returns the ingest report.
    pub async fn upload_gzip(&self, key: &str, sid: &str, body: Vec<u8>) -> Value {
        ok_json(self.upload_log(key, sid, "application/gzip", body).await, 200).await
    }

    /// Poll an evaluation job until it is done or failed (20 s at most); returns its record.
    pub async fn evaluation_finished(&self, key: &str, id: &str) -> Value {
        for _ in 0..200 {
            let v = ok_json(self.get(&format!("/v1/evaluations/{id}"), key).await, 200).await;
            if v["status"] == "done" || v["status"] == "failed" || v["status"] == "cancelled" {
                return v;
            }
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
        panic!("evaluation {id} did not finish");
    }
}

/// Assert the status and parse the JSON body.
pub async fn ok_json(r: Response, status: u16) -> Value {
    let got = r.status().as_u16();
    let text = r.text().await.expect("body");
    assert_eq!(got, status, "body: {text}");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

/// Assert a problem+json error with `status`; returns the problem.
pub async fn problem(r: Response, status: u16) -> Value {
    let ctype = r.headers().get("content-type").map(|v| v.to_str().unwrap_or("").to_string()).unwrap_or_default();
    let p = ok_json(r, status).await;
    assert_eq!(ctype, "application/problem+json", "{p}");
    assert_eq!(p["status"], status);
    assert!(p["title"].is_string() && p["type"].is_string() && p["detail"].is_string(), "{p}");
    p
}

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The data directory (`KROK_DATA_DIR`); a test calls `krok_testdata::data_or_skip!()`
/// first, so this is only reached when it exists.
pub fn data_dir() -> PathBuf {
    krok_testdata::dir().expect("call krok_testdata::data_or_skip!() at the start of the test")
}

/// A real log's bytes gzip-compressed (uploads go as `application/gzip`); `rel` as in the
/// data directory, `.txt` or `.txt.gz`.
pub fn real(rel: &str) -> Vec<u8> {
    krok_testdata::read_gzip(&krok_testdata::find(&data_dir(), rel))
}

/// A real text file of the data directory (a floor plan, say).
pub fn real_text(rel: &str) -> String {
    String::from_utf8(krok_testdata::read_plain(&krok_testdata::find(&data_dir(), rel))).expect("UTF-8")
}

/// The first MSFT path file of site1/F1, gzip-compressed.
pub fn msft_log() -> Vec<u8> {
    let files = krok_testdata::logs_under(&data_dir(), "msft-indoor/site1/F1/path_data_files");
    krok_testdata::read_gzip(files.first().expect("an MSFT log"))
}

/// A native folder log (zip, files under `folder/`): `steps` step events every 0.5 s and
/// `azimuths` compass readings every 0.2 s from `t0_ns` (Unix ns), plus `extra` step lines
/// (ns) appended.
pub fn native_zip(folder: &str, t0_ns: i64, steps: i64, azimuths: i64, extra: &[i64]) -> Vec<u8> {
    use std::io::Write;
    let mut st = String::from("timestamp_ns,value\n");
    for k in 1..=steps {
        st.push_str(&format!("{},1.0\n", t0_ns + k * 500_000_000));
    }
    for t in extra {
        st.push_str(&format!("{t},1.0\n"));
    }
    let mut az = String::from("timestamp_ns,azimuth_deg\n");
    for k in 0..azimuths {
        az.push_str(&format!("{},41.5\n", t0_ns + k * 200_000_000));
    }
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut z = zip::ZipWriter::new(&mut buf);
    for (sensor, text) in [("stepdetector", st), ("orientation", az)] {
        z.start_file(format!("{folder}/2023-11-14--22-13-20-{sensor}.csv"), zip::write::SimpleFileOptions::default()).expect("zip entry");
        z.write_all(text.as_bytes()).expect("zip write");
    }
    z.finish().expect("zip");
    buf.into_inner()
}
