//! The TCP-level gate in front of the page server: every accepted connection is admitted by
//! [`Admission::connect`] before a TLS handshake or an HTTP request is read, and stays counted
//! until it closes. A refused connection is closed at once and logged (sparingly) with its
//! address.

use std::future::Ready;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use axum_server::accept::Accept;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;

use crate::admission::ConnectionPermit;
use crate::server::{Inner, log_refusal};

/// An [`Accept`] that admits or closes each new TCP connection.
#[derive(Debug, Clone)]
pub(crate) struct GateAcceptor {
    inner: Arc<Inner>,
}

impl GateAcceptor {
    pub(crate) fn new(inner: Arc<Inner>) -> Self {
        GateAcceptor { inner }
    }
}

impl<S> Accept<TcpStream, S> for GateAcceptor {
    type Stream = GatedStream;
    type Service = S;
    type Future = Ready<io::Result<(GatedStream, S)>>;

    fn accept(&self, stream: TcpStream, service: S) -> Self::Future {
        let peer = match stream.peer_addr() {
            Ok(p) => p,
            Err(e) => return std::future::ready(Err(e)),
        };
        match self
            .inner
            .admission
            .connect(peer.ip(), std::time::Instant::now())
        {
            Ok(permit) => {
                // Poses and haptic cues are small messages that must not wait for Nagle.
                let _ = stream.set_nodelay(true);
                std::future::ready(Ok((
                    GatedStream {
                        stream,
                        _permit: permit,
                    },
                    service,
                )))
            }
            Err(r) => {
                log_refusal(&self.inner, peer, r.reason());
                // Dropping the stream closes the connection.
                std::future::ready(Err(io::Error::other(r.reason())))
            }
        }
    }
}

/// An admitted TCP connection; its place is given back when it is dropped.
#[derive(Debug)]
pub(crate) struct GatedStream {
    stream: TcpStream,
    _permit: ConnectionPermit,
}

impl AsyncRead for GatedStream {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for GatedStream {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}
