//! `krok`: dead reckoning from phone logs on the command line.

mod atomic;
mod backup_cmd;
mod eval_cmd;
mod evaluate_cmd;
mod floor_plan_file;
mod logfile;
mod parallel;
mod radiomap_cmd;
mod serve_cmd;
mod simulate_cmd;
mod track_cmd;
mod worker_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "krok", version, about = "GNSS-aided pedestrian dead reckoning from phone sensor logs")]
struct Cli {
    /// Log level filter (e.g. info, debug); also read from RUST_LOG.
    #[arg(long = "log-level", global = true, default_value = "warn")]
    log_level: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Dead-reckon a log into a track (CSV, GeoJSON or GPX).
    Track(track_cmd::TrackArgs),
    /// Score logs against their own checkpoints (thesis-style summary).
    Eval(eval_cmd::EvalArgs),
    /// Evaluate logs × strategies × systems in parallel: tables (Markdown, CSV, JSON) and SVG plots.
    Evaluate(evaluate_cmd::EvaluateArgs),
    /// Write a synthetic phone log (native format) with exact ground truth.
    Simulate(simulate_cmd::SimulateArgs),
    /// WiFi radio maps for the wifi and fused strategies.
    Radiomap(radiomap_cmd::RadioMapArgs),
    /// Run the REST server.
    Serve(serve_cmd::ServeArgs),
    /// Copy a SQLite database consistently while the server runs (VACUUM INTO).
    Backup(backup_cmd::BackupArgs),
    /// Run evaluation jobs only (no HTTP), on the database `krok serve` replicas share.
    Worker(worker_cmd::WorkerArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log_level));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let result = match cli.command {
        Command::Track(a) => track_cmd::run(&a),
        Command::Eval(a) => eval_cmd::run(&a),
        Command::Evaluate(a) => evaluate_cmd::run(&a),
        Command::Simulate(a) => simulate_cmd::run(&a),
        Command::Radiomap(a) => radiomap_cmd::run(&a),
        Command::Serve(a) => serve_cmd::run(&a),
        Command::Backup(a) => backup_cmd::run(&a),
        Command::Worker(a) => worker_cmd::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("krok: {e:#}");
            ExitCode::FAILURE
        }
    }
}
