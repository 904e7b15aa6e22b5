//! Errors of the view server.

use std::net::SocketAddr;

/// Errors of the view server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ViewError {
    /// The listening socket could not be opened.
    #[error("view server: cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
    /// The server's runtime or thread could not be started.
    #[error("view server: cannot start its runtime: {0}")]
    Runtime(std::io::Error),
    /// A setting is out of range.
    #[error("view server: {0}")]
    Config(String),
    /// The scene description could not be encoded.
    #[error("view server: cannot encode the scene: {0}")]
    Encode(#[from] serde_json::Error),
}
