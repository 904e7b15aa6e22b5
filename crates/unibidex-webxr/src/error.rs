//! Errors of the WebXR server.

use std::path::PathBuf;

/// What can go wrong while starting or talking to the WebXR server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WebXrError {
    /// A listening socket could not be opened.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address that was asked for.
        addr: std::net::SocketAddr,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The configuration directory or a certificate file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The self-signed certificate could not be generated or loaded.
    #[error("TLS certificate: {0}")]
    Certificate(String),
    /// The TLS configuration was rejected by rustls.
    #[error("TLS configuration: {0}")]
    Tls(#[from] rustls::Error),
    /// The server's runtime could not be started.
    #[error("server runtime: {0}")]
    Runtime(std::io::Error),
    /// The configuration is inconsistent.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The local control endpoint could not be reached or answered badly.
    #[error("control endpoint {addr}: {what}")]
    Control {
        /// The control endpoint's address.
        addr: std::net::SocketAddr,
        /// What failed.
        what: String,
    },
}
