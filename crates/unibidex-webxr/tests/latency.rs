//! Device → server latency of VR samples through a whole control session: a WebSocket client
//! keeps its own page clock (a known, large offset from the server's), answers the clock probes
//! with it, and sends pose frames stamped a known delay before they leave; the session's
//! `device_to_server` stage must read that delay, within the offset's reported uncertainty.

use futures_util::{SinkExt, StreamExt};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use unibidex_core::{Bimanual, JointVec, Modality, Pose};
use unibidex_hal::NoHaptics;
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::{Session, SessionOptions};
use unibidex_webxr::protocol::{HandFrame, PoseFrame, encode_frame};
use unibidex_webxr::{Transport, VrConfig, VrServer};

const TOKEN: &str = "latencytest0123";
/// The page clock reads this much more than the time since the client started, ms.
const PAGE_CLOCK_OFFSET_MS: f64 = 987_654.0;
/// Each frame's XR time is this long before the frame is sent, ms.
const FRAME_DELAY_MS: f64 = 12.0;

fn hand() -> HandFrame {
    HandFrame {
        present: true,
        emulated: false,
        pose: Some(Pose::translation(0.1, 1.1, -0.35)),
        buttons: 0,
        trigger: 0.0,
        squeeze: 1.0,
        stick: [0.0; 2],
    }
}

#[test]
fn a_vr_session_measures_the_frames_delay_through_the_clock_offset() {
    let cfg = VrConfig {
        transport: Transport::Http,
        port: 0,
        control_port: None,
        token: Some(TOKEN.into()),
        ..VrConfig::default()
    };
    let (server, input, _haptics) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    let streaming = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = streaming.clone();
    let client = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("rt");
        rt.block_on(async move {
            let start = Instant::now();
            let page_ms = move || start.elapsed().as_secs_f64() * 1e3 + PAGE_CLOCK_OFFSET_MS;
            let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws?token={TOKEN}"))
                .await
                .expect("ws");
            let (mut tx, mut rx) = ws.split();
            let (pong_tx, mut pong_rx) = tokio::sync::mpsc::unbounded_channel::<String>();
            // Answer every clock probe with the page clock, as the page does.
            tokio::spawn(async move {
                while let Some(Ok(m)) = rx.next().await {
                    if let Message::Text(t) = m
                        && let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str())
                        && v["t"] == "ping"
                    {
                        let pong = serde_json::json!({"t": "pong", "s": v["s"], "c": page_ms()});
                        let _ = pong_tx.send(pong.to_string());
                    }
                }
            });
            // The first probe comes 5 ms after the connection: stream once it is answered.
            let first = tokio::time::timeout(Duration::from_secs(3), pong_rx.recv())
                .await
                .expect("a clock probe")
                .expect("probe");
            tx.send(Message::text(first)).await.expect("pong");
            tokio::time::sleep(Duration::from_millis(20)).await;
            flag.store(true, std::sync::atomic::Ordering::Release);
            let mut seq = 0u32;
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_millis(2500) {
                while let Ok(p) = pong_rx.try_recv() {
                    tx.send(Message::text(p)).await.expect("pong");
                }
                seq += 1;
                let f = PoseFrame {
                    seq,
                    t_ms: page_ms() - FRAME_DELAY_MS,
                    desktop: false,
                    hands: Bimanual::new(hand(), hand()),
                };
                if tx
                    .send(Message::binary(encode_frame(&f).to_vec()))
                    .await
                    .is_err()
                {
                    break;
                }
                // About 90 Hz.
                tokio::time::sleep(Duration::from_micros(11_100)).await;
            }
        });
    });
    let t0 = Instant::now();
    while !streaming.load(std::sync::atomic::Ordering::Acquire) {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the client never streamed"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(50));
    let model = Model::xarm7(&Xarm7Options::default());
    let home = Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]));
    let mut session = Session {
        pipeline: Pipeline::new(
            &PipelineConfig {
                controller: ControllerKind::Unibidex,
                ..PipelineConfig::default()
            },
            model.clone(),
            QRefSet::default_xarm7(),
            &CellGeometry::default(),
            Modality::Vr,
        )
        .expect("pipeline"),
        input: Box::new(input),
        follower: Box::new(KinematicCell::new(model, home).expect("cell")),
        haptics: Box::new(NoHaptics),
    };
    let (_, report) = session
        .run(
            SessionOptions {
                realtime: true,
                duration_s: Some(1.5),
            },
            &mut [],
            &mut |_| {},
        )
        .expect("session");
    client.join().expect("client");
    let l = report.latency_ns;
    for line in l.lines() {
        println!("{line}");
    }
    let unc = l
        .clock_offset_uncertainty
        .expect("the clock offset's uncertainty after the probes");
    // Half a loopback round trip.
    assert!(unc > 0 && unc < 5_000_000, "{l:?}");
    // About 90 frames a second for 1.5 s, each used by a tick.
    assert!(l.device_to_server.count >= 60, "{l:?}");
    let delay_ns = (FRAME_DELAY_MS * 1e6) as u64;
    // The frame's own delay plus the loopback transit, within the offset's uncertainty.
    let p50 = l.device_to_server.p50;
    assert!(
        p50 + unc >= delay_ns && p50 <= delay_ns + unc + 3_000_000,
        "device_to_server p50 {p50} ns, expected {delay_ns} ns ± {unc} ns: {l:?}"
    );
    // A fresh sample waits at most about one 4 ms tick (and scheduling).
    assert!(l.sample_age.count >= 60, "{l:?}");
    assert!(l.sample_age.p50 <= 4_500_000, "{l:?}");
    assert!(l.control.count > 0 && l.control.p50 > 0, "{l:?}");
    drop(server);
}
