//! A live session replayed from an IPIN log (AppTimestamp: seconds since the app started)
//! exports UTC times: the replay sends the log's clock offset with its batches, and the
//! server's GPX (read by the `gpx` crate) and GeoJSON carry the UTC of the log's first
//! checkpoint, worked out here from the log's own GNSS and POSI lines.

use krok_client::api::{Client, NewSession, Timeouts};
use krok_client::replay::{self, ReplayJob};
use krok_client::retry::{Backoff, RetryPolicy};
use krok_engine::ingest::IngestOptions;
use std::time::Duration;

const LOG: &str = "ipin2023/logs/IPIN2023_T3_TrainingTrial01_repetition01.txt";
const ADMIN_KEY: &str = "krok_client_live_exports_key";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_session_replayed_from_an_ipin_log_exports_utc_times() {
    let data = krok_testdata::data_or_skip!();
    let log = krok_testdata::find(&data, LOG);
    let raw = String::from_utf8(krok_testdata::read_plain(&log)).unwrap();
    let want = krok_testdata::ipin_first_checkpoint_utc(&raw).expect("IPIN logs have POSI and GNSS lines");

    let dir = krok_testdata::scratch("live-exports");
    let running = krok_server::start(krok_server::Config {
        addr: "127.0.0.1:0".into(),
        database_url: format!("sqlite://{}", dir.join("krok.db").display()),
        admin_key: Some(ADMIN_KEY.into()),
        spool_dir: Some(dir.to_path_buf()),
        ..krok_server::Config::default()
    })
    .await
    .expect("start krok-server");
    let server = format!("http://{}", running.addr);
    let c = Client::new(&server, Some(ADMIN_KEY.into()), Timeouts { request: Duration::from_secs(120), ..Timeouts::default() }).unwrap();
    let prepared = replay::prepare(&log, &IngestOptions::default(), 2.0).expect("prepare");
    assert!(prepared.plan.iter().all(|p| p.batch.clock_unix_offset_s.is_some()), "every batch says how its clock maps to UTC");
    let job = ReplayJob {
        server: server.clone(),
        session: None,
        new_session: NewSession { device: "ipin".into(), ..NewSession::default() },
        state_path: dir.join("walk.replay.json"),
        batch_seconds: 2.0,
        speed: 0.0,
        retry: RetryPolicy { max_retries: 5, backoff: Backoff { base: Duration::from_millis(5), cap: Duration::from_millis(50) } },
    };
    let s = replay::run(&c, &prepared.plan, &job, &indicatif::ProgressBar::hidden()).await.expect("replay");

    let body = c.track(&s.session_id, "gpx", None).await.expect("live GPX").body;
    let g = gpx::read(&body[..]).expect("the gpx crate reads the live GPX");
    let pts = &g.tracks[0].segments[0].points;
    let times: Vec<f64> =
        pts.iter().map(|p| time::OffsetDateTime::from(p.time.expect("every point has a <time>")).unix_timestamp_nanos() as f64 / 1e9).collect();
    assert!(pts.len() > 50, "{} points", pts.len());
    assert!(times.windows(2).all(|w| w[1] > w[0]), "times strictly increasing");
    // The offset travels as JSON; the median of the log's offsets is the engine's too.
    assert!((times[0] - want).abs() < 2e-3, "first time {} vs the log's first checkpoint {want}", times[0]);
    let xml = String::from_utf8(body.to_vec()).unwrap();
    assert!(xml.contains("<krok:time_source>client</krok:time_source>"), "{}", &xml[..800.min(xml.len())]);

    let body = c.track(&s.session_id, "geojson", None).await.expect("live GeoJSON").body;
    let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let line = &v["features"][0];
    assert_eq!(line["properties"]["coordTimes"].as_array().unwrap().len(), pts.len());
    assert_eq!(line["geometry"]["coordinates"].as_array().unwrap().len(), pts.len());
    running.stop().await.expect("stop");
}
