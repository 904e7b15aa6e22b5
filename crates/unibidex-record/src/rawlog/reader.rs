//! Reading a raw log back, including one cut short by a crash.

use super::wire::{
    WireCommand, WireCycle, WireEpisode, WireFollower, WireHaptic, WirePair, WireSample,
};
use super::{
    TOPIC_COMMAND, TOPIC_CYCLE, TOPIC_EPISODE, TOPIC_FOLLOWER, TOPIC_HAPTIC, TOPIC_LIMITER,
    TOPIC_SAMPLE, TOPIC_TF,
};
use crate::error::{RecordError, Result};
use std::path::Path;

/// One decoded raw-log message.
#[derive(Debug, Clone)]
pub enum LogEvent {
    /// A fresh device sample.
    Sample(WireSample),
    /// Follower states of one tick.
    Follower(WirePair<WireFollower>),
    /// Commands of one tick.
    Command(WirePair<WireCommand>),
    /// Haptic cues of one tick.
    Haptic(WirePair<WireHaptic>),
    /// Controller internals of one tick (the tick's last message).
    Cycle(Box<WireCycle>),
    /// An episode command.
    Episode(WireEpisode),
    /// The last-line limiter's counts after a tick it intervened in (`/follower/limiter`).
    Limiter(super::wire::WireLimiter),
    /// A camera frame (`/camera/<name>`).
    Image(Box<WireImage>),
    /// The cell's geometry (`/scene/model`).
    SceneModel(Box<super::wire::WireSceneModel>),
    /// The cell's body poses at one tick (`/scene/poses`).
    ScenePoses(Box<super::wire::WireScenePoses>),
}

impl LogEvent {
    /// Folds a control-loop message into `rec`, the cycle record being rebuilt from the log:
    /// the sample, the follower states, the commands and the haptic cues fill their fields, and
    /// the cycle message (a tick's last) the controller internals. Returns `true` on the cycle
    /// message, when `rec` holds the whole tick; episode, camera and scene messages leave it as it is.
    pub fn apply_to(&self, rec: &mut unibidex_core::CycleRecord) -> bool {
        match self {
            LogEvent::Sample(s) => rec.sample = s.to_sample(),
            LogEvent::Follower(f) => {
                rec.arms.left.state = f.left.to_state();
                rec.arms.right.state = f.right.to_state();
            }
            LogEvent::Command(c) => {
                rec.arms.left.command = c.left.to_command();
                rec.arms.right.command = c.right.to_command();
            }
            LogEvent::Haptic(h) => {
                rec.arms.left.haptic = h.left.to_cue();
                rec.arms.right.haptic = h.right.to_cue();
            }
            LogEvent::Cycle(c) => {
                c.apply(rec);
                return true;
            }
            LogEvent::Episode(_)
            | LogEvent::Limiter(_)
            | LogEvent::Image(_)
            | LogEvent::SceneModel(_)
            | LogEvent::ScenePoses(_) => {}
        }
        false
    }
}

/// A camera frame as the raw log holds it.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct WireImage {
    /// The camera (its `/camera/<name>` topic's name; filled in by the reader).
    #[serde(skip)]
    pub camera: String,
    /// Capture stamp.
    pub timestamp: WireTime,
    /// The JPEG bytes, base64.
    pub data: String,
    /// The camera's sequence number.
    #[serde(default)]
    pub seq: u64,
    /// Width, pixels.
    #[serde(default)]
    pub width: u32,
    /// Height, pixels.
    #[serde(default)]
    pub height: u32,
}

/// Foxglove's `time` as read back.
#[derive(Debug, Clone, Copy, serde::Deserialize)]
pub struct WireTime {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl WireTime {
    /// The stamp in ns (saturating: a damaged or hostile log cannot overflow it).
    pub fn stamp_ns(&self) -> u64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(self.nsec)
    }
}

impl WireImage {
    /// The capture stamp, ns.
    pub fn stamp_ns(&self) -> u64 {
        self.timestamp.stamp_ns()
    }

    /// The JPEG bytes.
    pub fn jpeg(&self) -> Option<Vec<u8>> {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD
            .decode(self.data.as_bytes())
            .ok()
    }
}

/// What reading a log found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    /// Messages decoded.
    pub messages: u64,
    /// Messages on unknown topics or that failed to decode (skipped).
    pub skipped: u64,
    /// `true` when the file ended early (no footer: the session was killed); everything before
    /// the cut was read.
    pub truncated: bool,
}

