//! Errors of the camera layer.

use std::path::PathBuf;

/// What can go wrong with a camera.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// A camera setting is invalid (a one-line reason).
    #[error("camera config: {0}")]
    Config(String),
    /// The device could not be opened.
    #[error("camera `{name}`: cannot open {}: {reason}", device.display())]
    Open {
        /// The camera's name.
        name: String,
        /// Its device node.
        device: PathBuf,
        /// Why, and what to check.
        reason: String,
    },
    /// The device does not offer what the config asks for.
    #[error("camera `{name}`: {what}")]
    Unsupported {
        /// The camera's name.
        name: String,
        /// What was asked, what was negotiated and what the device offers.
        what: String,
    },
    /// A device call failed.
    #[error("camera `{name}`: {call}: {source}")]
    Io {
        /// The camera's name.
        name: String,
        /// The call that failed.
        call: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The device is gone (unplugged).
    #[error("camera `{name}`: device gone: {reason}")]
    Gone {
        /// The camera's name.
        name: String,
        /// What the driver said.
        reason: String,
    },
    /// A frame could not be decoded or encoded.
    #[error("camera `{name}`: {source}")]
    Codec {
        /// The camera's name.
        name: String,
        /// What failed.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}
