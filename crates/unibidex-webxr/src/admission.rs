//! Admission at the VR endpoint: a flood from one address is turned away as early as possible,
//! what a flood can hold open is bounded, and refusals are logged without flooding the log.
//!
//! Three stages, each with a token bucket per peer address:
//!
//! - **TCP connections** ([`Admission::connect`]): [`CONNECTIONS_PER_S`] new connections a
//!   second with a burst of [`CONNECTION_BURST`]; at most [`MAX_CONNECTIONS_PER_ADDRESS`] open
//!   from one address and [`MAX_CONNECTIONS`] in all. A refused connection is closed before a
//!   TLS handshake or an HTTP request is read. A TLS handshake must finish within
//!   [`HANDSHAKE_TIMEOUT`] and a request's headers arrive within [`HEADER_TIMEOUT`], so a peer
//!   that opens connections and sends nothing (or a byte at a time) holds them only that long.
//! - **Page requests** ([`Admission::admit_request`]): [`REQUESTS_PER_S`] a second, burst
//!   [`REQUEST_BURST`] (a page load is three requests); beyond, `429 Too Many Requests`.
//! - **WebSocket upgrades** ([`Admission::admit`]): [`UPGRADES_PER_S`] a second, burst
//!   [`UPGRADE_BURST`] (a page that reconnects — a headset waking up, a reload — never meets
//!   it; a script guessing tokens gets `429`), and at most [`MAX_SOCKETS`] WebSockets open at
//!   once (`503` beyond).
//!
//! A refusal is logged with its address at most once a second per address; the next line says
//! how many were not logged in between. Every refusal is counted in the link statistics
//! (`refused`).
//!
//! What this cannot do: tell many addresses apart from many attackers. A flood from many
//! addresses together can still fill [`MAX_CONNECTIONS`] (and the WebSocket slots), which keeps
//! a new page from connecting while it lasts, but bounds what the server spends on it.
//!
//! None of this runs on the control thread: it is the server's own task, and a mutex over a
//! small map is fine there. The maps are bounded ([`MAX_TRACKED`] addresses; the idlest are
//! forgotten first).

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Sustained WebSocket upgrade attempts per second from one address.
pub const UPGRADES_PER_S: f64 = 5.0;
/// Upgrade attempts one address may make at once.
pub const UPGRADE_BURST: f64 = 20.0;
/// WebSockets open at once, all addresses together.
pub const MAX_SOCKETS: usize = 32;
/// Sustained new TCP connections per second from one address.
pub const CONNECTIONS_PER_S: f64 = 30.0;
/// New TCP connections one address may open at once.
pub const CONNECTION_BURST: f64 = 100.0;
/// TCP connections open at once from one address.
pub const MAX_CONNECTIONS_PER_ADDRESS: usize = 24;
/// TCP connections open at once, all addresses together.
pub const MAX_CONNECTIONS: usize = 128;
/// Sustained HTTP requests per second from one address (the page, its script, the socket).
pub const REQUESTS_PER_S: f64 = 20.0;
/// HTTP requests one address may make at once.
pub const REQUEST_BURST: f64 = 100.0;
/// A TLS handshake not finished by then closes the connection.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// A request whose headers have not all arrived by then closes the connection.
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(5);
/// Addresses whose buckets are kept, per stage.
pub const MAX_TRACKED: usize = 4096;
/// Refusals of one address logged at most this often.
const LOG_EVERY: Duration = Duration::from_secs(1);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

#[derive(Debug, Clone, Copy)]
struct Peer {
    tokens: f64,
    refill: Instant,
}

/// A token bucket per peer address, bounded in the number of addresses it remembers.
#[derive(Debug)]
struct Buckets {
    per_s: f64,
    burst: f64,
    peers: Mutex<HashMap<IpAddr, Peer>>,
}

impl Buckets {
    fn new(per_s: f64, burst: f64) -> Self {
        Buckets {
            per_s,
            burst,
            peers: Mutex::new(HashMap::new()),
        }
    }

    /// Takes one token of `ip` at `now`; `false` when its bucket is empty.
    fn take(&self, ip: IpAddr, now: Instant) -> bool {
        let mut peers = lock(&self.peers);
        if peers.len() >= MAX_TRACKED && !peers.contains_key(&ip) {
            // Forget the address that has waited longest since its last attempt.
            if let Some(oldest) = peers.iter().min_by_key(|(_, p)| p.refill).map(|(k, _)| *k) {
                peers.remove(&oldest);
            }
        }
        let p = peers.entry(ip).or_insert(Peer {
            tokens: self.burst,
            refill: now,
        });
        let dt = now.saturating_duration_since(p.refill).as_secs_f64();
        p.tokens = (p.tokens + dt * self.per_s).min(self.burst);
        p.refill = now;
        if p.tokens < 1.0 {
            return false;
        }
        p.tokens -= 1.0;
        true
    }

