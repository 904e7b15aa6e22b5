//! A recorded session for the view: the states the live view would have published, rebuilt from
//! the session's cycle records, and a timeline over them.
//!
//! ```text
//! raw log ──(caller: one CycleRecord per cycle)──▶ RecordingBuilder (the live ViewObserver) ──▶ Recording: frames at ≤ 60 Hz
//! ```
//!
//! The builder feeds each record through the same [`ViewObserver`] the live view uses, so a
//! recorded frame is exactly what a live viewer would have received at that tick (at most
//! [`MAX_RATE_HZ`] frames per second of session time). A frame leaves out the cell's body poses:
//! a raw log does not hold them, so the arms are drawn as the robot model's capsule chain.

use crate::cameras::{RECORDED_BUDGET, RecordedCameras};
use crate::error::ViewError;
use crate::server::MAX_RATE_HZ;
use crate::slot::{ArmSnapshot, Slot, Snapshot, ViewObserver};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use unibidex_core::{Bimanual, CycleRecord, Pose, ScenePose};
use unibidex_runtime::CycleObserver;

/// One recorded view state (a [`Snapshot`] without the cell's body poses).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    tick: u64,
    stamp_ns: u64,
    arms: Bimanual<ArmSnapshot>,
    watchdog: bool,
    watchdog_trips: u32,
    inter_arm_distance_m: f64,
    recording: bool,
    qref_index: Option<u16>,
    has_chain: bool,
    chain: Bimanual<[[f32; 3]; 8]>,
}

impl Frame {
    fn of(s: &Snapshot) -> Self {
        Self {
            tick: s.tick,
            stamp_ns: s.stamp_ns,
            arms: s.arms,
            watchdog: s.watchdog,
            watchdog_trips: s.watchdog_trips,
            inter_arm_distance_m: s.inter_arm_distance_m,
            recording: s.recording,
            qref_index: s.qref_index,
            has_chain: s.has_chain,
            chain: s.chain,
        }
    }

    fn snapshot(&self, seq: u64) -> Snapshot {
        Snapshot {
            seq,
            tick: self.tick,
            stamp_ns: self.stamp_ns,
            arms: self.arms,
            watchdog: self.watchdog,
            watchdog_trips: self.watchdog_trips,
            inter_arm_distance_m: self.inter_arm_distance_m,
            recording: self.recording,
            qref_index: self.qref_index,
            has_chain: self.has_chain,
            chain: self.chain,
            ..Snapshot::default()
        }
    }
}

/// One episode on the timeline, s of session time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeMark {
    /// Where it starts, s.
    pub start_s: f64,
    /// Where it ends, s (the end of the recording if the log ends inside it).
    pub end_s: f64,
    /// Its task.
    pub task: String,
    /// `saved`, `discarded`, `cut_off` (ended by the end of the session) or `open` (the log ends
    /// inside it).
    pub outcome: String,
}

/// What the page's timeline shows (`/timeline.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timeline {
    /// Session time of the first frame, s.
    pub start_s: f64,
    /// Session time of the last frame, s.
    pub end_s: f64,
    /// Number of frames.
    pub frames: usize,
    /// First and last control tick.
    pub ticks: [u64; 2],
    /// The recording's episodes, in order.
    pub episodes: Vec<EpisodeMark>,
    /// What the recording is (the log's file name).
    pub source: String,
    /// A note on what the view of a recording does not show.
    pub note: String,
}

/// A recorded session, ready to serve.
#[derive(Debug, Clone)]
pub struct Recording {
    frames: Vec<Frame>,
    timeline: Timeline,
    /// The cell's body poses as logged (`/scene/poses`), in time order: stamp, 7 numbers per
    /// body.
    scenes: Vec<(u64, Vec<ScenePose>)>,
    /// The logged camera frames (`/camera/<name>`), at most 10 a second per camera.
    cameras: RecordedCameras,
}

impl Recording {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The timeline description.
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// The index of the frame shown at session time `t_s`: the last one at or before it (the
    /// first one before the start, the last one after the end). `None` when empty.
    pub fn index_at(&self, t_s: f64) -> Option<usize> {
        if self.frames.is_empty() {
            return None;
        }
        let t_ns = if t_s.is_finite() && t_s > 0.0 {
            (t_s * 1e9).min(u64::MAX as f64) as u64
        } else {
            0
        };
        let after = self.frames.partition_point(|f| f.stamp_ns <= t_ns);
        Some(after.saturating_sub(1))
    }

