//! HuMoLiRe on the real folders in the data directory (`humolire/data/imus/…`). The expected
//! counts were computed with shell tools on the files, not by this code:
//!   zcat $d/accelerometer-calibrated.txt.gz | awk 'f&&NF{n++} /^elapsed-time-system/{f=1} END{print n}'
//! (the same for the gyroscope and for references.txt): 1/forward 76158 / 76129 / 16,
//! 3/forward 78814 / 78783 / 16, 1/8_shape 33325 / 33296 / 8; `sort | uniq -d` finds no
//! exact duplicate rows and no row is out of time order.

use krok_engine::ingest::{IngestOptions, Ingested, LogFile, LogInput, ingest};
use krok_engine::session::{CheckpointPos, Format};
use std::path::Path;

/// A sequence folder as one log, with the dataset's `participant.txt`; names relative to
/// `humolire/data` (so the walker's folder is in them), `.gz` left for ingest to expand.
fn load(data: &Path, seq: &str) -> Ingested {
    let root = data.join("humolire/data");
    let mut files = Vec::new();
    for e in std::fs::read_dir(root.join("imus").join(seq)).unwrap().flatten() {
        let name = format!("imus/{seq}/{}", e.file_name().to_string_lossy());
        files.push(LogFile { name, data: std::fs::read(e.path()).unwrap().into() });
    }
    files.push(LogFile { name: "participant.txt".into(), data: std::fs::read(root.join("participant.txt")).unwrap().into() });
    files.sort_by(|a, b| a.name.cmp(&b.name));
    ingest(LogInput { files }, &IngestOptions::default()).unwrap_or_else(|e| panic!("{seq}: {e}"))
}

#[test]
fn every_sequence_reads_with_counts_checkpoints_and_walker() {
    let data = krok_testdata::data_or_skip!();
    // (sequence, accel rows, gyro rows, taps, first tap, last tap, walker, height m)
    // Heights: data/participant.txt (user 1: 186 cm, user 3: 180 cm).
    let cases = [
        ("1/forward", 76158, 76129, 16, 12.780, 181.718, "1", 1.86),
        ("3/forward", 78814, 78783, 16, 14.979, 187.529, "3", 1.80),
        ("1/8_shape", 33325, 33296, 8, 11.156, 78.926, "1", 1.86),
    ];
    for (seq, acc, gyr, taps, t0, t1, walker, height) in cases {
        let r = load(&data, seq);
        let s = &r.session;
        assert_eq!(r.report.format, Some(Format::Humolire), "{seq}");
        assert_eq!(r.report.malformed, 0, "{seq}: {:?}", r.report.issues);
        assert_eq!((s.accel.len(), s.gyro.len()), (acc, gyr), "{seq}");
        assert_eq!((r.report.cleanup.duplicates, r.report.cleanup.out_of_order), (0, 0), "{seq}");
        assert!(s.mag.is_empty() && s.pressure.is_empty() && s.orientation.is_empty(), "{seq}: no compass, no barometer");
        // The start plus one checkpoint per tap, in order, in the map's metres.
        assert_eq!(s.checkpoints.len(), taps + 1, "{seq}");
        assert_eq!(s.checkpoints[0].label.as_deref(), Some("start"));
        assert_eq!((s.checkpoints[1].t, s.checkpoints[taps].t), (t0, t1), "{seq}");
        assert!(s.checkpoints.iter().all(|c| matches!(c.pos, CheckpointPos::Local { .. })));
        // Every keypoints.json here says starting_heading 0: along +x, i.e. east.
        assert_eq!(s.meta.start_heading_deg, Some(90.0), "{seq}");
        assert_eq!((s.meta.walker.as_deref(), s.meta.walker_height_m), (Some(walker), Some(height)), "{seq}");
        assert_eq!(s.meta.device.as_deref(), Some("OnePlus ONEPLUS A6010"));
        assert!(s.meta.clock_unix_offset_s.is_some_and(|t| t > 1.62e9), "{seq}: StartTime is Unix seconds");
        // The dataset's own notes are not logs.
        assert!(r.report.ignored.keys().all(|k| k.starts_with("file:")), "{seq}: {:?}", r.report.ignored);
    }
    // Both forward walks start where keypoints.json says (the two files differ slightly).
    let one = load(&data, "1/forward");
    assert_eq!(one.session.checkpoints[0].pos, CheckpointPos::Local { east_m: 7.21875, north_m: 6.4296875 });
}

#[test]
fn the_folder_without_participants_still_names_the_walker_by_number() {
    let data = krok_testdata::data_or_skip!();
    let dir = data.join("humolire/data/imus/3/forward");
    let files: Vec<LogFile<'static>> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| LogFile { name: format!("imus/3/forward/{}", e.file_name().to_string_lossy()), data: std::fs::read(e.path()).unwrap().into() })
        .collect();
    let r = ingest(LogInput { files }, &IngestOptions::default()).unwrap();
    assert_eq!((r.session.meta.walker.as_deref(), r.session.meta.walker_height_m), (Some("3"), None));
}