/// Reads every message of the log at `path` in file order, calling `f` for each. A file cut
/// short (crash) is read up to the cut and reported as `truncated`.
pub fn read_log(path: &Path, f: impl FnMut(LogEvent)) -> Result<ReadReport> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::io("read", path, e))?;
    read_log_bytes(&bytes, path, f)
}

const CHUNK: u8 = 0x06;

/// Largest chunk the reader decompresses, bytes. The writer closes its chunks at 1 MiB (one
/// message may make a chunk larger); a chunk header claiming more is damage, and reading stops
/// there as at a cut.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// [`read_log`] of a log already in memory; `path` only names it in errors and logs.
///
/// The records are walked here rather than by `mcap::MessageStream`, so that no length field of a
/// damaged file decides an allocation and no record the reader does not need is parsed (the
/// `mcap` crate panics on some malformed attachment records and reserves whatever a record inside
/// a chunk claims): a chunk is decompressed as a stream into a buffer that grows with the bytes
/// that really come out (at most its declared size, at most [`MAX_CHUNK_BYTES`]), and the records
/// inside it are read from that buffer. Damage ends the log there, as a cut does.
pub fn read_log_bytes(
    bytes: &[u8],
    path: &Path,
    mut f: impl FnMut(LogEvent),
) -> Result<ReadReport> {
    let mut report = ReadReport {
        // A finished log ends with the footer and the closing magic; a killed session's does not.
        truncated: !bytes.ends_with(mcap::MAGIC),
        ..ReadReport::default()
    };
    let Some(body) = bytes.strip_prefix(mcap::MAGIC) else {
        return Err(RecordError::Mcap {
            path: path.to_path_buf(),
            detail: "not an MCAP file (no magic)".into(),
        });
    };
    let mut topics: std::collections::HashMap<u16, String> = std::collections::HashMap::new();
    let mut on_message = |topic: &str, data: &[u8], report: &mut ReadReport| {
        let ev = match topic {
            TOPIC_SAMPLE => serde_json::from_slice(data).map(LogEvent::Sample),
            TOPIC_FOLLOWER => serde_json::from_slice(data).map(LogEvent::Follower),
            TOPIC_COMMAND => serde_json::from_slice(data).map(LogEvent::Command),
            TOPIC_HAPTIC => serde_json::from_slice(data).map(LogEvent::Haptic),
            TOPIC_CYCLE => serde_json::from_slice(data).map(|c| LogEvent::Cycle(Box::new(c))),
            TOPIC_EPISODE => serde_json::from_slice(data).map(LogEvent::Episode),
            TOPIC_LIMITER => serde_json::from_slice(data).map(LogEvent::Limiter),
            super::TOPIC_SCENE_MODEL => {
                serde_json::from_slice(data).map(|m| LogEvent::SceneModel(Box::new(m)))
            }
            super::TOPIC_SCENE_POSES => {
                serde_json::from_slice(data).map(|p| LogEvent::ScenePoses(Box::new(p)))
            }
            // A view of `/control/cycle` for Foxglove: nothing to read back.
            TOPIC_TF => return,
            t if t.starts_with(super::TOPIC_CAMERA_PREFIX) => {
                serde_json::from_slice::<WireImage>(data).map(|mut i| {
                    i.camera = t[super::TOPIC_CAMERA_PREFIX.len()..].to_string();
                    LogEvent::Image(Box::new(i))
                })
            }
            _ => {
                report.skipped += 1;
                return;
            }
        };
        match ev {
            Ok(ev) => {
                report.messages += 1;
                f(ev);
            }
            Err(e) => {
                report.skipped += 1;
                tracing::debug!("undecodable {topic} message: {e}");
            }
        }
    };
    // Channels and messages of one record (at the top level or inside a chunk).
    let mut on_record = |r: mcap::records::Record<'_>,
                         topics: &mut std::collections::HashMap<u16, String>,
                         report: &mut ReadReport| {
        match r {
            mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            mcap::records::Record::Message { header, data } => {
                match topics.get(&header.channel_id) {
                    Some(t) => on_message(t, &data, report),
                    None => report.skipped += 1,
                }
            }
            _ => {}
        }
    };
    let ends_early = |why: String, report: &mut ReadReport| {
        tracing::warn!(path = %path.display(), "raw log ends early: {why}");
        report.truncated = true;
    };
    // Records of the file, then of each chunk: only channels, messages and chunks are parsed
    // (by `mcap::parse_record`); everything else is skipped unparsed.
    let mut damage = None;
    let walked = walk(body, true, |op, rec| {
        if damage.is_some() {
            return;
        }
        if op != CHUNK {
            match mcap::parse_record(op, rec) {
                Ok(r) => on_record(r, &mut topics, &mut report),
                Err(e) => damage = Some(e.to_string()),
            }
            return;
        }
        // The chunk is read here (a cut one too: up to the cut), its records below.
        let (records, cut) = match chunk_records(rec) {
            Ok(v) => v,
            Err(why) => {
                damage = Some(why);
                return;
            }
        };
        let mut inner_damage = None;
        let inner = walk(&records, false, |op, rec| {
            if inner_damage.is_some() {
                return;
            }
            match mcap::parse_record(op, rec) {
                Ok(r) => on_record(r, &mut topics, &mut report),
                Err(e) => inner_damage = Some(e.to_string()),
            }
        });
        if let Some(why) = cut.or(inner_damage).or(inner.err()) {
            damage.get_or_insert(why);
        }
    });
    if let Some(why) = damage.or(walked.err()) {
        ends_early(why, &mut report);
    }
    Ok(report)
}

