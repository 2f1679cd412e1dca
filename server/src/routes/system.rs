//! Health (public) and metrics (public unless `krok serve --metrics-key` is set).

use crate::auth::MetricsReader;
use crate::error::Problem;
use crate::state::AppState;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::IntoResponse;

#[utoipa::path(get, path = "/healthz", tag = "system",
    responses((status = 200, description = "The server is up", body = String, content_type = "text/plain")))]
pub async fn healthz() -> &'static str {
    "ok\n"
}

#[utoipa::path(get, path = "/metrics", tag = "system",
    description = "Public by default; when the server has a metrics key (`--metrics-key`, `KROK_METRICS_KEY`) it needs `Authorization: Bearer <metrics key>` (not an API key).",
    security((), ("bearer" = [])),
    responses(
        (status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"),
        (status = 401, description = "A metrics key is set and was not given", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn metrics(State(st): State<AppState>, _: MetricsReader) -> impl IntoResponse {
    use crate::metrics::Gauge;
    let gauges = [
        Gauge { name: "krok_parse_memory_bytes", help: "Bytes of the parsing memory budget held now.", value: st.memory.in_use() },
        Gauge { name: "krok_session_cache_bytes", help: "Bytes of parsed sessions cached.", value: st.sessions.weight() as u64 },
        Gauge { name: "krok_live_track_state_bytes", help: "Bytes of live-track states kept to extend tracks from.", value: st.live_tracks.weight() as u64 },
        Gauge {
            name: "krok_track_cache_bytes",
            help: "Bytes of tracks cached (engine tracks and served tracks with their reports; at most --track-cache-mib).",
            value: st.tracks.weight() as u64,
        },
    ];
    ([(CONTENT_TYPE, "text/plain; version=0.0.4")], st.metrics.render(&gauges))
}
