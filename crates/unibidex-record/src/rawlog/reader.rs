//! Reading a raw log back, including one cut short by a crash.

use super::wire::{
    WireCommand, WireCycle, WireEpisode, WireFollower, WireHaptic, WirePair, WireSample,
};
use super::{
    TOPIC_COMMAND, TOPIC_CYCLE, TOPIC_EPISODE, TOPIC_FOLLOWER, TOPIC_HAPTIC, TOPIC_SAMPLE, TOPIC_TF,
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
    /// A camera frame (`/camera/<name>`).
    Image(Box<WireImage>),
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

impl WireImage {
    /// The capture stamp, ns.
    pub fn stamp_ns(&self) -> u64 {
        self.timestamp.sec * 1_000_000_000 + self.timestamp.nsec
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
pub fn read_log(path: &Path, mut f: impl FnMut(LogEvent)) -> Result<ReadReport> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::io("read", path, e))?;
    let mut report = ReadReport {
        // A finished log ends with the footer and the closing magic; a killed session's does not.
        truncated: !bytes.ends_with(mcap::MAGIC),
        ..ReadReport::default()
    };
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|e| RecordError::Mcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!(path = %path.display(), "raw log ends early: {e}");
                report.truncated = true;
                break;
            }
        };
        let data: &[u8] = &m.data;
        let ev = match m.channel.topic.as_str() {
            TOPIC_SAMPLE => serde_json::from_slice(data).map(LogEvent::Sample),
            TOPIC_FOLLOWER => serde_json::from_slice(data).map(LogEvent::Follower),
            TOPIC_COMMAND => serde_json::from_slice(data).map(LogEvent::Command),
            TOPIC_HAPTIC => serde_json::from_slice(data).map(LogEvent::Haptic),
            TOPIC_CYCLE => serde_json::from_slice(data).map(|c| LogEvent::Cycle(Box::new(c))),
            TOPIC_EPISODE => serde_json::from_slice(data).map(LogEvent::Episode),
            // A view of `/control/cycle` for Foxglove: nothing to read back.
            TOPIC_TF => continue,
            t if t.starts_with(super::TOPIC_CAMERA_PREFIX) => {
                serde_json::from_slice::<WireImage>(data).map(|mut i| {
                    i.camera = t[super::TOPIC_CAMERA_PREFIX.len()..].to_string();
                    LogEvent::Image(Box::new(i))
                })
            }
            _ => {
                report.skipped += 1;
                continue;
            }
        };
        match ev {
            Ok(ev) => {
                report.messages += 1;
                f(ev);
            }
            Err(e) => {
                report.skipped += 1;
                tracing::debug!("undecodable {} message: {e}", m.channel.topic);
            }
        }
    }
    Ok(report)
}