/// Walks the records of `buf` (`opcode`, `u64` length, body), calling `on` with the opcode and
/// body of each channel, message and (at the top level) chunk record, until the footer, the end
/// or `on`'s first failure. Damage (a record that runs past the end) is `Err`.
fn walk(buf: &[u8], top: bool, mut on: impl FnMut(u8, &[u8])) -> std::result::Result<(), String> {
    const CHANNEL: u8 = 0x04;
    const MESSAGE: u8 = 0x05;
    const FOOTER: u8 = 0x02;
    let mut rest = buf;
    while !rest.is_empty() {
        if top && rest == mcap::MAGIC {
            return Ok(());
        }
        let Some((head, tail)) = rest.split_at_checked(9) else {
            return Err(format!("{} bytes of a record header", rest.len()));
        };
        let op = head[0];
        let mut len = [0u8; 8];
        len.copy_from_slice(&head[1..9]);
        let len = u64::from_le_bytes(len);
        let Some((body, after)) = usize::try_from(len)
            .ok()
            .and_then(|n| tail.split_at_checked(n))
        else {
            if top && op == CHUNK {
                // A session killed while writing a chunk: what of it is there.
                on(op, tail);
            }
            return Err(format!(
                "a record of {len} bytes with {} left in the file",
                tail.len()
            ));
        };
        match op {
            FOOTER if top => return Ok(()),
            CHANNEL | MESSAGE => on(op, body),
            CHUNK if top => on(op, body),
            _ => {}
        }
        rest = after;
    }
    Ok(())
}

