//! The page server: HTTP(S) for the page, a WebSocket per operator page, on its own tokio
//! runtime thread.

use crate::config::{Transport, VrConfig};
use crate::controls::Controls;
use crate::error::WebXrError;
use crate::haptics::VrHaptics;
use crate::input::VrInput;
use crate::pairing::{Credentials, Pairing, random_secret};
use crate::protocol::ServerMsg;
use crate::slot::Shared;
use crate::stats::{ClockSync, VrStats, Window};
use crate::{assets, clock, control, session, tls};
use axum::Router;
use axum::extract::{ConnectInfo, Query, State, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Deserialize;
use std::net::{IpAddr, SocketAddr, TcpListener};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use tokio::sync::Notify;

/// Rolling link statistics, updated by the connection task.
#[derive(Debug)]
pub(crate) struct StatsState {
    pub snapshot: VrStats,
    pub intervals: Window,
    pub ages: Window,
    pub clock: ClockSync,
    pub last_rx: Option<unibidex_core::Nanos>,
}

impl StatsState {
    /// Forgets per-connection link measurements.
    pub fn reset_link(&mut self) {
        self.intervals.clear();
        self.ages.clear();
        self.clock.reset();
        self.last_rx = None;
    }
}

/// State shared by the server's tasks.
#[derive(Debug)]
pub(crate) struct Inner {
    pub shared: Arc<Shared>,
    pub pairing: Mutex<Pairing>,
    pub kick: Mutex<Option<(u64, Arc<Notify>)>>,
    pub stats: Mutex<StatsState>,
    pub controls: Controls,
    pub max_message_bytes: usize,
    pub limits: Limits,
    pub allowed_origins: Vec<String>,
    pub transport: Transport,
    pub port: u16,
    /// Upgrade rate per address, open sockets, refusal logging.
    pub admission: Arc<crate::admission::Admission>,
    /// The simulated cell's routes under `/cell/` ([`crate::cell`]).
    pub cell: crate::cell::CellRoutes,
}

/// Per-connection bounds on what a page may send.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    /// A larger message closes the connection, bytes.
    pub hard_message_bytes: usize,
    /// Sustained messages per second (burst: two seconds' worth).
    pub messages_per_s: f64,
    /// Sustained bytes per second (burst: two seconds' worth).
    pub bytes_per_s: f64,
}

/// Counts a refused connection and logs it with its address (at most once a second per
/// address; the next line says how many were not logged in between).
pub(crate) fn log_refusal(inner: &Inner, peer: SocketAddr, why: &str) {
    inner.with_stats(|s| s.snapshot.refused += 1);
    match inner
        .admission
        .should_log(peer.ip(), std::time::Instant::now())
    {
        Some(0) => tracing::warn!(peer = %peer, "refused a connection: {why}"),
        Some(n) => tracing::warn!(
            peer = %peer,
            "refused a connection: {why} (and {n} more from this address since the last line)"
        ),
        None => {}
    }
}

impl Inner {
    pub fn with_stats<R>(&self, f: impl FnOnce(&mut StatsState) -> R) -> R {
        let mut g = match self.stats.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        f(&mut g)
    }

    pub fn snapshot(&self) -> VrStats {
        let recording = self.shared.recording.load(Ordering::Acquire);
        self.with_stats(|s| {
            let mut v = s.snapshot.clone();
            v.interval_ms = s.intervals.summary();
            v.age_ms = s.ages.summary();
            let fresh = s
                .last_rx
                .is_some_and(|t| clock::now().saturating_sub(t).0 < 1_000_000_000);
            v.rate_hz = if fresh && v.interval_ms.mean > 0.0 {
                1000.0 / v.interval_ms.mean
            } else {
                0.0
            };
            v.recording = recording;
            v
        })
    }

    pub fn status_msg(&self) -> ServerMsg {
        let s = self.snapshot();
        ServerMsg::Status {
            engaged: [s.left.engaged, s.right.engaged],
            recording: s.recording,
            quality: s.quality().to_string(),
            rate_hz: (s.rate_hz * 10.0).round() / 10.0,
            age_ms: (s.age_ms.n > 0).then_some((s.age_ms.mean * 10.0).round() / 10.0),
        }
    }

    pub fn token(&self) -> Option<String> {
        self.pairing
            .lock()
            .ok()
            .and_then(|p| p.token().map(str::to_string))
    }

    /// Server action: revoke the operator, open pairing with a new token.
    pub fn takeover(&self) -> String {
        let t = random_secret(12);
        let kicked = match self.pairing.lock() {
            Ok(mut p) => p.takeover(t.clone()),
            Err(_) => None,
        };
        if let (Some(id), Ok(k)) = (kicked, self.kick.lock())
            && let Some((kid, n)) = k.as_ref()
            && *kid == id
        {
            n.notify_one();
        }
        tracing::warn!("control handed over: pairing reopened with a new token");
        t
    }

