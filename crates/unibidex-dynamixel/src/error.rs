//! The crate's error type.

use crate::packet::{PacketError, StatusError};

/// Everything that can go wrong talking to Dynamixel servos.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DxlError {
    /// An I/O error on the port.
    #[error("I/O error on {port}: {source}")]
    Io {
        /// The port.
        port: String,
        /// The error.
        source: std::io::Error,
    },
    /// The serial port could not be opened or configured.
    #[error("serial port {port}: {source}")]
    Serial {
        /// The port.
        port: String,
        /// The error.
        source: serialport::Error,
    },
    /// A servo did not answer in time (after all retries).
    #[error(
        "servo {id} did not answer {instruction} within {timeout_ms:.1} ms ({attempts} attempts): check its cable, ID and baud rate"
    )]
    NoAnswer {
        /// The servo that did not answer.
        id: u8,
        /// The instruction it did not answer.
        instruction: &'static str,
        /// The timeout of one attempt, ms.
        timeout_ms: f64,
        /// How many times the instruction was sent.
        attempts: u32,
    },
    /// A reply was corrupt (after all retries).
    #[error("servo {id}: corrupt reply to {instruction}: {source}")]
    Corrupt {
        /// The servo whose reply was corrupt.
        id: u8,
        /// The instruction.
        instruction: &'static str,
        /// What was wrong.
        source: PacketError,
    },
    /// A servo answered with an error in its status packet.
    #[error("servo {id} reported {error} to {instruction}")]
    Servo {
        /// The servo.
        id: u8,
        /// The instruction.
        instruction: &'static str,
        /// The status error byte.
        error: StatusError,
    },
    /// A reply had the wrong size or the request was not well formed.
    #[error("{0}")]
    Protocol(String),
    /// Packet building failed.
    #[error("packet: {0}")]
    Packet(#[from] PacketError),
    /// A calibration problem.
    #[error("{0}")]
    Calibration(String),
    /// A configuration or file problem.
    #[error("{0}")]
    Config(String),
}

impl DxlError {
    /// `true` for errors worth retrying (no answer, corrupt reply).
    pub fn is_transient(&self) -> bool {
        matches!(self, DxlError::NoAnswer { .. } | DxlError::Corrupt { .. })
    }
}