    /// The view state at session time `t_s` (its `seq` is the frame's index + 1), with the
    /// cell's body poses last logged at or before the frame, if the log holds them.
    pub fn snapshot_at(&self, t_s: f64) -> Option<Snapshot> {
        let i = self.index_at(t_s)?;
        let f = self.frames.get(i)?;
        let mut s = f.snapshot(i as u64 + 1);
        let k = self.scenes.partition_point(|(t, _)| *t <= f.stamp_ns);
        if let Some((_, poses)) = self.scenes.get(k.saturating_sub(1)) {
            let n = poses.len().min(s.scene.poses.len());
            s.scene.poses[..n].copy_from_slice(&poses[..n]);
            s.scene.len = n as u16;
            // The cell's bodies are drawn: no capsule chains.
            s.has_chain = false;
        }
        Some(s)
    }

    /// Whether the recording holds the cell's body poses.
    pub fn has_scene(&self) -> bool {
        !self.scenes.is_empty()
    }

    /// The logged camera frames.
    pub fn cameras(&self) -> &RecordedCameras {
        &self.cameras
    }
}

/// Builds a [`Recording`] from a session's cycle records in order.
#[derive(Debug)]
pub struct RecordingBuilder {
    slot: Arc<Slot>,
    observer: ViewObserver,
    frames: Vec<Frame>,
    last_seq: u64,
    last_stamp_ns: u64,
    open: Option<(u64, String)>,
    episodes: Vec<(u64, u64, String, &'static str)>,
    scenes: Vec<(u64, Vec<ScenePose>)>,
    cameras: RecordedCameras,
}

impl RecordingBuilder {
    /// A builder for arms with base poses `bases` (world frame) drawn as `model`'s capsule chain.
    pub fn new(bases: Bimanual<Pose>, model: &unibidex_model::Model) -> Result<Self, ViewError> {
        let slot = Arc::new(Slot::default());
        // The observer publishes only while a viewer is connected: the builder is one.
        slot.viewers.store(1, Ordering::Relaxed);
        let mut observer = ViewObserver::new(slot.clone(), bases, MAX_RATE_HZ);
        observer.set_model(model)?;
        Ok(Self {
            slot,
            observer,
            frames: Vec::new(),
            last_seq: 0,
            last_stamp_ns: 0,
            open: None,
            episodes: Vec::new(),
            scenes: Vec::new(),
            cameras: RecordedCameras::with_budget(RECORDED_BUDGET),
        })
    }

    /// Adds one control tick's record.
    pub fn push(&mut self, rec: &CycleRecord) {
        self.last_stamp_ns = rec.stamp.0;
        self.observer.on_cycle(rec);
        if let Some(s) = self.slot.latest()
            && s.seq != self.last_seq
        {
            self.last_seq = s.seq;
            self.frames.push(Frame::of(&s));
        }
    }

    /// Adds the cell's body poses logged at one tick (kept in time order; a state older than
    /// the last one is dropped).
    pub fn push_scene(&mut self, s: &unibidex_core::SceneState) {
        if self.scenes.last().is_some_and(|(t, _)| *t > s.stamp.0) {
            return;
        }
        self.scenes.push((s.stamp.0, s.bodies().to_vec()));
    }

    /// Adds a logged frame of camera `name` (JPEG; capture stamp `stamp_ns`, size in
    /// pixels): kept at most 10 a second per camera, within a memory budget (see
    /// [`RecordedCameras`]).
    pub fn push_image(
        &mut self,
        name: &str,
        seq: u64,
        stamp_ns: u64,
        size: (u32, u32),
        jpeg: Vec<u8>,
    ) {
        self.cameras.push(name, seq, stamp_ns, size, jpeg);
    }

    /// Whether a frame of camera `name` at `stamp_ns` would be kept by
    /// [`RecordingBuilder::push_image`] (decode only those).
    pub fn wants_image(&self, name: &str, stamp_ns: u64) -> bool {
        self.cameras.wants(name, stamp_ns)
    }

    /// Whether cell body poses were added.
    pub fn has_scene(&self) -> bool {
        !self.scenes.is_empty()
    }

    fn close(&mut self, end_ns: u64, outcome: &'static str) {
        if let Some((start, task)) = self.open.take() {
            self.episodes.push((start, end_ns, task, outcome));
        }
        self.observer.set_recording(false);
    }

    /// An episode command (`start`, `stop`, `discard`) at session time `stamp_ns`; frames between
    /// a start and its stop show the recording badge. `cut_off` marks a stop by the end of the
    /// session.
    pub fn episode(&mut self, event: &str, stamp_ns: u64, task: Option<&str>, cut_off: bool) {
        match event {
            "start" => {
                self.close(stamp_ns, "saved");
                self.open = Some((stamp_ns, task.unwrap_or("").to_string()));
                self.observer.set_recording(true);
            }
            "stop" => self.close(stamp_ns, if cut_off { "cut_off" } else { "saved" }),
            "discard" => self.close(stamp_ns, "discarded"),
            other => tracing::debug!(event = other, "view: unknown episode event skipped"),
        }
    }

