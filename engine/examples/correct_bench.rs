//! Fusion speed: ns per step for the EKF (forward) and EKF + RTS smoothing, the whole
//! pipeline (ingest → PDR → fused correction) on a simulated 1-hour outdoor walk, and the
//! particle filter of the floor-plan strategies (on that walk inside a walled box, and on
//! the MSFT site2/F4 paths with their plan).
//!
//! `cargo run --release -p krok-engine --example correct_bench`

use krok_engine::correct::{self, Aids, CorrectOptions, FloorPlan, Smoothing, Strategy};
use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::pipeline::{TrackOptions, track};
use krok_engine::simulate::{SimOptions, simulate};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t = Instant::now();
    let sim = simulate("walk", &SimOptions { seed: 1, duration_s: Some(3600.0), ..SimOptions::default() })?;
    println!("simulated 1 h walk in {:.2} s ({} steps)", t.elapsed().as_secs_f64(), sim.truth.steps.len());
    let files = sim.files.iter().map(|(n, c)| LogFile { name: n.clone(), data: c.as_bytes().into() }).collect();
    let input = LogInput { files };

    let t_all = Instant::now();
    let s = ingest(input, &IngestOptions { skip_uncalibrated: true, ..IngestOptions::default() })?.session;
    let t_ingest = t_all.elapsed();
    let pdr = track(&s, &TrackOptions::default())?.track;
    let t_pdr = t_all.elapsed() - t_ingest;
    let fused = CorrectOptions { strategy: Strategy::Fused, ..CorrectOptions::default() };
    let c = correct::correct(&s, &pdr, None, &fused)?;
    let total = t_all.elapsed();
    let t_fuse = total - t_ingest - t_pdr;
    let steps = pdr.steps().max(1);
    println!(
        "pipeline: ingest {:.0} ms, PDR {:.0} ms, fused correction {:.1} ms; total {:.3} s (target < 1 s); {} GNSS fixes, {} used",
        t_ingest.as_secs_f64() * 1e3,
        t_pdr.as_secs_f64() * 1e3,
        t_fuse.as_secs_f64() * 1e3,
        total.as_secs_f64(),
        c.gnss.len(),
        c.gnss.iter().filter(|v| v.used).count()
    );
    for (label, smoothing) in [("EKF forward only", Smoothing::ForwardOnly), ("EKF + RTS smoothing", Smoothing::Rts)] {
        let o = CorrectOptions { smoothing, ..fused.clone() };
        let reps = 20;
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(correct::correct(&s, &pdr, None, &o)?);
        }
        let ns = t.elapsed().as_secs_f64() * 1e9 / (reps * steps) as f64;
        println!("{label}: {ns:.0} ns per step ({steps} steps, gates included)");
    }

    // The same walk inside a box 10 m wider than it on every side (the walls are met only
    // if the walk strays): the particle filter's own cost per step.
    let frame = correct::TrackFrame::of(&pdr);
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for p in &pdr.points {
        lo = (lo.0.min(p.east_m), lo.1.min(p.north_m));
        hi = (hi.0.max(p.east_m), hi.1.max(p.north_m));
    }
    let corner = |e: f64, n: f64| frame.to_geodetic(e, n).map(|(lat, lon)| format!("[{lon},{lat}]")).ok_or("no anchor");
    let ring = [corner(lo.0 - 10.0, lo.1 - 10.0)?, corner(hi.0 + 10.0, lo.1 - 10.0)?, corner(hi.0 + 10.0, hi.1 + 10.0)?, corner(lo.0 - 10.0, hi.1 + 10.0)?];
    let gj = format!(r#"{{"type":"Polygon","coordinates":[[{},{},{},{},{}]]}}"#, ring[0], ring[1], ring[2], ring[3], ring[0]);
    let plan = FloorPlan::from_geojson(&gj, None)?;
    let aids = Aids { radio_map: None, floor_plan: Some(&plan) };
    for (label, smoothing) in [("particle filter, forward only", Smoothing::ForwardOnly), ("particle filter + ancestry smoothing", Smoothing::Rts)] {
        let o = CorrectOptions { smoothing, ..fused.clone() };
        let t = Instant::now();
        let c = correct::correct_with(&s, &pdr, aids, &o)?;
        let el = t.elapsed().as_secs_f64();
        println!(
            "{label} ({} particles, 1 h walk in a box): {:.1} µs per step, {:.2} s for {steps} steps; {:?}",
            o.particles.count,
            el * 1e6 / steps as f64,
            el,
            c.walls
        );
    }

    // Real walls: the MSFT site2/F4 paths (a 328-polygon plan) with the plan strategy.
    let Some(data) = krok_testdata::require("correct_bench (MSFT site2/F4 with its plan)") else { return Ok(()) };
    let dir = data.join("msft-indoor/site2/F4");
    let plan = FloorPlan::from_geojson(&std::fs::read_to_string(dir.join("geojson_map.json"))?, Some((236.71181213998395, 219.74676479990106)))?;
    let (mut n_steps, mut secs) = (0usize, 0.0);
    for e in std::fs::read_dir(dir.join("path_data_files"))? {
        let path = e?.path();
        let s = ingest(LogInput::single(path.display().to_string(), std::fs::read(&path)?), &IngestOptions::default())?.session;
        let pdr = track(&s, &TrackOptions::default())?.track;
        let t = Instant::now();
        std::hint::black_box(correct::correct_with(
            &s,
            &pdr,
            Aids { radio_map: None, floor_plan: Some(&plan) },
            &CorrectOptions { strategy: Strategy::Plan, ..CorrectOptions::default() },
        )?);
        secs += t.elapsed().as_secs_f64();
        n_steps += pdr.steps();
    }
    println!("plan strategy on the MSFT site2/F4 paths: {:.1} µs per step ({n_steps} steps, {:.0} ms)", secs * 1e6 / n_steps.max(1) as f64, secs * 1e3);
    Ok(())
}
