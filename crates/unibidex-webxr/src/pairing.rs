//! Pairing: a one-time token admits one operator; a session key lets that operator's page
//! reconnect; a second operator is refused until the server hands over control. A token that
//! is not used within its time to live expires; the server then hands out a new one on a
//! takeover.

use rand::RngCore;
use std::time::{Duration, Instant};

/// Why a page was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No valid token or session key.
    Token,
    /// The token was already used by the operator in control.
    Used,
    /// The token was already used; its operator is not connected right now.
    UsedIdle,
    /// Another page of this operator is streaming.
    Busy,
    /// The token expired before anyone paired with it.
    Expired,
}

impl Refusal {
    /// Code sent to the page.
    pub fn code(self) -> &'static str {
        match self {
            Refusal::Token => "token",
            Refusal::Expired => "expired",
            Refusal::UsedIdle => "used",
            Refusal::Used | Refusal::Busy => "busy",
        }
    }

    /// Message for the operator.
    pub fn reason(self) -> &'static str {
        match self {
            Refusal::Token => {
                "This page has no valid pairing token. Open the URL (or scan the QR code) that the \
                 unibidex server printed."
            }
            Refusal::Used => {
                "Another operator is in control: this pairing link was already used. Only one \
                 operator at a time; the server can hand over control with `unibidex vr takeover`."
            }
            Refusal::UsedIdle => {
                "This pairing link was already used (a link pairs one page, once). The paired \
                 operator's page reconnects by itself; for a new operator, hand over control on \
                 the server with `unibidex vr takeover`."
            }
            Refusal::Expired => {
                "This pairing link expired unused. On the server, `unibidex vr takeover` opens \
                 pairing with a new link."
            }
            Refusal::Busy => {
                "Another page is already streaming for this operator. Close it first, or hand over \
                 control on the server with `unibidex vr takeover`."
            }
        }
    }
}

/// What a connection presented.
#[derive(Debug, Clone, Default)]
pub struct Credentials {
    /// `?token=` of the page URL.
    pub token: Option<String>,
    /// Session key from an earlier welcome.
    pub session: Option<String>,
}

/// The pairing state machine (guarded by a mutex in the server; touched only on connect,
/// disconnect and takeover, never by the control loop).
#[derive(Debug)]
pub struct Pairing {
    token: Option<String>,
    /// When the open token was issued.
    issued: Instant,
    /// How long an unused token stays valid (`None`: until used).
    ttl: Option<Duration>,
    expired_token: Option<String>,
    used_token: Option<String>,
    session: Option<String>,
    active: Option<u64>,
    next_conn: u64,
}