/// The records of one chunk record's body, decompressed (see [`read_log_bytes`]), and whether
/// the chunk is cut short (then the records are those of the part that is there).
fn chunk_records(
    body: &[u8],
) -> std::result::Result<(std::borrow::Cow<'_, [u8]>, Option<String>), String> {
    use std::io::Read;
    // message_start_time, message_end_time, uncompressed_size (u64), uncompressed_crc (u32),
    // compression (u32 length + bytes), compressed_size (u64), records.
    let u64_at = |at: usize| -> Option<u64> {
        let b = body.get(at..at.checked_add(8)?)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    };
    let short = || "a chunk header cut short".to_string();
    let size = u64_at(16).ok_or_else(short)?;
    let clen = body
        .get(28..32)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or_else(short)?;
    let compression = body.get(32..32 + clen).ok_or_else(short)?;
    let compressed_size = u64_at(32 + clen).ok_or_else(short)?;
    let data = &body[32 + clen + 8..];
    let (data, mut cut) = match usize::try_from(compressed_size) {
        Ok(n) if n <= data.len() => (&data[..n], None),
        _ => (
            data,
            Some(format!(
                "a chunk of {compressed_size} bytes with {} in the file",
                data.len()
            )),
        ),
    };
    if size > MAX_CHUNK_BYTES {
        return Err(format!(
            "a chunk claims {size} bytes (more than {MAX_CHUNK_BYTES})"
        ));
    }
    match compression {
        b"" => Ok((std::borrow::Cow::Borrowed(data), cut)),
        b"zstd" => {
            let mut out = Vec::new();
            // On an error (a cut chunk) `out` keeps what was decompressed before it.
            let read = zstd::stream::read::Decoder::new(data)
                .map_err(|e| format!("chunk: {e}"))?
                .take(size + 1)
                .read_to_end(&mut out);
            if cut.is_none() {
                if let Err(e) = read {
                    cut = Some(format!("chunk: {e}"));
                } else if out.len() as u64 != size {
                    cut = Some(format!(
                        "a chunk holds {} bytes, its header says {size}",
                        out.len()
                    ));
                }
            }
            out.truncate(usize::try_from(size).unwrap_or(usize::MAX));
            Ok((std::borrow::Cow::Owned(out), cut))
        }
        c => Err(format!(
            "chunk compression `{}` is not read",
            String::from_utf8_lossy(&c[..c.len().min(32)])
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut v = vec![op];
        v.extend_from_slice(&(body.len() as u64).to_le_bytes());
        v.extend_from_slice(body);
        v
    }

    /// A log of a header and one zstd chunk whose header claims `claimed` uncompressed bytes.
    fn log_with_chunk(inner: &[u8], claimed: u64) -> Vec<u8> {
        let compressed = zstd::bulk::compress(inner, 3).expect("zstd");
        let mut chunk = Vec::new();
        chunk.extend_from_slice(&0u64.to_le_bytes());
        chunk.extend_from_slice(&0u64.to_le_bytes());
        chunk.extend_from_slice(&claimed.to_le_bytes());
        chunk.extend_from_slice(&0u32.to_le_bytes());
        chunk.extend_from_slice(&string("zstd"));
        chunk.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&compressed);
        let mut header = string("");
        header.extend_from_slice(&string("test"));
        let mut v = mcap::MAGIC.to_vec();
        v.extend(record(0x01, &header));
        v.extend(record(0x06, &chunk));
        v.extend(record(0x02, &[0u8; 20]));
        v.extend_from_slice(mcap::MAGIC);
        v
    }

    #[test]
    fn a_sound_chunk_reads_to_the_end() {
        let mut channel = 1u16.to_le_bytes().to_vec();
        channel.extend_from_slice(&0u16.to_le_bytes());
        channel.extend(string(TOPIC_EPISODE));
        channel.extend(string("json"));
        channel.extend_from_slice(&0u32.to_le_bytes());
        let inner = record(0x04, &channel);
        let log = log_with_chunk(&inner, inner.len() as u64);
        let r = read_log_bytes(&log, Path::new("sound.mcap"), |_| {}).expect("read");
        assert!(!r.truncated, "{r:?}");
    }

    #[test]
    fn a_record_length_inside_a_chunk_does_not_decide_an_allocation() {
        // Found by fuzzing: a message record inside a chunk claiming 3.5e18 bytes made
        // `mcap::MessageStream` reserve that much and abort the process.
        let mut inner = vec![0x05];
        inner.extend_from_slice(&0x3030_3030_3030_3030u64.to_le_bytes());
        inner.extend_from_slice(&[0u8; 16]);
        let log = log_with_chunk(&inner, inner.len() as u64);
        let mut n = 0;
        let r = read_log_bytes(&log, Path::new("damaged.mcap"), |_| n += 1).expect("read");
        assert!(r.truncated);
        assert_eq!((n, r.messages), (0, 0));
    }

    #[test]
    fn a_chunk_that_claims_too_much_ends_the_log_there() {
        for claimed in [u64::MAX, MAX_CHUNK_BYTES + 1, 1 << 30] {
            let log = log_with_chunk(&[0u8; 32], claimed);
            let r = read_log_bytes(&log, Path::new("damaged.mcap"), |_| {}).expect("read");
            assert!(r.truncated, "{claimed}");
        }
        // Claiming less or more than the chunk holds is damage too.
        for claimed in [16, 33] {
            let log = log_with_chunk(&[0u8; 32], claimed);
            let r = read_log_bytes(&log, Path::new("damaged.mcap"), |_| {}).expect("read");
            assert!(r.truncated, "{claimed}");
        }
    }

    #[test]
    fn records_the_reader_does_not_need_are_not_parsed() {
        // Found by fuzzing: this attachment record made `mcap::parse_record` slice out of bounds
        // (a panic) in `mcap::MessageStream`.
        let log = [
            0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x09, 0x23, 0x00, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x36, 0x00, 0x00, 0x00, 0x00,
            0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x89, 0x00, 0x00, 0x20, 0x82,
            0x48, 0x8a,
        ];
        let r = read_log_bytes(&log, Path::new("damaged.mcap"), |_| {}).expect("read");
        assert!(r.truncated);
    }

    #[test]
    fn image_stamps_saturate() {
        let t = WireTime {
            sec: u64::MAX,
            nsec: 5,
        };
        assert_eq!(t.stamp_ns(), u64::MAX);
    }
}
