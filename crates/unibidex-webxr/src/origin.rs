//! Checks of the `Host` and `Origin` headers of requests to the page server and the control
//! endpoint.
//!
//! * A WebSocket upgrade from a browser carries the `Origin` of the page that opened it. It is
//!   accepted when that origin is the server's own (same scheme, host and port as the request's
//!   `Host`) or one of the configured `allowed_origins`; any other origin, `null` included, is
//!   refused. An upgrade without `Origin` comes from a program, not a browser page, and is
//!   accepted (a program can send any `Origin` it likes, so refusing it would protect nothing);
//!   it still needs the pairing token.
//! * The `Host` of a WebSocket upgrade must be an IP address or `localhost` (or the host of an
//!   allowed origin): a page on another site that re-points its own DNS name at this machine
//!   (DNS rebinding) would otherwise be "same-origin" with it.
//! * The control endpoint answers only requests whose `Host` is the loopback address or
//!   `localhost`, and no request that carries an `Origin` at all (its clients are
//!   `unibidex vr …` commands, never web pages).

use crate::config::Transport;
use std::net::IpAddr;

/// An origin, `scheme://host:port`, with the host lower-cased and the default port filled in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    /// `http` or `https`.
    pub scheme: String,
    /// The host name or address (IPv6 without brackets).
    pub host: String,
    /// The port.
    pub port: u16,
}

fn default_port(scheme: &str) -> Option<u16> {
    match scheme {
        "http" => Some(80),
        "https" => Some(443),
        _ => None,
    }
}

/// Splits `host[:port]` (IPv6 in brackets); `None` when it is not one.
pub fn parse_authority(s: &str, default: u16) -> Option<(String, u16)> {
    if s.is_empty() || s.len() > 255 {
        return None;
    }
    let (host, port) = if let Some(rest) = s.strip_prefix('[') {
        let (h, after) = rest.split_once(']')?;
        h.parse::<std::net::Ipv6Addr>().ok()?;
        let port = match after {
            "" => None,
            p => Some(p.strip_prefix(':')?),
        };
        (h.to_string(), port)
    } else {
        match s.rsplit_once(':') {
            Some((h, p)) => (h.to_string(), Some(p)),
            None => (s.to_string(), None),
        }
    };
    if host.is_empty()
        || !host
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | ':' | '_'))
    {
        return None;
    }
    let port = match port {
        None => default,
        Some(p) if !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) => p.parse().ok()?,
        Some(_) => return None,
    };
    Some((host.to_ascii_lowercase(), port))
}

/// Parses an `Origin` header value or an `allowed_origins` entry.
pub fn parse_origin(s: &str) -> Option<Origin> {
    let (scheme, rest) = s.split_once("://")?;
    let scheme = scheme.to_ascii_lowercase();
    let default = default_port(&scheme)?;
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    let (host, port) = parse_authority(rest, default)?;
    Some(Origin { scheme, host, port })
}

fn is_address_or_localhost(host: &str) -> bool {
    host == "localhost" || host.parse::<IpAddr>().is_ok()
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeaderRefusal {
    /// The `Host` header is missing, malformed or names a host this server does not serve.
    Host(String),
    /// The `Origin` header names another site.
    Origin(String),
}

impl std::fmt::Display for HeaderRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HeaderRefusal::Host(h) => write!(f, "Host `{h}` is not an address of this server"),
            HeaderRefusal::Origin(o) => write!(f, "Origin `{o}` is not allowed"),
        }
    }
}

