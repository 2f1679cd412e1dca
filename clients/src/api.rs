//! The Krok server's `/v1` HTTP API, one method per endpoint.
//!
//! Each method makes exactly one request; retrying is the caller's choice (see
//! [`crate::retry::retrying`]), since only some calls are safe to repeat.

use crate::batches::Batch;
use crate::retry::{Transient, Verdict, classify_status};
use bytes::Bytes;
use reqwest::{StatusCode, Url, header};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// An `application/problem+json` body (RFC 9457).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Problem {
    #[serde(default, rename = "type")]
    pub kind: Option<String>,
    #[serde(default)]
    pub title: Option<String>,
    #[serde(default)]
    pub status: Option<u16>,
    #[serde(default)]
    pub detail: Option<String>,
}

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("bad server URL `{url}`: {reason}")]
    BadUrl { url: String, reason: String },
    #[error("could not build the HTTP client: {0}")]
    Client(#[source] reqwest::Error),
    /// No (complete) response: refused, reset, timed out, cut off mid-body. `detail` is the
    /// whole cause chain, flattened, since reqwest's top-level message only repeats the URL.
    #[error("{method} {url}: {detail}")]
    Transport { method: &'static str, url: String, detail: String, retryable: bool },
    #[error("{method} {url}: {status} {message}")]
    Status { method: &'static str, url: String, status: u16, message: String, problem: Option<Box<Problem>>, retry_after: Option<Duration> },
    #[error("{method} {url}: unexpected response body: {reason}")]
    Decode { method: &'static str, url: String, reason: String },
}

impl Transient for ApiError {
    fn verdict(&self) -> Verdict {
        match self {
            // A request that never got a response (refused, reset, timed out, cut off mid-body)
            // may or may not have reached the server; the calls we retry are idempotent.
            ApiError::Transport { retryable: true, .. } => Verdict::Retry,
            ApiError::Status { status, .. } => classify_status(*status),
            _ => Verdict::GiveUp,
        }
    }

    fn retry_after(&self) -> Option<Duration> {
        match self {
            ApiError::Status { retry_after, .. } => *retry_after,
            _ => None,
        }
    }
}

/// `POST /v1/sessions` body.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NewSession {
    pub device: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walker_id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<String>,
    /// Sent as the contract's `start_lat` / `start_lon`.
    #[serde(default, flatten, skip_serializing_if = "Option::is_none")]
    pub start: Option<LatLon>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_alt_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatLon {
    #[serde(rename = "start_lat")]
    pub lat: f64,
    #[serde(rename = "start_lon")]
    pub lon: f64,
}

/// A created session: its id and whatever else the server said.
#[derive(Debug, Clone, PartialEq)]
pub struct CreatedSession {
    pub id: String,
    pub body: serde_json::Value,
}

/// The server's answer to a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchAck {
    pub seq: u64,
    #[serde(default)]
    pub duplicate: bool,
}

/// A fetched track: its bytes and content type.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackBody {
    pub content_type: Option<String>,
    pub body: Bytes,
}

/// Per-request timeouts. Uploads get more time per byte on top of `request`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timeouts {
    pub connect: Duration,
    pub request: Duration,
    /// Slowest upload rate allowed before an upload counts as stalled, bytes per second.
    pub min_upload_rate: u64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts { connect: Duration::from_secs(10), request: Duration::from_secs(30), min_upload_rate: 50_000 }
    }
}

/// A client of one Krok server.
#[derive(Debug, Clone)]
pub struct Client {
    http: reqwest::Client,
    base: Url,
    key: Option<String>,
    timeouts: Timeouts,
}

