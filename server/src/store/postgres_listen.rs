//! Session changes from every process on the database: one `LISTEN krok_session` connection
//! per process (the trigger of migration postgres 0004 notifies it with the session's id on
//! commit), fanned out to this process's watchers.

use super::SessionChange;
use sqlx::postgres::{PgListener, PgPool};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::broadcast;

pub(super) const CHANNEL: &str = "krok_session";

/// Listen until the pool closes, connecting again after an error (watchers are told
/// [`SessionChange::Any`] then: what changed meanwhile was not heard).
pub(super) fn spawn(pool: PgPool, tx: broadcast::Sender<SessionChange>) {
    tokio::spawn(async move {
        loop {
            match listen(&pool, &tx).await {
                Err(sqlx::Error::PoolClosed) => return,
                Err(e) => tracing::warn!("session change listener: {e}; listening again in 1 s"),
                Ok(()) => return,
            }
            if pool.is_closed() {
                return;
            }
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    });
}

async fn listen(pool: &PgPool, tx: &broadcast::Sender<SessionChange>) -> Result<(), sqlx::Error> {
    let mut l = PgListener::connect_with(pool).await?;
    l.listen(CHANNEL).await?;
    let _ = tx.send(SessionChange::Any);
    loop {
        match l.try_recv().await? {
            // No watcher is fine: the send fails, nothing to do.
            Some(n) => drop(tx.send(SessionChange::Session(Arc::from(n.payload())))),
            // The connection was lost and is back (listening again): notifications between
            // were lost.
            None => {
                tracing::info!("session change listener reconnected");
                let _ = tx.send(SessionChange::Any);
            }
        }
    }
}
