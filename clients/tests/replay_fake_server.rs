//! Replay against an in-test fake server: transient failures, a dropped connection and a
//! restart still deliver every batch exactly once by seq.

mod fake;

use fake::{Fake, KEY};
use krok_client::api::{Client, NewSession, Timeouts};
use krok_client::batches::{self, Planned, StepRec, Streams};
use krok_client::replay::{self, ReplayError, ReplayJob};
use krok_client::retry::{Backoff, RetryPolicy};
use krok_client::state;
use krok_engine::ingest::IngestOptions;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

const LOG: &str = "msft-indoor/site1/F1/path_data_files/5dda0216c5b77e0006b17408.txt";

/// A real MSFT walk from the data directory (`KROK_DATA_DIR`).
fn log_path(d: &Path) -> PathBuf {
    krok_testdata::find(d, LOG)
}

fn plan(d: &Path) -> Vec<Planned> {
    let p = replay::prepare(&log_path(d), &IngestOptions::default(), 0.5).expect("prepare the MSFT log");
    assert!(p.plan.len() >= 10, "want a plan with some batches, got {}", p.plan.len());
    p.plan
}

/// A scratch directory (removed when dropped) and the replay state's path in it.
fn tmp_state(tag: &str) -> (krok_testdata::Scratch, PathBuf) {
    let d = krok_testdata::scratch(&format!("client-it-{tag}"));
    let st = d.join("walk.replay.json");
    (d, st)
}

fn job(server: &str, state_path: PathBuf, batch_seconds: f64) -> ReplayJob {
    ReplayJob {
        server: server.into(),
        session: None,
        new_session: NewSession { device: "pixel".into(), ..NewSession::default() },
        state_path,
        batch_seconds,
        speed: 0.0,
        retry: RetryPolicy { max_retries: 50, backoff: Backoff { base: Duration::from_millis(2), cap: Duration::from_millis(20) } },
    }
}

fn client(server: &str, key: &str) -> Client {
    let t = Timeouts { connect: Duration::from_secs(2), request: Duration::from_secs(5), ..Timeouts::default() };
    Client::new(server, Some(key.into()), t).expect("client")
}

