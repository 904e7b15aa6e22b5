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
        }
    }
}

impl VrConfig {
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
