//! The edge's HTTP surface: `/ws/ui` ([`super::ws`]), the REST routes an edge can answer from
//! the bus (`/api/rigs`, `/api/bus`, `/api/status`), run downloads from the rig's server
//! ([`super::runs`]), `/api/health`, `/api/experiments` and the page, with the rig
//! server's access rule ([`crate::http::require_viewer`]) and request guard
//! ([`crate::guard::check_request`]).

use super::Edge;
use crate::http::{rig_of, AppError};
use crate::state::AppState;
use axum::extract::State;
use axum::routing::get;
use axum::Json;
use std::sync::Arc;
use std::time::Instant;

/// The router of edge `edge` (`state` is its server state).
pub fn router(edge: Arc<Edge>, state: Arc<AppState>) -> axum::Router {
    let web = crate::http::static_service(&state.cfg.web_dir);
    let data = axum::Router::new()
        .route("/api/status", get(status))
        .route("/api/bus", get(bus))
        .route("/api/rigs", get(rigs))
        .route("/api/runs", get(super::runs::runs))
        .route("/api/runs/{file}", get(super::runs::runs))
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            crate::http::require_viewer,
        ));
    axum::Router::new()
        .route("/ws/ui", get(super::ws::handler))
        .route("/api/health", get(crate::http::health))
        .route("/api/experiments", get(crate::http::experiments))
        .merge(data)
        .fallback_service(web)
        .layer(axum::middleware::from_fn_with_state(
            state,
            crate::guard::check_request,
        ))
        .with_state(edge)
}

/// `GET /api/rigs`: the `rig` entry of every fresh presence, in id order.
pub async fn rigs(State(edge): State<Arc<Edge>>) -> Json<Vec<serde_json::Value>> {
    let now = Instant::now();
    Json(
        edge.mirrors
            .all()
            .into_iter()
            .filter_map(|m| m.presence(now).map(|p| p.rig))
            .collect(),
    )
}

/// `GET /api/bus`: the edge's NATS state and every rig it heard of.
pub async fn bus(State(edge): State<Arc<Edge>>) -> Json<super::EdgeBus> {
    Json(edge.bus())
}

/// `GET /api/status?rig=ID`: the rig's last status on the bus (404 if none).
pub async fn status(
    State(edge): State<Arc<Edge>>,
    uri: axum::http::Uri,
) -> Result<Json<sea_protocol::ui::Status>, AppError> {
    let m = edge
        .mirrors
        .resolve(rig_of(&uri).as_deref(), Instant::now())
        .map_err(|e| AppError::NotFound(e.message))?;
    m.status()
        .map(Json)
        .ok_or_else(|| AppError::NotFound(format!("no status of rig {} heard", m.id)))
}
