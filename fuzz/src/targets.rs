//! What each input goes through, as the server would take it: ingest (detected and every
//! forced format, strict and not) and the upload's time checks; batch and push bodies
//! through serde, validation, the time checks and `live::to_session`; then the track, its
//! exports, evaluation and a correction. Returns the unclear rejections found. Serde's
//! messages are judged as the server's extractors return them (`clip_detail`).

use crate::{Input, NOW};
use krok_engine::correct::{self, Aids, CorrectOptions, Strategy};
use krok_engine::ingest::{IngestError, IngestOptions, LogFile, LogInput, ParseReport, ingest};
use krok_engine::live::{self, Batch};
use krok_engine::output::{self, OutputFormat};
use krok_engine::pipeline::{self, PipelineError, Start, TrackOptions};
use krok_engine::{Format, Session, System, eval};
use krok_server::error::clip_detail;
use krok_server::push::{self, OsmandFields, OsmandQuery, SensorLoggerMessage};
use krok_server::times;
use rand::Rng;
use rand::rngs::StdRng;
use std::collections::BTreeMap;

/// Longest rejection message still called clear: past it, the message is the input echoed.
pub const MAX_MESSAGE: usize = 2000;

/// Counts of what happened, by name (`ingest ok`, `track err`, …).
#[derive(Debug, Default, Clone)]
pub struct Stats(pub BTreeMap<String, u64>);

impl Stats {
    fn bump(&mut self, k: impl Into<String>) {
        *self.0.entry(k.into()).or_default() += 1;
    }
    pub fn merge(&mut self, o: &Stats) {
        for (k, v) in &o.0 {
            *self.0.entry(k.clone()).or_default() += v;
        }
    }
}

/// One run's observations.
#[derive(Debug, Default)]
pub struct Outcome {
    pub stats: Stats,
    /// Unclear rejections: where and what.
    pub unclear: Vec<String>,
}

impl Outcome {
    /// A rejection message must say something, and not be the input echoed back.
    fn message(&mut self, at: &str, msg: &str) {
        if msg.trim().is_empty() {
            self.unclear.push(format!("{at}: empty error message"));
        } else if msg.len() > MAX_MESSAGE {
            self.unclear.push(format!("{at}: error message of {} bytes: {}…", msg.len(), msg.chars().take(200).collect::<String>()));
        }
    }

    fn ingest_err(&mut self, at: &str, e: &IngestError) {
        self.message(at, &e.to_string());
        match e {
            IngestError::Malformed(i) if i.file.is_empty() || i.line == 0 || i.reason.trim().is_empty() => {
                self.unclear.push(format!("{at}: malformed-line error without file, line or reason: {i:?}"));
            }
            IngestError::Archive { reason, .. } | IngestError::Invalid { reason, .. } if reason.trim().is_empty() => {
                self.unclear.push(format!("{at}: error without a reason: {e:?}"));
            }
            _ => {}
        }
    }

    /// A lenient parse reports each skipped line with its file, line and reason.
    fn report(&mut self, at: &str, r: &ParseReport) {
        for i in &r.issues {
            if i.file.is_empty() || i.line == 0 || i.reason.trim().is_empty() || i.reason.len() > MAX_MESSAGE {
                self.unclear.push(format!("{at}: unclear line issue {}:{}: {}", i.file, i.line, i.reason.chars().take(200).collect::<String>()));
                return;
            }
        }
    }
}

/// Run one input through everything that takes it.
pub fn run(input: &Input, rng: &mut StdRng) -> Outcome {
    let mut o = Outcome::default();
    match input {
        Input::Log(files) => log(files, rng, &mut o),
        Input::Batches(bodies) => {
            let batches: Vec<Batch> = bodies.iter().filter_map(|b| parse_batch(b, &mut o)).collect();
            live_session(&batches, rng, &mut o);
        }
        Input::SensorLogger(body) => match serde_json::from_slice::<SensorLoggerMessage>(body) {
            Err(e) => {
                o.stats.bump("push json err");
                o.message("sensorlogger json", &clip_detail(e.to_string()));
            }
            Ok(m) => match push::sensorlogger_batch(&m, NOW) {
                Err(e) => {
                    o.stats.bump("push err");
                    o.message("sensorlogger batch", &e.to_string());
                }
                Ok((b, _)) => {
                    let b: Vec<Batch> = check_batch(b, &mut o).into_iter().collect();
                    live_session(&b, rng, &mut o);
                }
            },
        },
        Input::Osmand { query, body } => osmand(query, body, rng, &mut o),
    }
    o
}

fn log(files: &[(String, Vec<u8>)], rng: &mut StdRng, o: &mut Outcome) {
    let input = || LogInput { files: files.iter().map(|(n, d)| LogFile { name: n.clone(), data: d.as_slice().into() }).collect() };
    let name = files.first().map_or("upload", |f| f.0.as_str());
    // Detected, strict and not; every format forced; the skip options at random.
    let mut runs: Vec<IngestOptions> = vec![IngestOptions { strict: false, ..Default::default() }, IngestOptions { strict: true, ..Default::default() }];
    for f in Format::ALL {
        runs.push(IngestOptions { format: Some(f), strict: rng.random_bool(0.3), ..Default::default() });
    }
    for r in runs.iter_mut().skip(1) {
        r.skip_uncalibrated = rng.random_bool(0.2);
        r.skip_radio = rng.random_bool(0.2);
        r.skip_orientation = rng.random_bool(0.2);
    }
    // The detected lenient parse is tracked (what an upload gets), and one other success.
    let mut extra_track = true;
    for (k, opts) in runs.iter().enumerate() {
        let at = format!("ingest {:?} strict={}", opts.format.map(Format::name), opts.strict);
        match ingest(input(), opts) {
            Err(e) => {
                o.stats.bump("ingest err");
                o.ingest_err(&at, &e);
            }
            Ok(mut ing) => {
                o.stats.bump("ingest ok");
                o.report(&at, &ing.report);
                // The upload's time checks (strict like the upload's option).
                match times::drop_implausible(&mut ing.session, Some(&mut ing.report), name, opts.strict, NOW, times::DEFAULT_MAX_SPAN_S) {
                    Err(e) => {
                        o.stats.bump("upload times err");
                        o.ingest_err(&format!("{at} drop_implausible"), &e);
                    }
                    Ok(()) => {
                        let track_it = k == 0 || (extra_track && rng.random_bool(0.3));
                        if track_it {
                            extra_track &= k == 0;
                            track(&ing.session, rng, o);
                        }
                    }
                }
            }
        }
    }
}

