//! The `krok-client` binary against the in-test fake server: upload, track, report, and a
//! replay process killed mid-run and started again.

mod fake;

use fake::{Fake, KEY};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

const LOG: &str = "msft-indoor/site1/F1/path_data_files/5dda0216c5b77e0006b17408.txt";

/// A real MSFT walk from the data directory (`KROK_DATA_DIR`).
fn log_path(d: &Path) -> PathBuf {
    krok_testdata::find(d, LOG)
}

fn tmp(tag: &str) -> krok_testdata::Scratch {
    krok_testdata::scratch(&format!("client-cli-{tag}"))
}

fn cmd(server: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_krok-client"));
    c.arg("--server").arg(server).env("KROK_API_KEY", KEY).env_remove("RUST_LOG");
    c
}

/// Run a command off the async workers (the fake server runs on them).
async fn run(mut c: Command) -> Output {
    tokio::task::spawn_blocking(move || c.output().expect("run krok-client")).await.expect("join")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_track_and_report_commands() {
    let data = krok_testdata::data_or_skip!();
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);

    let mut c = cmd(&server);
    c.args(["upload", "--device", "pixel"]).arg(log_path(&data));
    let out = run(c).await;
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("report JSON on stdout");
    assert_eq!(report["format"], "msft");
    assert!(text(&out.stderr).contains("session s1"));
    assert_eq!(f.uploads.lock().unwrap()[0].2, std::fs::read(log_path(&data)).unwrap());

    let d = tmp("track");
    let mut c = cmd(&server);
    c.args(["track", "s1", "--format", "gpx", "--system", "a", "--out"]).arg(d.join("t.gpx"));
    let out = run(c).await;
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(std::fs::read_to_string(d.join("t.gpx")).unwrap(), "track of s1 (format=gpx&system=a)");

    let mut c = cmd(&server);
    c.args(["report", "s1"]);
    let out = run(c).await;
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()["id"], "s1");

    // A permanent error is reported with the problem's detail and a failing exit code.
    let mut c = cmd(&server);
    c.args(["report", "missing"]);
    let out = run(c).await;
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("no session missing"), "{}", text(&out.stderr));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_replay_resumes_and_delivers_every_batch_once() {
    let data = krok_testdata::data_or_skip!();
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let d = tmp("kill");
    let state = d.join("walk.replay.json");
    let replay = |speed: &str| {
        let mut c = cmd(&server);
        c.args(["replay", "--device", "pixel", "--batch-seconds", "0.5", "--speed", speed, "--state"]).arg(&state).arg(log_path(&data));
        c
    };

    // Real time ×4 makes the run last a few seconds; kill it once some batches are in.
    let mut first = replay("4");
    first.stdout(Stdio::null()).stderr(Stdio::null());
    let mut child = first.spawn().expect("spawn replay");
    let deadline = Instant::now() + Duration::from_secs(60);
    while f.stored.lock().unwrap().len() < 3 {
        assert!(Instant::now() < deadline, "the replay sent nothing");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    child.kill().expect("kill replay");
    let _ = child.wait();
    let stored_at_kill = f.stored.lock().unwrap().len();

    let out = run(replay("0")).await;
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout).trim(), "s1");
    assert!(text(&out.stderr).contains("resumed after batch"), "{}", text(&out.stderr));
    assert_eq!(f.sessions_created.load(Ordering::SeqCst), 1);

    let plan = krok_client::replay::prepare(&log_path(&data), &Default::default(), 0.5).unwrap().plan;
    let stored = f.stored.lock().unwrap();
    assert!(stored_at_kill < plan.len(), "killed too late to test a resume");
    assert_eq!(stored.keys().copied().collect::<Vec<_>>(), plan.iter().map(|p| p.batch.seq).collect::<Vec<_>>());
    // At most the batch in flight at the kill goes out twice; nothing acked is resent.
    let attempts = f.attempts.lock().unwrap();
    let resent = plan.iter().filter(|p| attempts.iter().filter(|&&q| q == p.batch.seq).count() > 1).count();
    assert!(resent <= 1, "{resent} batches sent twice");
}

#[test]
fn replay_dry_run_prints_the_planned_batches_as_json_lines() {
    let data = krok_testdata::data_or_skip!();
    let out = Command::new(env!("CARGO_BIN_EXE_krok-client"))
        .args(["--server", "http://127.0.0.1:9", "replay", "--dry-run", "--batch-seconds", "0.5"])
        .arg(log_path(&data))
        .output()
        .expect("run krok-client");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let plan = krok_client::replay::prepare(&log_path(&data), &Default::default(), 0.5).unwrap().plan;
    let lines: Vec<krok_client::batches::Batch> = text(&out.stdout).lines().map(|l| serde_json::from_str(l).expect("a batch per line")).collect();
    assert_eq!(lines, plan.into_iter().map(|p| p.batch).collect::<Vec<_>>());
}
