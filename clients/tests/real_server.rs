//! The client against the real `krok-server`, started in-process on 127.0.0.1 with a
//! temporary SQLite database: replay (with a resend that must come back as duplicates),
//! upload, track and report.

use krok_client::api::{Client, NewSession, Timeouts};
use krok_client::replay::{self, ReplayJob};
use krok_client::retry::{Backoff, RetryPolicy};
use krok_client::{logfile, state};
use krok_engine::ingest::IngestOptions;
use std::path::{Path, PathBuf};
use std::time::Duration;

const LOG: &str = "msft-indoor/site1/F1/path_data_files/5dda0216c5b77e0006b17408.txt";
const ADMIN_KEY: &str = "krok_client_test_admin_key";

/// A real MSFT walk from the data directory (`KROK_DATA_DIR`).
fn log_path(d: &Path) -> PathBuf {
    krok_testdata::find(d, LOG)
}

fn tmp(tag: &str) -> krok_testdata::Scratch {
    krok_testdata::scratch(&format!("client-real-{tag}"))
}

async fn start(dir: &Path) -> krok_server::Running {
    start_at(dir, "127.0.0.1:0").await
}

async fn start_at(dir: &Path, addr: &str) -> krok_server::Running {
    let config = krok_server::Config {
        addr: addr.into(),
        database_url: format!("sqlite://{}", dir.join("krok.db").display()),
        admin_key: Some(ADMIN_KEY.into()),
        spool_dir: Some(dir.to_path_buf()),
        ..krok_server::Config::default()
    };
    krok_server::start(config).await.expect("start krok-server")
}

