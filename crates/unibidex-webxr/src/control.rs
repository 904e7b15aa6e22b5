//! The local control endpoint (plain HTTP on `127.0.0.1` only, a port apart from the page so
//! that a headset behind `adb reverse` cannot reach it) and its client, used by
//! `unibidex vr buzz`, `unibidex vr takeover` and `unibidex vr status`.
//!
//! | request | answer |
//! |---|---|
//! | `GET /status` | [`VrStats`] as JSON |
//! | `POST /buzz?hand=left\|right&intensity=0..1&ms=N` | [`BuzzReport`] once the page acknowledged it (or after 2 s) |
//! | `POST /takeover` | `{"token": …, "urls": […]}`: the operator in control is disconnected, pairing reopens |

use crate::error::WebXrError;
use crate::server::Inner;
use crate::stats::VrStats;
use axum::Json;
use axum::Router;
use axum::extract::{Query, State};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use unibidex_core::Arm;

/// What became of a vibration request.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BuzzReport {
    /// Request id.
    pub id: u64,
    /// A paired page was connected when it was sent.
    pub connected: bool,
    /// The page acknowledged it.
    pub acked: bool,
    /// The page found a haptic actuator and played it.
    pub played: bool,
}

/// Answer to a takeover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TakeoverReport {
    /// The new one-time token.
    pub token: String,
    /// Page URLs with the new token.
    pub urls: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct BuzzQuery {
    hand: Arm,
    #[serde(default = "default_intensity")]
    intensity: f32,
    #[serde(default = "default_ms")]
    ms: u32,
}

fn default_intensity() -> f32 {
    0.8
}
fn default_ms() -> u32 {
    200
}

async fn status(State(inner): State<Arc<Inner>>) -> Json<VrStats> {
    Json(inner.snapshot())
}

async fn buzz(State(inner): State<Arc<Inner>>, Query(q): Query<BuzzQuery>) -> Json<BuzzReport> {
    let connected = inner.shared.connected.load(Ordering::Acquire);
    let id = inner.shared.buzz(q.hand, q.intensity, q.ms);
    let slot = inner.shared.haptics.get(q.hand);
    let mut acked = false;
    if connected {
        for _ in 0..200 {
            if slot.acked.load(Ordering::Acquire) >= id {
                acked = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    Json(BuzzReport {
        id,
        connected,
        acked,
        played: acked && slot.acked_ok.load(Ordering::Relaxed),
    })
}

async fn takeover(State(inner): State<Arc<Inner>>) -> Json<TakeoverReport> {
    let token = inner.takeover();
    let urls = inner.urls(&token);
    Json(TakeoverReport { token, urls })
}

pub(crate) fn router(inner: Arc<Inner>) -> Router {
    Router::new()
        .route("/status", get(status))
        .route("/buzz", post(buzz))
        .route("/takeover", post(takeover))
        .with_state(inner)
}

/// Sends one request to a control endpoint and returns the body of a 200 answer.
pub fn request(addr: SocketAddr, method: &str, path_and_query: &str) -> Result<String, WebXrError> {
    let err = |what: String| WebXrError::Control { addr, what };
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(2)).map_err(|e| {
        err(format!(
            "cannot connect ({e}); is `unibidex vr serve` running?"
        ))
    })?;
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .map_err(|e| err(e.to_string()))?;
    let req = format!(
        "{method} {path_and_query} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    );
    s.write_all(req.as_bytes())
        .map_err(|e| err(e.to_string()))?;
    let mut resp = Vec::new();
    s.take(1 << 20)
        .read_to_end(&mut resp)
        .map_err(|e| err(e.to_string()))?;
    let text = String::from_utf8_lossy(&resp);
    let (head, body) = text
        .split_once("\r\n\r\n")
        .ok_or_else(|| err("malformed answer".into()))?;
    let status = head.split_whitespace().nth(1).unwrap_or("");
    if status != "200" {
        return Err(err(format!("HTTP {status}: {}", body.trim())));
    }
    if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        return Ok(dechunk(body));
    }
    Ok(body.to_string())
}

fn dechunk(body: &str) -> String {
    let mut out = String::new();
    let mut rest = body;
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || tail.len() < n {
            break;
        }
        out.push_str(&tail[..n]);
        rest = tail[n..].trim_start_matches("\r\n");
    }
    out
}

/// Asks a running server to vibrate one controller.
pub fn buzz_remote(
    addr: SocketAddr,
    hand: Arm,
    intensity: f32,
    ms: u32,
) -> Result<BuzzReport, WebXrError> {
    let body = request(
        addr,
        "POST",
        &format!("/buzz?hand={}&intensity={intensity}&ms={ms}", hand.name()),
    )?;
    serde_json::from_str(&body).map_err(|e| WebXrError::Control {
        addr,
        what: format!("bad answer: {e}"),
    })
}

/// Asks a running server to hand over control (new pairing token).
pub fn takeover_remote(addr: SocketAddr) -> Result<TakeoverReport, WebXrError> {
    let body = request(addr, "POST", "/takeover")?;
    serde_json::from_str(&body).map_err(|e| WebXrError::Control {
        addr,
        what: format!("bad answer: {e}"),
    })
}

/// Reads a running server's statistics.
pub fn status_remote(addr: SocketAddr) -> Result<VrStats, WebXrError> {
    let body = request(addr, "GET", "/status")?;
    serde_json::from_str(&body).map_err(|e| WebXrError::Control {
        addr,
        what: format!("bad answer: {e}"),
    })
}
