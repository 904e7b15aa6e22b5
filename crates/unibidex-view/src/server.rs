//! The view server: plain HTTP and a WebSocket on its own port and runtime thread.
//!
//! Routes: `/` (the page), `/view.js`, `/vendor/*.js` (three.js), `/scene.json` (the one-time
//! scene description), `/ws` (the state stream, server to viewer only), `/cameras.json` (the
//! cameras and their newest frames' age), `/camera/<name>.jpg` (a camera's newest frame; see
//! [`crate::cameras`]) and `/status.json` (the session's latency per stage, tick lateness,
//! limiter, watchdog, recording and cameras; see [`crate::status`]). Each viewer has its
//! own task that samples the [`Slot`] at the viewer's rate (`/ws?hz=N`, 1–60, default the
//! server's rate) and sends the newest state; a send that has not completed holds that viewer's
//! next sample back, so a slow viewer gets fewer updates, never a queue. Messages a viewer sends
//! are read and dropped: viewing never grants control.
//!
//! A recorded session ([`ViewServer::start_playback`]) is served on the same routes plus
//! `/timeline.json` (its time range and episodes; 404 on a live server, which is how the page
//! knows to show no timeline) and `/state?t=S` (the state at session time S, s, as JSON). On its
//! `/ws` the viewer drives the clock: each text message is a session time in seconds (`12.5`)
//! and the server answers with the state shown at that time (the last frame at or before it),
//! so the page's play, pause, speed and scrub are all the page's own, and a slow link gets
//! fewer answers, never a queue.

use crate::cameras::{CameraBoard, Thumb, frame_response, list_entry};
use crate::encode::encode;
use crate::error::ViewError;
use crate::playback::Recording;
use crate::scene::SceneDesc;
use crate::slot::{Slot, ViewObserver};
use crate::status::{CameraStatus, StatusBoard};
use axum::Router;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Deserialize;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use unibidex_core::{Bimanual, Pose};

/// Settings of the view server.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewConfig {
    /// Address to listen on (default `0.0.0.0`: every interface, so the lab's network reaches it).
    pub bind: IpAddr,
    /// Port (0 = any free port). Default 8090.
    pub port: u16,
    /// Default update rate per viewer, Hz (a viewer may ask for 1–60). Default 30.
    pub rate_hz: f64,
    /// Most viewers at once; more are refused with 503. Default 32.
    pub max_viewers: usize,
    /// A viewer whose send has not completed for this long is dropped. Default 10 s.
    pub stall_timeout: Duration,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            bind: IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            port: 8090,
            rate_hz: 30.0,
            max_viewers: 32,
            stall_timeout: Duration::from_secs(10),
        }
    }
}

/// Highest rate a viewer may ask for, Hz (also the observer's publication rate).
pub const MAX_RATE_HZ: f64 = 60.0;

impl ViewConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ViewError> {
        if !(1.0..=MAX_RATE_HZ).contains(&self.rate_hz) {
            return Err(ViewError::Config(format!(
                "rate {} Hz outside [1, {MAX_RATE_HZ}] Hz",
                self.rate_hz
            )));
        }
        if self.max_viewers == 0 || self.max_viewers > 1024 {
            return Err(ViewError::Config(format!(
                "max_viewers {} outside [1, 1024]",
                self.max_viewers
            )));
        }
        Ok(())
    }
}

#[derive(Debug)]
struct Inner {
    slot: Arc<Slot>,
    scene_json: String,
    cfg: ViewConfig,
    shutdown: tokio::sync::watch::Receiver<bool>,
    /// A recorded session (`None`: the live view).
    playback: Option<Arc<Recording>>,
    /// The live cameras' newest frames.
    cameras: Arc<CameraBoard>,
    /// The session's status.
    status: Arc<StatusBoard>,
}

