//! A Dynamixel bus over any [`Transport`]: transactions with timeouts and retries.
//!
//! Every operation reuses the bus's own buffers, so once they have grown to the largest packet a
//! steady read/write loop does not allocate.

use crate::packet::{self, Instruction, Scan, StatusError, params};
use crate::transport::{Transport, wire_time};
use crate::{DxlError, control_table as ct};
use std::time::{Duration, Instant};

/// Tunables of a bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusConfig {
    /// How many times a failed transaction is retried (0 = send once).
    pub retries: u32,
    /// Time added to every reply timeout beyond wire time, return delays and the transport's
    /// latency allowance.
    pub extra_timeout: Duration,
    /// Return Delay Time assumed per answering servo for timeouts (the factory default is 500 µs).
    pub return_delay: Duration,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            retries: 2,
            extra_timeout: Duration::from_millis(2),
            return_delay: Duration::from_micros(500),
        }
    }
}

/// What a Ping returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct PingInfo {
    /// Servo ID.
    pub id: u8,
    /// Model Number.
    pub model: u16,
    /// Firmware version.
    pub firmware: u8,
}

/// Counters of a bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Transactions completed.
    pub ok: u64,
    /// Attempts that failed and were retried or reported.
    pub failed_attempts: u64,
    /// Status packets that carried the hardware-alert bit.
    pub alerts: u64,
}

/// A Dynamixel Protocol 2.0 bus.
pub struct Bus<T: Transport> {
    transport: T,
    config: BusConfig,
    tx: Vec<u8>,
    params: Vec<u8>,
    rx: Vec<u8>,
    chunk: Vec<u8>,
    scratch: Vec<u8>,
    stats: BusStats,
}

impl<T: Transport> std::fmt::Debug for Bus<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("port", &self.transport.name())
            .field("baud", &self.transport.baud())
            .field("config", &self.config)
            .field("stats", &self.stats)
            .finish()
    }
}

impl<T: Transport> Bus<T> {
    /// A bus over `transport` with the default configuration.
    pub fn new(transport: T) -> Self {
        Self::with_config(transport, BusConfig::default())
    }

