//! Where recorded data comes from: the identity of a raw log, what recorded it (controller,
//! modality, software version), and per episode the log and start tick it was built from.
//!
//! Every raw log written by the [`Recorder`](crate::Recorder) starts with an MCAP metadata
//! record named [`SESSION_METADATA`] holding a [`SessionInfo`]: a session id unique to the
//! recording, the controller, the modality and the software version. A log written before
//! session ids existed is identified by the SHA-1 of its bytes instead (`sha1:<hex>`, what
//! `sha1sum` prints). Each dataset episode records its [`EpisodeSource`] — the log's id and the
//! tick of the episode's `start` event — so the same episode is never added twice
//! (`dataset export` of a log already in the dataset, `dataset repair` run twice).

use crate::error::{RecordError, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// Name of the MCAP metadata record that identifies a recording session.
pub const SESSION_METADATA: &str = "unibidex.session";

/// The software version written into logs and datasets.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// What recorded a session: written into its raw log at the start and into every episode the
/// session saves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionInfo {
    /// Unique per recording session (32 hex digits).
    pub session_id: String,
    /// The control law (`unibidex`, `naive-vr`, `naive-lf`), if known.
    pub controller: Option<String>,
    /// The input modality (`vr`, `lf`), if known.
    pub modality: Option<String>,
    /// The software version that recorded it.
    pub version: String,
}

impl Default for SessionInfo {
    fn default() -> Self {
        Self::new(None, None)
    }
}

impl SessionInfo {
    /// A new session (a fresh id, this software's version).
    pub fn new(controller: Option<String>, modality: Option<String>) -> Self {
        Self {
            session_id: new_session_id(),
            controller,
            modality,
            version: VERSION.to_string(),
        }
    }

    /// The metadata record's key/value map.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("session_id".into(), self.session_id.clone());
        m.insert("version".into(), self.version.clone());
        if let Some(c) = &self.controller {
            m.insert("controller".into(), c.clone());
        }
        if let Some(c) = &self.modality {
            m.insert("modality".into(), c.clone());
        }
        m
    }

    /// Reads a metadata record's map (`None` without a non-empty `session_id`).
    pub fn from_map(m: &BTreeMap<String, String>) -> Option<Self> {
        let id = m.get("session_id").filter(|s| !s.is_empty())?;
        Some(Self {
            session_id: id.clone(),
            controller: m.get("controller").cloned(),
            modality: m.get("modality").cloned(),
            version: m.get("version").cloned().unwrap_or_default(),
        })
    }
}

/// Where one episode came from and what recorded it: the per-episode `unibidex/*` columns of
/// `meta/episodes/…parquet`. Every field is optional: episodes written before these columns
/// existed have none.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EpisodeSource {
    /// `unibidex/controller`.
    pub controller: Option<String>,
    /// `unibidex/modality`.
    pub modality: Option<String>,
    /// `unibidex/version`: the software version that recorded the episode.
    pub version: Option<String>,
    /// `unibidex/source_log`: the raw log's id (its session id, or `sha1:<hex>` of a log without
    /// one).
    pub source_log: Option<String>,
    /// `unibidex/source_start_tick`: the control tick of the episode's `start` event in that log.
    pub source_start_tick: Option<i64>,
    /// `unibidex/cut_off`: the recording ended inside the episode (it holds the frames up to
    /// that point).
    pub cut_off: Option<bool>,
}

impl EpisodeSource {
    /// The source of an episode of `log` starting at `start_tick`.
    pub fn of(log: &LogIdentity, start_tick: u64, cut_off: bool) -> Self {
        let s = log.session.as_ref();
        Self {
            controller: s.and_then(|s| s.controller.clone()),
            modality: s
                .and_then(|s| s.modality.clone())
                .or_else(|| log.inferred_modality.clone()),
            version: s.map(|s| s.version.clone()).filter(|v| !v.is_empty()),
            source_log: Some(log.id.clone()),
            source_start_tick: i64::try_from(start_tick).ok(),
            cut_off: Some(cut_off),
        }
    }

    /// The `(source log, start tick)` key that identifies the episode, when both are known.
    pub fn key(&self) -> Option<(String, i64)> {
        Some((self.source_log.clone()?, self.source_start_tick?))
    }
}

/// A raw log's identity.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogIdentity {
    /// The session id, or `sha1:<hex>` of the file for a log without one.
    pub id: String,
    /// The session metadata, when the log has it.
    pub session: Option<SessionInfo>,
    /// For a log without session metadata: the modality its samples show (leader-arm joints:
    /// `lf`, else `vr`), if it has samples.
    pub inferred_modality: Option<String>,
}

impl LogIdentity {
    /// The identity of a log already in memory.
    pub fn of_bytes(bytes: &[u8]) -> Self {
        if let Some(session) = read_session(bytes) {
            return Self {
                id: session.session_id.clone(),
                session: Some(session),
                inferred_modality: None,
            };
        }
        use sha1::Digest;
        let digest = sha1::Sha1::digest(bytes);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        Self {
            id: format!("sha1:{hex}"),
            session: None,
            inferred_modality: None,
        }
    }

    /// The identity of the log at `path`.
    pub fn of_file(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| RecordError::io("read", path, e))?;
        Ok(Self::of_bytes(&bytes))
    }
}

/// The session metadata record of a raw log, if it has one. Walks the top-level records from
/// the start (chunks are skipped, not decompressed) up to the record, the footer or damage, so a
/// log cut short is fine: the recorder writes the record at the start of the log. Every length
/// is checked against the bytes that are there; nothing is allocated from a length field.
pub fn read_session(bytes: &[u8]) -> Option<SessionInfo> {
    SessionInfo::from_map(&read_metadata(bytes, SESSION_METADATA)?)
}

