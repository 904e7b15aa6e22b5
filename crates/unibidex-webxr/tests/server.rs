//! The server against real WebSocket / TLS clients (tokio-tungstenite, tokio-rustls).

use futures_util::{SinkExt, StreamExt};
use nalgebra::{Translation3, UnitQuaternion};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use unibidex_core::{Arm, Bimanual, HapticCue, Nanos, Pose, Sample};
use unibidex_hal::{HapticOutput, InputDevice, Poll};
use unibidex_webxr::protocol::{HandFrame, PoseFrame, encode_frame};
use unibidex_webxr::{Transport, VrConfig, VrServer, control};

const TOKEN: &str = "testtoken0123";

fn http_config() -> VrConfig {
    VrConfig {
        transport: Transport::Http,
        port: 0,
        control_port: Some(0),
        token: Some(TOKEN.into()),
        ..VrConfig::default()
    }
}

fn frame(seq: u32, x: f64, squeeze: f32) -> PoseFrame {
    let pose = Pose::from_parts(
        Translation3::new(x, 1.1, -0.35),
        UnitQuaternion::from_euler_angles(0.0, 0.3, 0.0),
    );
    let hand = HandFrame {
        present: true,
        emulated: false,
        pose: Some(pose),
        buttons: 0,
        trigger: 0.5,
        squeeze,
        stick: [0.0; 2],
    };
    PoseFrame {
        seq,
        t_ms: 1000.0 + seq as f64 * 11.1,
        desktop: false,
        hands: Bimanual::new(hand, hand),
    }
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn open(addr: SocketAddr, query: &str) -> Ws {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws?{query}"))
        .await
        .expect("websocket");
    ws
}

/// Next JSON text message of type `t` (skipping pings/status), within 3 s.
async fn next_json<S>(ws: &mut S, t: &str) -> serde_json::Value
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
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

fn poll_until(input: &mut VrInput, f: impl Fn(&Sample) -> bool) -> Sample {
    let mut s = Sample::default();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        if input.poll(Nanos(0), &mut s) == Poll::Fresh && f(&s) {
            return s;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("condition not reached; last sample {s:?}");
}

use unibidex_webxr::VrInput;

#[test]
fn pairing_streaming_dropouts_haptics_and_takeover() {
    let (server, mut input, mut haptics) = VrServer::start(&http_config()).expect("start");
    let addr = server.local_addr();
    let ctl = server.control_addr().expect("control");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("rt");
    let mut s = Sample::default();
    assert_eq!(input.poll(Nanos(0), &mut s), Poll::Disconnected);

    // The page itself is served from the binary.
    let page = control::request(addr, "GET", "/").expect("page");
    assert!(page.contains("app.js"));
    let js = control::request(addr, "GET", "/app.js").expect("script");
    assert!(js.contains("hapticActuators"));

    rt.block_on(async {
        // No token, wrong token: refused.
        let mut bad = open(addr, "").await;
        assert_eq!(next_json(&mut bad, "refused").await["code"], "token");
        let mut bad = open(addr, "token=wrongtoken000").await;
        assert_eq!(next_json(&mut bad, "refused").await["code"], "token");

        let mut ws = open(addr, &format!("token={TOKEN}")).await;
        let welcome = next_json(&mut ws, "welcome").await;
        let session = welcome["session"].as_str().expect("session").to_string();
        assert!(
            welcome["controls"]
                .as_str()
                .expect("controls")
                .contains("squeeze")
        );

        // A second page with the same link is refused while the first one is in control.
        let mut second = open(addr, &format!("token={TOKEN}")).await;
        let r = next_json(&mut second, "refused").await;
        assert_eq!(r["code"], "busy");
        assert!(
            r["reason"]
                .as_str()
                .expect("reason")
                .contains("Another operator")
        );

        // Answer a clock probe, then stream.
        let ping = next_json(&mut ws, "ping").await;
        let pong = serde_json::json!({"t": "pong", "s": ping["s"], "c": 1000.0});
        ws.send(Message::text(pong.to_string()))
            .await
            .expect("pong");
        for seq in 1..=20u32 {
            let f = frame(seq, 0.01 * seq as f64, 1.0);
            ws.send(Message::binary(encode_frame(&f).to_vec()))
                .await
                .expect("send");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // Malformed, oversized and out-of-order messages are dropped and counted.
        ws.send(Message::binary(vec![1u8, 1, 0]))
            .await
            .expect("send");
        ws.send(Message::binary(vec![0u8; 5000]))
            .await
            .expect("send");
        ws.send(Message::binary(encode_frame(&frame(3, 9.0, 1.0)).to_vec()))
            .await
            .expect("send");
        ws.send(Message::text("{not json")).await.expect("send");
        ws.send(Message::binary(vec![0xffu8; 112]))
            .await
            .expect("send");
        tokio::time::sleep(Duration::from_millis(50)).await;

        let s = poll_until(&mut input, |s| s.seq == 20);
        assert!(s.arms.right.tracked && s.arms.right.engaged);
        assert!((s.arms.right.pose.translation.vector.x - 0.20).abs() < 1e-6);
        assert!((s.arms.left.gripper - (0.5 - 0.05) / 0.95).abs() < 1e-6);
        let st = server.stats();
        assert_eq!(st.frames, 20);
        assert_eq!(st.dropped.out_of_order, 1);
        assert_eq!(st.dropped.oversized, 1);
        assert_eq!(st.dropped.malformed, 3);
        // The input device reports the same counts to the session summary.
        let counts = input.decode_counts();
        assert_eq!(counts.parse_errors, 4, "malformed + oversized");
        assert_eq!(counts.bad_timestamps, 1, "out of order");
        assert_eq!(st.refused, 3);
        assert!(
            st.age_ms.n > 0,
            "pose age measured once the clocks are synchronised"
        );
        assert!(st.interval_ms.n == 19);

        // Tracking loss: the pose is kept, the arm drops out.
        let mut lost = frame(21, 0.5, 1.0);
        lost.hands.left.pose = None;
        ws.send(Message::binary(encode_frame(&lost).to_vec()))
            .await
            .expect("send");
        let s = poll_until(&mut input, |s| s.seq == 21);
        assert!(!s.arms.left.tracked && !s.arms.left.engaged);
        assert!((s.arms.left.pose.translation.vector.x - 0.20).abs() < 1e-6);
        assert!(s.arms.right.tracked);

        // The page goes silent: dropout after the stale timeout.
        tokio::time::sleep(Duration::from_millis(250)).await;
        let s = poll_until(&mut input, |s| !s.arms.right.tracked);
        assert!(!s.arms.right.engaged);

        // Haptics from the control loop's output reach the page.
        let mut cue = Bimanual::<HapticCue>::default();
        cue.left.vibration = 0.6;
        cue.left.vibration_s = 0.2;
        haptics.render(&cue);
        let b = next_json(&mut ws, "buzz").await;
        assert_eq!(b["hand"], "left");
        assert!((b["intensity"].as_f64().expect("i") - 0.6).abs() < 1e-6);
        assert_eq!(b["ms"], 200);

        // ... and from the control endpoint (as `unibidex vr buzz` does), acknowledged by the page.
        let report =
            tokio::task::spawn_blocking(move || control::buzz_remote(ctl, Arm::Right, 0.7, 120));
        let b = next_json(&mut ws, "buzz").await;
        assert_eq!(b["hand"], "right");
        assert_eq!(b["ms"], 120);
        let ack =
            serde_json::json!({"t": "haptic_ack", "hand": "right", "id": b["id"], "ok": true});
        ws.send(Message::text(ack.to_string())).await.expect("ack");
        let report = report.await.expect("join").expect("buzz");
        assert!(report.connected && report.acked && report.played);

        // The operator reconnects with its session key after a drop.
        ws.close(None).await.expect("close");
        drop(ws);
        tokio::time::sleep(Duration::from_millis(100)).await;
        let mut ws = open(addr, &format!("session={session}")).await;
        next_json(&mut ws, "welcome").await;

        // Takeover: only through the server; the old operator is told, the new link works.
        let t = tokio::task::spawn_blocking(move || control::takeover_remote(ctl))
            .await
            .expect("join")
            .expect("takeover");
        assert_eq!(next_json(&mut ws, "refused").await["code"], "taken_over");
        assert!(t.urls[0].contains(&t.token));
        let mut old = open(addr, &format!("session={session}")).await;
        assert_eq!(next_json(&mut old, "refused").await["code"], "token");
        let mut new = open(addr, &format!("token={}", t.token)).await;
        next_json(&mut new, "welcome").await;
    });
    server.shutdown();
}

#[test]
fn hostile_messages_never_break_the_server() {
    use rand::{Rng, SeedableRng};
    let (server, mut input, _h) = VrServer::start(&http_config()).expect("start");
    let addr = server.local_addr();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("rt");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    rt.block_on(async {
        let mut ws = open(addr, &format!("token={TOKEN}")).await;
        next_json(&mut ws, "welcome").await;
        let good = encode_frame(&frame(1, 0.1, 0.0));
        let mut sent = 0;
        for i in 0..500 {
            let m = match i % 4 {
                0 => {
                    let n = rng.random_range(0..300);
                    Message::binary((0..n).map(|_| rng.random::<u8>()).collect::<Vec<u8>>())
                }
                1 => {
                    // A valid frame with a few bytes flipped (not the sequence number, so
                    // that the final frame below is still newer).
                    let mut b = good.to_vec();
                    for _ in 0..3 {
                        let k = rng.random_range(8..b.len());
                        b[k] = rng.random();
                    }
                    Message::binary(b)
                }
                2 => {
                    let n = rng.random_range(0..2000);
                    Message::text(
                        (0..n)
                            .map(|_| rng.random_range(' '..'~'))
                            .collect::<String>(),
                    )
                }
                _ => Message::binary(vec![0u8; rng.random_range(113..6000)]),
            };
            ws.send(m).await.expect("send");
            sent += 1;
        }
        // Still alive: a valid frame with a fresh sequence number gets through.
        let f = frame(1_000_000, 0.42, 0.0);
        ws.send(Message::binary(encode_frame(&f).to_vec()))
            .await
            .expect("send");
        let s = poll_until(&mut input, |s| s.seq == 1_000_000);
        assert!((s.arms.left.pose.translation.vector.x - 0.42).abs() < 1e-6);
        let st = server.stats();
        let d = st.dropped;
        assert_eq!(
            st.frames + d.malformed + d.oversized + d.out_of_order,
            sent + 1,
            "every message is either accepted or counted: {st:?}"
        );
    });
}

#[test]
fn https_with_stored_self_signed_certificate() {
    let dir = std::env::temp_dir().join(format!("unibidex-webxr-https-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = VrConfig {
        transport: Transport::Https,
        bind: Some("127.0.0.1".parse().expect("ip")),
        port: 0,
        control_port: None,
        config_dir: Some(dir.clone()),
        token: Some(TOKEN.into()),
        ..VrConfig::default()
    };
    let (server, _input, _h) = VrServer::start(&cfg).expect("start");
    let cert = server.certificate().expect("cert").clone();
    assert!(cert.generated);
    let addr = server.local_addr();
    assert!(
        server
            .pairing_urls()
            .iter()
            .any(|u| u.starts_with("https://"))
    );

    // A client that trusts exactly this certificate and checks the IP SAN.
    use rustls::pki_types::pem::PemObject;
    let der = rustls::pki_types::CertificateDer::from_pem_file(&cert.cert).expect("pem");
    let mut roots = rustls::RootCertStore::empty();
    roots.add(der).expect("root");
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let client = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(Arc::new(client));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("rt");
    rt.block_on(async {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let name = rustls::pki_types::ServerName::try_from("127.0.0.1").expect("name");
        let tcp = tokio::net::TcpStream::connect(addr).await.expect("tcp");
        let mut tls = connector
            .connect(name.clone(), tcp)
            .await
            .expect("TLS handshake");
        tls.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            .await
            .expect("write");
        let mut body = Vec::new();
        tls.read_to_end(&mut body).await.ok();
        let body = String::from_utf8_lossy(&body);
        assert!(body.starts_with("HTTP/1.1 200"), "{body}");
        assert!(body.contains("unibidex"));

        let tcp = tokio::net::TcpStream::connect(addr).await.expect("tcp");
        let tls = connector.connect(name, tcp).await.expect("TLS handshake");
        let (mut ws, _) =
            tokio_tungstenite::client_async(format!("wss://127.0.0.1/ws?token={TOKEN}"), tls)
                .await
                .expect("wss");
        next_json(&mut ws, "welcome").await;
    });
    server.shutdown();
    // Second start: the stored certificate is reused.
    let (server, _i, _h) = VrServer::start(&cfg).expect("restart");
    let again = server.certificate().expect("cert");
    assert!(!again.generated);
    assert_eq!(
        std::fs::read(&again.cert).expect("read"),
        std::fs::read(&cert.cert).expect("read")
    );
    // A connection that never starts its TLS handshake is closed after the handshake timeout.
    {
        use std::io::Read;
        use unibidex_webxr::admission::HANDSHAKE_TIMEOUT;
        let mut s = std::net::TcpStream::connect(server.local_addr()).expect("tcp");
        s.set_read_timeout(Some(HANDSHAKE_TIMEOUT + Duration::from_secs(3)))
            .expect("timeout");
        let t0 = std::time::Instant::now();
        let mut buf = [0u8; 16];
        let r = s.read(&mut buf);
        let held = t0.elapsed();
        assert!(
            matches!(r, Ok(0))
                || r.as_ref()
                    .is_err_and(|e| e.kind() == std::io::ErrorKind::ConnectionReset),
            "not closed: {r:?} after {held:?}"
        );
        assert!(
            held >= HANDSHAKE_TIMEOUT - Duration::from_millis(500),
            "closed after {held:?}, before the handshake timeout"
        );
    }
    server.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
}
