//! The VR endpoint's bounds against a real WebSocket client: foreign `Origin` and `Host`
//! refused, message size and rate limits closing the connection, the unused pairing token
//! expiring, the control endpoint answering local programs only — and every refusal logged with
//! the peer's address.

use futures_util::{SinkExt, StreamExt};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use unibidex_webxr::{Transport, VrConfig, VrServer, control};

const TOKEN: &str = "limitstoken0123";

fn config() -> VrConfig {
    VrConfig {
        transport: Transport::Http,
        port: 0,
        control_port: Some(0),
        token: Some(TOKEN.into()),
        ..VrConfig::default()
    }
}

/// Everything the crate logs, for all tests of this binary.
#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<u8>>>);

impl Write for Log {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Ok(mut v) = self.0.lock() {
            v.extend_from_slice(b);
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn log() -> &'static Log {
    static LOG: OnceLock<Log> = OnceLock::new();
    LOG.get_or_init(|| {
        let log = Log::default();
        let w = log.clone();
        tracing_subscriber::fmt()
            .with_writer(move || w.clone())
            .with_ansi(false)
            .with_max_level(tracing::Level::INFO)
            .init();
        log
    })
}

/// Waits until a logged line contains all of `parts`.
fn assert_logged(parts: &[&str]) {
    for _ in 0..100 {
        let text = String::from_utf8_lossy(&log().0.lock().expect("log")).to_string();
        if text.lines().any(|l| parts.iter().all(|p| l.contains(p))) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let text = String::from_utf8_lossy(&log().0.lock().expect("log")).to_string();
    panic!("no log line with {parts:?} in:\n{text}");
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("rt")
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(addr: SocketAddr, query: &str, origin: Option<&str>) -> Result<Ws, WsError> {
    let mut req = format!("ws://{addr}/ws?{query}")
        .into_client_request()
        .expect("request");
    if let Some(o) = origin {
        req.headers_mut()
            .insert("Origin", o.parse().expect("header value"));
    }
    tokio_tungstenite::connect_async(req)
        .await
        .map(|(ws, _)| ws)
}

/// The next JSON message of type `t`, within 3 s.
async fn next_json(ws: &mut Ws, t: &str) -> serde_json::Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    loop {
        let m = tokio::time::timeout_at(deadline, ws.next())
            .await
            .unwrap_or_else(|_| panic!("no {t} message"))
            .expect("open")
            .expect("message");
        if let Message::Text(s) = m {
            let v: serde_json::Value = serde_json::from_str(s.as_str()).expect("json");
            if v["t"] == t {
                return v;
            }
        }
    }
}

/// Reads until the server closes; returns its close code (`None`: closed without a frame).
async fn close_code(ws: &mut Ws) -> Option<CloseCode> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        match tokio::time::timeout_at(deadline, ws.next()).await {
            Err(_) => panic!("the server did not close the connection"),
            Ok(Some(Ok(Message::Close(f)))) => return f.map(|f| f.code),
            Ok(Some(Ok(_))) => {}
            Ok(Some(Err(_))) | Ok(None) => return None,
        }
    }
}

fn status_of(e: WsError) -> u16 {
    match e {
        WsError::Http(r) => r.status().as_u16(),
        e => panic!("expected an HTTP refusal, got {e}"),
    }
}

/// A raw HTTP/1.1 request; returns the status code.
fn raw_status(addr: SocketAddr, req: &str) -> u16 {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(3)))
        .expect("timeout");
    s.write_all(req.as_bytes()).expect("write");
    let mut buf = [0u8; 256];
    let n = s.read(&mut buf).expect("read");
    let head = String::from_utf8_lossy(&buf[..n]).to_string();
    head.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {head:?}"))
}

fn upgrade_request(host: &str) -> String {
    format!(
        "GET /ws?token={TOKEN} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\n\r\n"
    )
}

