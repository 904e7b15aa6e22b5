//! Protocol 2.0 packet codec (no I/O): instruction and status packets, byte stuffing, CRC.
//!
//! Stuffing follows the ROBOTIS C++ SDK: on send every `FF FF FD` inside the parameters becomes
//! `FF FF FD FD` (and LEN grows accordingly) before the CRC is computed; on receive the CRC is
//! checked over the stuffed bytes and then the extra `FD` is dropped. (The Python SDK 4.1.0 does
//! not stuff outgoing packets; servos and this crate accept both forms on receive.)

use crate::crc;

/// The four header bytes that start every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast ID.
pub const BROADCAST_ID: u8 = 0xFE;
/// The largest unicast servo ID.
pub const MAX_ID: u8 = 0xFC;
/// The largest packet (header to CRC) this codec accepts, as the C++ SDK's `RXPACKET_MAX_LEN`.
pub const MAX_PACKET_LEN: usize = 1024;
/// Bytes before the parameters of an instruction packet: header, ID, LEN (2), INST.
pub const INSTRUCTION_OVERHEAD: usize = 8;
/// Total bytes of a status packet carrying `n` parameter bytes (no stuffing): 11 + n.
pub const fn status_len(n: usize) -> usize {
    11 + n
}

/// Instruction codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Instruction {
    /// Ping: the servo answers with its model number and firmware version.
    Ping = 0x01,
    /// Read `len` bytes at `addr`.
    Read = 0x02,
    /// Write bytes at `addr`.
    Write = 0x03,
    /// Register a write to be applied on Action.
    RegWrite = 0x04,
    /// Apply registered writes.
    Action = 0x05,
    /// Reset the control table to factory defaults.
    FactoryReset = 0x06,
    /// Reboot the servo (clears a hardware-error shutdown).
    Reboot = 0x08,
    /// Clear the multi-turn position information.
    Clear = 0x10,
    /// A status packet (a servo's reply).
    Status = 0x55,
    /// Read the same field of several servos; each answers in turn.
    SyncRead = 0x82,
    /// Write the same field of several servos.
    SyncWrite = 0x83,
    /// Sync Read answered by one combined packet.
    FastSyncRead = 0x8A,
    /// Read different fields of several servos.
    BulkRead = 0x92,
    /// Write different fields of several servos.
    BulkWrite = 0x93,
    /// Bulk Read answered by one combined packet.
    FastBulkRead = 0x9A,
}

impl Instruction {
    /// The instruction for a code, if known.
    pub fn from_code(code: u8) -> Option<Self> {
        use Instruction::*;
        Some(match code {
            0x01 => Ping,
            0x02 => Read,
            0x03 => Write,
            0x04 => RegWrite,
            0x05 => Action,
            0x06 => FactoryReset,
            0x08 => Reboot,
            0x10 => Clear,
            0x55 => Status,
            0x82 => SyncRead,
            0x83 => SyncWrite,
            0x8A => FastSyncRead,
            0x92 => BulkRead,
            0x93 => BulkWrite,
            0x9A => FastBulkRead,
            _ => return None,
        })
    }

    /// The instruction's name, for messages.
    pub fn name(self) -> &'static str {
        use Instruction::*;
        match self {
            Ping => "Ping",
            Read => "Read",
            Write => "Write",
            RegWrite => "RegWrite",
            Action => "Action",
            FactoryReset => "FactoryReset",
            Reboot => "Reboot",
            Clear => "Clear",
            Status => "Status",
            SyncRead => "SyncRead",
            SyncWrite => "SyncWrite",
            FastSyncRead => "FastSyncRead",
            BulkRead => "BulkRead",
            BulkWrite => "BulkWrite",
            FastBulkRead => "FastBulkRead",
        }
    }
}

/// What can be wrong with a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// The packet would exceed [`MAX_PACKET_LEN`].
    #[error("packet too long ({0} bytes)")]
    TooLong(usize),
    /// The CRC does not match.
    #[error("CRC mismatch: packet says {got:#06x}, computed {expected:#06x}")]
    Crc {
        /// CRC carried by the packet.
        got: u16,
        /// CRC computed over the packet.
        expected: u16,
    },
    /// The bytes are not a complete packet of the expected kind.
    #[error("malformed packet: {0}")]
    Malformed(&'static str),
}

/// The error byte of a status packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StatusError(pub u8);