/// The running view server. Dropping it stops the server and closes every viewer.
#[derive(Debug)]
pub struct ViewServer {
    addr: SocketAddr,
    slot: Arc<Slot>,
    cameras: Arc<CameraBoard>,
    status: Arc<StatusBoard>,
    stop: tokio::sync::watch::Sender<bool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The routes, to serve them from another server too ([`ViewServer::router`]).
    router: Router,
}

fn page(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

async fn scene(State(inner): State<Arc<Inner>>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        inner.scene_json.clone(),
    )
        .into_response()
}

#[derive(Debug, Deserialize)]
struct WsQuery {
    hz: Option<f64>,
}

/// A cross-site page must not read the robot's state: when the browser sends an `Origin`, its
/// host must be the one the page was served from.
fn same_origin(h: &HeaderMap) -> bool {
    let origin = match h.get(header::ORIGIN).map(|v| v.to_str()) {
        None => return true,
        Some(Ok(o)) => o,
        Some(Err(_)) => return false,
    };
    let Some(host) = h.get(header::HOST).and_then(|v| v.to_str().ok()) else {
        return false;
    };
    origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .is_some_and(|o| o.eq_ignore_ascii_case(host))
}

async fn ws(
    State(inner): State<Arc<Inner>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    Query(q): Query<WsQuery>,
    up: WebSocketUpgrade,
) -> Response {
    if !same_origin(&headers) {
        tracing::warn!(%peer, "view: WebSocket from another origin refused");
        return (StatusCode::FORBIDDEN, "cross-origin viewer refused\n").into_response();
    }
    if inner.slot.viewers() >= inner.cfg.max_viewers {
        tracing::warn!(%peer, max = inner.cfg.max_viewers, "view: viewer refused, too many");
        return (StatusCode::SERVICE_UNAVAILABLE, "too many viewers\n").into_response();
    }
    let hz =
        q.hz.filter(|h| h.is_finite())
            .unwrap_or(inner.cfg.rate_hz)
            .clamp(1.0, MAX_RATE_HZ);
    // Viewers send nothing useful (a recording's viewer sends times): keep it small.
    let up = up.max_message_size(4096).max_frame_size(4096);
    match inner.playback.clone() {
        Some(rec) => up.on_upgrade(move |socket| playback_viewer(socket, inner, rec, peer)),
        None => up.on_upgrade(move |socket| viewer(socket, inner, peer, hz)),
    }
}

/// The session time a recording's viewer asks for: a number of seconds, finite.
fn asked_time(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok().filter(|t| t.is_finite())
}

async fn playback_viewer(
    mut socket: WebSocket,
    inner: Arc<Inner>,
    rec: Arc<Recording>,
    peer: SocketAddr,
) {
    let _counted = Counted::new(&inner.slot);
    tracing::info!(%peer, frames = rec.len(), "view: viewer of the recording connected");
    let mut shutdown = inner.shutdown.clone();
    let mut buf = String::with_capacity(16 * 1024);
    let mut sent = 0u64;
    let mut ignored = 0u64;
    // The first frame straight away, so the page has a state before it asks.
    let mut asked = Some(rec.timeline().start_s);
    let why = loop {
        if let Some(t) = asked.take()
            && let Some(s) = rec.snapshot_at(t)
        {
            encode(&s, inner.slot.viewers(), false, &mut buf);
            match tokio::time::timeout(
                inner.cfg.stall_timeout,
                socket.send(Message::Text(buf.as_str().into())),
            )
            .await
            {
                Ok(Ok(())) => sent += 1,
                Ok(Err(_)) => break "connection error",
                Err(_) => break "stalled",
            }
        }
        tokio::select! {
            m = socket.recv() => match m {
                None | Some(Ok(Message::Close(_))) => break "closed by the viewer",
                Some(Err(_)) => break "connection error",
                Some(Ok(Message::Text(t))) => match asked_time(t.as_str()) {
                    Some(t) => asked = Some(t),
                    None => ignored += 1,
                },
                Some(Ok(_)) => {}
            },
            _ = shutdown.changed() => {
                let _ = tokio::time::timeout(Duration::from_millis(200), socket.send(Message::Close(None))).await;
                break "server stopped";
            }
        }
    };
    tracing::info!(%peer, sent, ignored, why, "view: viewer of the recording gone");
}

