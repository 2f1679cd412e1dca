//! `krok-client`: upload logs to a Krok server, fetch tracks and reports, and replay a log
//! as a live phone would stream it.

mod cmd_fetch;
mod cmd_replay;
mod cmd_upload;
mod output;
mod progress;

use clap::{Args, Parser, Subcommand};
use krok_client::api::{Client, LatLon, NewSession, Timeouts};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "krok-client", version, about = "Client of a Krok pedestrian dead-reckoning server")]
struct Cli {
    /// Server base URL.
    #[arg(long, global = true, env = "KROK_SERVER", default_value = "http://127.0.0.1:8080")]
    server: String,
    /// API key, sent as `Authorization: Bearer <key>`.
    #[arg(long, global = true, env = "KROK_API_KEY", hide_env_values = true)]
    key: Option<String>,
    /// Per-request timeout in seconds (uploads get extra time per megabyte).
    #[arg(long, global = true, default_value_t = 30.0)]
    timeout: f64,
    /// Log level filter (e.g. info, debug); also read from RUST_LOG.
    #[arg(long = "log-level", global = true, default_value = "warn")]
    log_level: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Upload a log file (or a folder, zipped on the fly) and print the parse report.
    Upload(cmd_upload::UploadArgs),
    /// Download a session's track.
    Track(cmd_fetch::TrackArgs),
    /// Print a session's report.
    Report(cmd_fetch::ReportArgs),
    /// Stream a log to the server in timed batches, as a live phone would; resumable.
    Replay(cmd_replay::ReplayArgs),
}

/// How to create a session when none is given.
#[derive(Args, Debug, Clone)]
pub struct SessionArgs {
    /// Device name for a new session.
    #[arg(long, default_value = "krok-client")]
    pub device: String,
    /// Walker id for a new session.
    #[arg(long)]
    pub walker_id: Option<String>,
    /// Site for a new session.
    #[arg(long)]
    pub site: Option<String>,
    /// Start position of a new session, LAT,LON in degrees.
    #[arg(long, value_parser = parse_lat_lon)]
    pub start: Option<LatLon>,
    /// Start altitude of a new session, metres: its exports' elevations are it plus the
    /// barometer's change.
    #[arg(long, allow_hyphen_values = true)]
    pub start_alt: Option<f64>,
}

impl SessionArgs {
    pub fn new_session(&self) -> NewSession {
        NewSession { device: self.device.clone(), walker_id: self.walker_id.clone(), site: self.site.clone(), start: self.start, start_alt_m: self.start_alt }
    }
}

fn parse_lat_lon(s: &str) -> Result<LatLon, String> {
    let bad = || format!("expected LAT,LON in degrees, got `{s}`");
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let lat: f64 = a.trim().parse().map_err(|_| bad())?;
    let lon: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(format!("`{s}`: latitude must be within ±90 and longitude within ±180"));
    }
    Ok(LatLon { lat, lon })
}

fn client(cli: &Cli) -> anyhow::Result<Client> {
    if !(cli.timeout.is_finite() && cli.timeout > 0.0) {
        anyhow::bail!("--timeout must be a positive number of seconds");
    }
    let t = Timeouts { request: std::time::Duration::from_secs_f64(cli.timeout), ..Timeouts::default() };
    Ok(Client::new(&cli.server, cli.key.clone(), t)?)
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let c = client(&cli)?;
    match &cli.command {
        Command::Upload(a) => cmd_upload::run(&c, a).await,
        Command::Track(a) => cmd_fetch::track(&c, a).await,
        Command::Report(a) => cmd_fetch::report(&c, a).await,
        Command::Replay(a) => cmd_replay::run(&c, &cli.server, a).await,
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log_level));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let rt = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("krok-client: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("krok-client: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn lat_lon_parses_and_checks_ranges() {
        assert_eq!(parse_lat_lon("49.2, 16.6"), Ok(LatLon { lat: 49.2, lon: 16.6 }));
        assert!(parse_lat_lon("91,0").is_err());
        assert!(parse_lat_lon("x").is_err());
    }
}
