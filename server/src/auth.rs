//! API keys: `Authorization: Bearer <key>`, stored as SHA-256 (keys are 256-bit random, so
//! a fast hash is enough), compared in constant time.

use crate::error::ApiError;
use crate::model::KeyGrant;
use crate::state::AppState;
use axum::extract::FromRequestParts;
use axum::http::header::AUTHORIZATION;
use axum::http::request::Parts;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

pub fn hash_key(key: &str) -> Vec<u8> {
    Sha256::digest(key.as_bytes()).to_vec()
}

/// A fresh high-entropy secret: `prefix_` + 64 hex digits.
pub fn generate_key(prefix: &str) -> String {
    format!("{prefix}_{}", hex::encode(rand::random::<[u8; 32]>()))
}

/// A caller with a valid API key.
#[derive(Debug, Clone)]
pub struct Auth(pub KeyGrant);

/// A caller with an admin key.
#[derive(Debug, Clone)]
pub struct Admin(pub KeyGrant);

fn bearer(parts: &Parts) -> Result<&str, ApiError> {
    let h = parts.headers.get(AUTHORIZATION).ok_or_else(|| ApiError::Unauthorized("missing `Authorization: Bearer <key>` header".into()))?;
    let s = h.to_str().map_err(|_| ApiError::Unauthorized("the Authorization header is not ASCII".into()))?;
    let (scheme, key) = s.split_once(' ').ok_or_else(|| ApiError::Unauthorized("the Authorization header must be `Bearer <key>`".into()))?;
    if !scheme.eq_ignore_ascii_case("bearer") || key.trim().is_empty() {
        return Err(ApiError::Unauthorized("the Authorization header must be `Bearer <key>`".into()));
    }
    Ok(key.trim())
}

/// The client's address (from the connection), where the server knows it.
pub fn client_ip(parts: &Parts) -> Option<std::net::IpAddr> {
    parts.extensions.get::<axum::extract::ConnectInfo<crate::conn::ClientAddr>>().map(|c| c.0.0.ip())
}

/// The client's address as an extractor (never fails).
#[derive(Debug, Clone, Copy)]
pub struct ClientIp(pub Option<std::net::IpAddr>);

impl<S: Send + Sync> FromRequestParts<S> for ClientIp {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientIp(client_ip(parts)))
    }
}

impl FromRequestParts<AppState> for Auth {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let key = bearer(parts)?;
        let hash = hash_key(key);
        let now = crate::model::now_ms();
        let ip = client_ip(parts);
        let cached = state.key_cache.get(&hash).filter(|(_, at)| at.elapsed() < crate::state::KEY_CACHE_TTL);
        if let Some((g, _)) = cached {
            if g.expired(now) {
                state.auth_limiter.failed(ip);
                return Err(ApiError::Unauthorized("the API key has expired".into()));
            }
            return Ok(Auth(g));
        }
        // An address that keeps failing waits before its next guess costs a database read.
        state.auth_limiter.check(ip).map_err(ApiError::too_many_failures)?;
        let found = state.store.key_by_hash(&hash).await.map_err(ApiError::from)?;
        match found {
            Some((grant, stored)) if bool::from(stored.ct_eq(&hash)) => {
                if grant.expired(now) {
                    state.auth_limiter.failed(ip);
                    return Err(ApiError::Unauthorized("the API key has expired".into()));
                }
                state.key_cache.put(hash, (grant.clone(), std::time::Instant::now()));
                Ok(Auth(grant))
            }
            _ => {
                state.auth_limiter.failed(ip);
                Err(ApiError::Unauthorized("unknown API key".into()))
            }
        }
    }
}

impl FromRequestParts<AppState> for Admin {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let Auth(g) = Auth::from_request_parts(parts, state).await?;
        if !g.admin {
            return Err(ApiError::Forbidden("this needs an admin key".into()));
        }
        Ok(Admin(g))
    }
}

/// A caller allowed to read `/metrics`: anyone when no metrics key is set, else a caller
/// presenting it (failures count against the address like unknown API keys).
#[derive(Debug, Clone, Copy)]
pub struct MetricsReader;

impl FromRequestParts<AppState> for MetricsReader {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let Some(want) = &state.metrics_key else {
            return Ok(MetricsReader);
        };
        let ip = client_ip(parts);
        state.auth_limiter.check(ip).map_err(ApiError::too_many_failures)?;
        // Digests are compared, in constant time, so the key's length does not leak either.
        let ok = bearer(parts).is_ok_and(|k| bool::from(hash_key(k).ct_eq(want)));
        if !ok {
            state.auth_limiter.failed(ip);
            return Err(ApiError::Unauthorized("`/metrics` needs `Authorization: Bearer <metrics key>`".into()));
        }
        Ok(MetricsReader)
    }
}