    /// The page URLs for the current token.
    pub fn urls(&self, token: &str) -> Vec<String> {
        let port = self.port;
        match self.transport {
            Transport::Http => vec![format!("http://localhost:{port}/?token={token}")],
            Transport::Https => {
                let mut v: Vec<String> = tls::lan_addresses()
                    .into_iter()
                    .filter(|ip| ip.is_ipv4())
                    .map(|ip| format!("https://{ip}:{port}/?token={token}"))
                    .collect();
                v.push(format!("https://localhost:{port}/?token={token}"));
                v
            }
        }
    }
}

#[derive(Debug, Deserialize)]
struct WsQuery {
    token: Option<String>,
    session: Option<String>,
}

async fn index() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        assets::INDEX_HTML,
    )
        .into_response()
}

async fn cell_js() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        assets::CELL_JS,
    )
        .into_response()
}

async fn app_js() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        assets::APP_JS,
    )
        .into_response()
}

fn header_str(h: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    h.get(name).map(|v| v.to_str().unwrap_or("\u{fffd}"))
}

async fn ws(
    State(inner): State<Arc<Inner>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    Query(q): Query<WsQuery>,
    up: WebSocketUpgrade,
) -> Response {
    if let Err(r) = inner.admission.admit(peer.ip(), std::time::Instant::now()) {
        log_refusal(&inner, peer, r.reason());
        return match r {
            crate::admission::Refusal::Sockets => (
                StatusCode::SERVICE_UNAVAILABLE,
                "too many connections open: try again later\n",
            ),
            _ => (
                StatusCode::TOO_MANY_REQUESTS,
                "too many connection attempts from this address: wait a few seconds\n",
            ),
        }
        .into_response();
    }
    if let Err(r) = crate::origin::check_upgrade(
        inner.transport,
        header_str(&headers, header::HOST),
        header_str(&headers, header::ORIGIN),
        &inner.allowed_origins,
    ) {
        log_refusal(&inner, peer, &format!("WebSocket upgrade: {r}"));
        return (StatusCode::FORBIDDEN, format!("{r}\n")).into_response();
    }
    let creds = Credentials {
        token: q.token,
        session: q.session,
    };
    // The transport limit is above the soft one (`max_message_bytes`) so that moderately
    // oversized messages are dropped and counted; one above it ends the connection.
    let hard = inner.limits.hard_message_bytes;
    up.max_message_size(hard)
        .max_frame_size(hard)
        .on_upgrade(move |socket| async move {
            let held = inner.clone();
            let _slot = held.admission.open();
            session::run(socket, creds, inner, peer).await;
        })
}

/// The control endpoint's guard: loopback `Host`, no `Origin` (see [`crate::origin`]).
async fn control_guard(
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    State(inner): State<Arc<Inner>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let h = req.headers();
    if let Err(r) =
        crate::origin::check_control(header_str(h, header::HOST), header_str(h, header::ORIGIN))
    {
        log_refusal(&inner, peer, &format!("control endpoint: {r}"));
        return (StatusCode::FORBIDDEN, format!("{r}\n")).into_response();
    }
    next.run(req).await
}

/// Puts the calling server thread in `SCHED_FIFO` at `priority` (see
/// [`VrConfig::io_priority`]); where that is not allowed, it stays in the normal class and the
/// first refusal is logged.
fn raise_io_thread(priority: Option<i32>) {
    static REFUSED: std::sync::Once = std::sync::Once::new();
    let Some(p) = priority else { return };
    let param = libc::sched_param { sched_priority: p };
    // SAFETY: `sched_setscheduler` with pid 0 changes only the calling thread's policy; `param`
    // is a valid, initialised struct that outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        REFUSED.call_once(|| {
            tracing::info!(
                priority = p,
                "the WebXR server's threads run in the normal scheduling class (SCHED_FIFO: {e})"
            );
        });
    }
}

/// Logs once when the unused pairing token expires.
async fn watch_expiry(inner: Arc<Inner>) {
    loop {
        let expired = match inner.pairing.lock() {
            Ok(mut p) => p.expire(std::time::Instant::now()),
            Err(_) => false,
        };
        if expired {
            tracing::warn!(
                "the pairing token expired unused; `unibidex vr takeover` opens pairing with a \
                 new one"
            );
        }
        tokio::time::sleep(std::time::Duration::from_millis(250)).await;
    }
}

fn page_router(inner: Arc<Inner>) -> Router {
    let guard = axum::middleware::from_fn_with_state(inner.clone(), request_guard);
    Router::new()
        .route("/", get(index))
        .route("/app.js", get(app_js))
        .route("/cell.js", get(cell_js))
        .route("/ws", get(ws))
        .route("/cell/{*rest}", axum::routing::any(crate::cell::forward))
        .layer(guard)
        .with_state(inner)
}

