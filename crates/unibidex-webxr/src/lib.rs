//! WebXR input for unibidex: a Meta Quest 3 (or any WebXR browser) streams both controllers'
//! grip poses, buttons and axes to a server inside the unibidex binary, which serves the page
//! itself (embedded assets) over HTTPS with a self-signed certificate or plain
//! `http://localhost` (USB tether with `adb reverse`).
//!
//! ```no_run
//! use unibidex_webxr::{VrConfig, VrServer};
//! let (server, input, haptics) = VrServer::start(&VrConfig::default())?;
//! println!("open {}", server.pairing_urls()[0]);
//! # Ok::<(), unibidex_webxr::WebXrError>(())
//! ```
//!
//! `input` implements [`unibidex_hal::InputDevice`] and `haptics`
//! [`unibidex_hal::HapticOutput`]; both are lock-free on the control path. The wire format is
//! documented in [`protocol`], the controls in [`controls`], the control endpoint in [`control`].

pub mod admission;
pub mod assets;
pub mod cell;
pub mod clock;
pub mod config;
pub mod control;
pub mod controls;
pub mod error;
mod gate;
pub mod haptics;
pub mod input;
pub mod origin;
pub mod pairing;
pub mod protocol;
pub mod qr;
mod server;
mod session;
pub mod slot;
pub mod stats;
pub mod tls;

pub use config::{Transport, VrConfig};
pub use controls::{ButtonRef, Controls};
pub use error::WebXrError;
pub use haptics::VrHaptics;
pub use input::VrInput;
pub use server::VrServer;
pub use stats::VrStats;
