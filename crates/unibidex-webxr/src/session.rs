//! One page connection: pairing check, pose frames in, clock probes, vibrations and status out.

use crate::clock;
use crate::controls::Mapper;
use crate::pairing::{Credentials, Refusal};
use crate::protocol::{DecodeError, PageMsg, ServerMsg, decode_frame};
use crate::server::Inner;
use axum::extract::ws::{CloseFrame, Message, WebSocket};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::sync::Notify;
use unibidex_core::{Arm, Nanos, Sample};

/// Largest accepted text message, bytes.
pub const MAX_TEXT_BYTES: usize = 1024;

fn text(m: &ServerMsg) -> Message {
    Message::Text(serde_json::to_string(m).unwrap_or_default().into())
}

async fn refuse(mut socket: WebSocket, code: u16, r: &str, reason: &str) {
    let _ = socket
        .send(text(&ServerMsg::Refused {
            code: r.to_string(),
            reason: reason.to_string(),
        }))
        .await;
    let _ = socket
        .send(Message::Close(Some(CloseFrame {
            code,
            reason: r.to_string().into(),
        })))
        .await;
}

/// Runs one WebSocket connection to completion.
pub async fn run(socket: WebSocket, creds: Credentials, inner: Arc<Inner>) {
    let admitted = match inner.pairing.lock() {
        Ok(mut p) => p.admit(&creds),
        Err(_) => Err(Refusal::Token),
    };
    let (id, key) = match admitted {
        Ok(v) => v,
        Err(r) => {
            inner.with_stats(|s| s.snapshot.refused += 1);
            tracing::warn!(code = r.code(), "refused a page: {}", r.reason());
            let close = if r == Refusal::Token { 4001 } else { 4009 };
            refuse(socket, close, r.code(), r.reason()).await;
            return;
        }
    };
    let kick = Arc::new(Notify::new());
    if let Ok(mut k) = inner.kick.lock() {
        *k = Some((id, kick.clone()));
    }
    tracing::info!(conn = id, "operator page connected");
    inner.with_stats(|s| {
        s.snapshot.connections += 1;
        s.snapshot.connected = true;
        s.reset_link();
    });
    inner.shared.connected.store(true, Ordering::Release);
    let taken_over = serve(socket, &inner, &key, &kick).await;
    if let Ok(mut p) = inner.pairing.lock() {
        p.release(id);
    }
    if let Ok(mut k) = inner.kick.lock()
        && k.as_ref().is_some_and(|(i, _)| *i == id)
    {
        *k = None;
    }
    // The operator is gone: publish a dropout (last poses kept, untracked, disengaged).
    let mut s = inner.shared.latest.load().sample;
    for arm in Arm::BOTH {
        s.arms.get_mut(arm).tracked = false;
        s.arms.get_mut(arm).engaged = false;
    }
    s.buttons = Default::default();
    inner.shared.publish(s, clock::now());
    inner.shared.connected.store(false, Ordering::Release);
    inner.with_stats(|st| {
        st.snapshot.connected = false;
        st.snapshot.mode = "none".into();
    });
    tracing::info!(conn = id, taken_over, "operator page disconnected");
}

struct Link {
    mapper: Mapper,
    sample: Sample,
    last_seq: Option<u32>,
    last_rx: Option<Nanos>,
    dropout_sent: bool,
    sent_buzz: [u64; 2],
}

async fn serve(mut socket: WebSocket, inner: &Arc<Inner>, key: &str, kick: &Notify) -> bool {
    let welcome = ServerMsg::Welcome {
        session: key.to_string(),
        controls: inner.controls.describe(),
    };
    if socket.send(text(&welcome)).await.is_err() {
        return false;
    }
    let mut link = Link {
        mapper: Mapper::new(inner.controls.clone()),
        sample: inner.shared.latest.load().sample,
        last_seq: None,
        last_rx: None,
        dropout_sent: false,
        sent_buzz: [
            inner.shared.haptics.left.id.load(Ordering::Acquire),
            inner.shared.haptics.right.id.load(Ordering::Acquire),
        ],
    };
    for arm in Arm::BOTH {
        link.sample.arms.get_mut(arm).tracked = false;
        link.sample.arms.get_mut(arm).engaged = false;
    }
    let mut tick = tokio::time::interval(Duration::from_millis(5));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut n: u64 = 0;
    loop {
        tokio::select! {
            m = socket.recv() => {
                match m {
                    Some(Ok(Message::Binary(b))) => on_frame(&b, inner, &mut link),
                    Some(Ok(Message::Text(t))) => {
                        if let Some(reply) = on_text(t.as_str(), inner)
                            && socket.send(text(&reply)).await.is_err()
                        {
                            return false;
                        }
                    }
                    Some(Ok(Message::Close(_))) | None => return false,
                    Some(Ok(_)) => {}
                    Some(Err(e)) => {
                        // Capacity errors (a message over the transport limit) end the connection.
                        inner.with_stats(|s| s.snapshot.dropped.oversized += 1);
                        tracing::warn!("WebSocket error: {e}");
                        return false;
                    }
                }
            }
            _ = kick.notified() => {
                refuse(socket, 4010, "taken_over",
                    "Control was handed over to another operator by the server.").await;
                return true;
            }
            _ = tick.tick() => {
                n += 1;
                for arm in Arm::BOTH {
                    let slot = inner.shared.haptics.get(arm);
                    let id = slot.id.load(Ordering::Acquire);
                    if id != link.sent_buzz[arm.index()] {
                        link.sent_buzz[arm.index()] = id;
                        let m = ServerMsg::Buzz {
                            hand: arm,
                            intensity: f32::from_bits(slot.intensity.load(Ordering::Relaxed)),
                            ms: slot.ms.load(Ordering::Relaxed),
                            id,
                        };
                        if socket.send(text(&m)).await.is_err() {
                            return false;
                        }
                        inner.with_stats(|s| s.snapshot.buzz_sent += 1);
                    }
                }
                if n % 100 == 1 {
                    let m = ServerMsg::Ping { s: clock::now().0 };
                    if socket.send(text(&m)).await.is_err() {
                        return false;
                    }
                }
                if n % 40 == 2 {
                    let m = inner.status_msg();
                    if socket.send(text(&m)).await.is_err() {
                        return false;
                    }
                }
                check_stale(inner, &mut link);
            }
        }
    }
}

