//! The Linux input-event ABI (`struct input_event` of `<linux/input.h>`) and a parser of a byte
//! stream of such records.
//!
//! A record is `struct timeval` (two `long`s: seconds, microseconds), `__u16 type`,
//! `__u16 code`, `__s32 value`, in native byte order: 24 bytes on 64-bit Linux, 16 on 32-bit.
//! An evdev device returns whole records from every `read`; a FIFO or a file may split them, so
//! the parser carries a partial record over to the next read.

/// Bytes of one `long` of `struct timeval` on this target.
const WORD: usize = std::mem::size_of::<usize>();

/// Bytes of one `struct input_event` on this target (24 on 64-bit Linux).
pub const EVENT_SIZE: usize = 2 * WORD + 8;

/// `EV_SYN`: end of a packet of events.
pub const EV_SYN: u16 = 0x00;
/// `EV_KEY`: a key or button changed state.
pub const EV_KEY: u16 = 0x01;
/// `EV_MSC`: miscellaneous (keyboards send the scan code as `MSC_SCAN` before each key event).
pub const EV_MSC: u16 = 0x04;
/// `EV_MAX`: the largest event type the kernel defines.
pub const EV_MAX: u16 = 0x1f;

/// `EV_KEY` value of a release.
pub const KEY_RELEASE: i32 = 0;
/// `EV_KEY` value of a press.
pub const KEY_PRESS: i32 = 1;
/// `EV_KEY` value of an autorepeat while held.
pub const KEY_REPEAT: i32 = 2;

/// One input event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputEvent {
    /// Time of the event, seconds (the kernel's `CLOCK_REALTIME` unless the reader changed it).
    pub sec: i64,
    /// Microseconds within the second, `0..1_000_000`.
    pub usec: i64,
    /// Event type (`EV_KEY`, `EV_SYN`, …).
    pub kind: u16,
    /// Key code for `EV_KEY` (`KEY_A` = 30, …).
    pub code: u16,
    /// For `EV_KEY`: 0 release, 1 press, 2 autorepeat.
    pub value: i32,
}

/// Why a record was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Malformed {
    /// The type is above `EV_MAX`.
    UnknownType(u16),
    /// An `EV_KEY` value other than release, press or autorepeat.
    BadKeyValue(i32),
    /// Microseconds outside `0..1_000_000`, or negative seconds.
    BadTime,
}

impl std::fmt::Display for Malformed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Malformed::UnknownType(t) => write!(f, "unknown event type {t:#x}"),
            Malformed::BadKeyValue(v) => write!(f, "key event value {v} (expected 0, 1 or 2)"),
            Malformed::BadTime => write!(f, "timestamp out of range"),
        }
    }
}

impl InputEvent {
    /// The event time in microseconds.
    pub fn micros(&self) -> i64 {
        self.sec.saturating_mul(1_000_000).saturating_add(self.usec)
    }

    /// Decodes one record (`bytes.len()` must be [`EVENT_SIZE`]; shorter input gives `None`).
    pub fn decode(bytes: &[u8]) -> Option<Result<Self, Malformed>> {
        let rec = bytes.get(..EVENT_SIZE)?;
        let word = |i: usize| read_long(&rec[i * WORD..(i + 1) * WORD]);
        let tail = &rec[2 * WORD..];
        let ev = InputEvent {
            sec: word(0),
            usec: word(1),
            kind: u16::from_ne_bytes([tail[0], tail[1]]),
            code: u16::from_ne_bytes([tail[2], tail[3]]),
            value: i32::from_ne_bytes([tail[4], tail[5], tail[6], tail[7]]),
        };
        Some(ev.validate().map(|()| ev))
    }

    fn validate(&self) -> Result<(), Malformed> {
        if self.kind > EV_MAX {
            return Err(Malformed::UnknownType(self.kind));
        }
        if self.kind == EV_KEY && !(KEY_RELEASE..=KEY_REPEAT).contains(&self.value) {
            return Err(Malformed::BadKeyValue(self.value));
        }
        if self.sec < 0 || !(0..1_000_000).contains(&self.usec) {
            return Err(Malformed::BadTime);
        }
        Ok(())
    }

