//! The emulator on a pseudo-terminal: any serial client (the official SDK, this crate's serial
//! transport) opens the pty's device path as if it were a USB-serial adapter.

use super::engine::{BusEmulator, Reply};
use super::transport::sleep_until;
use crate::DxlError;
use nix::fcntl::OFlag;
use nix::poll::{PollFd, PollFlags, poll};
use nix::pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A pty pair: the emulator serves the master side, clients open [`PtyPort::path`].
pub struct PtyPort {
    master: PtyMaster,
    /// Kept open so the master never sees a hang-up between clients; also read for the line's
    /// baud rate set by the client.
    slave: File,
    path: String,
}

impl std::fmt::Debug for PtyPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PtyPort").field("path", &self.path).finish()
    }
}

fn nix_err(what: &str, e: nix::Error) -> DxlError {
    DxlError::Io {
        port: what.to_string(),
        source: std::io::Error::from_raw_os_error(e as i32),
    }
}

impl PtyPort {
    /// Opens a new pty pair in raw mode.
    pub fn open() -> Result<Self, DxlError> {
        let master =
            posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).map_err(|e| nix_err("pty", e))?;
        grantpt(&master).map_err(|e| nix_err("pty", e))?;
        unlockpt(&master).map_err(|e| nix_err("pty", e))?;
        let path = ptsname_r(&master).map_err(|e| nix_err("pty", e))?;
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(&path)
            .map_err(|source| DxlError::Io {
                port: path.clone(),
                source,
            })?;
        let mut t = tcgetattr(slave.as_raw_fd()).map_err(|e| nix_err(&path, e))?;
        cfmakeraw(&mut t);
        tcsetattr(slave.as_raw_fd(), SetArg::TCSANOW, &t).map_err(|e| nix_err(&path, e))?;
        Ok(Self {
            master,
            slave,
            path,
        })
    }

    /// The device path clients open (`/dev/pts/N`).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The baud rate the client configured on its side, if it can be read.
    pub fn line_baud(&self) -> Option<u32> {
        let mut t = std::mem::MaybeUninit::<libc::termios2>::zeroed();
        // SAFETY: TCGETS2 fills a `termios2` on a valid tty fd; `t` is a properly sized buffer
        // that outlives the call, and it is only read after the call succeeded.
        let r = unsafe { libc::ioctl(self.slave.as_raw_fd(), libc::TCGETS2, t.as_mut_ptr()) };
        if r != 0 {
            return None;
        }
        // SAFETY: the ioctl succeeded, so the kernel initialised the struct (and it was zeroed).
        let t = unsafe { t.assume_init() };
        let speed = t.c_ospeed;
        (speed > 0).then_some(speed)
    }

    /// Serves `bus` until `stop` is set: reads requests, lets the servos answer, and writes each
    /// reply when the real bus would have delivered it.
    pub fn serve(mut self, mut bus: BusEmulator, stop: Arc<AtomicBool>) -> Result<(), DxlError> {
        let mut buf = [0u8; 4096];
        let mut replies: Vec<Reply> = Vec::with_capacity(16);
        let mut out: Vec<u8> = Vec::with_capacity(4096);
        let fd = self.master.as_raw_fd();
        while !stop.load(Ordering::Relaxed) {
            let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
            match poll(&mut fds, 50) {
                Ok(0) => continue,
                Ok(_) => {}
                Err(nix::Error::EINTR) => continue,
                Err(e) => return Err(nix_err(&self.path, e)),
            }
            let n = match self.master.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) if e.raw_os_error() == Some(libc::EIO) => {
                    // No client has the slave open (cannot happen while we hold it, but be safe).
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                }
                Err(source) => {
                    return Err(DxlError::Io {
                        port: self.path.clone(),
                        source,
                    });
                }
            };
            let received = Instant::now();
            if let Some(b) = self.line_baud() {
                bus.set_line_baud(b);
            }
            replies.clear();
            bus.feed(&buf[..n], &mut replies);
            // Write the replies as one burst when the last one is on the wire (a USB adapter
            // delivers in bursts too); the host's transaction ends at the same time.
            if let Some(last) = replies.last() {
                sleep_until(received + last.at);
                out.clear();
                for r in replies.drain(..) {
                    out.extend_from_slice(&r.bytes);
                }
                self.master.write_all(&out).map_err(|source| DxlError::Io {
                    port: self.path.clone(),
                    source,
                })?;
            }
        }
        Ok(())
    }
}
