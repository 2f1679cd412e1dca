//! Log upload: the raw body is spooled to disk, parsed by the engine, and stored verbatim
//! (gzip) with its parse report.

use crate::auth::Auth;
use crate::compute::blocking;
use crate::error::{ApiError, Problem};
use crate::extract::{Path, Query};
use crate::model::StoredLog;
use crate::state::AppState;
use axum::body::Body;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::http::header::CONTENT_TYPE;
use futures_util::StreamExt;
use krok_engine::ingest::{self, IngestError, IngestOptions, LogInput, ParseReport};
use serde::Deserialize;
use std::io::Write;
use std::sync::atomic::Ordering::Relaxed;
use tokio::io::AsyncWriteExt;
use utoipa::IntoParams;

use crate::extract::Json;

/// Content types a log may be sent as (formats are told from the bytes, not from this).
/// Form encoding is on the list only because `curl --data-binary` sends it by default; the
/// body is still taken as raw bytes.
pub const LOG_TYPES: [&str; 8] = [
    "application/octet-stream",
    "application/zip",
    "application/gzip",
    "application/x-gzip",
    "text/plain",
    "text/csv",
    "application/x-zip-compressed",
    "application/x-www-form-urlencoded",
];

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// File name of the log (shown in the report; a folder log must be a zip).
    pub name: Option<String>,
    /// Fail on the first malformed line instead of skipping it.
    pub strict: Option<bool>,
    /// Force a format instead of detecting it: native, msft, ipin, gnsslogger, sensorlogger, humolire.
    pub format: Option<String>,
}

