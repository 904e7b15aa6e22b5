//! The simulated cell in the headset: routes another server provides (the live view's scene
//! and state stream, `unibidex_view::ViewServer::router`), served under `/cell/` on the page's
//! own origin, so the page in its HTTPS secure context can fetch the scene and open the state
//! stream without mixed content. A session attaches them ([`crate::VrServer::show_cell`]) and may
//! replace them (a new scene per evaluation subtask); without any, `/cell/…` answers 404.

use crate::server::Inner;
use arc_swap::ArcSwapOption;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// The routes in use, already nested under `/cell`.
pub(crate) type CellRoutes = ArcSwapOption<Router>;

/// Wraps `routes` for [`CellRoutes`].
pub(crate) fn nested(routes: Router) -> Arc<Router> {
    Arc::new(Router::new().nest("/cell", routes))
}

/// Answers a `/cell/…` request with the attached routes.
pub(crate) async fn forward(
    State(inner): State<Arc<Inner>>,
    req: axum::extract::Request,
) -> Response {
    let Some(routes) = inner.cell.load_full() else {
        return (StatusCode::NOT_FOUND, "no simulated cell in this session\n").into_response();
    };
    match tower::ServiceExt::oneshot((*routes).clone(), req).await {
        Ok(r) => r,
        Err(never) => match never {},
    }
}

/// Serves or stops serving the cell's routes of a running server (see
/// [`crate::VrServer::cell`]).
#[derive(Clone)]
pub struct CellHandle(pub(crate) Arc<Inner>);

impl std::fmt::Debug for CellHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CellHandle")
    }
}

impl CellHandle {
    /// Serves `routes` under `/cell/`, replacing the ones before; `None` stops serving them.
    pub fn show(&self, routes: Option<Router>) {
        self.0.cell.store(routes.map(nested));
    }
}