/// A batch body as the batch route takes it: JSON, then `store_batch`'s checks.
fn parse_batch(body: &[u8], o: &mut Outcome) -> Option<Batch> {
    match serde_json::from_slice::<Batch>(body) {
        Err(e) => {
            o.stats.bump("batch json err");
            o.message("batch json", &clip_detail(e.to_string()));
            None
        }
        Ok(b) => check_batch(b, o),
    }
}

fn check_batch(b: Batch, o: &mut Outcome) -> Option<Batch> {
    if i64::try_from(b.seq).is_err() {
        o.stats.bump("batch err");
        return None;
    }
    if let Err(e) = b.validate() {
        o.stats.bump("batch err");
        if e.field.is_empty() || e.reason.trim().is_empty() {
            o.unclear.push(format!("batch validate: unclear error {e:?}"));
        }
        o.message("batch validate", &e.to_string());
        return None;
    }
    if let Err(e) = times::check_batch(&b, NOW, times::DEFAULT_MAX_SPAN_S) {
        o.stats.bump("batch err");
        o.message("batch times", &e.to_string());
        return None;
    }
    // The server stores the batch as JSON and rebuilds sessions from it: it must read back.
    match serde_json::to_string(&b).map(|s| serde_json::from_str::<Batch>(&s)) {
        Ok(Ok(back)) if back == b => {}
        Ok(Ok(_)) => o.unclear.push("an accepted batch reads back different from its stored JSON".into()),
        Ok(Err(e)) | Err(e) => o.unclear.push(format!("an accepted batch does not read back from its stored JSON: {e}")),
    }
    o.stats.bump("batch ok");
    Some(b)
}

fn live_session(batches: &[Batch], rng: &mut StdRng, o: &mut Outcome) {
    if batches.is_empty() {
        return;
    }
    let s = live::to_session(batches);
    track(&s, rng, o);
}

fn osmand(query: &[u8], body: &[u8], rng: &mut StdRng, o: &mut Outcome) {
    // The POST: query and form; the GET: the query alone.
    let post = serde_urlencoded::from_bytes::<OsmandFields>(query)
        .map_err(|e| clip_detail(e.to_string()))
        .and_then(|q| push::osmand_fields(q, body).map_err(|e| e.to_string()));
    let get = serde_urlencoded::from_bytes::<OsmandQuery>(query).map_err(|e| clip_detail(e.to_string()));
    for (at, q) in [("osmand post", post), ("osmand get", get)] {
        match q.and_then(|q| push::osmand_batch(&q, NOW).map_err(|e| e.to_string())) {
            Err(e) => {
                o.stats.bump("push err");
                o.message(at, &e);
            }
            Ok(b) => {
                let b: Vec<Batch> = check_batch(b, o).into_iter().collect();
                live_session(&b, rng, o);
            }
        }
    }
}

/// The track (the server's default system, sometimes the other), its exports, its
/// evaluation against the checkpoints and sometimes a correction.
fn track(s: &Session, rng: &mut StdRng, o: &mut Outcome) {
    let default = krok_server::compute::default_system(s);
    let other = if default == System::A { System::B } else { System::A };
    let systems: &[System] = if rng.random_bool(0.3) { &[default, other] } else { &[default] };
    for &system in systems {
        let mut opts = TrackOptions { system, ..Default::default() };
        let mut r = pipeline::track(s, &opts);
        if r == Err(PipelineError::NoStart) {
            // As a session created with a start position.
            opts.start = Start::Geodetic { lat: 50.0875, lon: 14.4213 };
            r = pipeline::track(s, &opts);
        }
        let out = match r {
            Err(e) => {
                // By kind: how far the inputs get into the pipeline.
                let kind = format!("{e:?}");
                o.stats.bump(format!("track err {}", kind.split(['(', ' ']).take(2).collect::<Vec<_>>().join(" ")));
                o.message("track", &e.to_string());
                continue;
            }
            Ok(out) => out,
        };
        o.stats.bump("track ok");
        for f in [OutputFormat::Csv, OutputFormat::Geojson, OutputFormat::Gpx] {
            if let Err(e) = output::write(&out.track, f, &mut Vec::new()) {
                o.message("export", &e.to_string());
            }
        }
        if let Err(e) = eval::evaluate(&out.track, &s.checkpoints) {
            o.message("evaluate", &e.to_string());
        }
        if rng.random_bool(0.3) {
            let strategy = Strategy::ALL[rng.random_range(0..Strategy::ALL.len())];
            let copts = CorrectOptions { strategy, ..CorrectOptions::default() };
            match correct::correct_with(s, &out.track, Aids { radio_map: None, floor_plan: None }, &copts) {
                Err(e) => o.message("correct", &e.to_string()),
                Ok(_) => o.stats.bump("correct ok"),
            }
        }
    }
}