/// The server holds every planned batch, once, exactly as planned.
fn assert_delivered_exactly_once(f: &Fake, plan: &[Planned]) {
    let stored = f.stored.lock().unwrap();
    let seqs: Vec<u64> = stored.keys().copied().collect();
    let want: Vec<u64> = plan.iter().map(|p| p.batch.seq).collect();
    assert_eq!(seqs, want);
    for p in plan {
        assert_eq!(stored.get(&p.batch.seq), Some(&p.batch), "batch {} differs", p.batch.seq);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn retries_and_a_dropped_connection_deliver_every_batch_exactly_once() {
    let data = krok_testdata::data_or_skip!();
    let plan = plan(&data);
    let f = Arc::new(Fake::default());
    f.fail_next.store(3, Ordering::SeqCst);
    f.drop_at_seq.store(5, Ordering::SeqCst);
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let (_dir, st) = tmp_state("retry");
    let j = job(&server, st.clone(), 0.5);
    let s = replay::run(&c, &plan, &j, &indicatif::ProgressBar::hidden()).await.expect("replay");

    assert_delivered_exactly_once(&f, &plan);
    assert_eq!(s.sent, plan.len() as u64);
    // The batch whose ack was lost was sent again and recognised as a duplicate.
    assert_eq!(s.duplicates, 1);
    assert_eq!(f.attempts.lock().unwrap().iter().filter(|&&q| q == 5).count(), 2);
    // Three 503s and one dropped connection.
    assert_eq!(s.retries, 4);
    assert_eq!(f.sessions_created.load(Ordering::SeqCst), 1);
    let saved = state::load(&st).unwrap().unwrap();
    assert_eq!(saved.last_acked_seq, plan.len() as u64);
    assert_eq!(saved.session_id, s.session_id);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_resumes_from_the_first_unacknowledged_batch() {
    let data = krok_testdata::data_or_skip!();
    let plan = plan(&data);
    let f = Arc::new(Fake::default());
    let crash_at = 7;
    f.refuse_seq_once.store(crash_at, Ordering::SeqCst);
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let (_dir, st) = tmp_state("resume");
    let j = job(&server, st.clone(), 0.5);
    let pb = indicatif::ProgressBar::hidden();

    // First run: the permanent 400 at seq 7 stops it, as a crash would.
    let e = replay::run(&c, &plan, &j, &pb).await.expect_err("first run stops at the refused batch");
    assert!(matches!(e, ReplayError::Api(_)), "{e}");
    assert_eq!(state::load(&st).unwrap().unwrap().last_acked_seq, crash_at - 1);

    // Second run resumes at seq 7 in the same session.
    let s = replay::run(&c, &plan, &j, &pb).await.expect("second run");
    assert_eq!(s.resumed_after, crash_at - 1);
    assert_eq!(s.sent, plan.len() as u64 - (crash_at - 1));
    assert_eq!(s.duplicates, 0);
    assert_eq!(f.sessions_created.load(Ordering::SeqCst), 1);
    assert_delivered_exactly_once(&f, &plan);
    {
        let attempts = f.attempts.lock().unwrap();
        for q in 1..crash_at {
            assert_eq!(attempts.iter().filter(|&&x| x == q).count(), 1, "seq {q} was resent");
        }
    }

    // A crash between the server storing a batch and the state being written: the state is
    // behind the server, the resend is answered as duplicates, nothing is stored twice.
    let mut behind = state::load(&st).unwrap().unwrap();
    behind.last_acked_seq -= 3;
    state::save(&st, &behind).unwrap();
    let s = replay::run(&c, &plan, &j, &pb).await.expect("third run");
    assert_eq!((s.sent, s.duplicates), (3, 3));
    assert_delivered_exactly_once(&f, &plan);

    // Nothing left: a fourth run sends nothing.
    let s = replay::run(&c, &plan, &j, &pb).await.expect("fourth run");
    assert_eq!(s.sent, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_state_file_for_other_settings_is_refused() {
    let data = krok_testdata::data_or_skip!();
    let plan = plan(&data);
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let (_dir, st) = tmp_state("mismatch");
    let pb = indicatif::ProgressBar::hidden();
    replay::run(&c, &plan, &job(&server, st.clone(), 0.5), &pb).await.expect("first run");
    let other = job(&server, st.clone(), 1.0);
    let e = replay::run(&c, &plan, &other, &pb).await.expect_err("other window");
    assert!(matches!(e, ReplayError::StateMismatch { .. }), "{e}");
    let mut other_session = job(&server, st, 0.5);
    other_session.session = Some("s99".into());
    let e = replay::run(&c, &plan, &other_session, &pb).await.expect_err("other session");
    assert!(matches!(e, ReplayError::StateMismatch { .. }), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_key_fails_at_once_without_retrying() {
    let data = krok_testdata::data_or_skip!();
    let plan = plan(&data);
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, "wrong");
    let (_dir, st) = tmp_state("auth");
    let mut j = job(&server, st, 0.5);
    j.session = Some("s1".into());
    let started = std::time::Instant::now();
    let e = replay::run(&c, &plan, &j, &indicatif::ProgressBar::hidden()).await.expect_err("401");
    assert!(e.to_string().contains("401"), "{e}");
    assert!(f.attempts.lock().unwrap().is_empty());
    assert!(started.elapsed() < Duration::from_secs(2));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_is_paced_at_session_time_over_speed() {
    // Four batches whose windows end 0, 1, 2, 3 s after the first: at 10× that is 0.3 s.
    let streams = Streams { steps: (0..4).map(|i| StepRec { t: 100.0 + i as f64, length_m: Some(0.7) }).collect(), ..Streams::default() };
    let plan = batches::plan(&streams, 1.0).unwrap();
    assert_eq!(plan.len(), 4);
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let (_dir, st) = tmp_state("pace");
    let mut j = job(&server, st, 1.0);
    j.speed = 10.0;
    let started = std::time::Instant::now();
    let s = replay::run(&c, &plan, &j, &indicatif::ProgressBar::hidden()).await.expect("replay");
    let took = started.elapsed();
    assert_eq!(s.steps_sent, 4);
    assert!(took >= Duration::from_millis(290), "too fast: {took:?}");
    assert!(took < Duration::from_secs(3), "too slow: {took:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_sends_the_file_bytes_and_a_folder_as_a_zip() {
    let data = krok_testdata::data_or_skip!();
    let f = Arc::new(Fake::default());
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let path = log_path(&data);
    // The data directory may store the log plain or gzip'd; the type follows the file.
    let want_type = if path.to_string_lossy().ends_with(".gz") { "application/gzip" } else { "text/plain" };
    let up = krok_client::logfile::read_upload(&path).unwrap();
    let created = c.create_session(&NewSession { device: "pixel".into(), ..NewSession::default() }).await.unwrap();
    let report = c.upload_log(&created.id, Some(&up.name), up.data.len() as u64, up.content_type, reqwest::Body::from(up.data.clone())).await.unwrap();
    assert_eq!(report["bytes"], up.data.len());
    {
        let uploads = f.uploads.lock().unwrap();
        assert_eq!(uploads[0].0, created.id);
        assert_eq!(uploads[0].1.as_deref(), Some(want_type));
        assert_eq!(uploads[0].2, up.data);
    }

    let (_dir, st) = tmp_state("folder");
    let dir = st.with_file_name("native");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("2024-01-01--00-00-00-ACC.csv"), b"1,2,3\n").unwrap();
    std::fs::write(dir.join("2024-01-01--00-00-00-GYRO.csv"), b"4,5,6\n").unwrap();
    let up = krok_client::logfile::read_upload(&dir).unwrap();
    c.upload_log(&created.id, Some(&up.name), up.data.len() as u64, up.content_type, reqwest::Body::from(up.data.clone())).await.unwrap();
    let uploads = f.uploads.lock().unwrap();
    assert_eq!(uploads[1].1.as_deref(), Some("application/zip"));
    let z = zip::ZipArchive::new(std::io::Cursor::new(uploads[1].2.clone())).unwrap();
    assert_eq!(z.len(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_429_with_retry_after_is_waited_out() {
    let data = krok_testdata::data_or_skip!();
    let plan = plan(&data);
    let f = Arc::new(Fake::default());
    f.throttle_once.store(true, Ordering::SeqCst);
    let server = format!("http://{}", fake::serve(f.clone()).await);
    let c = client(&server, KEY);
    let (_dir, st) = tmp_state("429");
    let mut j = job(&server, st, 0.5);
    // A cap above Retry-After, so the server's 1 s is what the client waits.
    j.retry.backoff.cap = Duration::from_secs(5);
    let started = std::time::Instant::now();
    let s = replay::run(&c, &plan, &j, &indicatif::ProgressBar::hidden()).await.expect("replay");
    assert!(started.elapsed() >= Duration::from_secs(1), "Retry-After ignored: {:?}", started.elapsed());
    assert_eq!(s.retries, 1);
    assert_delivered_exactly_once(&f, &plan);
}
