//! Errors of the xArm driver.

use crate::codec::CodecError;
use crate::codec::codes::{error_meaning, warn_meaning};
use std::net::SocketAddr;
use std::time::Duration;

/// An error of the xArm driver.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum XarmError {
    /// The TCP connection could not be made.
    #[error("cannot connect to {addr}")]
    Connect {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The connection failed while talking to the controller.
    #[error("connection to the controller failed: {0}")]
    Io(#[from] std::io::Error),
    /// The controller closed the connection.
    #[error("the controller closed the connection")]
    Closed,
    /// No reply within the timeout.
    #[error("no reply to register {reg} within {after:?}")]
    Timeout {
        /// The register of the request.
        reg: u8,
        /// The timeout.
        after: Duration,
    },
    /// A reply could not be decoded, or did not match the request.
    #[error("bad reply: {0}")]
    Codec(#[from] CodecError),
    /// The controller has an error (status bit 0x40 or a non-zero error code).
    #[error("controller error {code}: {}", error_meaning(*code))]
    ControllerError {
        /// Controller error code.
        code: u8,
    },
    /// The controller has a warning.
    #[error("controller warning {code}: {}", warn_meaning(*code))]
    ControllerWarning {
        /// Controller warning code.
        code: u8,
    },
    /// The controller rejected a request as invalid (status bit 0x08).
    #[error("the controller rejected register {reg} as invalid")]
    Invalid {
        /// The register.
        reg: u8,
    },
    /// The arm did not reach the expected state.
    #[error("arm not ready: {0}")]
    NotReady(&'static str),
    /// The address could not be parsed or resolved.
    #[error("bad address {0:?}")]
    BadAddress(String),
    /// An option is out of range.
    #[error("bad option: {0}")]
    BadOption(&'static str),
    /// A driver thread could not be started.
    #[error("cannot start driver thread: {0}")]
    Spawn(std::io::Error),
}