/// A random URL-safe secret of `n` bytes (hex).
pub fn random_secret(n: usize) -> String {
    let mut b = vec![0u8; n];
    rand::rng().fill_bytes(&mut b);
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn same(a: &str, b: &str) -> bool {
    // Constant-time comparison of equal-length secrets.
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

impl Pairing {
    /// A pairing with the given one-time token, valid until used.
    pub fn new(token: String) -> Self {
        Self::with_ttl(token, None)
    }

    /// A pairing with the given one-time token, which expires `ttl` after it was issued unless
    /// used (`None`: never).
    pub fn with_ttl(token: String, ttl: Option<Duration>) -> Self {
        Self {
            token: Some(token),
            issued: Instant::now(),
            ttl,
            expired_token: None,
            used_token: None,
            session: None,
            active: None,
            next_conn: 1,
        }
    }

    /// The token a new operator must present, if pairing is open (and the token has not expired).
    pub fn token(&self) -> Option<&str> {
        if self.is_expired(Instant::now()) {
            return None;
        }
        self.token.as_deref()
    }

    fn is_expired(&self, now: Instant) -> bool {
        self.token.is_some()
            && self
                .ttl
                .is_some_and(|ttl| now.saturating_duration_since(self.issued) >= ttl)
    }

    /// Retires the open token if its time to live has passed at `now`; returns `true` when it
    /// did (once per token).
    pub fn expire(&mut self, now: Instant) -> bool {
        if self.is_expired(now) {
            self.expired_token = self.token.take();
            true
        } else {
            false
        }
    }

    /// When the open token expires, if it does.
    pub fn expires_at(&self) -> Option<Instant> {
        self.token.as_ref()?;
        self.ttl.map(|ttl| self.issued + ttl)
    }

    /// Admits or refuses a connection. On success returns the connection id and the session key.
    pub fn admit(&mut self, c: &Credentials) -> Result<(u64, String), Refusal> {
        self.admit_at(c, Instant::now())
    }

    /// [`Pairing::admit`] at time `now`.
    pub fn admit_at(&mut self, c: &Credentials, now: Instant) -> Result<(u64, String), Refusal> {
        self.expire(now);
        let matches = |a: &Option<String>, b: &Option<String>| match (a, b) {
            (Some(a), Some(b)) => same(a, b),
            _ => false,
        };
        if matches(&c.session, &self.session) {
            if self.active.is_some() {
                return Err(Refusal::Busy);
            }
            let key = self.session.clone().unwrap_or_default();
            return Ok((self.activate(), key));
        }
        if matches(&c.token, &self.token) {
            if self.active.is_some() {
                return Err(Refusal::Busy);
            }
            self.used_token = self.token.take();
            let key = random_secret(16);
            self.session = Some(key.clone());
            return Ok((self.activate(), key));
        }
        if matches(&c.token, &self.used_token) {
            return Err(if self.active.is_some() {
                Refusal::Used
            } else {
                Refusal::UsedIdle
            });
        }
        if matches(&c.token, &self.expired_token) {
            return Err(Refusal::Expired);
        }
        Err(Refusal::Token)
    }

    fn activate(&mut self) -> u64 {
        let id = self.next_conn;
        self.next_conn += 1;
        self.active = Some(id);
        id
    }

    /// Marks connection `id` as gone (its operator stays paired and may reconnect).
    pub fn release(&mut self, id: u64) {
        if self.active == Some(id) {
            self.active = None;
        }
    }

    /// The connection currently streaming.
    pub fn active(&self) -> Option<u64> {
        self.active
    }

    /// Server action: revokes the current operator and opens pairing with a fresh token, which
    /// is returned. The caller disconnects the active connection.
    pub fn takeover(&mut self, token: String) -> Option<u64> {
        self.token = Some(token);
        self.issued = Instant::now();
        self.expired_token = None;
        self.used_token = None;
        self.session = None;
        self.active.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tok(t: &str) -> Credentials {
        Credentials {
            token: Some(t.into()),
            session: None,
        }
    }

    #[test]
    fn one_operator_at_a_time() {
        let mut p = Pairing::new("abc".into());
        assert_eq!(p.admit(&Credentials::default()), Err(Refusal::Token));
        assert_eq!(p.admit(&tok("abd")), Err(Refusal::Token));
        let (id, key) = p.admit(&tok("abc")).expect("paired");
        assert_eq!(p.admit(&tok("abc")), Err(Refusal::Used), "one-time token");
        let again = Credentials {
            token: None,
            session: Some(key.clone()),
        };
        assert_eq!(p.admit(&again), Err(Refusal::Busy));
        p.release(id);
        assert_eq!(p.admit(&tok("abc")), Err(Refusal::UsedIdle));
        let (id2, key2) = p.admit(&again).expect("reconnects");
        assert_eq!(key2, key);
        assert_eq!(p.takeover("new".into()), Some(id2));
        assert_eq!(p.admit(&again), Err(Refusal::Token), "old session revoked");
        assert!(p.admit(&tok("new")).is_ok());
    }

    #[test]
    fn an_unused_token_expires_and_a_takeover_issues_a_fresh_one() {
        let ttl = Duration::from_secs(600);
        let mut p = Pairing::with_ttl("abc".into(), Some(ttl));
        let t0 = p.issued;
        assert_eq!(p.expires_at(), Some(t0 + ttl));
        assert!(!p.expire(t0 + ttl - Duration::from_millis(1)));
        assert_eq!(
            p.admit_at(&tok("abc"), t0 + ttl),
            Err(Refusal::Expired),
            "expired at its time to live"
        );
        assert_eq!(p.token(), None);
        assert_eq!(p.expires_at(), None);
        assert_eq!(p.admit(&tok("abd")), Err(Refusal::Token));
        assert_eq!(p.takeover("fresh".into()), None);
        assert_eq!(
            p.admit(&tok("abc")),
            Err(Refusal::Token),
            "old token stays dead"
        );
        let (id, key) = p.admit(&tok("fresh")).expect("fresh token pairs");
        // A paired operator's session key does not expire with the token.
        let again = Credentials {
            token: None,
            session: Some(key),
        };
        p.release(id);
        assert!(p.admit_at(&again, Instant::now() + 2 * ttl).is_ok());
    }
}
