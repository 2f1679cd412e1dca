//! The small ones: hyper's own 414/431/400 answers are problem+json; a log named with
//! non-ASCII or control characters downloads with an RFC 6266 `filename*`; spool files a
//! crash left are removed at the next start.

mod common;

use common::*;
use reqwest::Method;
use serde_json::json;
use std::io::{Read, Write};
use std::time::Duration;

/// One raw HTTP/1.1 exchange: what the server sends back until it closes.
fn raw(base: &str, request: &[u8]) -> String {
    let addr = base.trim_start_matches("http://");
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    // The server may answer (and close) before it has read everything.
    let _ = s.write_all(request);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).to_string()
}

#[tokio::test]
async fn hyper_answers_are_problem_json() {
    let srv = TestServer::start().await;
    // A 100 kB OsmAnd query (raw: clients refuse to send one).
    let base = srv.base.clone();
    let long =
        tokio::task::spawn_blocking(move || raw(&base, format!("GET /v1/push/osmand/t?id={} HTTP/1.1\r\nhost: x\r\n\r\n", "x".repeat(100_000)).as_bytes()))
            .await
            .unwrap();
    assert!(long.starts_with("HTTP/1.1 414 URI Too Long\r\n"), "{}", &long[..long.len().min(300)]);
    let body: serde_json::Value = serde_json::from_str(long.split("\r\n\r\n").nth(1).unwrap_or("")).expect("a JSON body");
    assert_eq!(body["status"], 414);
    assert!(body["detail"].as_str().unwrap().contains("URI"), "{body}");
    assert!(long.contains("content-type: application/problem+json\r\n"), "{long}");
    // 150 headers (hyper takes 100).
    let mut r = srv.req(Method::GET, "/healthz", None);
    for i in 0..150 {
        r = r.header(format!("x-h{i}"), "v");
    }
    problem(r.send().await.unwrap(), 431).await;
    // 300 kB of headers: past the server's 64 KiB.
    let base = srv.base.clone();
    let big = tokio::task::spawn_blocking(move || {
        raw(&base, format!("GET /healthz HTTP/1.1\r\nhost: x\r\nconnection: close\r\nx-big: {}\r\n\r\n", "y".repeat(300_000)).as_bytes())
    })
    .await
    .unwrap();
    assert!(big.starts_with("HTTP/1.1 431 Request Header Fields Too Large\r\n"), "{}", &big[..big.len().min(300)]);
    assert!(big.contains("content-type: application/problem+json") && big.ends_with("}"), "{}", &big[..big.len().min(300)]);
    // Not HTTP at all.
    let base = srv.base.clone();
    let junk = tokio::task::spawn_blocking(move || raw(&base, b"GET /\x01 HTTP/1.1\r\n\r\n")).await.unwrap();
    assert!(junk.starts_with("HTTP/1.1 400 ") && junk.contains("\"status\":400"), "{}", &junk[..junk.len().min(300)]);
    // The connection still serves normal requests and keeps its own errors as they were.
    assert_eq!(srv.req(Method::GET, "/healthz", None).send().await.unwrap().status().as_u16(), 200);
    problem(srv.req(Method::GET, "/v1/nothing-here", None).send().await.unwrap(), 404).await;
}