#[test]
fn foreign_origins_are_refused_before_the_upgrade() {
    log();
    let cfg = VrConfig {
        allowed_origins: vec!["https://proxy.example:9443".into()],
        ..config()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let e = connect(
            addr,
            &format!("token={TOKEN}"),
            Some("https://evil.example"),
        )
        .await
        .expect_err("refused");
        assert_eq!(status_of(e), 403);
        assert_logged(&["refused a connection", "127.0.0.1:", "evil.example"]);
        let e = connect(addr, &format!("token={TOKEN}"), Some("null"))
            .await
            .expect_err("refused");
        assert_eq!(status_of(e), 403);
        // The other scheme is another origin.
        let e = connect(
            addr,
            &format!("token={TOKEN}"),
            Some(&format!("https://{addr}")),
        )
        .await
        .expect_err("refused");
        assert_eq!(status_of(e), 403);
        assert_eq!(server.stats().refused, 3);
        assert!(
            server.token().is_some(),
            "a refused upgrade does not use the token"
        );
        // A configured origin is accepted (and pairs).
        let mut ws = connect(
            addr,
            &format!("token={TOKEN}"),
            Some("https://proxy.example:9443"),
        )
        .await
        .expect("allowed origin");
        next_json(&mut ws, "welcome").await;
    });
    // The page's own origin is accepted.
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let mut ws = connect(
            addr,
            &format!("token={TOKEN}"),
            Some(&format!("http://{addr}")),
        )
        .await
        .expect("same origin");
        next_json(&mut ws, "welcome").await;
    });
}

#[test]
fn a_rebound_host_name_is_refused() {
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    let port = addr.port();
    assert_eq!(
        raw_status(addr, &upgrade_request(&format!("rebind.example:{port}"))),
        403
    );
    assert_logged(&["refused a connection", "127.0.0.1:", "rebind.example"]);
    assert_eq!(
        raw_status(addr, &upgrade_request(&format!("localhost:{port}"))),
        101
    );
}

#[test]
fn an_oversized_message_closes_the_connection() {
    log();
    let cfg = VrConfig {
        max_message_bytes: 1024,
        max_message_bytes_hard: 8192,
        ..config()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let mut ws = connect(addr, &format!("token={TOKEN}"), None)
            .await
            .expect("ws");
        next_json(&mut ws, "welcome").await;
        // Above the soft limit: dropped and counted, the connection stays.
        ws.send(Message::binary(vec![1u8; 2000]))
            .await
            .expect("send");
        ws.send(Message::text("x".repeat(1500)))
            .await
            .expect("send");
        let deadline = std::time::Instant::now() + Duration::from_secs(3);
        while server.stats().dropped.oversized < 2 {
            assert!(std::time::Instant::now() < deadline, "not counted");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        assert!(server.stats().connected);
        // Above the hard limit: closed with 1009.
        ws.send(Message::binary(vec![1u8; 9000]))
            .await
            .expect("send");
        assert_eq!(close_code(&mut ws).await, Some(CloseCode::Size));
    });
    assert_logged(&["closed the operator connection", "127.0.0.1:", "8192 bytes"]);
    assert_eq!(server.stats().limit_closes, 1);
}