    /// A bus over `transport`.
    pub fn with_config(transport: T, config: BusConfig) -> Self {
        Self {
            transport,
            config,
            tx: Vec::with_capacity(packet::MAX_PACKET_LEN),
            params: Vec::with_capacity(packet::MAX_PACKET_LEN),
            rx: Vec::with_capacity(4 * packet::MAX_PACKET_LEN),
            chunk: vec![0; packet::MAX_PACKET_LEN],
            scratch: Vec::with_capacity(packet::MAX_PACKET_LEN),
            stats: BusStats::default(),
        }
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// The configuration.
    pub fn config(&self) -> BusConfig {
        self.config
    }

    /// Changes the configuration.
    pub fn set_config(&mut self, config: BusConfig) {
        self.config = config;
    }

    /// Counters.
    pub fn stats(&self) -> BusStats {
        self.stats
    }

    /// The bytes of the last packet sent.
    pub fn last_tx(&self) -> &[u8] {
        &self.tx
    }

    fn timeout_for(&self, tx_bytes: usize, rx_bytes: usize, replies: usize) -> Duration {
        wire_time(tx_bytes + rx_bytes, self.transport.baud())
            + self.config.return_delay * replies as u32
            + self.transport.latency_allowance()
            + self.config.extra_timeout
    }

    fn send(&mut self, id: u8, inst: Instruction) -> Result<(), DxlError> {
        packet::encode_instruction(&mut self.tx, id, inst, &self.params)?;
        self.rx.clear();
        self.transport.clear_input()?;
        self.transport.write_all(&self.tx)
    }

    /// Receives the next status packet from `id` before `deadline`; its data lands in `scratch`
    /// (after the error byte). Packets from other IDs are skipped, as the SDK does.
    fn receive(
        &mut self,
        id: u8,
        inst: Instruction,
        deadline: Instant,
        timeout: Duration,
    ) -> Result<StatusError, DxlError> {
        loop {
            match packet::scan(&self.rx) {
                Scan::Skip(n) => {
                    self.rx.drain(..n.min(self.rx.len()));
                    continue;
                }
                Scan::Packet {
                    id: pid,
                    code,
                    len,
                    crc_ok,
                } => {
                    if !crc_ok {
                        let r = packet::decode_status(&self.rx[..len], &mut self.scratch);
                        self.rx.drain(..len);
                        let source = match r {
                            Err(e) => e,
                            Ok(_) => packet::PacketError::Malformed("bad CRC"),
                        };
                        return Err(DxlError::Corrupt {
                            id,
                            instruction: inst.name(),
                            source,
                        });
                    }
                    if pid != id || code != Instruction::Status as u8 {
                        self.rx.drain(..len);
                        continue;
                    }
                    let err = match packet::decode_status(&self.rx[..len], &mut self.scratch) {
                        Ok(s) => s.error,
                        Err(source) => {
                            self.rx.drain(..len);
                            return Err(DxlError::Corrupt {
                                id,
                                instruction: inst.name(),
                                source,
                            });
                        }
                    };
                    self.rx.drain(..len);
                    // scratch holds [INST, ERR, data...]: keep the data.
                    let head = self.scratch.len().min(2);
                    self.scratch.drain(..head);
                    if err.alert() {
                        self.stats.alerts += 1;
                        tracing::debug!(id, "servo reports a hardware alert");
                    }
                    if err.kind().is_some() {
                        return Err(DxlError::Servo {
                            id,
                            instruction: inst.name(),
                            error: err,
                        });
                    }
                    return Ok(err);
                }
                Scan::Incomplete => {}
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(DxlError::NoAnswer {
                    id,
                    instruction: inst.name(),
                    timeout_ms: timeout.as_secs_f64() * 1e3,
                    attempts: 1,
                });
            }
            let n = self.transport.read(&mut self.chunk, deadline - now)?;
            if n > 0 {
                let n = n.min(self.chunk.len());
                self.rx.extend_from_slice(&self.chunk[..n]);
            }
        }
    }

    fn retry<R>(
        &mut self,
        mut f: impl FnMut(&mut Self) -> Result<R, DxlError>,
    ) -> Result<R, DxlError> {
        let mut attempt = 0u32;
        loop {
            match f(self) {
                Ok(r) => {
                    self.stats.ok += 1;
                    return Ok(r);
                }
                Err(e) if e.is_transient() => {
                    self.stats.failed_attempts += 1;
                    attempt += 1;
                    if attempt > self.config.retries {
                        return Err(match e {
                            DxlError::NoAnswer {
                                id,
                                instruction,
                                timeout_ms,
                                ..
                            } => DxlError::NoAnswer {
                                id,
                                instruction,
                                timeout_ms,
                                attempts: attempt,
                            },
                            other => other,
                        });
                    }
                    tracing::debug!(attempt, error = %e, "retrying");
                }
                Err(e) => {
                    self.stats.failed_attempts += 1;
                    return Err(e);
                }
            }
        }
    }

    fn copy_scratch(&self, id: u8, inst: Instruction, out: &mut [u8]) -> Result<(), DxlError> {
        if self.scratch.len() != out.len() {
            return Err(DxlError::Corrupt {
                id,
                instruction: inst.name(),
                source: packet::PacketError::Malformed("reply has the wrong data length"),
            });
        }
        out.copy_from_slice(&self.scratch);
        Ok(())
    }

    /// Pings one servo.
    pub fn ping(&mut self, id: u8) -> Result<PingInfo, DxlError> {
        self.retry(|b| {
            b.params.clear();
            b.send(id, Instruction::Ping)?;
            let timeout = b.timeout_for(10, packet::status_len(3), 1);
            b.receive(id, Instruction::Ping, Instant::now() + timeout, timeout)?;
            let mut d = [0u8; 3];
            b.copy_scratch(id, Instruction::Ping, &mut d)?;
            Ok(PingInfo {
                id,
                model: u16::from_le_bytes([d[0], d[1]]),
                firmware: d[2],
            })
        })
    }

    /// Broadcast Ping: every servo answers; collects the answers that arrive within `wait`.
    pub fn broadcast_ping(&mut self, wait: Duration) -> Result<Vec<PingInfo>, DxlError> {
        self.params.clear();
        self.send(packet::BROADCAST_ID, Instruction::Ping)?;
        let deadline = Instant::now() + wait;
        let mut found = Vec::new();
        loop {
            match packet::scan(&self.rx) {
                Scan::Skip(n) => {
                    self.rx.drain(..n.min(self.rx.len()));
                    continue;
                }
                Scan::Packet { len, crc_ok, .. } => {
                    if crc_ok
                        && let Ok(s) = packet::decode_status(&self.rx[..len], &mut self.scratch)
                        && s.data.len() == 3
                    {
                        found.push(PingInfo {
                            id: s.id,
                            model: u16::from_le_bytes([s.data[0], s.data[1]]),
                            firmware: s.data[2],
                        });
                    }
                    self.rx.drain(..len);
                    continue;
                }
                Scan::Incomplete => {}
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            let n = self.transport.read(&mut self.chunk, deadline - now)?;
            self.rx
                .extend_from_slice(&self.chunk[..n.min(self.chunk.len())]);
        }
        found.sort_by_key(|p| p.id);
        found.dedup_by_key(|p| p.id);
        Ok(found)
    }

    /// Reads `out.len()` bytes at `addr` of servo `id`.
    pub fn read(&mut self, id: u8, addr: u16, out: &mut [u8]) -> Result<(), DxlError> {
        let len = out.len();
        self.retry(|b| {
            params::read(&mut b.params, addr, len as u16);
            b.send(id, Instruction::Read)?;
            let timeout = b.timeout_for(14, packet::status_len(len), 1);
            b.receive(id, Instruction::Read, Instant::now() + timeout, timeout)?;
            b.copy_scratch(id, Instruction::Read, out)
        })
    }

    /// Reads a 1-byte field.
    pub fn read_u8(&mut self, id: u8, addr: u16) -> Result<u8, DxlError> {
        let mut b = [0u8; 1];
        self.read(id, addr, &mut b)?;
        Ok(b[0])
    }

    /// Reads a 2-byte field.
    pub fn read_u16(&mut self, id: u8, addr: u16) -> Result<u16, DxlError> {
        let mut b = [0u8; 2];
        self.read(id, addr, &mut b)?;
        Ok(u16::from_le_bytes(b))
    }

    /// Reads a 4-byte field as a signed value.
    pub fn read_i32(&mut self, id: u8, addr: u16) -> Result<i32, DxlError> {
        let mut b = [0u8; 4];
        self.read(id, addr, &mut b)?;
        Ok(i32::from_le_bytes(b))
    }

    /// Writes `data` at `addr` of servo `id` and waits for its status (none for broadcast).
    pub fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), DxlError> {
        self.retry(|b| {
            params::write(&mut b.params, addr, data);
            b.send(id, Instruction::Write)?;
            if id == packet::BROADCAST_ID {
                return Ok(());
            }
            let timeout = b.timeout_for(b.tx.len(), packet::status_len(0), 1);
            b.receive(id, Instruction::Write, Instant::now() + timeout, timeout)?;
            Ok(())
        })
    }

    /// Writes a 1-byte field.
    pub fn write_u8(&mut self, id: u8, addr: u16, v: u8) -> Result<(), DxlError> {
        self.write(id, addr, &[v])
    }

    /// Writes a 2-byte field.
    pub fn write_u16(&mut self, id: u8, addr: u16, v: u16) -> Result<(), DxlError> {
        self.write(id, addr, &v.to_le_bytes())
    }

    /// Writes a 4-byte field.
    pub fn write_i32(&mut self, id: u8, addr: u16, v: i32) -> Result<(), DxlError> {
        self.write(id, addr, &v.to_le_bytes())
    }

    /// Reboots a servo and waits for its status.
    pub fn reboot(&mut self, id: u8) -> Result<(), DxlError> {
        self.retry(|b| {
            b.params.clear();
            b.send(id, Instruction::Reboot)?;
            let timeout = b.timeout_for(10, packet::status_len(0), 1);
            b.receive(id, Instruction::Reboot, Instant::now() + timeout, timeout)?;
            Ok(())
        })
    }

    /// Sync Read: `len` bytes at `addr` from each of `ids`, into `out` (`ids.len() * len` bytes,
    /// in `ids` order). One instruction; each servo answers with its own status packet.
    pub fn sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
        out: &mut [u8],
    ) -> Result<(), DxlError> {
        let l = len as usize;
        if out.len() != ids.len() * l || ids.is_empty() {
            return Err(DxlError::Protocol(format!(
                "sync read of {} servos × {l} bytes needs a {}-byte buffer, got {}",
                ids.len(),
                ids.len() * l,
                out.len()
            )));
        }
        self.retry(|b| {
            params::sync_read(&mut b.params, addr, len, ids);
            b.send(packet::BROADCAST_ID, Instruction::SyncRead)?;
            let timeout = b.timeout_for(b.tx.len(), packet::status_len(l) * ids.len(), ids.len());
            let deadline = Instant::now() + timeout;
            for (k, &id) in ids.iter().enumerate() {
                b.receive(id, Instruction::SyncRead, deadline, timeout)?;
                b.copy_scratch(id, Instruction::SyncRead, &mut out[k * l..(k + 1) * l])?;
            }
            Ok(())
        })
    }