/// The kind of error in the low 7 bits of a status error byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// 1: the servo failed to process the instruction.
    ResultFail,
    /// 2: undefined instruction, or Action without RegWrite.
    Instruction,
    /// 3: the servo saw a CRC mismatch.
    Crc,
    /// 4: the data is out of range.
    DataRange,
    /// 5: the data is shorter than the field.
    DataLength,
    /// 6: the data exceeds a limit.
    DataLimit,
    /// 7: the field is read-only, or EEPROM while torque is on.
    Access,
    /// Any other value.
    Other(u8),
}

impl StatusError {
    /// `true` when bit 7 (Alert) is set: read Hardware Error Status (address 70).
    pub fn alert(self) -> bool {
        self.0 & 0x80 != 0
    }

    /// The error kind, `None` when the low 7 bits are zero.
    pub fn kind(self) -> Option<ErrorKind> {
        Some(match self.0 & 0x7F {
            0 => return None,
            1 => ErrorKind::ResultFail,
            2 => ErrorKind::Instruction,
            3 => ErrorKind::Crc,
            4 => ErrorKind::DataRange,
            5 => ErrorKind::DataLength,
            6 => ErrorKind::DataLimit,
            7 => ErrorKind::Access,
            n => ErrorKind::Other(n),
        })
    }

    /// `true` when neither an error nor the alert bit is set.
    pub fn is_ok(self) -> bool {
        self.0 == 0
    }
}

impl ErrorKind {
    /// The e-manual's description of the error.
    pub fn describe(self) -> &'static str {
        match self {
            ErrorKind::ResultFail => "result fail",
            ErrorKind::Instruction => "instruction error",
            ErrorKind::Crc => "CRC error",
            ErrorKind::DataRange => "data range error",
            ErrorKind::DataLength => "data length error",
            ErrorKind::DataLimit => "data limit error",
            ErrorKind::Access => "access error",
            ErrorKind::Other(_) => "unknown error",
        }
    }
}

impl std::fmt::Display for StatusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.kind() {
            Some(k) => write!(f, "{} ({:#04x})", k.describe(), self.0 & 0x7F)?,
            None => write!(f, "no error")?,
        }
        if self.alert() {
            write!(f, ", hardware alert")?;
        }
        Ok(())
    }
}

/// Writes a packet into `out` (cleared first): header, `id`, LEN, `code`, the parameters with
/// stuffing as the C++ SDK applies it, and the CRC over the stuffed bytes.
///
/// Allocation-free once `out` has the capacity.
pub fn encode(out: &mut Vec<u8>, id: u8, code: u8, params: &[u8]) -> Result<(), PacketError> {
    out.clear();
    out.extend_from_slice(&HEADER);
    out.push(id);
    out.extend_from_slice(&[0, 0]);
    out.push(code);
    // C++ `addStuffing` leaves packets with LEN < 8 (fewer than 5 parameters) alone.
    let stuff = params.len() + 3 >= 8;
    let mut run = 0u8; // how much of `FF FF FD` the parameter bytes end with
    for &b in params {
        out.push(b);
        if !stuff {
            continue;
        }
        run = match (run, b) {
            (2, 0xFD) => {
                out.push(0xFD);
                0
            }
            (_, 0xFF) => (run + 1).min(2),
            _ => 0,
        };
    }
    let len = out.len() - 7 + 2;
    if out.len() + 2 > MAX_PACKET_LEN {
        return Err(PacketError::TooLong(out.len() + 2));
    }
    out[5] = (len & 0xFF) as u8;
    out[6] = (len >> 8) as u8;
    let c = crc::crc16(out);
    out.extend_from_slice(&c.to_le_bytes());
    Ok(())
}

/// Writes an instruction packet into `out`. See [`encode`].
pub fn encode_instruction(
    out: &mut Vec<u8>,
    id: u8,
    instruction: Instruction,
    params: &[u8],
) -> Result<(), PacketError> {
    encode(out, id, instruction as u8, params)
}

/// Writes a status packet into `out`: `params` are the data after the error byte.
pub fn encode_status(
    out: &mut Vec<u8>,
    id: u8,
    error: StatusError,
    data: &[u8],
    scratch: &mut Vec<u8>,
) -> Result<(), PacketError> {
    scratch.clear();
    scratch.push(error.0);
    scratch.extend_from_slice(data);
    encode(out, id, Instruction::Status as u8, scratch)
}