#[utoipa::path(post, path = "/v1/sessions/{id}/log", tag = "sessions", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id"), UploadQuery),
    request_body(description = "The log: a text file, a .gz, or a .zip of a folder log (native, Sensor Logger)",
        content(
            (Vec<u8> = "application/octet-stream"),
            (Vec<u8> = "application/zip"),
            (Vec<u8> = "application/gzip"),
            (Vec<u8> = "text/plain"),
        )),
    responses(
        (status = 200, description = "Parsed and stored: what was read, skipped and why. The track is not computed in this request: a process running jobs (`krok serve` without `--no-jobs`, `krok worker`) computes and stores the default one in the background, calibrating the session's walker first; until then the session has no `summary` (or one of an older `rev`), and `GET /v1/sessions/{id}/track` or `/report` computes it on demand", body = ParseReport),
        (status = 400, description = "Bad query or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body stopped arriving for longer than the body read timeout", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session already has a log or live batches", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Larger than the upload limit, or expands (gzip, zip) past the expanded-size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Content type is not a log type", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "The log cannot be read (with file and line)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The server's memory budget for parsing is spent; retry after `Retry-After` seconds", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn upload_log(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> Result<Json<ParseReport>, ApiError> {
    let ctype = match headers.get(CONTENT_TYPE) {
        None => "application/octet-stream".to_string(),
        Some(v) => {
            let s = v.to_str().unwrap_or("").split(';').next().unwrap_or("").trim().to_ascii_lowercase();
            if !LOG_TYPES.contains(&s.as_str()) {
                return Err(ApiError::UnsupportedMediaType(format!("a log is sent as one of {}", LOG_TYPES.join(", "))));
            }
            s
        }
    };
    // Refuse a declared-too-large body before reading any of it.
    let declared = headers.get(axum::http::header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > st.upload_limit) {
        return Err(ApiError::PayloadTooLarge(format!("a log may be at most {} MiB", st.upload_limit >> 20)));
    }
    let format = q
        .format
        .as_deref()
        .map(|f| f.parse::<krok_engine::Format>().map_err(|e| ApiError::BadRequest { detail: e, field: Some("format".into()) }))
        .transpose()?;
    let rec = st.store.get_session(&g.tenant_id, &id).await?;
    if rec.source != crate::model::Source::None {
        return Err(ApiError::Conflict(format!("the session already has data ({}); create a new session for another log", rec.source.as_str())));
    }
    // Control characters would end up in reports and headers: stored as `_`.
    let name = q
        .name
        .filter(|n| !n.trim().is_empty())
        .map(|n| n.chars().map(|c| if c.is_control() { '_' } else { c }).collect::<String>())
        .unwrap_or_else(|| default_name(&ctype).to_string());
    if name.len() > 255 {
        return Err(ApiError::BadRequest { detail: "name must be at most 255 bytes".into(), field: Some("name".into()) });
    }

    let spooled = spool(&st, body).await?;
    let size = spooled.1 as usize;
    // Memory is held before the log is read back: first its bytes, then, once their
    // expanded size is counted (decompressing into nothing), what parsing them takes.
    let raw_held = st.memory.hold(size as u64, "the upload").await?;
    let data = read_spool(spooled).await?;
    let (name, data, parse_held) = hold_for_parse(&st, name, data, "the upload").await?;
    let max_expanded = st.max_expanded;
    // The report covers the whole log, so nothing is skipped here.
    let opts = IngestOptions {
        format,
        strict: q.strict.unwrap_or(false),
        skip_uncalibrated: false,
        skip_radio: false,
        skip_orientation: false,
        max_expanded: Some(max_expanded),
    };
    let max_span_s = st.max_span_s;
    let (report, gz, name, place) = blocking(move || -> Result<(ParseReport, Vec<u8>, String, Place), ApiError> {
        let mut ing = ingest::ingest(LogInput::single(name.clone(), &data[..]), &opts).map_err(ingest_error)?;
        // Records at impossible times are skipped (and counted), as malformed lines are.
        crate::times::drop_implausible(&mut ing.session, Some(&mut ing.report), &name, opts.strict, crate::times::now_s(), max_span_s).map_err(ingest_error)?;
        // Where the log says it was recorded (the MSFT header's SiteID and FloorName).
        let place = (ing.session.meta.site.clone(), ing.session.meta.floor_name.clone());
        let report = ing.report;
        drop(ing.session);
        // Fast compression: the point is keeping the bytes, not the smallest blob.
        let mut enc = flate2::write::GzEncoder::new(Vec::with_capacity(data.len() / 4), flate2::Compression::fast());
        enc.write_all(&data).map_err(|e| ApiError::Internal(e.to_string()))?;
        let gz = enc.finish().map_err(|e| ApiError::Internal(e.to_string()))?;
        Ok((report, gz, name, place))
    })
    .await??;
    drop((raw_held, parse_held));
    let report_json = serde_json::to_string(&report).map_err(|e| ApiError::Internal(e.to_string()))?;
    let format = report.format.map_or("", krok_engine::Format::name).to_string();
    let log = StoredLog { name, content_type: ctype, format, size: size as i64, gz };
    st.store.put_log(&g.tenant_id, &id, log, &report_json).await?;
    // A session created without a site or floor takes the log's, so its floor plan is found.
    if (rec.site.is_none() && place.0.is_some()) || (rec.floor.is_none() && place.1.is_some()) {
        st.store.fill_place(&g.tenant_id, &id, place.0.as_deref(), place.1.as_deref()).await?;
    }
    st.metrics.uploads.fetch_add(1, Relaxed);
    st.metrics.upload_bytes.fetch_add(size as u64, Relaxed);
    // The track is not made here: the refresh loop (where jobs run) makes and stores the
    // default one within a moment, its walker's calibration first; a request for it before
    // then computes it. Woken here for a loop in this process; others find it on their pass.
    crate::stored_tracks::data_changed(&st);
    Ok(Json(report))
}

/// Site and floor name a log says it was recorded at.
type Place = (Option<String>, Option<String>);

fn default_name(ctype: &str) -> &'static str {
    match ctype {
        "application/zip" | "application/x-zip-compressed" => "upload.zip",
        "application/gzip" | "application/x-gzip" => "upload.gz",
        _ => "upload.txt",
    }
}

/// Count what `data` expands to and hold the memory parsing it takes (beyond its own bytes,
/// which the caller holds), or refuse it: past the expanded-size limit 413, no memory 503.
pub async fn hold_for_parse(st: &AppState, name: String, data: Vec<u8>, what: &str) -> Result<(String, Vec<u8>, crate::budget::Held), ApiError> {
    let max_expanded = st.max_expanded;
    let size = data.len() as u64;
    let (f, n) = blocking(move || {
        let input = LogInput::single(name, data);
        let n = ingest::expanded_size(&input.files, max_expanded);
        (input.files.into_iter().next().map(|f| (f.name, f.data.into_owned())), n)
    })
    .await?;
    let (name, data) = f.ok_or_else(|| ApiError::Internal("the log lost its file".into()))?;
    let expanded = n.map_err(ingest_error)?;
    let held = st.memory.hold(crate::budget::parse_estimate(size, expanded).saturating_sub(size), what).await?;
    Ok((name, data, held))
}

/// A body that failed while it was read: stalled (408) or broken (400).
fn body_error(e: axum::Error) -> ApiError {
    let inner = e.into_inner();
    let mut src: Option<&(dyn std::error::Error + 'static)> = Some(&*inner);
    while let Some(s) = src {
        if s.is::<tower_http::timeout::TimeoutError>() {
            return ApiError::RequestTimeout("the body stopped arriving (nothing for longer than the body read timeout); send it again".into());
        }
        src = s.source();
    }
    ApiError::bad_request(format!("reading the body: {inner}"))
}

/// A spooled body: its file (deleted when dropped) and length.
struct Spooled(tempfile::NamedTempFile, u64);

async fn read_spool(s: Spooled) -> Result<Vec<u8>, ApiError> {
    let data = tokio::fs::read(s.0.path()).await.map_err(|e| ApiError::Internal(format!("spool read: {e}")))?;
    drop(s); // deletes the spool file
    Ok(data)
}

/// Stream the body to a temporary file (so a slow client holds no big buffer while it
/// sends), refusing more than the upload limit.
async fn spool(st: &AppState, body: Body) -> Result<Spooled, ApiError> {
    // Named so the next start can tell (and remove) what a crash left behind.
    let tmp = tempfile::Builder::new()
        // The process id after the database's prefix: replicas sharing the directory leave
        // each other's files alone at start (see `remove_stale_spool`).
        .prefix(&format!("{}{}-", st.spool_prefix, std::process::id()))
        .tempfile_in(&st.spool_dir)
        .map_err(|e| ApiError::Internal(format!("spool file: {e}")))?;
    let mut file = tokio::fs::File::from_std(tmp.reopen().map_err(|e| ApiError::Internal(e.to_string()))?);
    let mut stream = body.into_data_stream();
    let mut n: u64 = 0;
    while let Some(chunk) = stream.next().await {
        let chunk = chunk.map_err(body_error)?;
        n += chunk.len() as u64;
        if n > st.upload_limit {
            return Err(ApiError::PayloadTooLarge(format!("a log may be at most {} MiB", st.upload_limit >> 20)));
        }
        file.write_all(&chunk).await.map_err(|e| ApiError::Internal(format!("spool write: {e}")))?;
    }
    file.flush().await.map_err(|e| ApiError::Internal(e.to_string()))?;
    drop(file);
    if n == 0 {
        return Err(ApiError::unprocessable("the body is empty; send the log's bytes"));
    }
    Ok(Spooled(tmp, n))
}

pub fn ingest_error(e: IngestError) -> ApiError {
    match &e {
        IngestError::Malformed(issue) => ApiError::Unprocessable { detail: e.to_string(), field: None, file: Some(issue.file.clone()), line: Some(issue.line) },
        IngestError::TooLarge { .. } => ApiError::PayloadTooLarge(e.to_string()),
        IngestError::Archive { file, .. } | IngestError::Invalid { file, .. } => {
            ApiError::Unprocessable { detail: e.to_string(), field: None, file: Some(file.clone()), line: None }
        }
        _ => ApiError::unprocessable(e.to_string()),
    }
}

#[utoipa::path(get, path = "/v1/sessions/{id}/log", tag = "sessions", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The uploaded log, byte for byte", body = Vec<u8>, content_type = "application/octet-stream"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has no uploaded log", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn download_log(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<axum::response::Response, ApiError> {
    use axum::response::IntoResponse;
    use std::io::Read;
    let rec = st.store.get_session(&g.tenant_id, &id).await?;
    let log = st.store.get_log(&rec.id).await?.ok_or_else(|| ApiError::Conflict("the session has no uploaded log".into()))?;
    let disposition = content_disposition(&log.name);
    // Decompressed as it is sent, a chunk at a time: a big log holds no second copy.
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Vec<u8>, std::io::Error>>(4);
    let length = log.size;
    tokio::task::spawn_blocking(move || {
        let mut dec = flate2::read::GzDecoder::new(&log.gz[..]);
        loop {
            let mut buf = vec![0u8; 64 << 10];
            let r = match dec.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    buf.truncate(n);
                    Ok(buf)
                }
                Err(e) => {
                    tracing::error!(error = %e, "stored log is corrupt");
                    Err(e)
                }
            };
            let failed = r.is_err();
            // The client went away, or the log is corrupt: stop.
            if tx.blocking_send(r).is_err() || failed {
                break;
            }
        }
    });
    let body = Body::from_stream(futures_util::stream::unfold(rx, |mut rx| async move { rx.recv().await.map(|c| (c, rx)) }));
    Ok((
        [
            (CONTENT_TYPE, "application/octet-stream".to_string()),
            (axum::http::header::CONTENT_DISPOSITION, disposition),
            (axum::http::header::CONTENT_LENGTH, length.max(0).to_string()),
        ],
        body,
    )
        .into_response())
}