#[tokio::test]
async fn a_non_ascii_log_name_downloads_with_filename_star() {
    let srv = TestServer::start().await;
    let key = srv.tenant("names").await;
    // A native folder of step events and compass (Unix ns), as a zip.
    let body = common::native_zip("w", 1_700_000_000_000_000_000, 20, 52, &[]);
    for (name, ascii, star) in
        [("Müller.txt.gz", "M_ller.txt.gz", Some("UTF-8''M%C3%BCller.txt.gz")), ("a\tb\r\nc.zip", "a_b__c.zip", None), ("plain.zip", "plain.zip", None)]
    {
        let sid = srv.session(&key, json!({"device": "d", "start_lat": 49.2, "start_lon": 16.6})).await;
        let enc: String = name.bytes().map(|b| format!("%{b:02X}")).collect();
        let r = srv
            .req(Method::POST, &format!("/v1/sessions/{sid}/log?name={enc}"), Some(&key))
            .header("content-type", "application/zip")
            .body(body.clone())
            .send()
            .await
            .unwrap();
        let rep = ok_json(r, 200).await;
        assert!(!rep.to_string().contains('\r'), "control characters are not stored: {rep}");
        for _ in 0..2 {
            let r = srv.get(&format!("/v1/sessions/{sid}/log"), &key).await;
            assert_eq!(r.status().as_u16(), 200, "{name}");
            let cd = r.headers()["content-disposition"].to_str().unwrap().to_string();
            assert!(cd.starts_with(&format!("attachment; filename=\"{ascii}\"")), "{name}: {cd}");
            match star {
                Some(s) => assert!(cd.ends_with(&format!("; filename*={s}")), "{cd}"),
                None => assert!(!cd.contains("filename*") || name.contains('\t'), "{cd}"),
            }
            assert_eq!(r.bytes().await.unwrap().as_ref(), &body[..]);
        }
    }
}

#[tokio::test]
async fn spool_files_left_by_a_crash_are_removed_at_start() {
    let srv = TestServer::start().await;
    let key = srv.tenant("spool").await;
    let sid = srv.session(&key, json!({"device": "d"})).await;
    let dir = srv.dir.path().to_path_buf();
    let spool_files = |dir: &std::path::Path| -> Vec<String> {
        std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().to_string()).filter(|n| n.starts_with("krok-spool-")).collect()
    };
    // An upload that stops half-way: its spool file is there while it hangs.
    let (base, key2, sid2) = (srv.base.clone(), key.clone(), sid.clone());
    let hanging = std::thread::spawn(move || {
        let addr = base.trim_start_matches("http://").to_string();
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        let head = format!(
            "POST /v1/sessions/{sid2}/log HTTP/1.1\r\nhost: x\r\nauthorization: Bearer {key2}\r\ncontent-type: text/plain\r\ncontent-length: 10000000\r\n\r\n"
        );
        s.write_all(head.as_bytes()).unwrap();
        s.write_all(&vec![b'a'; 100_000]).unwrap();
        std::thread::sleep(Duration::from_secs(2));
    });
    let mut seen = Vec::new();
    for _ in 0..100 {
        seen = spool_files(&dir);
        if !seen.is_empty() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(seen.len(), 1, "the upload is spooled: {seen:?}");
    let prefix = krok_server::spool_prefix(&config(&dir).database_url);
    assert!(seen[0].starts_with(&prefix), "{seen:?} vs {prefix}");
    hanging.join().unwrap();
    // What a kill -9 leaves: the file stays (here made by hand, as the process lives on),
    // beside another database's spool file and an unrelated file.
    std::fs::write(dir.join(format!("{prefix}leftover")), vec![0u8; 4096]).unwrap();
    std::fs::write(dir.join("krok-spool-000000000000-other-db"), b"x").unwrap();
    std::fs::write(dir.join("unrelated.tmp"), b"x").unwrap();
    let srv = srv.restart().await;
    let left = spool_files(&dir);
    assert_eq!(left, vec!["krok-spool-000000000000-other-db".to_string()], "only this database's leftovers go");
    assert!(dir.join("unrelated.tmp").exists());
    // Uploads still work.
    problem(srv.get(&format!("/v1/sessions/{sid}/log"), &key).await, 409).await;
}

#[tokio::test]
async fn a_nul_character_is_bad_input_never_a_server_error() {
    // PostgreSQL cannot store U+0000 in text (SQLite can): there it is a 422, on either
    // backend never a 500.
    let srv = TestServer::start().await;
    let r = srv.post_json("/v1/tenants", ADMIN_KEY, json!({"name": "nul\u{0}name"})).await;
    if common::on_postgres() {
        let p = problem(r, 422).await;
        assert!(p["detail"].as_str().unwrap().contains("NUL"), "{p}");
    } else {
        assert_eq!(r.status(), 201);
    }
    let key = srv.tenant("nul").await;
    let r = srv.post_json("/v1/sessions", &key, json!({"device": "a\u{0}b"})).await;
    assert!(r.status() == 201 || r.status() == 422, "{}", r.status());
}