/// Bounds how long a connection may take to send a request's headers (a peer that opens
/// connections and trickles bytes holds them only that long).
fn header_timeout(b: &mut hyper_util::server::conn::auto::Builder<hyper_util::rt::TokioExecutor>) {
    b.http1()
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(crate::admission::HEADER_TIMEOUT);
}

/// Every page request takes a token of its address's request bucket; beyond it, `429`.
async fn request_guard(
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    State(inner): State<Arc<Inner>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    if let Err(r) = inner
        .admission
        .admit_request(peer.ip(), std::time::Instant::now())
    {
        log_refusal(&inner, peer, r.reason());
        return (
            StatusCode::TOO_MANY_REQUESTS,
            "too many requests from this address: wait a few seconds\n",
        )
            .into_response();
    }
    next.run(req).await
}

/// The running WebXR server. Dropping it stops the server.
#[derive(Debug)]
pub struct VrServer {
    inner: Arc<Inner>,
    addr: SocketAddr,
    control_addr: Option<SocketAddr>,
    cert: Option<tls::CertFiles>,
    handle: axum_server::Handle,
    control_handle: axum_server::Handle,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn bind(addr: SocketAddr) -> Result<TcpListener, WebXrError> {
    let l = TcpListener::bind(addr).map_err(|source| WebXrError::Bind { addr, source })?;
    l.set_nonblocking(true)
        .map_err(|source| WebXrError::Bind { addr, source })?;
    Ok(l)
}

impl VrServer {
    /// Starts the server on its own runtime thread and returns it with the input device and
    /// the haptic output that the control loop uses.
    pub fn start(cfg: &VrConfig) -> Result<(VrServer, VrInput, VrHaptics), WebXrError> {
        cfg.validate().map_err(WebXrError::Config)?;
        if cfg.transport == Transport::Http
            && let Some(ip) = cfg.bind
            && !ip.is_loopback()
        {
            return Err(WebXrError::Config(format!(
                "plain HTTP serves only on the loopback interface (a page from \
                 http://{ip} is not a secure context and gets no WebXR); use HTTPS"
            )));
        }
        let token = match &cfg.token {
            Some(t) if t.len() >= 8 && t.chars().all(|c| c.is_ascii_alphanumeric()) => t.clone(),
            Some(_) => {
                return Err(WebXrError::Config(
                    "the pairing token must be at least 8 ASCII letters or digits".into(),
                ));
            }
            None => random_secret(12),
        };
        clock::epoch();
        let listener = bind(cfg.listen_addr())?;
        let addr = listener.local_addr().map_err(|source| WebXrError::Bind {
            addr: cfg.listen_addr(),
            source,
        })?;
        let control_listener = match cfg.control_port {
            Some(p) => Some(bind(SocketAddr::new(IpAddr::from([127, 0, 0, 1]), p))?),
            None => None,
        };
        let control_addr = control_listener.as_ref().and_then(|l| l.local_addr().ok());
        let (cert, rustls_cfg) = match cfg.transport {
            Transport::Https => {
                let dir = cfg.resolved_config_dir().ok_or_else(|| {
                    WebXrError::Config(
                        "no configuration directory (set HOME, XDG_CONFIG_HOME or config_dir)"
                            .into(),
                    )
                })?;
                let files = tls::ensure_certificate(&dir)?;
                let rc = tls::server_config(&files)?;
                (Some(files), Some(rc))
            }
            Transport::Http => (None, None),
        };
        let shared = Arc::new(Shared::new(cfg.stale_ms.max(1) * 1_000_000));
        let inner = Arc::new(Inner {
            shared: shared.clone(),
            pairing: Mutex::new(Pairing::with_ttl(
                token,
                (cfg.token_ttl_s > 0).then(|| std::time::Duration::from_secs(cfg.token_ttl_s)),
            )),
            kick: Mutex::new(None),
            stats: Mutex::new(StatsState {
                snapshot: VrStats {
                    mode: "none".into(),
                    ..VrStats::default()
                },
                intervals: Window::new(256),
                ages: Window::new(256),
                clock: ClockSync::default(),
                last_rx: None,
            }),
            controls: cfg.controls.clone(),
            max_message_bytes: cfg.max_message_bytes,
            limits: Limits {
                hard_message_bytes: cfg.max_message_bytes_hard,
                messages_per_s: f64::from(cfg.max_messages_per_s),
                bytes_per_s: f64::from(cfg.max_bytes_per_s),
            },
            allowed_origins: cfg.allowed_origins.clone(),
            transport: cfg.transport,
            port: addr.port(),
            admission: Arc::default(),
            cell: crate::cell::CellRoutes::empty(),
        });
        let io_priority = cfg.io_priority;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("unibidex-webxr")
            .on_thread_start(move || raise_io_thread(io_priority))
            .enable_all()
            .build()
            .map_err(WebXrError::Runtime)?;
        let handle = axum_server::Handle::new();
        let control_handle = axum_server::Handle::new();
        let app = page_router(inner.clone());
        let (h, ch, ci, wi, gi) = (
            handle.clone(),
            control_handle.clone(),
            inner.clone(),
            inner.clone(),
            inner.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("unibidex-webxr".into())
            .spawn(move || {
                raise_io_thread(io_priority);
                rt.block_on(async move {
                    tokio::spawn(watch_expiry(wi));
                    let page = async {
                        let svc = app.into_make_service_with_connect_info::<SocketAddr>();
                        let gate = crate::gate::GateAcceptor::new(gi);
                        let r = match rustls_cfg {
                            Some(c) => {
                                let c = axum_server::tls_rustls::RustlsConfig::from_config(c);
                                let mut s = axum_server::from_tcp_rustls(listener, c).map(|a| {
                                    a.handshake_timeout(crate::admission::HANDSHAKE_TIMEOUT)
                                        .acceptor(gate)
                                });
                                header_timeout(s.http_builder());
                                s.handle(h).serve(svc).await
                            }
                            None => {
                                let mut s = axum_server::from_tcp(listener).acceptor(gate);
                                header_timeout(s.http_builder());
                                s.handle(h).serve(svc).await
                            }
                        };
                        if let Err(e) = r {
                            tracing::error!("page server stopped: {e}");
                        }
                    };
                    let ctl = async {
                        if let Some(l) = control_listener {
                            let guard =
                                axum::middleware::from_fn_with_state(ci.clone(), control_guard);
                            let svc = control::router(ci)
                                .layer(guard)
                                .into_make_service_with_connect_info::<SocketAddr>();
                            if let Err(e) = axum_server::from_tcp(l).handle(ch).serve(svc).await {
                                tracing::error!("control endpoint stopped: {e}");
                            }
                        }
                    };
                    tokio::join!(page, ctl);
                });
            })
            .map_err(WebXrError::Runtime)?;
        let server = VrServer {
            inner,
            addr,
            control_addr,
            cert,
            handle,
            control_handle,
            thread: Some(thread),
        };
        Ok((server, VrInput::new(shared.clone()), VrHaptics::new(shared)))
    }

    /// Serves `routes` (the live view's: `scene.json`, `ws`, …) under `/cell/`, replacing
    /// the ones before; `None` stops serving them. The page draws the simulated cell from them
    /// inside its immersive session.
    pub fn show_cell(&self, routes: Option<Router>) {
        self.cell().show(routes);
    }

    /// A handle that serves or stops serving the cell's routes ([`VrServer::show_cell`]) from
    /// anywhere, as long as the server runs.
    pub fn cell(&self) -> crate::cell::CellHandle {
        crate::cell::CellHandle(self.inner.clone())
    }

    /// The page server's address.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The local control endpoint's address, if enabled.
    pub fn control_addr(&self) -> Option<SocketAddr> {
        self.control_addr
    }

    /// The certificate in use (HTTPS only).
    pub fn certificate(&self) -> Option<&tls::CertFiles> {
        self.cert.as_ref()
    }

    /// The one-time pairing token, while pairing is open (`None` once an operator paired).
    pub fn token(&self) -> Option<String> {
        self.inner.token()
    }

    /// Page URLs carrying the current pairing token (first: the one to show as a QR code).
    pub fn pairing_urls(&self) -> Vec<String> {
        match self.inner.token() {
            Some(t) => self.inner.urls(&t),
            None => Vec::new(),
        }
    }

    /// A snapshot of the link statistics.
    pub fn stats(&self) -> VrStats {
        self.inner.snapshot()
    }

    /// Sends a vibration to one controller of the paired page; returns the request id.
    pub fn buzz(&self, arm: unibidex_core::Arm, intensity: f32, ms: u32) -> u64 {
        self.inner.shared.buzz(arm, intensity, ms)
    }

    /// Revokes the operator in control and reopens pairing; returns the new token.
    pub fn takeover(&self) -> String {
        self.inner.takeover()
    }

    /// Sets the recording flag shown in the headset (the recorder owns the truth).
    pub fn set_recording(&self, on: bool) {
        self.inner.shared.recording.store(on, Ordering::Release);
    }

    /// Stops the server and waits for its thread.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.handle
            .graceful_shutdown(Some(std::time::Duration::from_millis(300)));
        self.control_handle
            .graceful_shutdown(Some(std::time::Duration::from_millis(300)));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for VrServer {
    fn drop(&mut self) {
        self.stop();
    }
}
