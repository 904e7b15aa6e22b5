//! Server configuration.

use crate::controls::Controls;
use serde::{Deserialize, Serialize};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

/// How the page is served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// HTTPS with a self-signed certificate (for a headset on the LAN). WebXR needs a secure
    /// context, and a plain `http://<LAN-IP>` page is not one.
    #[default]
    Https,
    /// Plain HTTP on the loopback interface, for a USB-tethered headset through `adb reverse`
    /// (`http://localhost` is a secure context) and for desktop browsers on this machine.
    Http,
}

/// The server threads' default `SCHED_FIFO` priority: below the control loop's default (50).
pub const DEFAULT_IO_PRIORITY: i32 = 40;

/// Configuration of the WebXR server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VrConfig {
    /// HTTPS (LAN) or plain HTTP (localhost only).
    pub transport: Transport,
    /// Address the page server listens on. `None` picks `0.0.0.0` for HTTPS and `127.0.0.1` for
    /// HTTP.
    pub bind: Option<IpAddr>,
    /// Port of the page server (0 = any free port).
    pub port: u16,
    /// Port of the local control endpoint on `127.0.0.1` (used by `unibidex vr buzz` and
    /// `unibidex vr takeover`); 0 = any free port, `None` = no control endpoint.
    pub control_port: Option<u16>,
    /// Where the certificate is stored. `None` = `$XDG_CONFIG_HOME/unibidex` or
    /// `~/.config/unibidex`.
    pub config_dir: Option<PathBuf>,
    /// A fixed pairing token instead of a random one (for scripted setups; keep it secret).
    pub token: Option<String>,
    /// The operator's controls.
    pub controls: Controls,
    /// A connected page that sent no pose for this long becomes a dropout (ms).
    pub stale_ms: u64,
    /// Largest WebSocket message accepted, bytes; larger ones are dropped and counted.
    pub max_message_bytes: usize,
    /// Largest WebSocket message a connection may send at all, bytes: a larger one closes the
    /// connection (close code 1009), with the reason logged.
    pub max_message_bytes_hard: usize,
    /// Messages per second a connection may send on average (with a burst of two seconds'
    /// worth); a connection above it is closed (close code 1008), with the reason logged.
    pub max_messages_per_s: u32,
    /// Bytes per second a connection may send on average (with a burst of two seconds'
    /// worth); a connection above it is closed (close code 1008), with the reason logged.
    pub max_bytes_per_s: u32,
    /// A pairing token that no page used within this time expires, s (0 = never); `unibidex vr
    /// takeover` then opens pairing with a new one.
    pub token_ttl_s: u64,
    /// Origins (`scheme://host[:port]`) allowed to open the WebSocket besides the page's own
    /// (same-origin), e.g. a proxy's. A browser upgrade from any other origin is refused (403).
    pub allowed_origins: Vec<String>,
    /// `SCHED_FIFO` priority of the server's threads (1–99; keep it below the control loop's,
    /// 50 by default, so the loop always runs first), so a pose frame is read as soon as it
    /// arrives rather than when the scheduler gets to a normal thread; `None` leaves them in the
    /// normal class. Where the process may not use real-time scheduling, the threads stay normal
    /// and the log says so once.
    pub io_priority: Option<i32>,
}

impl Default for VrConfig {
    fn default() -> Self {
        Self {
            transport: Transport::Https,
            bind: None,
            port: 8443,
            control_port: Some(8444),
            config_dir: None,
            token: None,
            controls: Controls::default(),
            stale_ms: 150,
            max_message_bytes: 4096,
            max_message_bytes_hard: 64 * 1024,
            max_messages_per_s: 400,
            max_bytes_per_s: 512 * 1024,
            token_ttl_s: 600,
            allowed_origins: Vec::new(),
            io_priority: Some(DEFAULT_IO_PRIORITY),
        }
    }
}

impl VrConfig {
    /// Checks the limits: every bound is positive, a message that the server reads at all fits
    /// in a burst, and every allowed origin is a `scheme://host[:port]` origin.
    pub fn validate(&self) -> Result<(), String> {
        let frame = crate::protocol::FRAME_LEN;
        if self.max_message_bytes < frame {
            return Err(format!(
                "[vr] max_message_bytes {} is below a pose frame ({frame} bytes)",
                self.max_message_bytes
            ));
        }
        if self.max_message_bytes_hard < self.max_message_bytes
            || self.max_message_bytes_hard > 16 * 1024 * 1024
        {
            return Err(format!(
                "[vr] max_message_bytes_hard {} must be within max_message_bytes ({})..=16777216",
                self.max_message_bytes_hard, self.max_message_bytes
            ));
        }
        if !(1..=100_000).contains(&self.max_messages_per_s) {
            return Err(format!(
                "[vr] max_messages_per_s {} is outside 1..=100000",
                self.max_messages_per_s
            ));
        }
        if 2 * (self.max_bytes_per_s as usize) < self.max_message_bytes_hard {
            return Err(format!(
                "[vr] max_bytes_per_s {} must allow one largest message (max_message_bytes_hard \
                 {}) within its two-second burst",
                self.max_bytes_per_s, self.max_message_bytes_hard
            ));
        }
        if self.token_ttl_s > 7 * 24 * 3600 {
            return Err(format!(
                "[vr] token_ttl_s {} is outside 0..=604800 (0 = never)",
                self.token_ttl_s
            ));
        }
        if let Some(p) = self.io_priority
            && !(1..=99).contains(&p)
        {
            return Err(format!(
                "[vr] io_priority = {p} is out of range: must be within [1, 99] (or left out)"
            ));
        }
        for o in &self.allowed_origins {
            if crate::origin::parse_origin(o).is_none() {
                return Err(format!(
                    "[vr] allowed_origins: `{o}` is not an origin (scheme://host[:port])"
                ));
            }
        }
        Ok(())
    }

    /// The page server's socket address.
    pub fn listen_addr(&self) -> SocketAddr {
        let ip = self.bind.unwrap_or(match self.transport {
            Transport::Https => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            Transport::Http => IpAddr::V4(Ipv4Addr::LOCALHOST),
        });
        SocketAddr::new(ip, self.port)
    }

    /// The configuration directory in use (certificate storage).
    pub fn resolved_config_dir(&self) -> Option<PathBuf> {
        if let Some(d) = &self.config_dir {
            return Some(d.clone());
        }
        if let Some(x) = std::env::var_os("XDG_CONFIG_HOME").filter(|v| !v.is_empty()) {
            return Some(PathBuf::from(x).join("unibidex"));
        }
        std::env::var_os("HOME")
            .filter(|v| !v.is_empty())
            .map(|h| PathBuf::from(h).join(".config").join("unibidex"))
    }
}
