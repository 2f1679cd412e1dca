//! `krok serve --demo`: something to look at on a fresh machine. A `demo` tenant with a new
//! key, and (once per database) a session holding a simulated walk of the thesis's FEL
//! course, uploaded as a native-format zip, so that a track can be fetched at once.

use crate::auth;
use crate::model::{NewSession, SessionFilter, StoredLog};
use crate::state::AppState;
use crate::store::{Store, StoreError};
use krok_engine::ingest::{IngestOptions, LogInput, ingest};
use krok_engine::simulate::{SimOptions, simulate};
use std::io::Write;

/// The demo's tenant and session, and a key for it (shown once).
#[derive(Debug)]
pub struct Demo {
    pub key: String,
    pub session_id: String,
    pub tenant_id: String,
    pub created: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("simulating the demo walk: {0}")]
    Simulate(String),
    #[error("packing the demo log: {0}")]
    Pack(String),
}

const TENANT: &str = "demo";
const DEVICE: &str = "demo-fel-simulated";

/// Create (or find) the demo tenant and session; a new key every start. The session's
/// track is computed at once, so the session list shows what the walk was.
pub async fn seed(state: &AppState) -> Result<Demo, DemoError> {
    let d = seed_store(state.store.as_ref()).await?;
    let rec = state.store.get_session(&d.tenant_id, &d.session_id).await?;
    if rec.summary.as_ref().is_none_or(|s| s.rev != rec.rev)
        && let Err(e) = crate::compute::track(state, &rec, None).await
    {
        tracing::warn!("demo session has no track: {e}");
    }
    Ok(d)
}

async fn seed_store(store: &dyn Store) -> Result<Demo, DemoError> {
    let tenant = match store.tenant_by_name(TENANT).await? {
        Some(t) => t,
        None => store.create_tenant(TENANT).await?,
    };
    let key = auth::generate_key("krok");
    let hash = auth::hash_key(&key);
    store
        .create_key(crate::model::NewKeyRec {
            tenant_id: &tenant.id,
            admin: false,
            label: Some("krok serve --demo"),
            hash: &hash,
            expires_ms: None,
            bootstrap: false,
        })
        .await?;
    let filter = SessionFilter { device: Some(DEVICE.into()), from_ms: None, to_ms: None, after_seq: 0, limit: 1 };
    if let Some(s) = store.list_sessions(&tenant.id, &filter).await?.0.into_iter().next() {
        return Ok(Demo { key, session_id: s.id, tenant_id: tenant.id, created: false });
    }
    use krok_engine::step_length::{DEFAULT_A, DEFAULT_B};
    let profile = crate::model::WalkerProfile { name: "demo walker".into(), step_a: DEFAULT_A, step_b: DEFAULT_B, height_m: None };
    let walker = store.create_walker(&tenant.id, &profile).await?;
    let sim = simulate("fel", &SimOptions::default()).map_err(|e| DemoError::Simulate(e.to_string()))?;
    let zip = pack(&sim.files)?;
    let report = ingest(LogInput::single("fel.zip", &zip[..]), &IngestOptions::default()).map_err(|e| DemoError::Pack(e.to_string()))?.report;
    let report_json = serde_json::to_string(&report).map_err(|e| DemoError::Pack(e.to_string()))?;
    let session = store
        .create_session(
            &tenant.id,
            // No start: the track starts at the log's first checkpoint (WGS84, floor 4).
            &NewSession {
                walker_id: Some(walker.id),
                device: Some(DEVICE.into()),
                site: Some("FEL CTU (simulated)".into()),
                floor: None,
                start: None,
                start_alt_m: None,
            },
        )
        .await?;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(&zip).map_err(|e| DemoError::Pack(e.to_string()))?;
    let gz = enc.finish().map_err(|e| DemoError::Pack(e.to_string()))?;
    let log = StoredLog { name: "fel.zip".into(), content_type: "application/zip".into(), format: "native".into(), size: zip.len() as i64, gz };
    store.put_log(&tenant.id, &session.id, log, &report_json).await?;
    Ok(Demo { key, session_id: session.id, tenant_id: tenant.id, created: true })
}

fn pack(files: &[(String, String)]) -> Result<Vec<u8>, DemoError> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    for (name, body) in files {
        w.start_file(name.as_str(), opts).map_err(|e| DemoError::Pack(e.to_string()))?;
        w.write_all(body.as_bytes()).map_err(|e| DemoError::Pack(e.to_string()))?;
    }
    Ok(w.finish().map_err(|e| DemoError::Pack(e.to_string()))?.into_inner())
}
