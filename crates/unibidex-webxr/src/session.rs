//! One page connection: pairing check, pose frames in, clock probes, vibrations and status out.

use crate::clock;
use crate::controls::Mapper;
use crate::pairing::{Credentials, Refusal};
use crate::protocol::{DecodeError, PageMsg, ServerMsg, TextError, decode_frame, decode_text};
use crate::server::{Inner, log_refusal};
use axum::extract::ws::{CloseFrame, Message, WebSocket};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::sync::Notify;
use unibidex_core::{Arm, Nanos, Sample};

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

/// A token bucket: `rate` per second sustained, `2 × rate` at once.
#[derive(Debug)]
struct Bucket {
    level: f64,
    rate: f64,
    last: tokio::time::Instant,
}

impl Bucket {
    fn new(rate: f64) -> Self {
        Self {
            level: 2.0 * rate,
            rate,
            last: tokio::time::Instant::now(),
        }
    }

    fn take(&mut self, n: f64, now: tokio::time::Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.level = (self.level + dt * self.rate).min(2.0 * self.rate);
        if self.level >= n {
            self.level -= n;
            true
        } else {
            false
        }
    }
}

/// The per-connection rate limits.
#[derive(Debug)]
struct RateLimit {
    messages: Bucket,
    bytes: Bucket,
}

impl RateLimit {
    fn new(l: &crate::server::Limits) -> Self {
        Self {
            messages: Bucket::new(l.messages_per_s),
            bytes: Bucket::new(l.bytes_per_s),
        }
    }

    /// Accounts one message of `len` bytes; `Err` names the limit it broke.
    fn admit(&mut self, len: usize, l: &crate::server::Limits) -> Result<(), String> {
        let now = tokio::time::Instant::now();
        if !self.messages.take(1.0, now) {
            return Err(format!("over {} messages/s", l.messages_per_s));
        }
        if !self.bytes.take(len as f64, now) {
            return Err(format!("over {} bytes/s", l.bytes_per_s));
        }
        Ok(())
    }
}

fn message_len(m: &Message) -> usize {
    match m {
        Message::Text(t) => t.len(),
        Message::Binary(b) => b.len(),
        Message::Ping(b) | Message::Pong(b) => b.len(),
        Message::Close(_) => 0,
    }
}

/// Closes a connection that broke a limit, with the reason logged (with the peer's address).
async fn close_for(mut socket: WebSocket, inner: &Inner, peer: SocketAddr, code: u16, why: &str) {
    inner.with_stats(|s| s.snapshot.limit_closes += 1);
    tracing::warn!(peer = %peer, code, "closed the operator connection: {why}");
    let _ = socket
        .send(Message::Close(Some(CloseFrame {
            code,
            reason: why.chars().take(120).collect::<String>().into(),
        })))
        .await;
}

/// Runs one WebSocket connection to completion.
pub async fn run(socket: WebSocket, creds: Credentials, inner: Arc<Inner>, peer: SocketAddr) {
    let admitted = match inner.pairing.lock() {
        Ok(mut p) => p.admit(&creds),
        Err(_) => Err(Refusal::Token),
    };
    let (id, key) = match admitted {
        Ok(v) => v,
        Err(r) => {
            log_refusal(
                &inner,
                peer,
                &format!("pairing ({}): {}", r.code(), r.reason()),
            );
            let close = if matches!(r, Refusal::Token | Refusal::Expired) {
                4001
            } else {
                4009
            };
            refuse(socket, close, r.code(), r.reason()).await;
            return;
        }
    };
    let kick = Arc::new(Notify::new());
    if let Ok(mut k) = inner.kick.lock() {
        *k = Some((id, kick.clone()));
    }
    tracing::info!(conn = id, peer = %peer, "operator page connected");
    inner.with_stats(|s| {
        s.snapshot.connections += 1;
        s.snapshot.connected = true;
        s.reset_link();
    });
    // A new page has a new clock: its offset is unknown until its first probe returns.
    inner
        .shared
        .clock_uncertainty_ns
        .store(0, Ordering::Relaxed);
    inner.shared.connected.store(true, Ordering::Release);
    let taken_over = serve(socket, &inner, &key, &kick, peer).await;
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

async fn serve(
    mut socket: WebSocket,
    inner: &Arc<Inner>,
    key: &str,
    kick: &Notify,
    peer: SocketAddr,
) -> bool {
    let mut rate = RateLimit::new(&inner.limits);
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
                if let Some(Ok(msg)) = &m
                    && let Err(why) = rate.admit(message_len(msg), &inner.limits)
                {
                    close_for(socket, inner, peer, 1008, &format!("rate limit: {why}")).await;
                    return false;
                }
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
                        // Capacity errors (a message over the hard limit) end the connection.
                        inner.with_stats(|s| s.snapshot.dropped.oversized += 1);
                        let why = format!(
                            "WebSocket error (messages are limited to {} bytes): {e}",
                            inner.limits.hard_message_bytes
                        );
                        close_for(socket, inner, peer, 1009, &why).await;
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
        inner.shared.parse_errors.fetch_add(1, Ordering::Relaxed);
        return;
    }
    let frame = match decode_frame(b) {
        Ok(f) => f,
        Err(e) => {
            inner.shared.parse_errors.fetch_add(1, Ordering::Relaxed);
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
        inner.shared.out_of_order.fetch_add(1, Ordering::Relaxed);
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
    let m = match decode_text(t) {
        Ok(m) => m,
        Err(TextError::Oversized(_)) => {
            inner.with_stats(|s| s.snapshot.dropped.oversized += 1);
            inner.shared.parse_errors.fetch_add(1, Ordering::Relaxed);
            return None;
        }
        Err(_) => {
            inner.with_stats(|s| s.snapshot.dropped.malformed += 1);
            inner.shared.parse_errors.fetch_add(1, Ordering::Relaxed);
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
            let best = inner.with_stats(|st| {
                st.snapshot.rtt_ms = st.clock.record(s, c, rx).or(st.snapshot.rtt_ms);
                st.clock.best_rtt_ns()
            });
            if let Some(b) = best {
                let half = (b / 2.0).round() as u64;
                inner
                    .shared
                    .clock_uncertainty_ns
                    .store(half.max(1), Ordering::Relaxed);
            }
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