/// The check of a WebSocket upgrade to the page server (see the module documentation).
pub fn check_upgrade(
    transport: Transport,
    host: Option<&str>,
    origin: Option<&str>,
    allowed: &[String],
) -> Result<(), HeaderRefusal> {
    let scheme = match transport {
        Transport::Https => "https",
        Transport::Http => "http",
    };
    let default = default_port(scheme).unwrap_or(443);
    let host_raw = host.unwrap_or("");
    let allowed: Vec<Origin> = allowed.iter().filter_map(|o| parse_origin(o)).collect();
    let Some((h, p)) = parse_authority(host_raw, default) else {
        return Err(HeaderRefusal::Host(host_raw.chars().take(80).collect()));
    };
    if !is_address_or_localhost(&h) && !allowed.iter().any(|o| o.host == h) {
        return Err(HeaderRefusal::Host(host_raw.chars().take(80).collect()));
    }
    let Some(origin) = origin else {
        return Ok(());
    };
    let refused = || HeaderRefusal::Origin(origin.chars().take(80).collect());
    let o = parse_origin(origin).ok_or_else(refused)?;
    let own = Origin {
        scheme: scheme.to_string(),
        host: h,
        port: p,
    };
    if o == own || allowed.contains(&o) {
        Ok(())
    } else {
        Err(refused())
    }
}

/// The check of a request to the control endpoint (see the module documentation).
pub fn check_control(host: Option<&str>, origin: Option<&str>) -> Result<(), HeaderRefusal> {
    if let Some(o) = origin {
        return Err(HeaderRefusal::Origin(o.chars().take(80).collect()));
    }
    let host_raw = host.unwrap_or("");
    match parse_authority(host_raw, 80) {
        Some((h, _))
            if h == "localhost" || h.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback()) =>
        {
            Ok(())
        }
        _ => Err(HeaderRefusal::Host(host_raw.chars().take(80).collect())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origins_parse_with_default_ports() {
        let o = parse_origin("HTTPS://Quest.Local").expect("origin");
        assert_eq!(
            (o.scheme.as_str(), o.host.as_str(), o.port),
            ("https", "quest.local", 443)
        );
        let o = parse_origin("http://[::1]:8443").expect("v6");
        assert_eq!((o.host.as_str(), o.port), ("::1", 8443));
        for bad in [
            "null",
            "ftp://a",
            "https://",
            "https://a:b",
            "https://a b",
            "https://[zz]:1",
        ] {
            assert_eq!(parse_origin(bad), None, "{bad}");
        }
    }

    #[test]
    fn upgrades_same_origin_or_listed_only() {
        let t = Transport::Https;
        let h = Some("192.168.1.5:8443");
        assert_eq!(
            check_upgrade(t, h, Some("https://192.168.1.5:8443"), &[]),
            Ok(())
        );
        assert_eq!(
            check_upgrade(t, h, None, &[]),
            Ok(()),
            "no Origin: not a browser"
        );
        assert!(check_upgrade(t, h, Some("http://192.168.1.5:8443"), &[]).is_err());
        assert!(check_upgrade(t, h, Some("https://evil.example"), &[]).is_err());
        assert!(check_upgrade(t, h, Some("null"), &[]).is_err());
        let allowed = vec!["https://evil.example".to_string()];
        assert_eq!(
            check_upgrade(t, h, Some("https://evil.example"), &allowed),
            Ok(())
        );
        // DNS rebinding: same-origin in name only.
        let rebind = Some("attacker.example:8443");
        assert!(matches!(
            check_upgrade(t, rebind, Some("https://attacker.example:8443"), &[]),
            Err(HeaderRefusal::Host(_))
        ));
        assert!(
            check_upgrade(
                Transport::Http,
                Some("localhost:8443"),
                Some("http://localhost:8443"),
                &[]
            )
            .is_ok()
        );
        assert!(check_upgrade(t, None, None, &[]).is_err());
    }

    #[test]
    fn control_requests_from_loopback_programs_only() {
        assert_eq!(check_control(Some("127.0.0.1:8444"), None), Ok(()));
        assert_eq!(check_control(Some("localhost:8444"), None), Ok(()));
        assert!(check_control(Some("127.0.0.1:8444"), Some("http://127.0.0.1:8444")).is_err());
        assert!(check_control(Some("rebind.example:8444"), None).is_err());
        assert!(check_control(None, None).is_err());
    }
}
