//! [`RawLogWriter`]: writes the session's MCAP file.

use super::foxglove::{self, FrameTransforms, TF_PERIOD_NS};
use super::wire::{
    WireCommand, WireCycle, WireEpisode, WireFollower, WireHaptic, WireLimiter, WirePair,
    WireSample, WireSceneModel, WireScenePoses,
};
use super::{
    TOPIC_COMMAND, TOPIC_CYCLE, TOPIC_EPISODE, TOPIC_FOLLOWER, TOPIC_HAPTIC, TOPIC_LIMITER,
    TOPIC_SAMPLE, TOPIC_SCENE_MODEL, TOPIC_SCENE_POSES, TOPIC_TF, schema,
};
use crate::error::{RecordError, Result, is_storage_full};
use crate::storage::{BudgetedWriter, ByteBudget, create_dir_all};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use unibidex_core::CycleRecord;

type Sink = BudgetedWriter<BufWriter<File>>;

/// Channel ids, in topic order.
#[derive(Debug, Clone, Copy)]
struct Channels {
    sample: u16,
    follower: u16,
    command: u16,
    haptic: u16,
    cycle: u16,
    episode: u16,
    limiter: u16,
    scene_model: u16,
    scene_poses: u16,
    tf: u16,
}

/// Writes one session's raw log.
pub struct RawLogWriter {
    path: PathBuf,
    w: mcap::Writer<Sink>,
    ch: Channels,
    seq: u32,
    buf: Vec<u8>,
    messages: u64,
    last_tf_ns: Option<u64>,
}

impl std::fmt::Debug for RawLogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawLogWriter")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish()
    }
}

