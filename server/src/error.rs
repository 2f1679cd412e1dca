//! The API's one error type and its RFC 9457 `application/problem+json` body.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

pub const PROBLEM_JSON: &str = "application/problem+json";

/// An RFC 9457 problem document.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Problem {
    /// A URI naming the kind of problem.
    #[serde(rename = "type")]
    pub type_: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    /// The request field at fault (JSON path or query parameter), where there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The log file and 1-based line at fault, for log uploads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<u64>,
}

/// Why a request failed.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("{detail}")]
    BadRequest { detail: String, field: Option<String> },
    #[error("{0}")]
    Unauthorized(String),
    #[error("{0}")]
    Forbidden(String),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    MethodNotAllowed(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    RequestTimeout(String),
    #[error("{0}")]
    PayloadTooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// Too many failed authentications from this address, or a tenant's queue is full;
    /// retry after the seconds given.
    #[error("{detail}")]
    TooManyRequests { detail: String, retry_after_s: u64 },
    /// A server limit is reached for now; retry after the seconds given.
    #[error("{detail}")]
    Unavailable { detail: String, retry_after_s: u64 },
    #[error("{detail}")]
    Unprocessable { detail: String, field: Option<String>, file: Option<String>, line: Option<u64> },
    #[error("internal error: {0}")]
    Internal(String),
}

/// Longest detail a rejection repeats from the request, characters: serde quotes the bad
/// value, which may be megabytes.
pub const MAX_DETAIL: usize = 1000;

/// A rejection's detail cut to [`MAX_DETAIL`] characters.
pub fn clip_detail(s: String) -> String {
    match s.char_indices().nth(MAX_DETAIL) {
        Some((i, _)) => format!("{}… ({} more bytes)", &s[..i], s.len() - i),
        None => s,
    }
}

impl ApiError {
    pub fn bad_request(detail: impl Into<String>) -> Self {
        ApiError::BadRequest { detail: detail.into(), field: None }
    }
    pub fn unprocessable(detail: impl Into<String>) -> Self {
        ApiError::Unprocessable { detail: detail.into(), field: None, file: None, line: None }
    }
    pub fn invalid_field(field: impl Into<String>, detail: impl Into<String>) -> Self {
        ApiError::Unprocessable { detail: detail.into(), field: Some(field.into()), file: None, line: None }
    }
    pub fn too_many_failures(retry_after_s: u64) -> Self {
        ApiError::TooManyRequests { detail: format!("too many failed authentications from this address; retry in {retry_after_s} s"), retry_after_s }
    }
    pub fn not_found(what: &str) -> Self {
        ApiError::NotFound(format!("no {what} with that id"))
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest { .. } => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::RequestTimeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::TooManyRequests { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Unavailable { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn problem(&self) -> Problem {
        let status = self.status();
        let (field, file, line) = match self {
            ApiError::BadRequest { field, .. } => (field.clone(), None, None),
            ApiError::Unprocessable { field, file, line, .. } => (field.clone(), file.clone(), *line),
            _ => (None, None, None),
        };
        // Internal details stay in the log, not in the response.
        let detail = match self {
            ApiError::Internal(_) => "the server failed; the request may be retried".to_string(),
            e => e.to_string(),
        };
        problem(status, detail, field, file, line)
    }
}

pub fn problem(status: StatusCode, detail: String, field: Option<String>, file: Option<String>, line: Option<u64>) -> Problem {
    let title = status.canonical_reason().unwrap_or("Error").to_string();
    let slug = title.to_ascii_lowercase().replace(' ', "-");
    Problem { type_: format!("https://krok.dev/problems/{slug}"), title, status: status.as_u16(), detail, field, file, line }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let body = serde_json::to_vec(&self).unwrap_or_default();
        let mut resp = (status, body).into_response();
        resp.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if status == StatusCode::UNAUTHORIZED {
            resp.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        resp
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(e) = &self {
            tracing::error!(error = %e, "request failed");
        }
        let mut resp = self.problem().into_response();
        if let ApiError::TooManyRequests { retry_after_s, .. } | ApiError::Unavailable { retry_after_s, .. } = &self {
            resp.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(*retry_after_s));
        }
        resp
    }
}

impl From<crate::store::StoreError> for ApiError {
    fn from(e: crate::store::StoreError) -> Self {
        use crate::store::StoreError;
        match e {
            StoreError::NotFound(what) => ApiError::not_found(what),
            StoreError::Conflict(m) => ApiError::Conflict(m),
            StoreError::Db(e) => ApiError::Internal(e.to_string()),
            StoreError::Sqlite(m) => ApiError::Internal(format!("database: {m}")),
            StoreError::Unstorable(m) => ApiError::unprocessable(m),
            StoreError::Migrate(e) => ApiError::Internal(e.to_string()),
            e @ StoreError::SpanTooLong { .. } => ApiError::unprocessable(e.to_string()),
            StoreError::SessionFull { what, have, max } => {
                let field = (what == "steps").then(|| "steps".to_string());
                ApiError::Unprocessable { detail: StoreError::SessionFull { what, have, max }.to_string(), field, file: None, line: None }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_huge_bad_value_is_not_echoed_whole() {
        // Fuzz finding: serde quoted a 5000-character string back in the 422.
        let long = format!("invalid type: string \"{}\", expected f64", "é".repeat(5000));
        let d = super::clip_detail(long.clone());
        assert_eq!(d.chars().count(), super::MAX_DETAIL + "… (8059 more bytes)".chars().count(), "{d}");
        assert!(d.starts_with("invalid type: string \"éé"));
        assert_eq!(super::clip_detail("short".into()), "short");
    }
}
