//! The byte transport under a bus: a serial port, a pty, or an in-process emulator.

use crate::DxlError;
use std::time::Duration;

/// A half-duplex byte pipe to a servo bus.
pub trait Transport: Send {
    /// Sends all bytes.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DxlError>;

    /// Reads whatever is available into `buf`, waiting at most `timeout` for the first byte.
    /// Returns the number of bytes read; 0 means the timeout passed with nothing to read.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, DxlError>;

    /// Drops any bytes waiting to be read.
    fn clear_input(&mut self) -> Result<(), DxlError>;

    /// The current baud rate.
    fn baud(&self) -> u32;

    /// Changes the baud rate.
    fn set_baud(&mut self, baud: u32) -> Result<(), DxlError>;

    /// Extra time to allow for a reply beyond the bytes on the wire (USB latency, scheduling).
    fn latency_allowance(&self) -> Duration {
        Duration::from_millis(4)
    }

    /// A stable name of the adapter (its USB serial number when known), used to key calibrations.
    fn adapter_id(&self) -> String;

    /// The port's name for messages.
    fn name(&self) -> String;
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DxlError> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, DxlError> {
        (**self).read(buf, timeout)
    }
    fn clear_input(&mut self) -> Result<(), DxlError> {
        (**self).clear_input()
    }
    fn baud(&self) -> u32 {
        (**self).baud()
    }
    fn set_baud(&mut self, baud: u32) -> Result<(), DxlError> {
        (**self).set_baud(baud)
    }
    fn latency_allowance(&self) -> Duration {
        (**self).latency_allowance()
    }
    fn adapter_id(&self) -> String {
        (**self).adapter_id()
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

/// Time for `bytes` on the wire at `baud` (10 bits per byte: start, 8 data, stop).
pub fn wire_time(bytes: usize, baud: u32) -> Duration {
    if baud == 0 {
        return Duration::ZERO;
    }
    Duration::from_nanos((bytes as u64 * 10 * 1_000_000_000) / u64::from(baud))
}