impl RawLogWriter {
    /// Creates the log file at `path` (its directory is created).
    pub fn create(path: impl Into<PathBuf>, budget: &ByteBudget) -> Result<Self> {
        let path = path.into();
        if let Some(p) = path.parent() {
            create_dir_all(p)?;
        }
        let file = File::create(&path).map_err(|e| RecordError::io("create", &path, e))?;
        let sink = BudgetedWriter::new(BufWriter::with_capacity(1 << 16, file), budget.clone());
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("unibidex-record ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(1 << 20))
            // Chunks are assembled in memory and written whole: a crash never leaves a
            // half-written chunk with a placeholder length in the file.
            .disable_seeking(true);
        let mut w = opts.create(sink).map_err(|e| mcap_err(&path, e))?;
        let mut add = |topic: &str, s: serde_json::Value| -> Result<u16> {
            let name = s["title"].as_str().unwrap_or(topic).to_string();
            let bytes = serde_json::to_vec(&s).unwrap_or_default();
            let sid = w
                .add_schema(&name, "jsonschema", &bytes)
                .map_err(|e| mcap_err(&path, e))?;
            w.add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(|e| mcap_err(&path, e))
        };
        let ch = Channels {
            sample: add(TOPIC_SAMPLE, schema::sample())?,
            follower: add(TOPIC_FOLLOWER, schema::follower())?,
            command: add(TOPIC_COMMAND, schema::command())?,
            haptic: add(TOPIC_HAPTIC, schema::haptic())?,
            cycle: add(TOPIC_CYCLE, schema::cycle())?,
            episode: add(TOPIC_EPISODE, schema::episode())?,
            limiter: add(TOPIC_LIMITER, schema::limiter())?,
            scene_model: add(TOPIC_SCENE_MODEL, schema::scene_model())?,
            scene_poses: add(TOPIC_SCENE_POSES, schema::scene_poses())?,
            tf: add(TOPIC_TF, foxglove::schema())?,
        };
        Ok(Self {
            path,
            w,
            ch,
            seq: 0,
            buf: Vec::with_capacity(4096),
            messages: 0,
            last_tf_ns: None,
        })
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    fn put<T: serde::Serialize>(
        &mut self,
        channel: u16,
        log_ns: u64,
        pub_ns: u64,
        msg: &T,
    ) -> Result<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|e| RecordError::Mcap {
            path: self.path.clone(),
            detail: e.to_string(),
        })?;
        self.seq = self.seq.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: log_ns,
            publish_time: pub_ns,
        };
        self.w
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.messages += 1;
        Ok(())
    }

    /// Writes every stream of one control cycle.
    pub fn write_cycle(&mut self, r: &CycleRecord) -> Result<()> {
        let t = r.stamp.0;
        if r.input_fresh {
            let s = WireSample::new(r.tick, &r.sample);
            self.put(self.ch.sample, t, r.sample.stamp.0, &s)?;
        }
        let f = WirePair {
            tick: r.tick,
            left: WireFollower::from(&r.arms.left.state),
            right: WireFollower::from(&r.arms.right.state),
        };
        self.put(self.ch.follower, t, t, &f)?;
        let c = WirePair {
            tick: r.tick,
            left: WireCommand::from(&r.arms.left.command),
            right: WireCommand::from(&r.arms.right.command),
        };
        self.put(self.ch.command, t, t, &c)?;
        let h = WirePair {
            tick: r.tick,
            left: WireHaptic::from(&r.arms.left.haptic),
            right: WireHaptic::from(&r.arms.right.haptic),
        };
        self.put(self.ch.haptic, t, t, &h)?;
        if self
            .last_tf_ns
            .is_none_or(|last| t < last || t - last >= TF_PERIOD_NS)
        {
            self.last_tf_ns = Some(t);
            self.put(self.ch.tf, t, t, &FrameTransforms::of(r))?;
        }
        self.put(self.ch.cycle, t, t, &WireCycle::new(r))
    }

    /// Adds a `/camera/<name>` channel of `foxglove.CompressedImage` messages; returns its id.
    pub fn add_camera(&mut self, name: &str) -> Result<u16> {
        let topic = format!("{}{name}", super::TOPIC_CAMERA_PREFIX);
        let s = foxglove::compressed_image_schema();
        let bytes = serde_json::to_vec(&s).unwrap_or_default();
        let sid = self
            .w
            .add_schema("foxglove.CompressedImage", "jsonschema", &bytes)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.w
            .add_channel(sid, &topic, "json", &BTreeMap::new())
            .map_err(|e| mcap_err(&self.path, e))
    }

    /// Writes one camera frame (JPEG) on a channel from [`add_camera`](Self::add_camera): log
    /// time = the capture stamp, publish time = when the recorder received it.
    pub fn write_image(
        &mut self,
        channel: u16,
        camera: &str,
        frame: &foxglove::ImageMeta,
        jpeg: &[u8],
    ) -> Result<()> {
        let msg = foxglove::CompressedImage::new(camera, frame, jpeg);
        self.put(channel, frame.stamp_ns, frame.received_ns, &msg)
    }

    /// Writes the session's identity and settings (a [`SESSION_METADATA`] metadata record) and
    /// flushes, so even a log cut short right after the start names its session.
    ///
    /// [`SESSION_METADATA`]: crate::provenance::SESSION_METADATA
    pub fn write_session(&mut self, info: &crate::provenance::SessionInfo) -> Result<()> {
        let m = mcap::records::Metadata {
            name: crate::provenance::SESSION_METADATA.to_string(),
            metadata: info.to_map(),
        };
        self.w
            .write_metadata(&m)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.flush()
    }

    /// Writes the session's latency per stage (a [`LATENCY_METADATA`] metadata record whose
    /// `latency_ns` is the summary's JSON) and flushes.
    ///
    /// [`LATENCY_METADATA`]: crate::provenance::LATENCY_METADATA
    pub fn write_latency(&mut self, latency_json: &str) -> Result<()> {
        let m = mcap::records::Metadata {
            name: crate::provenance::LATENCY_METADATA.to_string(),
            metadata: [("latency_ns".to_string(), latency_json.to_string())].into(),
        };
        self.w
            .write_metadata(&m)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.flush()
    }

    /// Writes the cell's geometry (once, before its first poses).
    pub fn write_scene_model(&mut self, m: &unibidex_camera::render::SceneModel) -> Result<()> {
        self.put(self.ch.scene_model, 0, 0, &WireSceneModel::of(m))
    }

    /// Writes the cell's body poses at one tick.
    pub fn write_scene_poses(&mut self, s: &unibidex_core::SceneState) -> Result<()> {
        self.put(
            self.ch.scene_poses,
            s.stamp.0,
            s.stamp.0,
            &WireScenePoses::of(s),
        )
    }

    /// Writes the last-line limiter's counts after a tick it intervened in.
    pub fn write_limiter(&mut self, l: &WireLimiter) -> Result<()> {
        self.put(self.ch.limiter, l.stamp_ns, l.stamp_ns, l)
    }

    /// Writes an episode event.
    pub fn write_episode(&mut self, ev: &WireEpisode) -> Result<()> {
        self.put(self.ch.episode, ev.stamp_ns, ev.stamp_ns, ev)
    }

    /// Closes the current chunk and flushes it to the file, so a crash loses nothing before now.
    pub fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| mcap_err(&self.path, e))
    }

    /// Writes the summary and footer and closes the file.
    pub fn finish(mut self) -> Result<()> {
        self.w.finish().map_err(|e| mcap_err(&self.path, e))?;
        Ok(())
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> RecordError {
    if let mcap::McapError::Io(io) = &e
        && is_storage_full(io)
    {
        return RecordError::StorageFull {
            path: path.to_path_buf(),
        };
    }
    RecordError::Mcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}
