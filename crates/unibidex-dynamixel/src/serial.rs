//! The serial transport (U2D2 or any USB-serial adapter) with the `serialport` crate.

use crate::DxlError;
use crate::transport::Transport;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Lowest and highest baud rates accepted (the servos' 57600 default to 4 Mbps).
pub const BAUD_RANGE: (u32, u32) = (9_600, 4_500_000);

/// A serial port to a servo bus.
pub struct SerialTransport {
    port: serialport::TTYPort,
    path: String,
    baud: u32,
    latency_timer_ms: Option<u32>,
    adapter: String,
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .field("latency_timer_ms", &self.latency_timer_ms)
            .field("adapter", &self.adapter)
            .finish()
    }
}

/// The tty name behind a port path (`/dev/serial/by-id/…` links are followed): `ttyUSB0`.
fn tty_name(path: &Path) -> Option<String> {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    real.file_name().map(|n| n.to_string_lossy().into_owned())
}

/// The USB latency timer of a USB-serial adapter, in ms, if the adapter has one.
pub fn latency_timer_ms(path: &Path) -> Option<u32> {
    let tty = tty_name(path)?;
    let file = PathBuf::from("/sys/bus/usb-serial/devices")
        .join(tty)
        .join("latency_timer");
    std::fs::read_to_string(file).ok()?.trim().parse().ok()
}

/// The USB serial number of the adapter behind `path`, if it is a USB device.
pub fn usb_serial_number(path: &Path) -> Option<String> {
    let tty = tty_name(path)?;
    let dev = PathBuf::from("/sys/class/tty").join(&tty).join("device");
    for up in ["../../serial", "../serial"] {
        if let Ok(s) = std::fs::read_to_string(dev.join(up)) {
            let s = s.trim();
            if !s.is_empty() {
                return Some(s.to_string());
            }
        }
    }
    None
}

impl SerialTransport {
    /// Opens `path` (a `/dev/serial/by-id/…` path is best: it survives re-plugging) at `baud`.
    /// Warns when the USB latency timer is not 1 ms.
    pub fn open(path: &str, baud: u32) -> Result<Self, DxlError> {
        if baud < BAUD_RANGE.0 || baud > BAUD_RANGE.1 {
            return Err(DxlError::Config(format!(
                "baud {baud} is outside {}..={}",
                BAUD_RANGE.0, BAUD_RANGE.1
            )));
        }
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(10))
            .open_native()
            .map_err(|source| DxlError::Serial {
                port: path.to_string(),
                source,
            })?;
        let p = Path::new(path);
        let latency_timer_ms = latency_timer_ms(p);
        match latency_timer_ms {
            Some(1) => {}
            Some(ms) => tracing::warn!(
                port = path,
                latency_timer_ms = ms,
                "USB latency timer is {ms} ms, not 1 ms: reads will be slow; fix with `echo 1 | sudo tee /sys/bus/usb-serial/devices/{}/latency_timer`",
                tty_name(p).unwrap_or_default()
            ),
            None => tracing::debug!(
                port = path,
                "no USB latency timer (not a USB-serial adapter)"
            ),
        }
        let adapter = usb_serial_number(p).unwrap_or_else(|| {
            std::fs::canonicalize(p)
                .map(|r| r.display().to_string())
                .unwrap_or_else(|_| path.to_string())
        });
        Ok(Self {
            port,
            path: path.to_string(),
            baud,
            latency_timer_ms,
            adapter,
        })
    }

    /// The USB latency timer, ms, if known.
    pub fn latency_timer(&self) -> Option<u32> {
        self.latency_timer_ms
    }

    fn io(&self, source: std::io::Error) -> DxlError {
        DxlError::Io {
            port: self.path.clone(),
            source,
        }
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DxlError> {
        self.port.write_all(bytes).map_err(|e| self.io(e))?;
        self.port.flush().map_err(|e| self.io(e))
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, DxlError> {
        use serialport::SerialPort;
        let t = timeout.max(Duration::from_micros(100));
        self.port
            .set_timeout(t)
            .map_err(|source| DxlError::Serial {
                port: self.path.clone(),
                source,
            })?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e)
                if e.kind() == std::io::ErrorKind::TimedOut
                    || e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::Interrupted =>
            {
                Ok(0)
            }
            Err(e) => Err(self.io(e)),
        }
    }

    fn clear_input(&mut self) -> Result<(), DxlError> {
        use serialport::SerialPort;
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(|source| DxlError::Serial {
                port: self.path.clone(),
                source,
            })
    }

    fn baud(&self) -> u32 {
        self.baud
    }

    fn set_baud(&mut self, baud: u32) -> Result<(), DxlError> {
        use serialport::SerialPort;
        self.port
            .set_baud_rate(baud)
            .map_err(|source| DxlError::Serial {
                port: self.path.clone(),
                source,
            })?;
        self.baud = baud;
        Ok(())
    }

    fn latency_allowance(&self) -> Duration {
        match self.latency_timer_ms {
            Some(ms) => Duration::from_millis(2 * u64::from(ms) + 2),
            None => Duration::from_millis(4),
        }
    }

    fn adapter_id(&self) -> String {
        self.adapter.clone()
    }

    fn name(&self) -> String {
        self.path.clone()
    }
}
