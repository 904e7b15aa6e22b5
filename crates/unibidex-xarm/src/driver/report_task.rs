//! The report thread: reads the pushed report frames and publishes joint states.

use super::arm::ArmShared;
use crate::codec::{ReportKind, decode_report, report_frame_len};
use std::io::{ErrorKind, Read};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Reads one frame of `kind` from `addr` (for status tools).
pub fn read_one_report(
    addr: SocketAddr,
    kind: ReportKind,
    timeout: Duration,
) -> Result<crate::codec::Report, super::XarmError> {
    let mut s = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|source| super::XarmError::Connect { addr, source })?;
    s.set_read_timeout(Some(timeout))?;
    let mut buf = [0u8; 1024];
    let size = kind.size();
    s.read_exact(&mut buf[..size])?;
    Ok(decode_report(kind, &buf[..size])?)
}

pub(crate) fn run(sh: &ArmShared, addr: SocketAddr, kind: ReportKind) {
    let mut backoff = sh.opts.backoff_initial;
    while !sh.shutdown.load(Ordering::Relaxed) {
        match TcpStream::connect_timeout(&addr, sh.opts.connect_timeout) {
            Ok(s) => {
                backoff = sh.opts.backoff_initial;
                tracing::debug!(arm = sh.name, %addr, "report socket connected");
                read_stream(sh, s, kind);
                sh.report_online.store(false, Ordering::Relaxed);
                if !sh.shutdown.load(Ordering::Relaxed) {
                    tracing::warn!(arm = sh.name, %addr, "report socket lost; reconnecting");
                }
            }
            Err(e) => {
                tracing::debug!(arm = sh.name, %addr, error = %e, "report connect failed");
            }
        }
        sleep_unless_shutdown(sh, backoff);
        backoff = (backoff * 2).min(sh.opts.backoff_max);
    }
}

fn sleep_unless_shutdown(sh: &ArmShared, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end && !sh.shutdown.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(10).min(end - Instant::now()));
    }
}

fn read_stream(sh: &ArmShared, mut s: TcpStream, kind: ReportKind) {
    // Three report periods of silence (at least 0.5 s) is a lost stream.
    let silence = Duration::from_secs_f64((3.0 / kind.rate_hz()).max(0.5));
    let _ = s.set_read_timeout(Some(Duration::from_millis(50)));
    let size = kind.size();
    let mut buf = [0u8; 2048];
    let mut have = 0usize;
    let mut last_frame = Instant::now();
    let mut prev: Option<(Instant, [f32; 7])> = None;
    while !sh.shutdown.load(Ordering::Relaxed) {
        let read;
        match s.read(&mut buf[have..]) {
            Ok(0) => return,
            Ok(n) => {
                read = unibidex_core::monotonic_now();
                have += n;
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                if last_frame.elapsed() > silence {
                    tracing::warn!(arm = sh.name, "report stream silent");
                    return;
                }
                continue;
            }
            Err(_) => return,
        }
        while let Some(len) = report_frame_len(&buf[..have]) {
            if len != size {
                sh.bad_reports.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    arm = sh.name,
                    len,
                    expected = size,
                    "bad report length; resync"
                );
                return;
            }
            if have < len {
                break;
            }
            let now = Instant::now();
            match decode_report(kind, &buf[..len]) {
                Ok(r) => {
                    last_frame = now;
                    let dq = match (r.dq, prev) {
                        (Some(dq), _) => dq,
                        (None, Some((t0, q0))) => {
                            let dt = (now - t0).as_secs_f32().max(1e-4);
                            std::array::from_fn(|i| (r.q[i] - q0[i]) / dt)
                        }
                        (None, None) => [0.0; 7],
                    };
                    prev = Some((now, r.q));
                    sh.publish_report(&r, &dq, read);
                }
                Err(e) => {
                    sh.bad_reports.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(arm = sh.name, error = %e, "undecodable report frame");
                }
            }
            buf.copy_within(len..have, 0);
            have -= len;
        }
    }
}