    /// Fast Sync Read: as [`Bus::sync_read`] but all servos answer in one combined packet.
    pub fn fast_sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
        out: &mut [u8],
    ) -> Result<(), DxlError> {
        let l = len as usize;
        if out.len() != ids.len() * l || ids.is_empty() {
            return Err(DxlError::Protocol(format!(
                "fast sync read of {} servos × {l} bytes needs a {}-byte buffer, got {}",
                ids.len(),
                ids.len() * l,
                out.len()
            )));
        }
        let first = ids[0];
        self.retry(|b| {
            params::sync_read(&mut b.params, addr, len, ids);
            b.send(packet::BROADCAST_ID, Instruction::FastSyncRead)?;
            let expect = packet::fast_sync_reply_len(ids.len(), l);
            let timeout = b.timeout_for(b.tx.len(), expect, ids.len());
            let deadline = Instant::now() + timeout;
            loop {
                match packet::scan(&b.rx) {
                    Scan::Skip(n) => {
                        b.rx.drain(..n.min(b.rx.len()));
                        continue;
                    }
                    Scan::Packet {
                        id,
                        len: plen,
                        crc_ok,
                        ..
                    } => {
                        if id != packet::BROADCAST_ID {
                            b.rx.drain(..plen);
                            continue;
                        }
                        if !crc_ok || plen != expect {
                            b.rx.drain(..plen);
                            return Err(DxlError::Corrupt {
                                id: first,
                                instruction: Instruction::FastSyncRead.name(),
                                source: packet::PacketError::Malformed(
                                    "fast sync read reply has a bad CRC or length",
                                ),
                            });
                        }
                        let mut result = Ok(());
                        for (k, &want) in ids.iter().enumerate() {
                            match packet::fast_sync_entry(&b.rx[..plen], l, k) {
                                Some(e) if e.id == want && e.error.kind().is_none() => {
                                    out[k * l..(k + 1) * l].copy_from_slice(e.data);
                                }
                                Some(e) if e.id == want => {
                                    result = Err(DxlError::Servo {
                                        id: want,
                                        instruction: Instruction::FastSyncRead.name(),
                                        error: e.error,
                                    });
                                    break;
                                }
                                _ => {
                                    result = Err(DxlError::Corrupt {
                                        id: want,
                                        instruction: Instruction::FastSyncRead.name(),
                                        source: packet::PacketError::Malformed(
                                            "fast sync read entry missing or out of order",
                                        ),
                                    });
                                    break;
                                }
                            }
                        }
                        b.rx.drain(..plen);
                        return result;
                    }
                    Scan::Incomplete => {}
                }
                let now = Instant::now();
                if now >= deadline {
                    return Err(DxlError::NoAnswer {
                        id: first,
                        instruction: Instruction::FastSyncRead.name(),
                        timeout_ms: timeout.as_secs_f64() * 1e3,
                        attempts: 1,
                    });
                }
                let n = b.transport.read(&mut b.chunk, deadline - now)?;
                let n = n.min(b.chunk.len());
                b.rx.extend_from_slice(&b.chunk[..n]);
            }
        })
    }

    /// Sync Write: `len` bytes at `addr` to each of `ids` (`data` holds `ids.len() * len` bytes).
    /// No servo answers.
    pub fn sync_write(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
        data: &[u8],
    ) -> Result<(), DxlError> {
        if !params::sync_write(&mut self.params, addr, len, ids, data) {
            return Err(DxlError::Protocol(format!(
                "sync write of {} servos × {len} bytes got {} data bytes",
                ids.len(),
                data.len()
            )));
        }
        self.send(packet::BROADCAST_ID, Instruction::SyncWrite)?;
        self.stats.ok += 1;
        Ok(())
    }

    /// Bulk Read: `(id, addr, len)` items; `out` receives the data of each item in order.
    pub fn bulk_read(&mut self, items: &[(u8, u16, u16)], out: &mut [u8]) -> Result<(), DxlError> {
        let total: usize = items.iter().map(|i| i.2 as usize).sum();
        if out.len() != total || items.is_empty() {
            return Err(DxlError::Protocol(format!(
                "bulk read of {total} bytes got a {}-byte buffer",
                out.len()
            )));
        }
        self.retry(|b| {
            params::bulk_read(&mut b.params, items);
            b.send(packet::BROADCAST_ID, Instruction::BulkRead)?;
            let rx: usize = items.iter().map(|i| packet::status_len(i.2 as usize)).sum();
            let timeout = b.timeout_for(b.tx.len(), rx, items.len());
            let deadline = Instant::now() + timeout;
            let mut at = 0;
            for &(id, _, len) in items {
                let l = len as usize;
                b.receive(id, Instruction::BulkRead, deadline, timeout)?;
                b.copy_scratch(id, Instruction::BulkRead, &mut out[at..at + l])?;
                at += l;
            }
            Ok(())
        })
    }

    /// Bulk Write: `(id, addr, data)` items. No servo answers.
    pub fn bulk_write(&mut self, items: &[(u8, u16, &[u8])]) -> Result<(), DxlError> {
        params::bulk_write(&mut self.params, items);
        self.send(packet::BROADCAST_ID, Instruction::BulkWrite)?;
        self.stats.ok += 1;
        Ok(())
    }

    /// Sets Torque Enable of each servo.
    pub fn set_torque(&mut self, ids: &[u8], on: bool) -> Result<(), DxlError> {
        for &id in ids {
            self.write_u8(id, ct::TORQUE_ENABLE, u8::from(on))?;
        }
        Ok(())
    }
}
