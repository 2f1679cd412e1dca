//! The dashboard at `/`: static files compiled into the binary (so it works offline), which
//! talk only to the public REST API. Sources are in `server/dashboard/`.

use axum::Router;
use axum::http::header::{CACHE_CONTROL, CONTENT_TYPE};
use axum::http::{HeaderName, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::sync::Arc;

/// (URL path, content type, bytes).
const ASSETS: &[(&str, &str, &[u8])] = &[
    ("/", "text/html; charset=utf-8", include_bytes!("../dashboard/index.html")),
    ("/dashboard/app.js", "text/javascript; charset=utf-8", include_bytes!("../dashboard/app.js")),
    ("/dashboard/api.js", "text/javascript; charset=utf-8", include_bytes!("../dashboard/api.js")),
    ("/dashboard/draw.js", "text/javascript; charset=utf-8", include_bytes!("../dashboard/draw.js")),
    ("/dashboard/tiles.js", "text/javascript; charset=utf-8", include_bytes!("../dashboard/tiles.js")),
    ("/dashboard/style.css", "text/css; charset=utf-8", include_bytes!("../dashboard/style.css")),
];

/// A tile URL template must be http(s) and name the tile by `{z}`, `{x}` and `{y}`.
pub fn check_tile_url(u: &str) -> Result<(), String> {
    let ok_scheme = u.starts_with("https://") || u.starts_with("http://");
    let has_xyz = ["{z}", "{x}", "{y}"].iter().all(|p| u.contains(p));
    let clean = !u.chars().any(|c| c.is_whitespace() || c == '\'' || c == '"' || c == ';');
    if ok_scheme && has_xyz && clean && origin(u).is_some() {
        Ok(())
    } else {
        Err(format!("--tile-url must be an http(s) URL template with {{z}}, {{x}} and {{y}}, got `{u}`"))
    }
}

/// `scheme://host[:port]` of a URL.
fn origin(u: &str) -> Option<&str> {
    let rest = u.split_once("://")?.1;
    let host_end = rest.find('/').unwrap_or(rest.len());
    (host_end > 0).then(|| &u[..u.len() - rest.len() + host_end])
}

/// Only this origin (and the tile server's images, when configured): no CDN, no inline
/// script, API calls to the same server.
fn csp(tile_url: Option<&str>) -> String {
    let tiles = tile_url.and_then(origin).map(|o| format!(" {o}")).unwrap_or_default();
    format!("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:{tiles}; connect-src 'self'; frame-ancestors 'none'")
}

fn asset(ctype: &'static str, body: &'static [u8], csp: &HeaderValue) -> Response {
    (
        [
            (CONTENT_TYPE, HeaderValue::from_static(ctype)),
            // Assets change with the binary; revalidating is cheap on localhost.
            (CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            (HeaderName::from_static("content-security-policy"), csp.clone()),
            (HeaderName::from_static("x-content-type-options"), HeaderValue::from_static("nosniff")),
        ],
        body,
    )
        .into_response()
}

/// The asset routes, and `/dashboard/config.json` telling the page the server's options.
pub fn router<S: Clone + Send + Sync + 'static>(tile_url: Option<&str>) -> Router<S> {
    let csp = HeaderValue::from_str(&csp(tile_url)).unwrap_or_else(|_| HeaderValue::from_static("default-src 'self'"));
    // The storey height the engine's floor estimate uses: the height chart draws floors at it.
    let storey_m = krok_engine::height::HeightParams::default().floor_height_m;
    let config = Arc::new(serde_json::json!({ "tile_url": tile_url, "storey_m": storey_m }));
    let r = ASSETS.iter().fold(Router::new(), |r, &(path, ctype, body)| {
        let csp = csp.clone();
        r.route(path, get(move || async move { asset(ctype, body, &csp) }))
    });
    r.route("/dashboard/config.json", get(move || async move { axum::Json((*config).clone()) }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_urls() {
        assert!(check_tile_url("https://tile.example.org/{z}/{x}/{y}.png").is_ok());
        assert!(check_tile_url("http://127.0.0.1:9000/t/{z}/{x}/{y}").is_ok());
        assert!(check_tile_url("https://tile.example.org/{z}/{x}.png").is_err());
        assert!(check_tile_url("javascript:alert(1)//{z}{x}{y}").is_err());
        assert!(check_tile_url("https://a.org/{z}/{x}/{y}; script-src *").is_err());
        assert_eq!(origin("http://127.0.0.1:9000/t/{z}"), Some("http://127.0.0.1:9000"));
        assert!(csp(Some("https://tile.example.org/{z}/{x}/{y}.png")).contains("img-src 'self' data: blob: https://tile.example.org;"));
    }
}