    #[cfg(test)]
    fn len(&self) -> usize {
        lock(&self.peers).len()
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct LogState {
    last: Option<Instant>,
    unlogged: u64,
}

/// Why a connection, request or upgrade was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The address is over its WebSocket upgrade rate.
    Rate,
    /// Too many WebSockets are open.
    Sockets,
    /// The address is over its rate of new TCP connections.
    ConnectionRate,
    /// The address has too many TCP connections open.
    AddressConnections,
    /// Too many TCP connections are open.
    Connections,
    /// The address is over its HTTP request rate.
    RequestRate,
}

impl Refusal {
    /// What the log says about it.
    pub fn reason(self) -> &'static str {
        match self {
            Refusal::Rate => "too many WebSocket upgrades from this address",
            Refusal::Sockets => "too many WebSockets open",
            Refusal::ConnectionRate => "too many new TCP connections from this address",
            Refusal::AddressConnections => "too many TCP connections open from this address",
            Refusal::Connections => "too many TCP connections open",
            Refusal::RequestRate => "too many HTTP requests from this address",
        }
    }
}

/// The admission state of a server.
#[derive(Debug)]
pub struct Admission {
    upgrades: Buckets,
    connections: Buckets,
    requests: Buckets,
    open_sockets: AtomicUsize,
    /// Open TCP connections per address (entries leave at zero, so at most
    /// [`MAX_CONNECTIONS`] of them) and in all.
    open_connections: Mutex<(HashMap<IpAddr, usize>, usize)>,
    logged: Mutex<HashMap<IpAddr, LogState>>,
}

impl Default for Admission {
    fn default() -> Self {
        Admission {
            upgrades: Buckets::new(UPGRADES_PER_S, UPGRADE_BURST),
            connections: Buckets::new(CONNECTIONS_PER_S, CONNECTION_BURST),
            requests: Buckets::new(REQUESTS_PER_S, REQUEST_BURST),
            open_sockets: AtomicUsize::new(0),
            open_connections: Mutex::new((HashMap::new(), 0)),
            logged: Mutex::new(HashMap::new()),
        }
    }
}

/// An open WebSocket: counted until dropped.
#[derive(Debug)]
pub struct SocketSlot<'a> {
    admission: &'a Admission,
}

impl Drop for SocketSlot<'_> {
    fn drop(&mut self) {
        self.admission.open_sockets.fetch_sub(1, Ordering::AcqRel);
    }
}

/// An open TCP connection: counted against its address and the total until dropped.
#[derive(Debug)]
pub struct ConnectionPermit {
    admission: Arc<Admission>,
    ip: IpAddr,
}

impl Drop for ConnectionPermit {
    fn drop(&mut self) {
        let mut g = lock(&self.admission.open_connections);
        let (per_ip, total) = &mut *g;
        *total = total.saturating_sub(1);
        if let Some(n) = per_ip.get_mut(&self.ip) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                per_ip.remove(&self.ip);
            }
        }
    }
}

impl Admission {
    /// Takes one WebSocket upgrade attempt of `ip` at `now` from its bucket.
    pub fn admit(&self, ip: IpAddr, now: Instant) -> Result<(), Refusal> {
        if !self.upgrades.take(ip, now) {
            return Err(Refusal::Rate);
        }
        if self.open_sockets.load(Ordering::Acquire) >= MAX_SOCKETS {
            return Err(Refusal::Sockets);
        }
        Ok(())
    }

    /// Takes one HTTP request of `ip` at `now` from its bucket.
    pub fn admit_request(&self, ip: IpAddr, now: Instant) -> Result<(), Refusal> {
        if self.requests.take(ip, now) {
            Ok(())
        } else {
            Err(Refusal::RequestRate)
        }
    }

