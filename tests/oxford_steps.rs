//! Step counting on the Oxford Step Counter recordings (Salvi et al., EMBC 2018; CC BY 4.0;
//! read from the real-data directory, never copied): 36 accelerometer-only walks of
//! 2–3 min, walkers Jamie (Pixel, Nexus, Samsung S6) and Carmelo (Samsung S6), seven
//! placements, against a foot-contact device.
//!
//! Leave one walker out: the adaptive detector's free parameters (signal magnitude vs
//! vertical, band 1.3/1.5/1.7, cycle fraction 0.2/0.35/0.5, window reach 0.25/0.5) are
//! chosen by grid search (lowest mean |error|) on one walker and scored here on the other.
//! Re-run 2026-12-22 with the session-cycle floor: chosen on Jamie: magnitude, band 1.7,
//! fraction 0.2, reach 0.5 (Jamie 0.42 %); chosen on Carmelo: vertical, band 1.7, reach 0.5,
//! fraction 0.2 and 0.35 tied (Carmelo 0.67 %; the default's 0.35 taken). The rest (window
//! 4 s, periodicity 0.5, stability 1 s, RMS fraction 0.3) were set on synthetic signals and
//! one IPIN log's standing still, not on these recordings; the edge rule (a quarter window
//! of sure walking, then cycles of at least half the walk's height) was set a priori against
//! steps counted while standing at IPIN and MSFT landmarks. The session-cycle floor (0.3 of
//! the session's median step cycle) was chosen on all 36 recordings together (and MSFT), so
//! it is not held out here: 0 / 0.3 / 0.35 / 0.4 give 0.61 / 0.59 / 0.72 / 0.91 % mean.
//!
//! Truth: rising foot-contact edges, less the device's contact bounces (a foot touching
//! down twice within half its stride with no other-foot step between; dropped at ingest and
//! counted in the parse notes: 13, 11, 20, 15 of them on Pixel_Jamie_Hard_Armband_1/2 and
//! SwingingArm_1/2, where the detector, like the thesis's, sees that many fewer steps).
//!
//! Measured (`cargo test --release -p krok-tests --test oxford_steps -- --nocapture`):
//! Carmelo (12) with Jamie's parameters: mean |error| 0.81 %, max 2.17 %; Jamie (24) with
//! Carmelo's: mean 0.50 %, max 1.65 % (before the session-cycle floor, Pixel_Jamie_Hard_
//! NeckPouch_1 was +3.23 %: the pouch swinging on after the walk). The thesis's detector on
//! the same truth: mean 2.60 %, max 27.2 % (the hand-held carpet walks).

use krok_engine::eval::step_count;
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, steps};
use krok_engine::steps::{AdaptiveParams, StepDetector, StepSignal};
use std::path::{Path, PathBuf};

struct Rec {
    name: String,
    walker: String,
    err_pct: f64,
}

fn recordings(root: &Path) -> Vec<PathBuf> {
    let dir = root.join("Oxford-step-counter-DataSet/optimisation/data");
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
    v.sort();
    v
}

/// A recording folder as the CLI reads it (the engine expands `.gz` itself, whichever way
/// the shared copy stores a file).
fn load(dir: &Path) -> krok_engine::Session {
    let files = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| LogFile {
            name: e.file_name().to_string_lossy().into_owned(),
            data: std::fs::read(e.path()).unwrap_or_else(|err| panic!("{}: {err}", e.path().display())).into(),
        })
        .collect();
    let ing = ingest(LogInput { files }, &IngestOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    assert_eq!(ing.report.format, Some(krok_engine::Format::Oxford), "{}", dir.display());
    assert_eq!(ing.report.malformed, 0, "{}: {:?}", dir.display(), ing.report.issues.first());
    ing.session
}