    /// Encodes the record as the kernel writes it (for tests, and for feeding a FIFO).
    pub fn encode(&self) -> [u8; EVENT_SIZE] {
        let mut out = [0u8; EVENT_SIZE];
        let mut put_word = |i: usize, v: i64| write_long(&mut out[i * WORD..(i + 1) * WORD], v);
        put_word(0, self.sec);
        put_word(1, self.usec);
        let t = 2 * WORD;
        out[t..t + 2].copy_from_slice(&self.kind.to_ne_bytes());
        out[t + 2..t + 4].copy_from_slice(&self.code.to_ne_bytes());
        out[t + 4..t + 8].copy_from_slice(&self.value.to_ne_bytes());
        out
    }

    /// A key event at `micros` µs.
    pub fn key(micros: i64, code: u16, value: i32) -> Self {
        InputEvent {
            sec: micros.div_euclid(1_000_000),
            usec: micros.rem_euclid(1_000_000),
            kind: EV_KEY,
            code,
            value,
        }
    }

    /// An `EV_SYN` / `SYN_REPORT` at `micros` µs.
    pub fn syn(micros: i64) -> Self {
        InputEvent {
            kind: EV_SYN,
            code: 0,
            value: 0,
            ..Self::key(micros, 0, 0)
        }
    }
}

/// Reads a C `long` (`WORD` bytes, native order).
fn read_long(b: &[u8]) -> i64 {
    let mut w = [0u8; WORD];
    w.copy_from_slice(&b[..WORD]);
    isize::from_ne_bytes(w) as i64
}

/// Writes a C `long` (`WORD` bytes, native order; truncated on 32-bit targets).
fn write_long(dst: &mut [u8], v: i64) {
    dst[..WORD].copy_from_slice(&(v as isize).to_ne_bytes());
}

/// Splits a byte stream into input events, carrying partial records across reads.
#[derive(Debug, Default)]
pub struct EventParser {
    partial: Vec<u8>,
    malformed: u64,
}

impl EventParser {
    /// A parser with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Parses `bytes` (what one `read` returned), calling `on_event` for each complete record
    /// and `on_malformed` for each rejected one (which is skipped). A trailing partial record is
    /// kept for the next call.
    pub fn feed(
        &mut self,
        mut bytes: &[u8],
        mut on_event: impl FnMut(InputEvent),
        mut on_malformed: impl FnMut(Malformed),
    ) {
        let mut handle = |rec: &[u8], malformed: &mut u64| match InputEvent::decode(rec) {
            Some(Ok(ev)) => on_event(ev),
            Some(Err(m)) => {
                *malformed += 1;
                on_malformed(m);
            }
            None => {}
        };
        if !self.partial.is_empty() {
            let need = EVENT_SIZE - self.partial.len();
            let take = need.min(bytes.len());
            self.partial.extend_from_slice(&bytes[..take]);
            bytes = &bytes[take..];
            if self.partial.len() < EVENT_SIZE {
                return;
            }
            let rec = std::mem::take(&mut self.partial);
            handle(&rec, &mut self.malformed);
        }
        let mut chunks = bytes.chunks_exact(EVENT_SIZE);
        for rec in &mut chunks {
            handle(rec, &mut self.malformed);
        }
        self.partial.extend_from_slice(chunks.remainder());
    }

    /// Bytes of an incomplete record waiting for the rest.
    pub fn pending(&self) -> usize {
        self.partial.len()
    }

