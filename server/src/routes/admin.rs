//! Tenants and API keys: admins make them; a tenant's key may list and revoke its own
//! tenant's keys.

use crate::auth::{Admin, Auth, generate_key, hash_key};
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path, Query};
use crate::model::{KeyInfo, NewKey, NewKeyRec, Tenant, now_ms, rfc3339};
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// The longest key lifetime that can be asked for (ten years).
const MAX_EXPIRY_S: u64 = 10 * 366 * 86_400;

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateTenant {
    /// Unique, 1–100 characters.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateKey {
    pub tenant_id: String,
    /// An admin key can manage tenants and keys.
    #[serde(default)]
    pub admin: bool,
    #[serde(default)]
    #[schema(max_length = 200)]
    pub label: Option<String>,
    /// Seconds the key works for (at most ten years); absent: until revoked.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 316_224_000)]
    pub expires_in_s: Option<u64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct KeyList {
    pub items: Vec<KeyInfo>,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct KeyListQuery {
    /// Only this tenant's keys (an admin key sees every tenant's without it; a tenant's key
    /// sees its own tenant's only).
    pub tenant_id: Option<String>,
}

#[utoipa::path(post, path = "/v1/tenants", tag = "admin", security(("bearer" = [])),
    request_body = CreateTenant,
    responses(
        (status = 201, description = "Tenant created", body = Tenant),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 403, description = "Not an admin key", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Name taken", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_tenant(State(st): State<AppState>, _a: Admin, Json(req): Json<CreateTenant>) -> Result<(StatusCode, Json<Tenant>), ApiError> {
    let name = req.name.trim();
    if name.is_empty() || name.chars().count() > 100 {
        return Err(ApiError::invalid_field("name", "name must be 1–100 characters"));
    }
    Ok((StatusCode::CREATED, Json(st.store.create_tenant(name).await?)))
}

#[utoipa::path(post, path = "/v1/keys", tag = "admin", security(("bearer" = [])),
    request_body = CreateKey,
    responses(
        (status = 201, description = "Key created; `key` is shown only now", body = NewKey),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 403, description = "Not an admin key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field or unknown tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_key(State(st): State<AppState>, _a: Admin, Json(req): Json<CreateKey>) -> Result<(StatusCode, Json<NewKey>), ApiError> {
    if !st.store.tenant_exists(&req.tenant_id).await? {
        return Err(ApiError::invalid_field("tenant_id", "no tenant with that id"));
    }
    if req.label.as_ref().is_some_and(|l| l.chars().count() > 200) {
        return Err(ApiError::invalid_field("label", "label must be at most 200 characters"));
    }
    let expires_ms = match req.expires_in_s {
        None => None,
        Some(s) if (1..=MAX_EXPIRY_S).contains(&s) => Some(now_ms() + s as i64 * 1000),
        Some(_) => return Err(ApiError::invalid_field("expires_in_s", format!("expires_in_s must be 1–{MAX_EXPIRY_S} seconds"))),
    };
    let key = generate_key("krok");
    let hash = hash_key(&key);
    let rec = NewKeyRec { tenant_id: &req.tenant_id, admin: req.admin, label: req.label.as_deref(), hash: &hash, expires_ms, bootstrap: false };
    let (id, ms) = st.store.create_key(rec).await?;
    Ok((
        StatusCode::CREATED,
        Json(NewKey { id, tenant_id: req.tenant_id, admin: req.admin, key, created_at: rfc3339(ms), expires_at: expires_ms.map(rfc3339) }),
    ))
}

#[utoipa::path(get, path = "/v1/keys", tag = "admin", security(("bearer" = [])),
    params(KeyListQuery),
    responses(
        (status = 200, description = "The keys (never the keys themselves): an admin key sees every tenant's, a tenant's key its own tenant's", body = KeyList),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No, unknown or expired key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_keys(State(st): State<AppState>, Auth(g): Auth, Query(q): Query<KeyListQuery>) -> Result<Json<KeyList>, ApiError> {
    // A tenant's key never sees another tenant's keys, whatever it asks for.
    let tenant = if g.admin { q.tenant_id } else { Some(g.tenant_id) };
    Ok(Json(KeyList { items: st.store.list_keys(tenant.as_deref()).await? }))
}

#[utoipa::path(delete, path = "/v1/keys/{id}", tag = "admin", security(("bearer" = [])),
    params(("id" = String, Path, description = "Key id")),
    responses(
        (status = 204, description = "Revoked: the key no longer works"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No, unknown or expired key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such key (for a tenant's key: no such non-admin key in its own tenant)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_key(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    let scope = (!g.admin).then_some(g.tenant_id.as_str());
    st.store.delete_key(scope, &id).await?;
    // Cached grants would keep the revoked key working.
    st.key_cache.clear();
    Ok(StatusCode::NO_CONTENT)
}