#[test]
fn a_message_flood_closes_the_connection() {
    log();
    let cfg = VrConfig {
        max_messages_per_s: 50,
        ..config()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let mut ws = connect(addr, &format!("token={TOKEN}"), None)
            .await
            .expect("ws");
        next_json(&mut ws, "welcome").await;
        // Within the rate (and its burst): fine.
        for _ in 0..60 {
            ws.send(Message::text(r#"{"t":"mode","mode":"desktop"}"#))
                .await
                .expect("send");
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(server.stats().connected, "a burst within the limit is fine");
        // A flood: closed with 1008.
        for _ in 0..400 {
            if ws
                .send(Message::text(r#"{"t":"mode","mode":"x"}"#))
                .await
                .is_err()
            {
                break;
            }
        }
        assert_eq!(close_code(&mut ws).await, Some(CloseCode::Policy));
    });
    assert_logged(&[
        "closed the operator connection",
        "127.0.0.1:",
        "50 messages/s",
    ]);
}

#[test]
fn a_byte_flood_closes_the_connection() {
    log();
    let cfg = VrConfig {
        max_message_bytes: 4096,
        max_message_bytes_hard: 8192,
        max_bytes_per_s: 8192,
        ..config()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let mut ws = connect(addr, &format!("token={TOKEN}"), None)
            .await
            .expect("ws");
        next_json(&mut ws, "welcome").await;
        for _ in 0..40 {
            if ws.send(Message::binary(vec![0u8; 4000])).await.is_err() {
                break;
            }
        }
        assert_eq!(close_code(&mut ws).await, Some(CloseCode::Policy));
    });
    assert_logged(&[
        "closed the operator connection",
        "127.0.0.1:",
        "8192 bytes/s",
    ]);
}

#[test]
fn an_unused_token_expires_and_takeover_issues_a_new_one() {
    log();
    let cfg = VrConfig {
        token_ttl_s: 1,
        ..config()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    assert_eq!(server.token().as_deref(), Some(TOKEN));
    std::thread::sleep(Duration::from_millis(1300));
    assert_eq!(server.token(), None, "expired");
    assert!(server.pairing_urls().is_empty());
    assert_logged(&["pairing token expired unused"]);
    rt().block_on(async {
        let mut ws = connect(addr, &format!("token={TOKEN}"), None)
            .await
            .expect("ws");
        let v = next_json(&mut ws, "refused").await;
        assert_eq!(v["code"], "expired");
        assert_eq!(close_code(&mut ws).await, Some(CloseCode::Library(4001)));
    });
    assert_logged(&["refused a connection", "127.0.0.1:", "expired"]);
    let report =
        control::takeover_remote(server.control_addr().expect("control")).expect("takeover");
    assert_ne!(report.token, TOKEN);
    rt().block_on(async {
        let mut ws = connect(addr, &format!("token={}", report.token), None)
            .await
            .expect("ws");
        next_json(&mut ws, "welcome").await;
    });
}

#[test]
fn the_control_endpoint_answers_local_programs_only() {
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let c = server.control_addr().expect("control");
    let port = c.port();
    assert_eq!(
        raw_status(
            c,
            &format!("GET /status HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n")
        ),
        200
    );
    // A web page (it sends Origin) — here one rebound onto the loopback address.
    assert_eq!(
        raw_status(
            c,
            &format!(
                "POST /takeover HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://evil.example\r\n\
                 Content-Length: 0\r\nConnection: close\r\n\r\n"
            )
        ),
        403
    );
    assert_eq!(
        raw_status(
            c,
            &format!(
                "POST /takeover HTTP/1.1\r\nHost: evil.example:{port}\r\nContent-Length: 0\r\n\
                 Connection: close\r\n\r\n"
            )
        ),
        403
    );
    assert_logged(&["refused a connection", "control endpoint", "evil.example"]);
    assert_eq!(
        server.token().as_deref(),
        Some(TOKEN),
        "no takeover happened"
    );
}

#[test]
fn a_bad_token_is_logged_with_the_address() {
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    rt().block_on(async {
        let mut ws = connect(addr, "token=wrongtoken99", None).await.expect("ws");
        let v = next_json(&mut ws, "refused").await;
        assert_eq!(v["code"], "token");
    });
    assert_logged(&["refused a connection", "127.0.0.1:", "pairing (token)"]);
}

#[test]
fn inconsistent_limits_are_refused_at_start() {
    for cfg in [
        VrConfig {
            max_message_bytes: 10,
            ..config()
        },
        VrConfig {
            max_message_bytes_hard: 100,
            ..config()
        },
        VrConfig {
            max_messages_per_s: 0,
            ..config()
        },
        VrConfig {
            max_bytes_per_s: 1000,
            ..config()
        },
        VrConfig {
            allowed_origins: vec!["evil.example".into()],
            ..config()
        },
    ] {
        let e = VrServer::start(&cfg).expect_err("refused");
        assert!(e.to_string().contains("[vr]"), "{e}");
    }
}

#[test]
fn an_upgrade_flood_from_one_address_is_turned_away_and_logged_sparingly() {
    use unibidex_webxr::admission::{UPGRADE_BURST, UPGRADES_PER_S};
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    let attempts = 60;
    let (upgraded, too_many) = rt().block_on(async {
        let (mut upgraded, mut too_many) = (0, 0);
        for _ in 0..attempts {
            match connect(addr, "token=wrongtoken99", None).await {
                Ok(mut ws) => {
                    upgraded += 1;
                    assert_eq!(next_json(&mut ws, "refused").await["code"], "token");
                }
                Err(e) => {
                    assert_eq!(status_of(e), 429);
                    too_many += 1;
                }
            }
        }
        (upgraded, too_many)
    });
    // The burst, plus what the bucket refilled while the attempts ran.
    assert!(upgraded >= UPGRADE_BURST as usize, "{upgraded} upgraded");
    assert!(too_many > 0, "no attempt was turned away");
    assert_eq!(upgraded + too_many, attempts);
    let st = server.stats();
    assert_eq!(st.refused, attempts as u64);
    // After a second the address may try again (at the sustained rate), and the next log line
    // says how many refusals went unlogged.
    std::thread::sleep(Duration::from_millis(
        1000 + (1000.0 / UPGRADES_PER_S) as u64,
    ));
    rt().block_on(async {
        let mut ws = connect(addr, "token=wrongtoken99", None)
            .await
            .expect("admitted again");
        assert_eq!(next_json(&mut ws, "refused").await["code"], "token");
    });
    assert_logged(&[
        "refused a connection",
        "more from this address since the last line",
    ]);
}

/// Whether the server closed `s` (EOF or reset) within `within`.
fn closed_within(s: &mut TcpStream, within: Duration) -> bool {
    s.set_read_timeout(Some(within)).expect("timeout");
    let mut buf = [0u8; 64];
    match s.read(&mut buf) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => !matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
    }
}

#[test]
fn idle_tcp_connections_from_one_address_are_bounded() {
    use unibidex_webxr::admission::MAX_CONNECTIONS_PER_ADDRESS;
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    // Connections that send nothing, as a handshake flood would.
    let mut idle: Vec<TcpStream> = (0..MAX_CONNECTIONS_PER_ADDRESS)
        .map(|_| TcpStream::connect(addr).expect("connect"))
        .collect();
    // Give the accept loop time to admit them all.
    for _ in 0..100 {
        if idle
            .iter_mut()
            .all(|s| !closed_within(s, Duration::from_millis(5)))
        {
            break;
        }
    }
    let mut over = TcpStream::connect(addr).expect("the kernel accepts");
    assert!(
        closed_within(&mut over, Duration::from_secs(2)),
        "a connection over the per-address bound was not closed"
    );
    assert_logged(&[
        "refused a connection",
        "too many TCP connections open from this address",
    ]);
    assert!(server.stats().refused >= 1);
    // Closing them gives the places back: a page request gets through again.
    idle.clear();
    let mut status = 0;
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(20));
        let mut s = TcpStream::connect(addr).expect("connect");
        if closed_within(&mut s, Duration::from_millis(1)) {
            continue;
        }
        drop(s);
        status = raw_status(addr, &format!("GET / HTTP/1.1\r\nHost: {addr}\r\n\r\n"));
        break;
    }
    assert_eq!(status, 200);
}

#[test]
fn a_connection_that_never_finishes_its_request_is_closed() {
    use unibidex_webxr::admission::HEADER_TIMEOUT;
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let mut s = TcpStream::connect(server.local_addr()).expect("connect");
    // Half a request line, then nothing (a slow-headers attack).
    s.write_all(b"GET / HTTP/1.1\r\nHost: 127.0")
        .expect("write");
    let t0 = std::time::Instant::now();
    assert!(
        closed_within(&mut s, HEADER_TIMEOUT + Duration::from_secs(3)),
        "still open after {:?}",
        t0.elapsed()
    );
    let held = t0.elapsed();
    assert!(
        held >= HEADER_TIMEOUT - Duration::from_millis(500),
        "closed after {held:?}, before the header timeout"
    );
}

#[test]
fn a_request_flood_on_one_connection_gets_429() {
    use unibidex_webxr::admission::REQUEST_BURST;
    log();
    let (server, _input, _h) = VrServer::start(&config()).expect("start");
    let addr = server.local_addr();
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(3)))
        .expect("timeout");
    let n = REQUEST_BURST as usize + 40;
    // Pipelined on one keep-alive connection: the TCP gate sees one connection, the request
    // bucket sees every request.
    let req = format!("GET /app.js HTTP/1.1\r\nHost: {addr}\r\n\r\n").repeat(n);
    s.write_all(req.as_bytes()).expect("write");
    let mut got = Vec::new();
    let mut buf = vec![0u8; 1 << 16];
    let (mut ok, mut too_many) = (0, 0);
    while ok + too_many < n {
        let k = s.read(&mut buf).expect("read");
        assert!(k > 0, "closed after {ok} + {too_many} responses");
        got.extend_from_slice(&buf[..k]);
        let text = String::from_utf8_lossy(&got);
        ok = text.matches("HTTP/1.1 200").count();
        too_many = text.matches("HTTP/1.1 429").count();
    }
    assert!(ok >= REQUEST_BURST as usize, "{ok} served");
    assert!(too_many > 0, "no request was turned away");
    assert_logged(&[
        "refused a connection",
        "too many HTTP requests from this address",
    ]);
}
