//! The emulator as an in-process [`Transport`], with real bus timing or none.

use super::engine::{BusEmulator, EmulatorHandle, Reply};
use crate::DxlError;
use crate::transport::Transport;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Sleeps until `t`: a coarse sleep, then a short spin for the last ~60 µs (the usual timer
/// slack), so emulated bus timing stays accurate without spinning a core.
pub fn sleep_until(t: Instant) {
    loop {
        let now = Instant::now();
        if now >= t {
            return;
        }
        let left = t - now;
        if left > Duration::from_micros(120) {
            std::thread::sleep(left - Duration::from_micros(60));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// An in-process emulated bus behind the [`Transport`] trait.
#[derive(Debug)]
pub struct EmulatedTransport {
    bus: BusEmulator,
    baud: u32,
    realtime: bool,
    pending: VecDeque<(Instant, Vec<u8>)>,
    ready: VecDeque<u8>,
    replies: Vec<Reply>,
    name: String,
}

impl EmulatedTransport {
    /// Wraps `bus`. With `realtime`, replies arrive when the real bus would deliver them (bytes on
    /// the wire at the line's baud plus the servos' return delays); without it, at once.
    pub fn new(bus: BusEmulator, realtime: bool, name: &str) -> Self {
        let baud = bus.line_baud();
        Self {
            bus,
            baud,
            realtime,
            pending: VecDeque::new(),
            ready: VecDeque::with_capacity(4096),
            replies: Vec::with_capacity(16),
            name: name.to_string(),
        }
    }

    /// A handle to the emulator's motion and faults.
    pub fn handle(&self) -> EmulatorHandle {
        self.bus.handle()
    }

    /// The emulated bus.
    pub fn bus(&self) -> &BusEmulator {
        &self.bus
    }

    /// The emulated bus, mutably.
    pub fn bus_mut(&mut self) -> &mut BusEmulator {
        &mut self.bus
    }

    fn promote(&mut self, now: Instant) {
        while let Some((t, _)) = self.pending.front() {
            if *t > now && self.realtime {
                break;
            }
            if let Some((_, b)) = self.pending.pop_front() {
                self.ready.extend(b);
            }
        }
    }
}

impl Transport for EmulatedTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), DxlError> {
        let now = Instant::now();
        // Replies wait for the bus to be free: after any reply still on the wire.
        let base = self
            .pending
            .back()
            .map(|(t, _)| (*t).max(now))
            .unwrap_or(now);
        self.replies.clear();
        self.bus.feed(bytes, &mut self.replies);
        for r in self.replies.drain(..) {
            self.pending.push_back((base + r.at, r.bytes));
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, DxlError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.promote(Instant::now());
            if !self.ready.is_empty() {
                let n = buf.len().min(self.ready.len());
                for (dst, src) in buf.iter_mut().zip(self.ready.drain(..n)) {
                    *dst = src;
                }
                return Ok(n);
            }
            // Replies of one instruction arrive as a burst; like a USB adapter flushing its
            // buffer, deliver the burst when its last byte is on the wire (the transaction ends
            // at the same time, and the thread sleeps instead of spinning per reply).
            let burst_end = self
                .pending
                .iter()
                .map(|(t, _)| *t)
                .take_while(|t| *t <= deadline)
                .last();
            match burst_end {
                Some(t) => sleep_until(t),
                _ => {
                    if self.realtime {
                        sleep_until(deadline);
                    }
                    return Ok(0);
                }
            }
        }
    }

    fn clear_input(&mut self) -> Result<(), DxlError> {
        self.promote(Instant::now());
        self.ready.clear();
        Ok(())
    }

    fn baud(&self) -> u32 {
        self.baud
    }

    fn set_baud(&mut self, baud: u32) -> Result<(), DxlError> {
        self.baud = baud;
        self.bus.set_line_baud(baud);
        Ok(())
    }

    fn latency_allowance(&self) -> Duration {
        Duration::from_millis(1)
    }

    fn adapter_id(&self) -> String {
        self.name.clone()
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}
