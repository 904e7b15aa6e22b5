//! Admission of WebSocket upgrades: a connection flood from one address is turned away before
//! any socket is opened, the number of open sockets is bounded, and refusals are logged without
//! flooding the log.
//!
//! - Each peer address has a token bucket of [`UPGRADES_PER_S`] upgrade attempts per second with
//!   a burst of [`UPGRADE_BURST`]: a page that reconnects (a headset waking up, a reload) never
//!   meets it; a script hammering the endpoint gets `429 Too Many Requests`.
//! - At most [`MAX_SOCKETS`] WebSockets are open at once (one operator, plus pages being
//!   refused or taken over); more get `503 Service Unavailable`.
//! - A refusal is logged with its address at most once a second per address; the next line says
//!   how many were not logged in between. Every refusal is counted in the link statistics
//!   (`refused`).
//!
//! None of this runs on the control thread: it is the server's own task, and a mutex over a
//! small map is fine there. The map is bounded ([`MAX_TRACKED`] addresses; the idlest are
//! forgotten first).

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Sustained WebSocket upgrade attempts per second from one address.
pub const UPGRADES_PER_S: f64 = 5.0;
/// Upgrade attempts one address may make at once.
pub const UPGRADE_BURST: f64 = 20.0;
/// WebSockets open at once, all addresses together.
pub const MAX_SOCKETS: usize = 32;
/// Addresses whose buckets are kept.
pub const MAX_TRACKED: usize = 4096;
/// Refusals of one address logged at most this often.
const LOG_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug, Clone, Copy)]
struct Peer {
    tokens: f64,
    refill: Instant,
    last_log: Option<Instant>,
    unlogged: u64,
}

/// Why an upgrade was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The address is over its upgrade rate.
    Rate,
    /// Too many sockets are open.
    Sockets,
}

/// The admission state of a server.
#[derive(Debug, Default)]
pub struct Admission {
    peers: Mutex<HashMap<IpAddr, Peer>>,
    open: AtomicUsize,
}

/// An open WebSocket: counted until dropped.
#[derive(Debug)]
pub struct SocketSlot<'a> {
    admission: &'a Admission,
}

impl Drop for SocketSlot<'_> {
    fn drop(&mut self) {
        self.admission.open.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Admission {
    /// Takes one upgrade attempt of `ip` at `now` from its bucket.
    pub fn admit(&self, ip: IpAddr, now: Instant) -> Result<(), Refusal> {
        let mut peers = match self.peers.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        if peers.len() >= MAX_TRACKED && !peers.contains_key(&ip) {
            // Forget the address that has waited longest since its last attempt.
            if let Some(oldest) = peers.iter().min_by_key(|(_, p)| p.refill).map(|(k, _)| *k) {
                peers.remove(&oldest);
            }
        }
        let p = peers.entry(ip).or_insert(Peer {
            tokens: UPGRADE_BURST,
            refill: now,
            last_log: None,
            unlogged: 0,
        });
        let dt = now.saturating_duration_since(p.refill).as_secs_f64();
        p.tokens = (p.tokens + dt * UPGRADES_PER_S).min(UPGRADE_BURST);
        p.refill = now;
        if p.tokens < 1.0 {
            return Err(Refusal::Rate);
        }
        p.tokens -= 1.0;
        if self.open.load(Ordering::Acquire) >= MAX_SOCKETS {
            return Err(Refusal::Sockets);
        }
        Ok(())
    }

    /// Counts an open WebSocket until the returned slot is dropped.
    pub fn open(&self) -> SocketSlot<'_> {
        self.open.fetch_add(1, Ordering::AcqRel);
        SocketSlot { admission: self }
    }

    /// WebSockets open now.
    pub fn open_sockets(&self) -> usize {
        self.open.load(Ordering::Acquire)
    }

    /// Whether a refusal of `ip` at `now` should be logged: `Some(n)` with the refusals of that
    /// address not logged since the last line, or `None` to stay quiet (counted for the next
    /// line).
    pub fn should_log(&self, ip: IpAddr, now: Instant) -> Option<u64> {
        let mut peers = match self.peers.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        let Some(p) = peers.get_mut(&ip) else {
            // Not tracked (evicted): log it.
            return Some(0);
        };
        match p.last_log {
            Some(t) if now.saturating_duration_since(t) < LOG_EVERY => {
                p.unlogged += 1;
                None
            }
            _ => {
                p.last_log = Some(now);
                Some(std::mem::take(&mut p.unlogged))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(last: u8) -> IpAddr {
        IpAddr::from([192, 168, 1, last])
    }

    #[test]
    fn a_burst_then_the_sustained_rate() {
        let a = Admission::default();
        let t0 = Instant::now();
        let ok = (0..100).filter(|_| a.admit(ip(2), t0).is_ok()).count();
        assert_eq!(ok, UPGRADE_BURST as usize);
        assert_eq!(a.admit(ip(2), t0), Err(Refusal::Rate));
        // Another address is not affected.
        assert!(a.admit(ip(3), t0).is_ok());
        // One second later: five more.
        let t1 = t0 + Duration::from_secs(1);
        let ok = (0..100).filter(|_| a.admit(ip(2), t1).is_ok()).count();
        assert_eq!(ok, UPGRADES_PER_S as usize);
    }

    #[test]
    fn open_sockets_are_bounded_and_released() {
        let a = Admission::default();
        let t = Instant::now();
        let mut slots = Vec::new();
        for i in 0..MAX_SOCKETS {
            let peer = ip((i % 200) as u8);
            assert!(a.admit(peer, t).is_ok(), "socket {i}");
            slots.push(a.open());
        }
        assert_eq!(a.admit(ip(250), t), Err(Refusal::Sockets));
        slots.pop();
        assert!(a.admit(ip(250), t).is_ok());
        drop(slots);
        assert_eq!(a.open_sockets(), 0);
    }

    #[test]
    fn refusals_are_logged_once_a_second_with_the_count_between() {
        let a = Admission::default();
        let t0 = Instant::now();
        let _ = a.admit(ip(9), t0);
        assert_eq!(a.should_log(ip(9), t0), Some(0));
        for k in 1..=10 {
            assert_eq!(
                a.should_log(ip(9), t0 + Duration::from_millis(k * 50)),
                None
            );
        }
        assert_eq!(
            a.should_log(ip(9), t0 + Duration::from_millis(1100)),
            Some(10)
        );
    }

    #[test]
    fn the_map_stays_bounded() {
        let a = Admission::default();
        let t = Instant::now();
        for i in 0..(MAX_TRACKED as u32 + 100) {
            let peer = IpAddr::from(std::net::Ipv4Addr::from(0x0a00_0000 + i));
            let _ = a.admit(peer, t + Duration::from_micros(u64::from(i)));
        }
        assert!(a.peers.lock().map(|p| p.len()).unwrap_or(0) <= MAX_TRACKED);
    }
}