/// Where the next packet is in a receive buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scan {
    /// More bytes are needed.
    Incomplete,
    /// The first `n` bytes are not (the start of) a packet: drop them and scan again.
    Skip(usize),
    /// A complete packet of `len` bytes starts at 0 (its CRC may still be wrong).
    Packet {
        /// Servo ID.
        id: u8,
        /// Instruction code (0x55 for a status).
        code: u8,
        /// Total length in bytes, header to CRC.
        len: usize,
        /// Whether the CRC matches.
        crc_ok: bool,
    },
}

/// Finds the next packet at the start of `buf`. Never panics, whatever the bytes.
pub fn scan(buf: &[u8]) -> Scan {
    // Find the header FF FF FD (followed by a reserved byte other than FD).
    let mut start = None;
    let mut i = 0;
    while i + 3 <= buf.len() {
        if buf[i] == 0xFF && buf[i + 1] == 0xFF && buf[i + 2] == 0xFD {
            start = Some(i);
            break;
        }
        i += 1;
    }
    let Some(start) = start else {
        // Keep a tail that could be the beginning of a header.
        let keep = match buf {
            [.., 0xFF, 0xFF] => 2,
            [.., 0xFF] => 1,
            _ => 0,
        };
        let drop = buf.len() - keep;
        return if drop == 0 {
            Scan::Incomplete
        } else {
            Scan::Skip(drop)
        };
    };
    if start > 0 {
        return Scan::Skip(start);
    }
    if buf.len() < 7 {
        return Scan::Incomplete;
    }
    let id = buf[4];
    let len = u16::from_le_bytes([buf[5], buf[6]]) as usize;
    if buf[3] == 0xFD || (id > MAX_ID && id != BROADCAST_ID) || len < 3 || 7 + len > MAX_PACKET_LEN
    {
        return Scan::Skip(1);
    }
    let total = 7 + len;
    if buf.len() < total {
        return Scan::Incomplete;
    }
    let expected = crc::crc16(&buf[..total - 2]);
    let got = u16::from_le_bytes([buf[total - 2], buf[total - 1]]);
    Scan::Packet {
        id,
        code: buf[7],
        len: total,
        crc_ok: expected == got,
    }
}

/// Removes stuffing from `body` (the bytes from INST to the last parameter) into `out`: an `FD`
/// that follows `FF FF FD` inside the parameters is dropped.
pub fn unstuff(body: &[u8], out: &mut Vec<u8>) {
    out.clear();
    // 0: nothing, 1: FF, 2: FF FF, 3: FF FF FD seen in the input since the last dropped byte.
    let mut state = 0u8;
    for (i, &b) in body.iter().enumerate() {
        if i == 0 {
            out.push(b);
            continue;
        }
        if state == 3 && b == 0xFD {
            state = 0;
            continue;
        }
        state = match (state, b) {
            (1 | 2, 0xFF) => 2,
            (_, 0xFF) => 1,
            (2, 0xFD) => 3,
            _ => 0,
        };
        out.push(b);
    }
}

/// A decoded packet: ID, code and the unstuffed parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decoded<'a> {
    /// Servo ID.
    pub id: u8,
    /// Instruction code.
    pub code: u8,
    /// Unstuffed parameters (for a status: starting with the error byte).
    pub params: &'a [u8],
}

/// Decodes one complete packet (`packet` is exactly one packet as found by [`scan`]) into its
/// unstuffed parameters, kept in `scratch`.
pub fn decode<'a>(packet: &[u8], scratch: &'a mut Vec<u8>) -> Result<Decoded<'a>, PacketError> {
    match scan(packet) {
        Scan::Packet {
            id,
            code,
            len,
            crc_ok,
        } if len == packet.len() => {
            if !crc_ok {
                let expected = crc::crc16(&packet[..len - 2]);
                let got = u16::from_le_bytes([packet[len - 2], packet[len - 1]]);
                return Err(PacketError::Crc { got, expected });
            }
            unstuff(&packet[7..len - 2], scratch);
            Ok(Decoded {
                id,
                code,
                params: scratch.get(1..).unwrap_or(&[]),
            })
        }
        Scan::Packet { .. } => Err(PacketError::Malformed("trailing bytes after the packet")),
        _ => Err(PacketError::Malformed("not a complete packet")),
    }
}