fn check_stale(inner: &Inner, link: &mut Link) {
    let Some(rx) = link.last_rx else { return };
    if link.dropout_sent || clock::now().saturating_sub(rx).0 < inner.shared.stale_ns {
        return;
    }
    link.dropout_sent = true;
    for arm in Arm::BOTH {
        link.sample.arms.get_mut(arm).tracked = false;
        link.sample.arms.get_mut(arm).engaged = false;
    }
    link.sample.buttons = Default::default();
    link.mapper.reset();
    inner.shared.publish(link.sample, clock::now());
    tracing::warn!(
        "no pose from the page for {} ms: dropout",
        inner.shared.stale_ns / 1_000_000
    );
}

fn on_frame(b: &[u8], inner: &Inner, link: &mut Link) {
    let rx = clock::now();
    if b.len() > inner.max_message_bytes {
        inner.with_stats(|s| s.snapshot.dropped.oversized += 1);
        return;
    }
    let frame = match decode_frame(b) {
        Ok(f) => f,
        Err(e) => {
            inner.with_stats(|s| match e {
                DecodeError::Oversized(_) => s.snapshot.dropped.oversized += 1,
                _ => s.snapshot.dropped.malformed += 1,
            });
            tracing::debug!("dropped a pose frame: {e}");
            return;
        }
    };
    if link.last_seq.is_some_and(|last| frame.seq <= last) {
        inner.with_stats(|s| s.snapshot.dropped.out_of_order += 1);
        return;
    }
    link.last_seq = Some(frame.seq);
    let was = [
        link.sample.arms.left.tracked,
        link.sample.arms.right.tracked,
    ];
    let edges = link.mapper.apply(&frame, &mut link.sample);
    let stats_age = inner.with_stats(|s| s.clock.to_server_ns(frame.t_ms));
    // Stamp with the XR frame time on the server clock when the clocks are synchronised.
    link.sample.stamp = match stats_age {
        Some(t) if t.is_finite() && t > 0.0 && t <= rx.0 as f64 => Nanos(t as u64),
        _ => rx,
    };
    if edges.record_toggle {
        inner.shared.recording.fetch_xor(true, Ordering::AcqRel);
    }
    if edges.discard {
        inner.shared.recording.store(false, Ordering::Release);
    }
    if edges.estop {
        tracing::warn!("emergency stop gesture from the operator");
    }
    inner.shared.publish(link.sample, rx);
    link.dropout_sent = false;
    let prev_rx = link.last_rx.replace(rx);
    inner.with_stats(|s| {
        s.snapshot.frames += 1;
        s.last_rx = Some(rx);
        if let Some(p) = prev_rx {
            s.intervals.push(rx.saturating_sub(p).0 as f64 / 1e6);
        }
        if let Some(t) = stats_age {
            s.ages.push((rx.0 as f64 - t) / 1e6);
        }
        s.snapshot.mode = if frame.desktop {
            "desktop".into()
        } else if s.snapshot.mode == "desktop" || s.snapshot.mode == "none" {
            "immersive".into()
        } else {
            std::mem::take(&mut s.snapshot.mode)
        };
        for arm in Arm::BOTH {
            let a = link.sample.arms.get(arm);
            let h = match arm {
                Arm::Left => &mut s.snapshot.left,
                Arm::Right => &mut s.snapshot.right,
            };
            h.tracked = a.tracked;
            h.engaged = a.engaged;
            h.gripper = a.gripper;
            let t = a.pose.translation.vector;
            h.pos = [t.x, t.y, t.z];
            if a.tracked {
                h.tracked_frames += 1;
            } else if was[arm.index()] {
                h.dropouts += 1;
            }
        }
    });
}

fn on_text(t: &str, inner: &Inner) -> Option<ServerMsg> {
    if t.len() > MAX_TEXT_BYTES {
        inner.with_stats(|s| s.snapshot.dropped.oversized += 1);
        return None;
    }
    let m: PageMsg = match serde_json::from_str(t) {
        Ok(m) => m,
        Err(_) => {
            inner.with_stats(|s| s.snapshot.dropped.malformed += 1);
            return None;
        }
    };
    match m {
        PageMsg::Hello { mode, ua } => {
            tracing::info!(%mode, %ua, "page hello");
            inner.with_stats(|s| s.snapshot.mode = mode.chars().take(32).collect());
        }
        PageMsg::Mode { mode } => {
            inner.with_stats(|s| s.snapshot.mode = mode.chars().take(32).collect());
        }
        PageMsg::Pong { s, c } => {
            let rx = clock::now().0;
            inner.with_stats(|st| {
                st.snapshot.rtt_ms = st.clock.record(s, c, rx).or(st.snapshot.rtt_ms)
            });
        }
        PageMsg::HapticAck { hand, id, ok } => {
            let slot = inner.shared.haptics.get(hand);
            slot.acked_ok.store(ok, Ordering::Relaxed);
            slot.acked.store(id, Ordering::Release);
            if ok {
                inner.with_stats(|s| s.snapshot.buzz_played += 1);
            }
        }
    }
    None
}