async fn timeline(State(inner): State<Arc<Inner>>) -> Response {
    match &inner.playback {
        None => (StatusCode::NOT_FOUND, "live view: no timeline\n").into_response(),
        Some(rec) => match serde_json::to_string(rec.timeline()) {
            Ok(body) => (
                [
                    (header::CONTENT_TYPE, "application/json"),
                    (header::CACHE_CONTROL, "no-store"),
                ],
                body,
            )
                .into_response(),
            Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response(),
        },
    }
}

#[derive(Debug, Deserialize)]
struct StateQuery {
    t: Option<f64>,
}

async fn state_at(State(inner): State<Arc<Inner>>, Query(q): Query<StateQuery>) -> Response {
    let Some(rec) = &inner.playback else {
        return (StatusCode::NOT_FOUND, "live view: the state is on /ws\n").into_response();
    };
    let t =
        q.t.filter(|t| t.is_finite())
            .unwrap_or(rec.timeline().start_s);
    let Some(s) = rec.snapshot_at(t) else {
        return (StatusCode::NOT_FOUND, "the recording is empty\n").into_response();
    };
    let mut buf = String::with_capacity(16 * 1024);
    encode(&s, inner.slot.viewers(), false, &mut buf);
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        buf,
    )
        .into_response()
}

/// How old the live frame `t` is: the newest published state's stamp minus the frame's capture
/// stamp (both on the control loop's clock, so this holds for simulated time too), or, without
/// a state newer than the frame, the time since the frame arrived.
fn live_age_s(inner: &Inner, t: &Thumb) -> f64 {
    match inner.slot.latest() {
        Some(s) if s.seq > 0 && s.stamp_ns >= t.stamp_ns => (s.stamp_ns - t.stamp_ns) as f64 * 1e-9,
        _ => t.received.elapsed().as_secs_f64(),
    }
}

/// The frame of camera `name` the viewer sees, with its age, s: live, the newest; on a
/// recording, the one at session time `t` (s).
fn camera_frame(inner: &Inner, name: &str, t: Option<f64>) -> Option<(Arc<Thumb>, f64)> {
    match &inner.playback {
        Some(rec) => {
            let t = t
                .filter(|t| t.is_finite())
                .unwrap_or(rec.timeline().start_s);
            let t_ns = (t.max(0.0) * 1e9).min(u64::MAX as f64) as u64;
            let f = rec.cameras().at(name, t_ns)?;
            let age = t_ns.saturating_sub(f.stamp_ns) as f64 * 1e-9;
            Some((f, age))
        }
        None => {
            let f = inner.cameras.latest(name)?;
            let age = live_age_s(inner, &f);
            Some((f, age))
        }
    }
}

fn camera_names(inner: &Inner) -> Vec<String> {
    match &inner.playback {
        Some(rec) => rec.cameras().names(),
        None => inner.cameras.names(),
    }
}

async fn cameras_list(State(inner): State<Arc<Inner>>, Query(q): Query<StateQuery>) -> Response {
    inner.cameras.note_request();
    let mut out = String::from("{\"max_hz\":");
    out.push_str(&format!("{}", crate::cameras::MAX_CAMERA_HZ));
    out.push_str(",\"cameras\":[");
    for (i, name) in camera_names(&inner).iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let f = camera_frame(&inner, name, q.t);
        list_entry(
            &mut out,
            name,
            f.as_ref().map(|(t, _)| &**t),
            f.as_ref().map(|(_, a)| *a),
        );
    }
    out.push_str("]}");
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        out,
    )
        .into_response()
}