/// A decoded status packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status<'a> {
    /// Servo ID.
    pub id: u8,
    /// The error byte.
    pub error: StatusError,
    /// The data after the error byte.
    pub data: &'a [u8],
}

/// Decodes one complete status packet.
pub fn decode_status<'a>(
    packet: &[u8],
    scratch: &'a mut Vec<u8>,
) -> Result<Status<'a>, PacketError> {
    let d = decode(packet, scratch)?;
    if d.code != Instruction::Status as u8 {
        return Err(PacketError::Malformed("not a status packet"));
    }
    let Some((&err, data)) = d.params.split_first() else {
        return Err(PacketError::Malformed(
            "status packet without an error byte",
        ));
    };
    Ok(Status {
        id: d.id,
        error: StatusError(err),
        data,
    })
}

/// One servo's entry in a Fast Sync Read reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FastEntry<'a> {
    /// Servo ID.
    pub id: u8,
    /// Its error byte.
    pub error: StatusError,
    /// Its data.
    pub data: &'a [u8],
}

/// Total length of a Fast Sync Read reply for `n` servos of `len` bytes each.
pub const fn fast_sync_reply_len(n: usize, len: usize) -> usize {
    7 + 1 + (len + 4) * n
}

/// Splits a complete, CRC-checked Fast Sync Read reply (`55 [ERR ID DATA CRC2]×n`, not unstuffed,
/// as the SDK reads it) into entry `k`. Returns `None` when `k` is out of range or the packet is
/// too short.
pub fn fast_sync_entry(packet: &[u8], len: usize, k: usize) -> Option<FastEntry<'_>> {
    let at = 8 + k.checked_mul(len + 4)?;
    let block = packet.get(at..at + 2 + len)?;
    // The last block's CRC is the packet CRC: the block must end at least 2 bytes before the end.
    if at + 2 + len + 2 > packet.len() {
        return None;
    }
    Some(FastEntry {
        error: StatusError(block[0]),
        id: block[1],
        data: &block[2..],
    })
}

/// Parameter builders for the instructions.
pub mod params {
    /// Read: `addr u16, len u16`.
    pub fn read(out: &mut Vec<u8>, addr: u16, len: u16) {
        out.clear();
        out.extend_from_slice(&addr.to_le_bytes());
        out.extend_from_slice(&len.to_le_bytes());
    }

    /// Write: `addr u16, data…`.
    pub fn write(out: &mut Vec<u8>, addr: u16, data: &[u8]) {
        out.clear();
        out.extend_from_slice(&addr.to_le_bytes());
        out.extend_from_slice(data);
    }

    /// Sync Read and Fast Sync Read: `addr u16, len u16, id…`.
    pub fn sync_read(out: &mut Vec<u8>, addr: u16, len: u16, ids: &[u8]) {
        read(out, addr, len);
        out.extend_from_slice(ids);
    }

    /// Sync Write: `addr u16, len u16, (id, data[len])…`; `data` holds `ids.len() * len` bytes.
    /// Returns `false` (and writes nothing) when the sizes do not match.
    pub fn sync_write(out: &mut Vec<u8>, addr: u16, len: u16, ids: &[u8], data: &[u8]) -> bool {
        out.clear();
        let l = len as usize;
        if l == 0 || data.len() != ids.len() * l {
            return false;
        }
        read(out, addr, len);
        for (id, chunk) in ids.iter().zip(data.chunks_exact(l)) {
            out.push(*id);
            out.extend_from_slice(chunk);
        }
        true
    }

    /// Bulk Read: `(id, addr u16, len u16)…`.
    pub fn bulk_read(out: &mut Vec<u8>, items: &[(u8, u16, u16)]) {
        out.clear();
        for &(id, addr, len) in items {
            out.push(id);
            out.extend_from_slice(&addr.to_le_bytes());
            out.extend_from_slice(&len.to_le_bytes());
        }
    }

    /// Bulk Write: `(id, addr u16, len u16, data[len])…`.
    pub fn bulk_write(out: &mut Vec<u8>, items: &[(u8, u16, &[u8])]) {
        out.clear();
        for &(id, addr, data) in items {
            out.push(id);
            out.extend_from_slice(&addr.to_le_bytes());
            out.extend_from_slice(&(data.len() as u16).to_le_bytes());
            out.extend_from_slice(data);
        }
    }
}