impl Client {
    pub fn new(server: &str, key: Option<String>, timeouts: Timeouts) -> Result<Client, ApiError> {
        let base = Url::parse(server).map_err(|e| ApiError::BadUrl { url: server.into(), reason: e.to_string() })?;
        if base.cannot_be_a_base() || !matches!(base.scheme(), "http" | "https") {
            return Err(ApiError::BadUrl { url: server.into(), reason: "expected an http:// or https:// URL".into() });
        }
        let http = reqwest::Client::builder()
            .connect_timeout(timeouts.connect)
            .user_agent(concat!("krok-client/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(ApiError::Client)?;
        Ok(Client { http, base, key: key.filter(|k| !k.is_empty()), timeouts })
    }

    pub fn base(&self) -> &Url {
        &self.base
    }

    /// `base` + `/v1/...` with each segment percent-encoded (session ids come from users).
    fn url(&self, segments: &[&str]) -> Url {
        let mut u = self.base.clone();
        if let Ok(mut p) = u.path_segments_mut() {
            p.pop_if_empty().push("v1").extend(segments);
        }
        u
    }

    fn request(&self, method: reqwest::Method, url: Url) -> reqwest::RequestBuilder {
        let rb = self.http.request(method, url).timeout(self.timeouts.request);
        match &self.key {
            Some(k) => rb.bearer_auth(k),
            None => rb,
        }
    }

    /// Send and turn non-2xx answers into [`ApiError::Status`] with the problem details.
    async fn send(&self, method: &'static str, rb: reqwest::RequestBuilder) -> Result<reqwest::Response, ApiError> {
        let req = rb.build().map_err(|e| transport(method, String::new(), &e))?;
        let url = req.url().to_string();
        tracing::debug!("{method} {url}");
        let resp = self.http.execute(req).await.map_err(|e| transport(method, url.clone(), &e))?;
        let status = resp.status();
        if status.is_success() {
            return Ok(resp);
        }
        let retry_after =
            resp.headers().get(header::RETRY_AFTER).and_then(|v| v.to_str().ok()).and_then(|v| v.trim().parse::<u64>().ok()).map(Duration::from_secs);
        // A body we cannot read still leaves a useful status.
        let text = resp.text().await.unwrap_or_default();
        let problem = serde_json::from_str::<Problem>(&text).ok().filter(|p| p.title.is_some() || p.detail.is_some()).map(Box::new);
        let message = problem_message(status, problem.as_deref(), &text);
        Err(ApiError::Status { method, url, status: status.as_u16(), message, problem, retry_after })
    }

    async fn json<T: serde::de::DeserializeOwned>(method: &'static str, resp: reqwest::Response) -> Result<T, ApiError> {
        let url = resp.url().to_string();
        let bytes = resp.bytes().await.map_err(|e| transport(method, url.clone(), &e))?;
        serde_json::from_slice(&bytes).map_err(|e| ApiError::Decode { method, url, reason: e.to_string() })
    }

    /// `POST /v1/sessions`.
    pub async fn create_session(&self, new: &NewSession) -> Result<CreatedSession, ApiError> {
        let url = self.url(&["sessions"]);
        let resp = self.send("POST", self.request(reqwest::Method::POST, url).json(new)).await?;
        let u = resp.url().to_string();
        let body: serde_json::Value = Self::json("POST", resp).await?;
        // Accept a numeric id too: the contract says string, but nothing is lost by allowing both.
        let id = match body.get("id") {
            Some(serde_json::Value::String(s)) if !s.is_empty() => s.clone(),
            Some(serde_json::Value::Number(n)) => n.to_string(),
            _ => return Err(ApiError::Decode { method: "POST", url: u, reason: "no `id` in the created session".into() }),
        };
        Ok(CreatedSession { id, body })
    }

    /// `POST /v1/sessions/{id}/log` with a raw body of `len` bytes. The caller builds a fresh
    /// body per attempt, so a retry streams the bytes again (and a progress bar follows them).
    /// `name` (the file name) goes in `?name=` for the server's report; servers that do not
    /// know the parameter ignore it.
    pub async fn upload_log(&self, id: &str, name: Option<&str>, len: u64, content_type: &str, body: reqwest::Body) -> Result<serde_json::Value, ApiError> {
        let mut url = self.url(&["sessions", id, "log"]);
        if let Some(n) = name {
            url.query_pairs_mut().append_pair("name", n);
        }
        let timeout = self.timeouts.request + Duration::from_secs(len / self.timeouts.min_upload_rate.max(1));
        let rb =
            self.request(reqwest::Method::POST, url).timeout(timeout).header(header::CONTENT_TYPE, content_type).header(header::CONTENT_LENGTH, len).body(body);
        let resp = self.send("POST", rb).await?;
        Self::json("POST", resp).await
    }

    /// `GET /v1/sessions/{id}/track?format=..&system=..`.
    pub async fn track(&self, id: &str, format: &str, system: Option<&str>) -> Result<TrackBody, ApiError> {
        let mut url = self.url(&["sessions", id, "track"]);
        {
            let mut q = url.query_pairs_mut();
            q.append_pair("format", format);
            if let Some(s) = system {
                q.append_pair("system", s);
            }
        }
        let resp = self.send("GET", self.request(reqwest::Method::GET, url)).await?;
        let content_type = resp.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).map(str::to_owned);
        let u = resp.url().to_string();
        let body = resp.bytes().await.map_err(|e| transport("GET", u, &e))?;
        Ok(TrackBody { content_type, body })
    }

    /// `GET /v1/sessions/{id}/report[?system=..]`.
    pub async fn report(&self, id: &str, system: Option<&str>) -> Result<serde_json::Value, ApiError> {
        let mut url = self.url(&["sessions", id, "report"]);
        if let Some(s) = system {
            url.query_pairs_mut().append_pair("system", s);
        }
        let resp = self.send("GET", self.request(reqwest::Method::GET, url)).await?;
        Self::json("GET", resp).await
    }

    /// `POST /v1/sessions/{id}/batches`. Idempotent by `seq`, so safe to retry.
    pub async fn post_batch(&self, id: &str, batch: &Batch) -> Result<BatchAck, ApiError> {
        let url = self.url(&["sessions", id, "batches"]);
        let resp = self.send("POST", self.request(reqwest::Method::POST, url).json(batch)).await?;
        Self::json("POST", resp).await
    }
}

fn transport(method: &'static str, url: String, e: &reqwest::Error) -> ApiError {
    let mut parts = Vec::new();
    let mut src: Option<&dyn std::error::Error> = std::error::Error::source(e);
    while let Some(s) = src {
        parts.push(s.to_string());
        src = s.source();
    }
    if e.is_timeout() && !parts.iter().any(|p| p.contains("timed out")) {
        parts.insert(0, "timed out".into());
    }
    let detail = if parts.is_empty() { e.to_string() } else { parts.join(": ") };
    // A request that could not even be built will fail the same way every time.
    ApiError::Transport { method, url, detail, retryable: !e.is_builder() }
}

/// A one-line message for a failed response: the problem's title and detail, else the body.
fn problem_message(status: StatusCode, problem: Option<&Problem>, body: &str) -> String {
    let reason = status.canonical_reason().unwrap_or("");
    match problem {
        Some(p) => {
            let parts: Vec<&str> = [p.title.as_deref(), p.detail.as_deref()].into_iter().flatten().collect();
            parts.join(": ")
        }
        None => {
            let body = body.trim();
            if body.is_empty() {
                reason.to_string()
            } else {
                let short: String = body.chars().take(200).collect();
                format!("{reason}: {short}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status_err(status: u16) -> ApiError {
        ApiError::Status { method: "GET", url: "u".into(), status, message: String::new(), problem: None, retry_after: None }
    }

    #[test]
    fn a_new_session_sends_the_contracts_start_fields() {
        let n = NewSession { device: "p".into(), start: Some(LatLon { lat: 49.2, lon: 16.6 }), start_alt_m: Some(310.5), ..NewSession::default() };
        let v = serde_json::to_value(&n).unwrap();
        assert_eq!(v, serde_json::json!({"device": "p", "start_lat": 49.2, "start_lon": 16.6, "start_alt_m": 310.5}));
        assert_eq!(serde_json::to_value(NewSession { device: "p".into(), ..NewSession::default() }).unwrap(), serde_json::json!({"device": "p"}));
    }

    #[test]
    fn status_errors_classify_per_contract() {
        assert_eq!(status_err(503).verdict(), Verdict::Retry);
        assert_eq!(status_err(429).verdict(), Verdict::Retry);
        assert_eq!(status_err(408).verdict(), Verdict::Retry);
        assert_eq!(status_err(404).verdict(), Verdict::GiveUp);
        assert_eq!(status_err(401).verdict(), Verdict::GiveUp);
        let d = ApiError::Decode { method: "GET", url: "u".into(), reason: "x".into() };
        assert_eq!(d.verdict(), Verdict::GiveUp);
    }

    #[test]
    fn urls_keep_a_base_path_and_encode_ids() {
        let c = Client::new("http://127.0.0.1:8080/krok/", None, Timeouts::default()).unwrap();
        assert_eq!(c.url(&["sessions", "a b/c", "log"]).as_str(), "http://127.0.0.1:8080/krok/v1/sessions/a%20b%2Fc/log");
        let c = Client::new("http://127.0.0.1:8080", None, Timeouts::default()).unwrap();
        assert_eq!(c.url(&["sessions"]).as_str(), "http://127.0.0.1:8080/v1/sessions");
    }

    #[test]
    fn bad_urls_are_rejected() {
        assert!(matches!(Client::new("not a url", None, Timeouts::default()), Err(ApiError::BadUrl { .. })));
        assert!(matches!(Client::new("ftp://x", None, Timeouts::default()), Err(ApiError::BadUrl { .. })));
    }

    #[test]
    fn problem_details_make_the_message() {
        let p = Problem { kind: None, title: Some("Not Found".into()), status: Some(404), detail: Some("no session x".into()) };
        assert_eq!(problem_message(StatusCode::NOT_FOUND, Some(&p), ""), "Not Found: no session x");
        assert_eq!(problem_message(StatusCode::BAD_GATEWAY, None, ""), "Bad Gateway");
        assert_eq!(problem_message(StatusCode::BAD_GATEWAY, None, "oops"), "Bad Gateway: oops");
    }
}