/// `attachment` with the name as RFC 6266 says: an ASCII `filename` (other characters as
/// `_`) for old clients, and the exact name as RFC 5987 `filename*` (UTF-8, percent-encoded)
/// when it is not plain ASCII. Never a character a header value cannot hold.
pub fn content_disposition(name: &str) -> String {
    let ascii: String = name.chars().map(|c| if (c.is_ascii_graphic() || c == ' ') && c != '"' && c != '\\' { c } else { '_' }).collect();
    let mut v = format!("attachment; filename=\"{ascii}\"");
    if ascii != name {
        v.push_str("; filename*=UTF-8''");
        for b in name.bytes() {
            // RFC 5987 attr-char; everything else percent-encoded.
            if b.is_ascii_alphanumeric() || b"!#$&+-.^_`|~".contains(&b) {
                v.push(b as char);
            } else {
                v.push_str(&format!("%{b:02X}"));
            }
        }
    }
    v
}

/// Remove the spool files a crash left (a killed upload's partial body) from `dir`; how
/// many went. Only files with this database's `prefix` are touched, and of those only the
/// ones whose process is gone: another replica on the same database and directory may be
/// spooling uploads right now.
pub fn remove_stale_spool(dir: &std::path::Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut n = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|f| f.strip_prefix(prefix)) else { continue };
        let owner: Option<u32> = rest.split_once('-').and_then(|(pid, _)| pid.parse().ok());
        if owner.is_some_and(process_alive) {
            continue;
        }
        if e.file_type().is_ok_and(|t| t.is_file()) && std::fs::remove_file(e.path()).is_ok() {
            n += 1;
        }
    }
    n
}

/// Whether process `pid` exists (this one included).
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let Ok(pid) = libc::pid_t::try_from(pid) else { return false };
    if pid <= 0 {
        return false;
    }
    // Signal 0 checks only; EPERM: it exists under another user.
    // SAFETY: kill with signal 0 sends nothing and touches no memory.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

#[cfg(test)]
mod tests {
    use super::content_disposition;

    #[test]
    fn names_are_safe_header_values() {
        assert_eq!(content_disposition("walk.txt.gz"), "attachment; filename=\"walk.txt.gz\"");
        assert_eq!(content_disposition("Müller.txt.gz"), "attachment; filename=\"M_ller.txt.gz\"; filename*=UTF-8''M%C3%BCller.txt.gz");
        assert_eq!(content_disposition("a \"b\".txt"), "attachment; filename=\"a _b_.txt\"; filename*=UTF-8''a%20%22b%22.txt");
        for n in ["x\r\ny", "\u{7f}", "日本.zip"] {
            assert!(axum::http::HeaderValue::from_str(&content_disposition(n)).is_ok(), "{n}");
        }
    }
}