    /// Admits a new TCP connection of `ip` at `now`: counted as open until the permit is
    /// dropped.
    pub fn connect(
        self: &Arc<Self>,
        ip: IpAddr,
        now: Instant,
    ) -> Result<ConnectionPermit, Refusal> {
        if !self.connections.take(ip, now) {
            return Err(Refusal::ConnectionRate);
        }
        let mut g = lock(&self.open_connections);
        let (per_ip, total) = &mut *g;
        if *total >= MAX_CONNECTIONS {
            return Err(Refusal::Connections);
        }
        let n = per_ip.entry(ip).or_insert(0);
        if *n >= MAX_CONNECTIONS_PER_ADDRESS {
            return Err(Refusal::AddressConnections);
        }
        *n += 1;
        *total += 1;
        Ok(ConnectionPermit {
            admission: self.clone(),
            ip,
        })
    }

    /// Counts an open WebSocket until the returned slot is dropped.
    pub fn open(&self) -> SocketSlot<'_> {
        self.open_sockets.fetch_add(1, Ordering::AcqRel);
        SocketSlot { admission: self }
    }

    /// WebSockets open now.
    pub fn open_sockets(&self) -> usize {
        self.open_sockets.load(Ordering::Acquire)
    }

    /// TCP connections open now (admitted and not yet closed).
    pub fn open_connections(&self) -> usize {
        lock(&self.open_connections).1
    }

    /// Whether a refusal of `ip` at `now` should be logged: `Some(n)` with the refusals of that
    /// address not logged since the last line, or `None` to stay quiet (counted for the next
    /// line).
    pub fn should_log(&self, ip: IpAddr, now: Instant) -> Option<u64> {
        let mut logged = lock(&self.logged);
        if logged.len() >= MAX_TRACKED && !logged.contains_key(&ip) {
            // Forget the address logged longest ago (never-logged ones first).
            if let Some(oldest) = logged.iter().min_by_key(|(_, l)| l.last).map(|(k, _)| *k) {
                logged.remove(&oldest);
            }
        }
        let l = logged.entry(ip).or_default();
        match l.last {
            Some(t) if now.saturating_duration_since(t) < LOG_EVERY => {
                l.unlogged += 1;
                None
            }
            _ => {
                l.last = Some(now);
                Some(std::mem::take(&mut l.unlogged))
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
        assert!(a.upgrades.len() <= MAX_TRACKED);
    }

    #[test]
    fn connections_are_bounded_per_address_and_in_all_and_released() {
        let a = Arc::new(Admission::default());
        let t = Instant::now();
        let mut held = Vec::new();
        for _ in 0..MAX_CONNECTIONS_PER_ADDRESS {
            held.push(a.connect(ip(5), t).expect("admitted"));
        }
        assert_eq!(
            a.connect(ip(5), t).map(|_| ()),
            Err(Refusal::AddressConnections)
        );
        // Other addresses fill the rest, then nobody gets in.
        let mut last = 10u8;
        while a.open_connections() < MAX_CONNECTIONS {
            for _ in 0..MAX_CONNECTIONS_PER_ADDRESS {
                if a.open_connections() == MAX_CONNECTIONS {
                    break;
                }
                held.push(a.connect(ip(last), t).expect("admitted"));
            }
            last += 1;
        }
        assert_eq!(a.connect(ip(200), t).map(|_| ()), Err(Refusal::Connections));
        held.truncate(held.len() - 1);
        assert!(
            a.connect(ip(200), t).is_ok(),
            "a closed connection frees its place"
        );
        drop(held);
        assert_eq!(a.open_connections(), 0);
        assert!(lock(&a.open_connections).0.is_empty());
    }

    #[test]
    fn a_connection_flood_meets_the_rate_before_the_count() {
        let a = Arc::new(Admission::default());
        let t0 = Instant::now();
        let mut refused = 0;
        for _ in 0..(CONNECTION_BURST as usize + 10) {
            match a.connect(ip(7), t0) {
                Ok(p) => drop(p),
                Err(r) => {
                    assert_eq!(r, Refusal::ConnectionRate);
                    refused += 1;
                }
            }
        }
        assert_eq!(refused, 10);
        let t1 = t0 + Duration::from_secs(1);
        let ok = (0..100).filter(|_| a.connect(ip(7), t1).is_ok()).count();
        assert_eq!(ok, CONNECTIONS_PER_S as usize);
    }

    #[test]
    fn requests_have_their_own_bucket() {
        let a = Admission::default();
        let t = Instant::now();
        let ok = (0..200)
            .filter(|_| a.admit_request(ip(4), t).is_ok())
            .count();
        assert_eq!(ok, REQUEST_BURST as usize);
        assert_eq!(a.admit_request(ip(4), t), Err(Refusal::RequestRate));
        assert!(a.admit(ip(4), t).is_ok(), "upgrades are counted apart");
    }
}