/// The metadata record named [`LATENCY_METADATA`]: the session's latency per stage as its
/// summary gave it, the follower's output stages (command out, follower) included, written when
/// the recording finishes.
pub const LATENCY_METADATA: &str = "unibidex.latency";

/// The session's latency per stage ([`LATENCY_METADATA`]; `None` in a log cut short before its
/// end, or older than the record). The stages' reasons for being empty are in the record's
/// JSON (`latency_ns`), not in the value returned.
pub fn read_latency(bytes: &[u8]) -> Option<unibidex_runtime::stages::StageLatency> {
    let m = read_metadata(bytes, LATENCY_METADATA)?;
    serde_json::from_str(m.get("latency_ns")?).ok()
}

/// The key/value map of the first metadata record named `name`, walking the top-level records
/// as [`read_session`] does.
pub fn read_metadata(bytes: &[u8], name: &str) -> Option<BTreeMap<String, String>> {
    const METADATA: u8 = 0x0C;
    const FOOTER: u8 = 0x02;
    let mut rest = bytes.strip_prefix(mcap::MAGIC)?;
    while let Some((head, tail)) = rest.split_at_checked(9) {
        let op = head[0];
        let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
        let (body, after) = tail.split_at_checked(len)?;
        match op {
            FOOTER => return None,
            METADATA => {
                if let Some(m) = parse_metadata(body)
                    && m.0 == name
                {
                    return Some(m.1);
                }
            }
            _ => {}
        }
        rest = after;
    }
    None
}

/// A metadata record's body: its name and its key/value map.
fn parse_metadata(body: &[u8]) -> Option<(&str, BTreeMap<String, String>)> {
    fn string(b: &[u8]) -> Option<(&str, &[u8])> {
        let (n, rest) = b.split_at_checked(4)?;
        let n = usize::try_from(u32::from_le_bytes(n.try_into().ok()?)).ok()?;
        let (s, rest) = rest.split_at_checked(n)?;
        Some((std::str::from_utf8(s).ok()?, rest))
    }
    let (name, rest) = string(body)?;
    let (n, rest) = rest.split_at_checked(4)?;
    let n = usize::try_from(u32::from_le_bytes(n.try_into().ok()?)).ok()?;
    let (mut map, _) = rest.split_at_checked(n)?;
    let mut out = BTreeMap::new();
    while !map.is_empty() {
        let (k, r) = string(map)?;
        let (v, r) = string(r)?;
        out.insert(k.to_string(), v.to_string());
        map = r;
    }
    Some((name, out))
}

/// A new session id: 128 random bits from the kernel, as 32 hex digits (from the clock and the
/// process id where `/dev/urandom` cannot be read).
pub fn new_session_id() -> String {
    use std::io::Read;
    let mut b = [0u8; 16];
    let ok = std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .is_ok();
    if !ok {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let mixed = t ^ (u128::from(std::process::id()) << 64);
        b = mixed.to_le_bytes();
    }
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut v = vec![op];
        v.extend_from_slice(&(body.len() as u64).to_le_bytes());
        v.extend_from_slice(body);
        v
    }

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn metadata(name: &str, kv: &[(&str, &str)]) -> Vec<u8> {
        let mut map = Vec::new();
        for (k, v) in kv {
            map.extend(string(k));
            map.extend(string(v));
        }
        let mut body = string(name);
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend(map);
        record(0x0C, &body)
    }

    fn log(records: &[Vec<u8>]) -> Vec<u8> {
        let mut v = mcap::MAGIC.to_vec();
        for r in records {
            v.extend_from_slice(r);
        }
        v
    }

    #[test]
    fn the_session_record_is_found_after_other_records() {
        let bytes = log(&[
            record(0x01, &string("header")),
            record(0x06, &[0u8; 40]),
            metadata("other", &[("session_id", "nope")]),
            metadata(
                SESSION_METADATA,
                &[("session_id", "abc"), ("controller", "naive-lf")],
            ),
        ]);
        let s = read_session(&bytes).unwrap();
        assert_eq!(s.session_id, "abc");
        assert_eq!(s.controller.as_deref(), Some("naive-lf"));
        assert_eq!(s.modality, None);
    }

    #[test]
    fn damaged_or_hostile_bytes_are_no_session() {
        assert_eq!(read_session(b""), None);
        assert_eq!(read_session(b"not an mcap file at all"), None);
        // A record longer than the file, a map longer than its record, strings longer than the
        // map, a session record without an id, and a footer before the record.
        let mut huge = vec![0x0C];
        huge.extend_from_slice(&u64::MAX.to_le_bytes());
        assert_eq!(read_session(&log(&[huge])), None);
        let mut body = string(SESSION_METADATA);
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(read_session(&log(&[record(0x0C, &body)])), None);
        let mut body = string(SESSION_METADATA);
        body.extend_from_slice(&8u32.to_le_bytes());
        body.extend_from_slice(&1000u32.to_le_bytes());
        body.extend_from_slice(&[0; 4]);
        assert_eq!(read_session(&log(&[record(0x0C, &body)])), None);
        assert_eq!(
            read_session(&log(&[metadata(SESSION_METADATA, &[("controller", "x")])])),
            None
        );
        assert_eq!(
            read_session(&log(&[
                record(0x02, &[0; 20]),
                metadata(SESSION_METADATA, &[("session_id", "abc")]),
            ])),
            None
        );
    }
}