async fn camera_image(
    State(inner): State<Arc<Inner>>,
    Path(file): Path<String>,
    Query(q): Query<StateQuery>,
    headers: HeaderMap,
) -> Response {
    inner.cameras.note_request();
    let Some(name) = file.strip_suffix(".jpg") else {
        return (StatusCode::NOT_FOUND, "cameras are at /camera/<name>.jpg\n").into_response();
    };
    if !camera_names(&inner).iter().any(|n| n == name) {
        return (StatusCode::NOT_FOUND, "no such camera\n").into_response();
    }
    match camera_frame(&inner, name, q.t) {
        Some((f, age)) => {
            let inm = headers
                .get(header::IF_NONE_MATCH)
                .and_then(|v| v.to_str().ok());
            frame_response(&f, age, inm)
        }
        None => (StatusCode::NOT_FOUND, "no frame yet\n").into_response(),
    }
}

async fn status(State(inner): State<Arc<Inner>>) -> Response {
    let cams = inner
        .cameras
        .names()
        .into_iter()
        .map(|name| {
            let f = inner.cameras.latest(&name);
            CameraStatus {
                frames_shown: inner.cameras.published(&name),
                seq: f.as_ref().map(|f| f.seq),
                size: f.as_ref().map(|f| [f.width, f.height]),
                age_s: f.as_ref().map(|f| live_age_s(&inner, f)),
                name,
            }
        })
        .collect();
    let mut st = inner.status.status(cams, inner.slot.viewers());
    st.ended |= inner.slot.ended.load(Ordering::Acquire);
    match serde_json::to_string(&st) {
        Ok(body) => (
            [
                (header::CONTENT_TYPE, "application/json"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            body,
        )
            .into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response(),
    }
}

/// Counts a viewer while it is connected.
struct Counted(Arc<Slot>);

impl Counted {
    fn new(slot: &Arc<Slot>) -> Self {
        slot.viewers.fetch_add(1, Ordering::Relaxed);
        Self(slot.clone())
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.0.viewers.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn viewer(mut socket: WebSocket, inner: Arc<Inner>, peer: SocketAddr, hz: f64) {
    let _counted = Counted::new(&inner.slot);
    tracing::info!(%peer, hz, "view: viewer connected");
    let mut every = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut shutdown = inner.shutdown.clone();
    let mut last = (0u64, false);
    let mut buf = String::with_capacity(16 * 1024);
    let mut sent = 0u64;
    let why = loop {
        tokio::select! {
            m = socket.recv() => match m {
                None | Some(Ok(Message::Close(_))) => break "closed by the viewer",
                Some(Err(_)) => break "connection error",
                Some(Ok(_)) => {} // read-only: anything a viewer sends is dropped
            },
            _ = shutdown.changed() => {
                let _ = tokio::time::timeout(Duration::from_millis(200), socket.send(Message::Close(None))).await;
                break "server stopped";
            }
            _ = every.tick() => {
                let Some(s) = inner.slot.latest() else { break "state slot poisoned" };
                let ended = inner.slot.ended.load(Ordering::Acquire);
                if s.seq == 0 || (s.seq, ended) == last {
                    continue;
                }
                last = (s.seq, ended);
                encode(&s, inner.slot.viewers(), ended, &mut buf);
                match tokio::time::timeout(inner.cfg.stall_timeout, socket.send(Message::Text(buf.as_str().into()))).await {
                    Ok(Ok(())) => sent += 1,
                    Ok(Err(_)) => break "connection error",
                    Err(_) => break "stalled",
                }
            }
        }
    };
    tracing::info!(%peer, sent, why, "view: viewer gone");
}

fn router(inner: Arc<Inner>) -> Router {
    use crate::assets::*;
    Router::new()
        .route(
            "/",
            get(|| async { page("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/view.js",
            get(|| async { page("text/javascript; charset=utf-8", VIEW_JS) }),
        )
        .route(
            "/vendor/three.module.js",
            get(|| async { page("text/javascript; charset=utf-8", THREE_MODULE_JS) }),
        )
        .route(
            "/vendor/three.core.js",
            get(|| async { page("text/javascript; charset=utf-8", THREE_CORE_JS) }),
        )
        .route(
            "/vendor/OrbitControls.js",
            get(|| async { page("text/javascript; charset=utf-8", ORBIT_CONTROLS_JS) }),
        )
        .route("/scene.json", get(scene))
        .route("/ws", get(ws))
        .route("/timeline.json", get(timeline))
        .route("/state", get(state_at))
        .route("/cameras.json", get(cameras_list))
        .route("/camera/{file}", get(camera_image))
        .route("/status.json", get(status))
        .with_state(inner)
}

impl ViewServer {
    /// Opens the port, starts the server on its own thread, and returns it with the observer
    /// the control loop feeds. `bases` are the arms' base poses in the world.
    pub fn start(
        cfg: &ViewConfig,
        scene: &SceneDesc,
        bases: Bimanual<Pose>,
    ) -> Result<(ViewServer, ViewObserver), ViewError> {
        let server = Self::spawn(cfg, scene, None)?;
        let observer = ViewObserver::new(server.slot.clone(), bases, MAX_RATE_HZ);
        Ok((server, observer))
    }

    /// Opens the port and serves a recorded session with its timeline (see the module's
    /// documentation). Fails on an empty recording.
    pub fn start_playback(
        cfg: &ViewConfig,
        scene: &SceneDesc,
        recording: Recording,
    ) -> Result<ViewServer, ViewError> {
        if recording.is_empty() {
            return Err(ViewError::Config(
                "the recording has no control cycle to show".into(),
            ));
        }
        Self::spawn(cfg, scene, Some(Arc::new(recording)))
    }

    fn spawn(
        cfg: &ViewConfig,
        scene: &SceneDesc,
        playback: Option<Arc<Recording>>,
    ) -> Result<ViewServer, ViewError> {
        cfg.validate()?;
        let want = SocketAddr::new(cfg.bind, cfg.port);
        let listener = std::net::TcpListener::bind(want)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|source| ViewError::Bind { addr: want, source })?;
        let addr = listener
            .local_addr()
            .map_err(|source| ViewError::Bind { addr: want, source })?;
        let slot = Arc::new(Slot::default());
        let cameras = Arc::new(CameraBoard::default());
        let status = Arc::new(StatusBoard::default());
        let (stop, shutdown) = tokio::sync::watch::channel(false);
        let inner = Arc::new(Inner {
            slot: slot.clone(),
            cameras: cameras.clone(),
            status: status.clone(),
            scene_json: serde_json::to_string(scene)?,
            cfg: cfg.clone(),
            shutdown: shutdown.clone(),
            playback,
        });
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(ViewError::Runtime)?;
        let app = router(inner);
        let routes = app.clone();
        let mut done = shutdown;
        let status_thread = status.clone();
        let thread = std::thread::Builder::new()
            .name("unibidex-view".into())
            .spawn(move || {
                rt.block_on(async move {
                    // The control thread's status queue, emptied into its histograms.
                    tokio::spawn(async move {
                        let mut every = tokio::time::interval(Duration::from_millis(50));
                        every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
                        loop {
                            every.tick().await;
                            status.drain();
                        }
                    });
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("view server: {e}");
                            return;
                        }
                    };
                    let mut graceful = done.clone();
                    let serve = axum::serve(
                        listener,
                        app.into_make_service_with_connect_info::<SocketAddr>(),
                    )
                    .with_graceful_shutdown(async move {
                        let _ = graceful.changed().await;
                    });
                    // Stop at most a second after being asked, whatever a connection does.
                    let deadline = async {
                        let _ = done.changed().await;
                        tokio::time::sleep(Duration::from_secs(1)).await;
                    };
                    tokio::select! {
                        r = serve => if let Err(e) = r {
                            tracing::error!("view server stopped: {e}");
                        },
                        () = deadline => {}
                    }
                });
            })
            .map_err(ViewError::Runtime)?;
        Ok(ViewServer {
            addr,
            slot,
            cameras,
            status: status_thread,
            stop,
            thread: Some(thread),
            router: routes,
        })
    }

    /// The view's routes, for another server to serve under a prefix of its own (the WebXR
    /// page server serves them under `/cell/`, so the headset's page reaches the cell on its
    /// own HTTPS origin). They read the same state as this server's viewers.
    pub fn router(&self) -> Router {
        self.router.clone()
    }

    /// The address the server listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URLs: one per IPv4 address of this machine's network interfaces when listening
    /// on every interface (the loopback one last), else the one address.
    pub fn urls(&self) -> Vec<String> {
        let port = self.addr.port();
        let ip = self.addr.ip();
        if ip.is_unspecified() {
            let mut v: Vec<String> = if_addrs::get_if_addrs()
                .unwrap_or_default()
                .into_iter()
                .map(|i| i.ip())
                .filter(|ip| ip.is_ipv4() && !ip.is_loopback())
                .map(|ip| format!("http://{ip}:{port}/"))
                .collect();
            v.push(format!("http://localhost:{port}/"));
            v
        } else {
            match ip {
                IpAddr::V6(v6) => vec![format!("http://[{v6}]:{port}/")],
                IpAddr::V4(v4) => vec![format!("http://{v4}:{port}/")],
            }
        }
    }

    /// The live cameras' latest-value store: each camera publishes its newest frame there
    /// (see [`crate::cameras::tee`]) and the server serves it.
    pub fn cameras(&self) -> Arc<CameraBoard> {
        self.cameras.clone()
    }

    /// The session's status board (`/status.json`): its observer goes on the control thread
    /// ([`StatusBoard::observer`]).
    pub fn status(&self) -> Arc<StatusBoard> {
        self.status.clone()
    }

    /// Viewers connected now.
    pub fn viewers(&self) -> usize {
        self.slot.viewers()
    }

    /// Ticks that were not published because a viewer was copying the slot at that instant.
    pub fn contended(&self) -> u64 {
        self.slot.contended()
    }

    /// Stops the server, closes every viewer and waits for its thread.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        let _ = self.stop.send(true);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!("the view server thread panicked");
        }
    }
}

impl Drop for ViewServer {
    fn drop(&mut self) {
        self.stop_now();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(origin: Option<&str>, host: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(
            header::HOST,
            host.parse()
                .unwrap_or(header::HeaderValue::from_static("x")),
        );
        if let Some(o) = origin {
            h.insert(
                header::ORIGIN,
                o.parse().unwrap_or(header::HeaderValue::from_static("x")),
            );
        }
        h
    }

    #[test]
    fn only_same_origin_viewers() {
        assert!(same_origin(&headers(None, "10.0.0.2:8090")));
        assert!(same_origin(&headers(
            Some("http://10.0.0.2:8090"),
            "10.0.0.2:8090"
        )));
        assert!(!same_origin(&headers(
            Some("http://evil.example"),
            "10.0.0.2:8090"
        )));
        assert!(!same_origin(&headers(Some("null"), "10.0.0.2:8090")));
    }

    #[test]
    fn a_viewer_of_a_recording_asks_for_a_time_in_seconds() {
        assert_eq!(asked_time(" 12.5\n"), Some(12.5));
        assert_eq!(asked_time("0"), Some(0.0));
        assert_eq!(asked_time("NaN"), None);
        assert_eq!(asked_time("inf"), None);
        assert_eq!(asked_time("{\"t\":1}"), None);
    }

    #[test]
    fn settings_have_ranges() {
        assert!(ViewConfig::default().validate().is_ok());
        let bad = ViewConfig {
            rate_hz: 0.5,
            ..ViewConfig::default()
        };
        assert!(bad.validate().is_err());
        let bad = ViewConfig {
            max_viewers: 0,
            ..ViewConfig::default()
        };
        assert!(bad.validate().is_err());
    }
}
