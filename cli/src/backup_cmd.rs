//! `krok backup`: a consistent copy of a SQLite database while the server runs.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct BackupArgs {
    /// The database to copy (`sqlite://…`); a PostgreSQL database is backed up with `pg_dump`.
    #[arg(long, env = "KROK_DATABASE_URL", default_value = "sqlite://krok.db")]
    pub db: String,
    /// The new file to write (refused if it exists).
    #[arg(long)]
    pub to: PathBuf,
}

pub fn run(a: &BackupArgs) -> Result<()> {
    if a.db.starts_with("postgres://") || a.db.starts_with("postgresql://") {
        bail!("back up a PostgreSQL database with pg_dump (docs/deploy.md); krok backup copies SQLite files");
    }
    let rt = tokio::runtime::Runtime::new().context("starting the runtime")?;
    rt.block_on(async {
        krok_server::store::sqlite::SqliteStore::backup(&a.db, &a.to).await.with_context(|| format!("copying {} to {}", a.db, a.to.display()))
    })?;
    println!("krok: {} copied to {}", a.db, a.to.display());
    Ok(())
}