fn client(server: &str) -> Client {
    let t = Timeouts { connect: Duration::from_secs(2), request: Duration::from_secs(60), ..Timeouts::default() };
    Client::new(server, Some(ADMIN_KEY.into()), t).expect("client")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_and_upload_against_the_real_server() {
    let data = krok_testdata::data_or_skip!();
    let dir = tmp("e2e");
    let running = start(&dir).await;
    let server = format!("http://{}", running.addr);
    let c = client(&server);

    // Replay: every batch acked once, then a rewound state resends three as duplicates.
    let prepared = replay::prepare(&log_path(&data), &IngestOptions::default(), 1.0).expect("prepare");
    let plan = prepared.plan;
    let st = dir.join("walk.replay.json");
    let job = ReplayJob {
        server: server.clone(),
        session: None,
        new_session: NewSession { device: "pixel".into(), ..NewSession::default() },
        state_path: st.clone(),
        batch_seconds: 1.0,
        speed: 0.0,
        retry: RetryPolicy { max_retries: 5, backoff: Backoff { base: Duration::from_millis(5), cap: Duration::from_millis(50) } },
    };
    let pb = indicatif::ProgressBar::hidden();
    let s = replay::run(&c, &plan, &job, &pb).await.expect("replay to the real server");
    assert_eq!(s.sent, plan.len() as u64);
    assert_eq!(s.duplicates, 0);
    assert_eq!(s.steps_sent, prepared.steps as u64);

    let mut behind = state::load(&st).unwrap().unwrap();
    behind.last_acked_seq -= 3;
    state::save(&st, &behind).unwrap();
    let again = replay::run(&c, &plan, &job, &pb).await.expect("resend");
    assert_eq!((again.sent, again.duplicates), (3, 3));

    // The live session's track and report, made from the batches alone.
    let track = c.track(&s.session_id, "csv", None).await.expect("live track as CSV");
    let lines = std::str::from_utf8(&track.body).expect("CSV is text").lines().count();
    // Header, start point, one line per step the server placed.
    assert!(lines >= prepared.steps, "{lines} CSV lines for {} steps", prepared.steps);
    let report = c.report(&s.session_id, None).await.expect("live report");
    assert!(report.is_object(), "{report}");

    // Upload: the same log as a file into a new session, then its track and report.
    let created = c.create_session(&NewSession { device: "pixel".into(), ..NewSession::default() }).await.expect("create");
    let up = logfile::read_upload(&log_path(&data)).unwrap();
    let parse = c.upload_log(&created.id, Some(&up.name), up.data.len() as u64, up.content_type, reqwest::Body::from(up.data)).await.expect("upload");
    assert_eq!(parse["format"], "msft", "{parse}");
    let t = c.track(&created.id, "json", Some("b")).await.expect("uploaded track");
    assert!(!t.body.is_empty());
    c.report(&created.id, None).await.expect("uploaded report");

    // Permanent errors come back as problems, not retries.
    let e = c.report("no-such-session", None).await.expect_err("404");
    assert!(e.to_string().contains("404"), "{e}");

    running.stop().await.expect("stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_waits_out_a_server_restart() {
    let data = krok_testdata::data_or_skip!();
    let dir = tmp("restart");
    let running = start(&dir).await;
    let addr = running.addr;
    let server = format!("http://{addr}");
    let c = client(&server);
    let prepared = replay::prepare(&log_path(&data), &IngestOptions::default(), 0.5).expect("prepare");
    let plan = prepared.plan.clone();
    let job = ReplayJob {
        server: server.clone(),
        session: None,
        new_session: NewSession { device: "pixel".into(), ..NewSession::default() },
        state_path: dir.join("walk.replay.json"),
        batch_seconds: 0.5,
        // ~15 s of log at 8× takes ~2 s: long enough to stop the server in the middle.
        speed: 8.0,
        retry: RetryPolicy { max_retries: 1000, backoff: Backoff { base: Duration::from_millis(20), cap: Duration::from_millis(200) } },
    };
    let (c2, plan2, job2) = (c.clone(), plan.clone(), job.clone());
    let replaying = tokio::spawn(async move { replay::run(&c2, &plan2, &job2, &indicatif::ProgressBar::hidden()).await });

    tokio::time::sleep(Duration::from_millis(500)).await;
    running.stop().await.expect("stop");
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert!(!replaying.is_finished(), "the replay should be waiting for the server");
    let running = start_at(&dir, &addr.to_string()).await;

    let s = replaying.await.expect("join").expect("replay survives the restart");
    assert_eq!(s.sent, plan.len() as u64);
    assert!(s.retries > 0, "the restart should have cost retries");
    // The server counted every step exactly once.
    let rec: serde_json::Value = reqwest::Client::new()
        .get(format!("{server}/v1/sessions/{}", s.session_id))
        .bearer_auth(ADMIN_KEY)
        .send()
        .await
        .and_then(|r| r.error_for_status())
        .expect("get session")
        .json()
        .await
        .expect("session JSON");
    assert_eq!(rec["steps_total"], prepared.steps, "{rec}");
    running.stop().await.expect("stop");
}

/// A simulated native recording (a folder of CSV files), uploaded as a zip into one session
/// and replayed into another: the server sees the same steps both ways.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_native_folder_uploads_as_a_zip_and_replays_with_the_same_steps() {
    let dir = tmp("native");
    let sim = krok_engine::simulate::simulate("straight", &krok_engine::simulate::SimOptions::default()).expect("simulate");
    let folder = dir.join("walk");
    std::fs::create_dir_all(&folder).unwrap();
    for (name, body) in &sim.files {
        std::fs::write(folder.join(name), body).unwrap();
    }
    let running = start(&dir).await;
    let server = format!("http://{}", running.addr);
    let c = client(&server);

    let uploaded = c.create_session(&NewSession { device: "sim".into(), ..NewSession::default() }).await.expect("create");
    let up = logfile::read_upload(&folder).unwrap();
    assert_eq!(up.content_type, "application/zip");
    let parse = c
        .upload_log(&uploaded.id, Some(&up.name), up.data.len() as u64, up.content_type, reqwest::Body::from(up.data))
        .await
        .expect("upload the zipped folder");
    assert_eq!(parse["format"], "native", "{parse}");

    let prepared = replay::prepare(&folder, &IngestOptions::default(), 1.0).expect("prepare");
    assert_eq!(prepared.step_source, krok_client::steps_source::StepSource::AndroidEvents);
    let job = ReplayJob {
        server: server.clone(),
        session: None,
        new_session: NewSession { device: "sim".into(), ..NewSession::default() },
        state_path: dir.join("walk.replay.json"),
        batch_seconds: 1.0,
        speed: 0.0,
        retry: RetryPolicy::default(),
    };
    let s = replay::run(&c, &prepared.plan, &job, &indicatif::ProgressBar::hidden()).await.expect("replay");
    assert_eq!(s.steps_sent as usize, prepared.steps);

    // System A steps on the phone's step events in both sessions, so both tracks have a
    // point per event (after the start).
    let rows = |b: &[u8]| std::str::from_utf8(b).expect("CSV").lines().count();
    let live = c.track(&s.session_id, "csv", Some("a")).await.expect("live track");
    let file = c.track(&uploaded.id, "csv", Some("a")).await.expect("uploaded track");
    assert_eq!(rows(&live.body), rows(&file.body));
    running.stop().await.expect("stop");
}
