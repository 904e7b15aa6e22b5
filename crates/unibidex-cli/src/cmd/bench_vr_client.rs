//! The VR page of `bench latency`: a WebSocket client that pairs with the WebXR server by its
//! token, answers the server's clock probes with its page clock, and sends pose frames at 90 Hz
//! (both controllers squeezed, moving on a small circle so that every tick's command differs),
//! noting when each frame originated.

use anyhow::Context;
use futures_util::{SinkExt, StreamExt};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;
use unibidex_core::{Bimanual, Nanos, Pose, monotonic_now};
use unibidex_runtime::chain::FrameLog;
use unibidex_webxr::protocol::{HandFrame, PoseFrame, encode_frame};

/// The frame rate of the page, Hz.
const FRAME_HZ: f64 = 90.0;

fn hand(t_s: f64, side: f64) -> HandFrame {
    // A 3 cm circle at 0.25 Hz in front of the operator.
    let w = std::f64::consts::TAU * 0.25 * t_s;
    HandFrame {
        present: true,
        emulated: false,
        pose: Some(Pose::translation(
            0.1 * side + 0.03 * w.cos(),
            1.1 + 0.03 * w.sin(),
            -0.35,
        )),
        buttons: 0,
        trigger: 0.0,
        squeeze: 1.0,
        stick: [0.0; 2],
    }
}

/// Runs the client until `stop`; sets `streaming` once the first frame is sent. Each frame's
/// origin (its send time less `frame_age`, on the process clock) goes into `frames`.
pub fn run(
    addr: SocketAddr,
    token: &str,
    frame_age: Duration,
    frames: &FrameLog,
    sent: &AtomicU64,
    stop: &AtomicBool,
    streaming: &AtomicBool,
) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the client's runtime")?;
    rt.block_on(async move {
        // The page clock, ms: the process clock (the server estimates the offset anyway).
        let page_ms = || monotonic_now().0 as f64 / 1e6;
        // Browsers send WebSocket frames without Nagle's delay (TCP_NODELAY); so does this client.
        let (ws, _) = tokio_tungstenite::connect_async_with_config(
            format!("ws://{addr}/ws?token={token}"),
            None,
            true,
        )
        .await
        .context("connecting to the WebXR server")?;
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
                    if pong_tx.send(pong.to_string()).is_err() {
                        return;
                    }
                }
            }
        });
        let first = tokio::time::timeout(Duration::from_secs(3), pong_rx.recv())
            .await
            .context("no clock probe from the server within 3 s")?
            .context("the server closed the connection")?;
        tx.send(Message::text(first))
            .await
            .context("answering a probe")?;
        let period = Duration::from_secs_f64(1.0 / FRAME_HZ);
        let start = tokio::time::Instant::now();
        let mut next = start;
        let mut seq = 0u32;
        while !stop.load(Ordering::Acquire) {
            while let Ok(p) = pong_rx.try_recv() {
                tx.send(Message::text(p))
                    .await
                    .context("answering a probe")?;
            }
            seq = seq.wrapping_add(1);
            let t_s = start.elapsed().as_secs_f64();
            let now = monotonic_now();
            let origin = Nanos(now.0.saturating_sub(frame_age.as_nanos() as u64));
            let f = PoseFrame {
                seq,
                t_ms: origin.0 as f64 / 1e6,
                desktop: false,
                hands: Bimanual::new(hand(t_s, 1.0), hand(t_s, -1.0)),
            };
            frames.set(u64::from(seq), origin);
            if tx
                .send(Message::binary(encode_frame(&f).to_vec()))
                .await
                .is_err()
            {
                break;
            }
            sent.fetch_add(1, Ordering::Relaxed);
            streaming.store(true, Ordering::Release);
            next += period;
            tokio::time::sleep_until(next).await;
        }
        Ok(())
    })
}
