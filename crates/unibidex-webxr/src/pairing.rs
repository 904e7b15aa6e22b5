//! Pairing: a one-time token admits one operator; a session key lets that operator's page
//! reconnect; a second operator is refused until the server hands over control.

use rand::RngCore;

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
}

impl Refusal {
    /// Code sent to the page.
    pub fn code(self) -> &'static str {
        match self {
            Refusal::Token => "token",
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
    /// A pairing with the given one-time token.
    pub fn new(token: String) -> Self {
        Self {
            token: Some(token),
            used_token: None,
            session: None,
            active: None,
            next_conn: 1,
        }
    }

    /// The token a new operator must present, if pairing is open.
    pub fn token(&self) -> Option<&str> {
        self.token.as_deref()
    }

    /// Admits or refuses a connection. On success returns the connection id and the session key.
    pub fn admit(&mut self, c: &Credentials) -> Result<(u64, String), Refusal> {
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
}