    /// Frames so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame was built.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The recording; `source` names it on the page, `note` says what it does not show.
    pub fn finish(mut self, source: &str, note: &str) -> Recording {
        let end = self.last_stamp_ns;
        if self.open.is_some() {
            self.close(end, "open");
        }
        let s = |ns: u64| ns as f64 * 1e-9;
        let timeline = Timeline {
            start_s: self.frames.first().map_or(0.0, |f| s(f.stamp_ns)),
            end_s: self.frames.last().map_or(0.0, |f| s(f.stamp_ns)),
            frames: self.frames.len(),
            ticks: [
                self.frames.first().map_or(0, |f| f.tick),
                self.frames.last().map_or(0, |f| f.tick),
            ],
            episodes: self
                .episodes
                .iter()
                .map(|(a, b, task, outcome)| EpisodeMark {
                    start_s: s(*a),
                    end_s: s(*b),
                    task: task.clone(),
                    outcome: (*outcome).to_string(),
                })
                .collect(),
            source: source.to_string(),
            note: note.to_string(),
        };
        Recording {
            frames: self.frames,
            scenes: self.scenes,
            cameras: self.cameras,
            timeline,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_core::Nanos;

    fn recording(ticks: u64, dt_ns: u64) -> Recording {
        let model = unibidex_model::Model::xarm7(&unibidex_model::Xarm7Options::default());
        let mut b = match RecordingBuilder::new(Bimanual::splat(Pose::identity()), &model) {
            Ok(b) => b,
            Err(e) => panic!("{e}"),
        };
        let mut rec = CycleRecord::default();
        for k in 0..ticks {
            rec.tick = k;
            rec.stamp = Nanos(k * dt_ns);
            rec.arms.left.state.q[0] = k as f64 * 1e-3;
            if k == 100 {
                b.episode("start", rec.stamp.0, Some("fold"), false);
            }
            if k == 300 {
                b.episode("stop", rec.stamp.0, None, false);
            }
            b.push(&rec);
        }
        b.finish("test.mcap", "")
    }

    #[test]
    fn frames_are_what_the_live_view_publishes_at_most_at_its_rate() {
        // 2 s at 500 Hz: the live observer publishes at most every 1/60 s, so on the first tick
        // at least 16.7 ms after the last one: every 9th tick (18 ms), 112 frames.
        let r = recording(1000, 2_000_000);
        assert_eq!(r.len(), 112);
        let tl = r.timeline();
        assert_eq!(tl.start_s, 0.0);
        assert!((tl.end_s - 1.998).abs() < 0.02, "{}", tl.end_s);
        assert_eq!(tl.episodes.len(), 1);
        assert_eq!(tl.episodes[0].task, "fold");
        assert!((tl.episodes[0].start_s - 0.2).abs() < 1e-9);
        assert!((tl.episodes[0].end_s - 0.6).abs() < 1e-9);
        // Frames inside the episode show it recording, the others do not.
        let inside = r.snapshot_at(0.4).map(|s| s.recording);
        let outside = r.snapshot_at(1.0).map(|s| s.recording);
        assert_eq!((inside, outside), (Some(true), Some(false)));
    }

    #[test]
    fn the_state_at_a_time_is_the_last_frame_at_or_before_it() {
        let r = recording(1000, 2_000_000);
        let Some(s) = r.snapshot_at(1.0) else {
            panic!("no frame")
        };
        assert!(s.stamp_ns <= 1_000_000_000);
        assert!(1_000_000_000 - s.stamp_ns < 1_000_000_000 / 60 + 2_000_000);
        assert!((s.arms.left.q[0] - s.tick as f64 * 1e-3).abs() < 1e-12);
        assert!(s.has_chain);
        assert_eq!(r.snapshot_at(-5.0).map(|s| s.tick), Some(0));
        assert_eq!(r.snapshot_at(f64::NAN).map(|s| s.tick), Some(0));
        let last = r.snapshot_at(1e9).map(|s| s.tick);
        assert_eq!(last, Some(r.timeline().ticks[1]));
    }

    #[test]
    fn an_empty_recording_has_no_state() {
        let r = recording(0, 1);
        assert!(r.is_empty());
        assert!(r.snapshot_at(0.0).is_none());
    }
}