    /// Records rejected so far.
    pub fn malformed(&self) -> u64 {
        self.malformed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_all(parser: &mut EventParser, bytes: &[u8]) -> (Vec<InputEvent>, Vec<Malformed>) {
        let (mut evs, mut bad) = (Vec::new(), Vec::new());
        parser.feed(bytes, |e| evs.push(e), |m| bad.push(m));
        (evs, bad)
    }

    #[test]
    fn the_record_layout_is_the_kernel_abi() {
        assert_eq!(
            EVENT_SIZE,
            if cfg!(target_pointer_width = "64") {
                24
            } else {
                16
            }
        );
        let ev = InputEvent::key(1_700_000_000_250_000, 30, KEY_PRESS);
        let b = ev.encode();
        if cfg!(all(target_pointer_width = "64", target_endian = "little")) {
            // struct timeval { 1700000000, 250000 }, type 1, code 30, value 1.
            assert_eq!(&b[..8], &1_700_000_000i64.to_le_bytes());
            assert_eq!(&b[8..16], &250_000i64.to_le_bytes());
            assert_eq!(&b[16..], &[1, 0, 30, 0, 1, 0, 0, 0]);
        }
        assert_eq!(InputEvent::decode(&b), Some(Ok(ev)));
        assert_eq!(ev.micros(), 1_700_000_000_250_000);
    }

    #[test]
    fn records_split_across_reads_are_reassembled() {
        let evs: Vec<InputEvent> = (0..5)
            .map(|i| InputEvent::key(1_000_000 + i * 10, 48, (i % 3) as i32))
            .collect();
        let bytes: Vec<u8> = evs.iter().flat_map(|e| e.encode()).collect();
        for step in [1, 5, 7, EVENT_SIZE - 1, EVENT_SIZE, EVENT_SIZE + 3, 1000] {
            let mut p = EventParser::new();
            let mut got = Vec::new();
            for chunk in bytes.chunks(step) {
                p.feed(chunk, |e| got.push(e), |m| panic!("{m}"));
            }
            assert_eq!(got, evs, "read size {step}");
            assert_eq!(p.pending(), 0);
        }
    }

    #[test]
    fn a_short_read_yields_nothing_until_completed() {
        let b = InputEvent::key(5, 30, 1).encode();
        let mut p = EventParser::new();
        let (evs, bad) = parse_all(&mut p, &b[..EVENT_SIZE - 1]);
        assert!(evs.is_empty() && bad.is_empty());
        assert_eq!(p.pending(), EVENT_SIZE - 1);
        assert!(InputEvent::decode(&b[..3]).is_none());
        let (evs, _) = parse_all(&mut p, &b[EVENT_SIZE - 1..]);
        assert_eq!(evs.len(), 1);
    }

    #[test]
    fn malformed_records_are_skipped_and_counted() {
        let good = InputEvent::key(10, 30, KEY_PRESS);
        let bad_type = InputEvent {
            kind: 0x7777,
            ..good
        };
        let bad_value = InputEvent { value: 7, ..good };
        let bad_time = InputEvent {
            usec: 2_000_000,
            ..good
        };
        let negative = InputEvent { sec: -1, ..good };
        let bytes: Vec<u8> = [good, bad_type, bad_value, bad_time, negative, good]
            .iter()
            .flat_map(|e| e.encode())
            .collect();
        let mut p = EventParser::new();
        let (evs, bad) = parse_all(&mut p, &bytes);
        assert_eq!(evs, vec![good, good]);
        assert_eq!(
            bad,
            vec![
                Malformed::UnknownType(0x7777),
                Malformed::BadKeyValue(7),
                Malformed::BadTime,
                Malformed::BadTime
            ]
        );
        assert_eq!(p.malformed(), 4);
        // Garbage that is all 0xff is rejected, not misread as a key.
        let (evs, bad) = parse_all(&mut EventParser::new(), &[0xff; EVENT_SIZE * 3]);
        assert!(evs.is_empty());
        assert_eq!(bad.len(), 3);
    }

    #[test]
    fn non_key_events_pass_through() {
        let msc = InputEvent {
            kind: EV_MSC,
            code: 4,
            value: 0x70004,
            ..InputEvent::syn(3)
        };
        let bytes: Vec<u8> = [msc, InputEvent::syn(3)]
            .iter()
            .flat_map(|e| e.encode())
            .collect();
        let (evs, bad) = parse_all(&mut EventParser::new(), &bytes);
        assert_eq!(evs.len(), 2);
        assert!(bad.is_empty());
        assert_eq!(evs[0].value, 0x70004);
    }
}
