//! Which database a test server uses: SQLite in its temp dir, or with `KROK_TEST_POSTGRES`
//! (e.g. `postgres://krok@127.0.0.1:5432/postgres`) a database `krok_test_<hash of the dir>`
//! made on first use and dropped when the [`DbGuard`] of its first server goes.

use sha2::Digest;
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Mutex;

/// The PostgreSQL server URL the tests run against, if any.
pub fn postgres() -> Option<String> {
    std::env::var("KROK_TEST_POSTGRES").ok().filter(|u| !u.trim().is_empty())
}

pub fn on_postgres() -> bool {
    postgres().is_some()
}

fn db_name(dir: &Path) -> String {
    let h = hex::encode(sha2::Sha256::digest(dir.as_os_str().as_encoded_bytes()));
    format!("krok_test_{}", &h[..16])
}

/// `base` with its database path replaced by `name` (query parameters kept).
fn with_database(base: &str, name: &str) -> String {
    let (head, query) = base.split_once('?').map_or((base, None), |(h, q)| (h, Some(q)));
    let after_scheme = head.find("://").map_or(0, |i| i + 3);
    let root = match head[after_scheme..].find('/') {
        Some(i) => &head[..after_scheme + i],
        None => head,
    };
    match query {
        Some(q) => format!("{root}/{name}?{q}"),
        None => format!("{root}/{name}"),
    }
}

/// Run `f` on a runtime of its own in another thread: the harness is called from sync code
/// and from inside the tests' runtimes alike.
fn blocking<T: Send + 'static>(f: impl FnOnce() -> std::pin::Pin<Box<dyn std::future::Future<Output = T> + Send>> + Send + 'static) -> T {
    std::thread::spawn(move || tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime").block_on(f()))
        .join()
        .expect("database helper thread")
}

async fn admin_conn(base: &str) -> sqlx::PgConnection {
    use sqlx::Connection;
    sqlx::PgConnection::connect(base).await.unwrap_or_else(|e| panic!("connecting to KROK_TEST_POSTGRES: {e}"))
}

/// The database URL for a server on `dir` (the PostgreSQL database is created if missing).
pub fn database_url(dir: &Path) -> String {
    let Some(base) = postgres() else {
        return format!("sqlite://{}", dir.join("krok.db").display());
    };
    let name = db_name(dir);
    let url = with_database(&base, &name);
    blocking(move || {
        Box::pin(async move {
            let mut c = admin_conn(&base).await;
            let exists = sqlx::query("SELECT 1 FROM pg_database WHERE datname = $1").bind(&name).fetch_optional(&mut c).await.expect("pg_database");
            if exists.is_none() {
                sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut c).await.expect("CREATE DATABASE");
            }
        })
    });
    url
}

/// Names of the databases a live guard will drop (a restarted server on the same dir makes
/// no second guard).
static GUARDED: Mutex<BTreeSet<String>> = Mutex::new(BTreeSet::new());

/// Drops its PostgreSQL database (and the connections still on it) when it goes.
pub struct DbGuard {
    name: String,
}

impl DbGuard {
    /// A guard for `dir`'s database; `None` on SQLite (the temp dir goes anyway) or when one
    /// is already held.
    pub fn new(dir: &Path) -> Option<DbGuard> {
        postgres()?;
        let name = db_name(dir);
        let fresh = GUARDED.lock().ok()?.insert(name.clone());
        // Not `then_some`: a guard made and dropped here would drop the database.
        if fresh { Some(DbGuard { name }) } else { None }
    }
}

impl Drop for DbGuard {
    fn drop(&mut self) {
        if let Ok(mut g) = GUARDED.lock() {
            g.remove(&self.name);
        }
        let (Some(base), name) = (postgres(), self.name.clone()) else { return };
        blocking(move || {
            Box::pin(async move {
                let mut c = admin_conn(&base).await;
                // FORCE: a server the test did not stop still holds connections.
                if let Err(e) = sqlx::query(sqlx::AssertSqlSafe(format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)"))).execute(&mut c).await {
                    eprintln!("dropping test database {name}: {e}");
                }
            })
        });
    }
}