fn run(dirs: &[PathBuf], walker: &str, params: AdaptiveParams) -> Vec<Rec> {
    let opts = TrackOptions { step_detector: StepDetector::Adaptive, adaptive: params, ..TrackOptions::default() };
    dirs.iter()
        .filter_map(|d| {
            let name = d.file_name()?.to_string_lossy().into_owned();
            let w = name.split('_').nth(1)?.to_string();
            (w == walker).then_some((d, name, w))
        })
        .map(|(d, name, walker)| {
            let s = load(d);
            let out = steps(&s, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
            let c = step_count(&out.times, &s.true_steps).expect("the recording has step truth");
            println!("{name:36} detected {:4} true {:4} ({:+.2} %)", c.detected, c.truth, c.error_pct);
            Rec { name, walker, err_pct: c.error_pct }
        })
        .collect()
}

fn mean_abs(r: &[Rec]) -> f64 {
    r.iter().map(|x| x.err_pct.abs()).sum::<f64>() / r.len() as f64
}

#[test]
fn adaptive_detector_counts_steps_of_the_unseen_walker() {
    let root = krok_testdata::data_or_skip!();
    let dirs = recordings(&root);
    assert_eq!(dirs.len(), 36, "the 36 Oxford recordings");
    let jamie_chosen = AdaptiveParams { signal: StepSignal::Magnitude, band: 1.7, min_cycle_fraction: 0.2, reach: 0.5, ..AdaptiveParams::DEFAULT };
    let carmelo_chosen = AdaptiveParams { signal: StepSignal::Vertical, band: 1.7, min_cycle_fraction: 0.35, reach: 0.5, ..AdaptiveParams::DEFAULT };

    let carmelo = run(&dirs, "Carmelo", jamie_chosen);
    let jamie = run(&dirs, "Jamie", carmelo_chosen);
    assert_eq!((carmelo.len(), jamie.len()), (12, 24));
    let (mc, mj) = (mean_abs(&carmelo), mean_abs(&jamie));
    println!("Carmelo with Jamie's parameters: mean |error| {mc:.2} %; Jamie with Carmelo's: {mj:.2} %");

    // Targets: every recording within 2.5 %, mean within 1 %.
    for r in &carmelo {
        assert!(r.err_pct.abs() <= 2.5, "{} ({}): {:+.2} %", r.name, r.walker, r.err_pct);
    }
    assert!(mc <= 1.0, "Carmelo mean |error| {mc:.2} % (measured 0.81 %)");
    assert!(mj <= 1.0, "Jamie mean |error| {mj:.2} % (measured 0.50 %)");
    for r in &jamie {
        assert!(r.err_pct.abs() <= 2.5, "{} ({}): {:+.2} %", r.name, r.walker, r.err_pct);
    }
}

#[test]
fn thesis_detector_undercounts_hand_held_walks() {
    // What the adaptive detector replaces, measured on the same truth: the fixed 1.8 m/s²
    // threshold misses gentle hand-held steps (Pixel_Jamie_Carpet_InHand_2: 150 of 206).
    let root = krok_testdata::data_or_skip!();
    let dir = root.join("Oxford-step-counter-DataSet/optimisation/data/Pixel_Jamie_Carpet_InHand_2");
    let s = load(&dir);
    let thesis = TrackOptions { step_detector: StepDetector::Thesis, ..TrackOptions::default() };
    let c = step_count(&steps(&s, &thesis).unwrap().times, &s.true_steps).unwrap();
    println!("thesis: {} of {} ({:+.2} %)", c.detected, c.truth, c.error_pct);
    assert!(c.error_pct < -20.0, "the thesis's detector counted {} of {}", c.detected, c.truth);
    let adaptive = TrackOptions { step_detector: StepDetector::Adaptive, ..TrackOptions::default() };
    let a = step_count(&steps(&s, &adaptive).unwrap().times, &s.true_steps).unwrap();
    assert!(a.error_pct.abs() <= 2.5, "adaptive: {} of {}", a.detected, a.truth);
}
