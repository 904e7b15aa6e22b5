//! [`Recorder`]: takes cycle records from the control thread without blocking or allocating, and
//! writes the raw log and the dataset on its own thread.

use crate::dataset::{DatasetOptions, DatasetWriter, OpenReport};
use crate::episode::{EpisodeBuilder, EpisodeCmd, FinishedEpisode, TaskId};
use crate::error::{RecordError, Result};
use crate::rawlog::RawLogWriter;
use crate::rawlog::wire::WireEpisode;
use crate::video::{LogFrame, TrackConfig, TrackEpisode, VideoTrack};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, RwLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use unibidex_core::CycleRecord;

/// The file under `DIR/raw/` listing episodes the recorder could not save because a video could
/// not be encoded (one JSON object per line: `raw_log`, `start_tick`, `task`, `reason`).
pub const UNSAVED_EPISODES: &str = "unsaved-episodes.jsonl";

/// Where the control loop hands its records and episode commands. Both calls must never block
/// and never allocate: implementations queue and return.
pub trait CycleSink {
    /// Hands over one control cycle.
    fn push(&mut self, rec: &CycleRecord);
    /// Hands over an episode command.
    fn episode(&mut self, cmd: EpisodeCmd);
}

/// A sink that drops everything (recording off).
impl CycleSink for () {
    fn push(&mut self, _rec: &CycleRecord) {}
    fn episode(&mut self, _cmd: EpisodeCmd) {}
}

/// How a [`Recorder`] is set up.
#[derive(Debug)]
pub struct RecorderConfig {
    /// The dataset directory (created, or appended to).
    pub root: PathBuf,
    /// Dataset settings (fps, robot type, features, byte budget).
    pub dataset: DatasetOptions,
    /// Write the MCAP raw log (`root/raw/session-….mcap`).
    pub raw_log: bool,
    /// Raw log file; default `root/raw/session-<unix seconds>-<pid>.mcap`.
    pub raw_log_path: Option<PathBuf>,
    /// Queue length between the control thread and the writer thread (records).
    pub queue_capacity: usize,
    /// Cameras recorded as video features (their frames arrive on their own queues).
    pub cameras: Vec<RecorderCamera>,
    /// What records the session (its id, controller, modality, software version): written into
    /// the raw log and into every saved episode.
    pub session: crate::provenance::SessionInfo,
    /// What happens to an episode still running when the recording ends (the session reached
    /// its duration or the end of its input, or a signal stopped it): saved up to its last frame
    /// and marked `unibidex/cut_off` (`true`, the default), or dropped (`false`). The raw log
    /// notes the cut either way, and `dataset export` applies the same rule.
    pub keep_partial: bool,
    /// The control thread's sinks wait for room in the queue instead of dropping records and
    /// commands: for off-line sessions (simulated time), which have no deadline to keep and
    /// would otherwise outrun the writer and lose data. Real-time sessions leave it off.
    pub lossless: bool,
    /// The simulated cell's geometry: written once into the raw log (`/scene/model`), with the
    /// body poses the control thread hands over ([`RecorderSink::push_scene`]) on
    /// `/scene/poses`, so `unibidex view LOG` draws the items too. `None` for other followers.
    pub scene: Option<unibidex_camera::render::SceneModel>,
}

/// A camera the recorder records.
#[derive(Debug)]
pub struct RecorderCamera {
    /// Its name (`observation.images.<name>`, `/camera/<name>`).
    pub name: String,
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Where its frames arrive.
    pub frames: unibidex_camera::CameraRx,
    /// How its rows are decided (live or simulated).
    pub feed: crate::video::Feed,
}

impl RecorderConfig {
    /// Defaults (30 fps, raw log on, 4096-record queue ≈ 16 s at 250 Hz) for `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self {
            root: root.into(),
            dataset: DatasetOptions::default(),
            raw_log: true,
            raw_log_path: None,
            queue_capacity: 4096,
            cameras: Vec::new(),
            session: crate::provenance::SessionInfo::default(),
            keep_partial: true,
            lossless: false,
            scene: None,
        }
    }
}

/// Scene poses waiting for the raw log (a few; the control thread drops what does not fit).
const SCENE_QUEUE: usize = 32;

#[allow(clippy::large_enum_variant)] // records are moved by value: boxing would allocate per tick
enum Msg {
    Cycle(CycleRecord),
    Episode(EpisodeCmd),
    Limiter(crate::rawlog::wire::WireLimiter),
    /// The session's latency per stage, as JSON.
    Latency(String),
    Shutdown,
}

#[derive(Debug, Default)]
struct Shared {
    /// Scene states the raw log could not take.
    scene_dropped: AtomicU64,
    pushed: AtomicU64,
    processed: AtomicU64,
    dropped: AtomicU64,
    lost_commands: AtomicU64,
    episodes_saved: AtomicU64,
    episodes_discarded: AtomicU64,
    frames_saved: AtomicU64,
    video_frames_saved: AtomicU64,
    episodes_video_failed: AtomicU64,
    last_save_ns: AtomicU64,
    max_save_ns: AtomicU64,
    recording: AtomicBool,
    failed: AtomicBool,
    error: Mutex<Option<String>>,
}

/// A snapshot of the recorder's counters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecorderStatus {
    /// Records handed to the queue.
    pub pushed: u64,
    /// Records the writer thread has taken off the queue.
    pub processed: u64,
    /// Records dropped because the queue was full (or the writer had stopped).
    pub dropped: u64,
    /// Episode commands that could not be queued.
    pub lost_commands: u64,
    /// Episodes saved this session.
    pub episodes_saved: u64,
    /// Episodes discarded this session.
    pub episodes_discarded: u64,
    /// Frames saved this session.
    pub frames_saved: u64,
    /// Video frames saved this session (all cameras).
    pub video_frames_saved: u64,
    /// Episodes not saved because a camera's video could not be encoded (the raw log keeps
    /// their frames).
    pub episodes_video_failed: u64,
    /// Per camera: name, rows that repeated the previous frame, driver drops, raw-log drops,
    /// disconnects, encode time (s).
    pub cameras: Vec<CameraStatus>,
    /// Duration of the last save.
    pub last_save: Duration,
    /// Longest save.
    pub max_save: Duration,
    /// An episode is being recorded.
    pub recording: bool,
    /// Why recording stopped, if it failed (e.g. the disk is full).
    pub error: Option<String>,
}

impl Shared {
    fn snapshot(&self) -> RecorderStatus {
        RecorderStatus {
            pushed: self.pushed.load(Ordering::Relaxed),
            processed: self.processed.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            lost_commands: self.lost_commands.load(Ordering::Relaxed),
            episodes_saved: self.episodes_saved.load(Ordering::Relaxed),
            episodes_discarded: self.episodes_discarded.load(Ordering::Relaxed),
            frames_saved: self.frames_saved.load(Ordering::Relaxed),
            video_frames_saved: self.video_frames_saved.load(Ordering::Relaxed),
            episodes_video_failed: self.episodes_video_failed.load(Ordering::Relaxed),
            cameras: Vec::new(),
            last_save: Duration::from_nanos(self.last_save_ns.load(Ordering::Relaxed)),
            max_save: Duration::from_nanos(self.max_save_ns.load(Ordering::Relaxed)),
            recording: self.recording.load(Ordering::Relaxed),
            error: self.error.lock().ok().and_then(|e| e.clone()),
        }
    }
}

/// One camera's counters in a [`RecorderStatus`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraStatus {
    /// The camera.
    pub name: String,
    /// Frames received.
    pub received: u64,
    /// Rows given a frame.
    pub rows: u64,
    /// Rows that repeated the previous row's frame.
    pub repeated: u64,
    /// Frames the driver dropped.
    pub driver_drops: u64,
    /// Frames the raw log could not take.
    pub log_drops: u64,
    /// Times the camera was lost.
    pub disconnects: u64,
    /// Time spent handing frames to the encoder, s.
    pub encode_s: f64,
}

/// The control thread's end of the recorder queue. Cheap to clone; `push` and `episode` only
/// move a `Copy` value into a preallocated bounded queue (`try_send`), counting what does not
/// fit. An episode command that does not fit is kept and retried before the next record, so
/// commands are never reordered or silently lost while the queue drains.
///
/// A sink of a [`lossless`](RecorderConfig::lossless) recorder blocks instead, until the queue
/// has room. A command still waiting when a sink is dropped is sent then (blocking).
#[derive(Debug, Clone)]
pub struct RecorderSink {
    tx: SyncSender<Msg>,
    scene_tx: SyncSender<unibidex_core::SceneState>,
    shared: Arc<Shared>,
    pending: Option<EpisodeCmd>,
    lossless: bool,
}

impl Drop for RecorderSink {
    fn drop(&mut self) {
        if let Some(cmd) = self.pending.take()
            && self.tx.send(Msg::Episode(cmd)).is_err()
        {
            self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl std::fmt::Debug for Msg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Msg::Cycle(r) => write!(f, "Cycle({})", r.tick),
            Msg::Episode(c) => write!(f, "Episode({c:?})"),
            Msg::Limiter(l) => write!(f, "Limiter({})", l.tick),
            Msg::Latency(_) => write!(f, "Latency"),
            Msg::Shutdown => write!(f, "Shutdown"),
        }
    }
}

impl RecorderSink {
    /// Hands over the cell's body poses at one tick for the raw log's `/scene/poses` (without
    /// waiting: a state that does not fit is dropped, except on a lossless recorder). Callers
    /// pace it ([`crate::rawlog::SCENE_POSES_HZ`]).
    pub fn push_scene(&mut self, s: &unibidex_core::SceneState) {
        let sent = if self.lossless {
            self.scene_tx.send(*s).is_ok()
        } else {
            self.scene_tx.try_send(*s).is_ok()
        };
        if !sent {
            self.shared.scene_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Hands over the last-line limiter's counts after a tick it intervened in, for the raw
    /// log's `/follower/limiter` (without waiting, except on a lossless recorder: counts that do
    /// not fit are dropped, and the next intervention's cumulative counts include them).
    pub fn push_limiter(&mut self, rec: &CycleRecord, report: &unibidex_hal::LimiterReport) {
        let msg = Msg::Limiter(crate::rawlog::wire::WireLimiter::new(rec, report));
        let sent = if self.lossless {
            self.tx.send(msg).is_ok()
        } else {
            self.tx.try_send(msg).is_ok()
        };
        if !sent {
            tracing::debug!("the recorder's queue did not take the limiter's counts");
        }
    }

    fn flush_pending(&mut self) -> bool {
        if let Some(cmd) = self.pending {
            match self.tx.try_send(Msg::Episode(cmd)) {
                Ok(()) => self.pending = None,
                Err(TrySendError::Full(_)) => return false,
                Err(TrySendError::Disconnected(_)) => {
                    self.pending = None;
                    self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        true
    }
}

impl CycleSink for RecorderSink {
    fn push(&mut self, rec: &CycleRecord) {
        if self.lossless {
            if let Some(cmd) = self.pending.take()
                && self.tx.send(Msg::Episode(cmd)).is_err()
            {
                self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
            }
            match self.tx.send(Msg::Cycle(*rec)) {
                Ok(()) => self.shared.pushed.fetch_add(1, Ordering::Relaxed),
                Err(_) => self.shared.dropped.fetch_add(1, Ordering::Relaxed),
            };
            return;
        }
        if !self.flush_pending() {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        match self.tx.try_send(Msg::Cycle(*rec)) {
            Ok(()) => {
                self.shared.pushed.fetch_add(1, Ordering::Relaxed);
            }
            Err(_) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn episode(&mut self, cmd: EpisodeCmd) {
        if self.lossless {
            let pending = self.pending.take();
            for c in pending.into_iter().chain([cmd]) {
                if self.tx.send(Msg::Episode(c)).is_err() {
                    self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
                }
            }
            return;
        }
        if self.pending.is_some() && !self.flush_pending() {
            // Still full: the newer command replaces the older one (the operator's latest wish).
            self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
            self.pending = Some(cmd);
            return;
        }
        match self.tx.try_send(Msg::Episode(cmd)) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.pending = Some(cmd),
            Err(TrySendError::Disconnected(_)) => {
                self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Records a session: the MCAP raw log of every stream and the LeRobot v3.0 dataset of its
/// episodes. All file work happens on the recorder's writer thread.
#[derive(Debug)]
pub struct Recorder {
    sink: RecorderSink,
    tasks: Arc<RwLock<Vec<String>>>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<()>>>,
    raw_log: Option<PathBuf>,
    root: PathBuf,
    open_report: OpenReport,
    tracks: Vec<Arc<VideoTrack>>,
}

impl Recorder {
    /// Opens (or creates) the dataset and the raw log and starts the writer thread. A dataset of
    /// another version or feature set is refused here, before anything is recorded. A start that
    /// fails leaves nothing behind: a directory it created is removed again, and in an existing
    /// dataset the raw log it began.
    pub fn start(cfg: RecorderConfig) -> Result<Self> {
        let created = crate::storage::first_missing_ancestor(&cfg.root);
        let raw_dir = cfg.root.join("raw");
        let raw_dir_existed = raw_dir.exists();
        let mut log_path = None;
        let r = Self::start_inner(cfg, &mut log_path);
        if r.is_err() {
            if let Some(dir) = created {
                let _ = std::fs::remove_dir_all(&dir);
            } else {
                if let Some(p) = log_path {
                    let _ = std::fs::remove_file(p);
                }
                if !raw_dir_existed {
                    let _ = std::fs::remove_dir(&raw_dir);
                }
            }
        }
        r
    }

    fn start_inner(mut cfg: RecorderConfig, log_path: &mut Option<PathBuf>) -> Result<Self> {
        if cfg.queue_capacity == 0 {
            return Err(RecordError::Config(
                "queue_capacity must be at least 1".into(),
            ));
        }
        let mut cameras = std::mem::take(&mut cfg.cameras);
        // Features in name order, as meta/info.json lists them, so a dataset reopened (or
        // exported) later has the same column order.
        cameras.sort_by(|a, b| a.name.cmp(&b.name));
        if let Some(w) = cameras.windows(2).find(|w| w[0].name == w[1].name) {
            return Err(RecordError::Config(format!(
                "two cameras are named `{}`",
                w[0].name
            )));
        }
        if !cameras.is_empty() {
            cfg.dataset.video.check_encoder()?;
        }
        for c in &cameras {
            let v = crate::features::VideoFeature::new(
                &c.name,
                c.width,
                c.height,
                cfg.dataset.video.codec,
            );
            cfg.dataset.features = cfg.dataset.features.clone().with_camera(v);
        }
        let dataset = DatasetWriter::open(&cfg.root, cfg.dataset.clone())?;
        let open_report = dataset.open_report().clone();
        let log = if cfg.raw_log {
            let path = cfg.raw_log_path.clone().unwrap_or_else(|| {
                let secs = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs());
                cfg.root
                    .join("raw")
                    .join(format!("session-{secs}-{}.mcap", std::process::id()))
            });
            *log_path = Some(path.clone());
            let mut log = RawLogWriter::create(path, &cfg.dataset.budget)?;
            log.write_session(&cfg.session)?;
            if let Some(m) = &cfg.scene {
                log.write_scene_model(m)?;
            }
            Some(log)
        } else {
            None
        };
        let mut log = log;
        let raw_log = log.as_ref().map(|l| l.path().to_path_buf());
        let mut camera_channels = Vec::new();
        if let Some(l) = log.as_mut() {
            for c in &cameras {
                camera_channels.push(l.add_camera(&c.name)?);
            }
        }
        let (log_tx, log_rx) = sync_channel::<LogFrame>(256);
        let mut tracks = Vec::new();
        let mut camera_names = Vec::new();
        for (index, c) in cameras.into_iter().enumerate() {
            camera_names.push(c.name.clone());
            tracks.push(Arc::new(VideoTrack::spawn(
                TrackConfig {
                    name: c.name,
                    index,
                    width: c.width,
                    height: c.height,
                    fps: cfg.dataset.fps,
                    feed: c.feed,
                    video: cfg.dataset.video.clone(),
                },
                c.frames,
                log.is_some().then(|| log_tx.clone()),
            )?));
        }
        drop(log_tx);
        let (tx, rx) = sync_channel(cfg.queue_capacity);
        let (scene_tx, scene_rx) = sync_channel(SCENE_QUEUE);
        let shared = Arc::new(Shared::default());
        let tasks = Arc::new(RwLock::new(Vec::new()));
        let worker = Worker {
            rx,
            scene_rx,
            shared: shared.clone(),
            tasks: tasks.clone(),
            builder: EpisodeBuilder::new(cfg.dataset.features.clone(), cfg.dataset.fps),
            dataset,
            log,
            last: (0, 0),
            tracks: tracks.clone(),
            log_rx,
            camera_channels,
            camera_names,
            video_tmp: cfg
                .root
                .join("raw")
                .join(format!(".video-{}", std::process::id())),
            video_episodes: 0,
            start_event_tick: 0,
            session: cfg.session.clone(),
            keep_partial: cfg.keep_partial,
        };
        let thread = std::thread::Builder::new()
            .name("unibidex-recorder".into())
            .spawn(move || worker.run())
            .map_err(|e| RecordError::io("spawn recorder thread", &cfg.root, e))?;
        Ok(Self {
            sink: RecorderSink {
                tx,
                scene_tx,
                shared: shared.clone(),
                pending: None,
                lossless: cfg.lossless,
            },
            tasks,
            shared,
            thread: Some(thread),
            raw_log,
            root: cfg.root,
            open_report,
            tracks,
        })
    }

    /// The dataset directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The raw log file, if one is written.
    pub fn raw_log_path(&self) -> Option<&Path> {
        self.raw_log.as_deref()
    }

    /// What opening the dataset found (episodes already there, repairs).
    pub fn open_report(&self) -> &OpenReport {
        &self.open_report
    }

    /// Interns a task string (allocates; call before the control loop needs it).
    pub fn intern_task(&self, task: &str) -> TaskId {
        let mut t = match self.tasks.write() {
            Ok(t) => t,
            Err(p) => p.into_inner(),
        };
        if let Some(i) = t.iter().position(|x| x == task) {
            return TaskId(i as u32);
        }
        t.push(task.to_string());
        TaskId(t.len() as u32 - 1)
    }

    /// A sink for the control thread.
    pub fn sink(&self) -> RecorderSink {
        RecorderSink {
            tx: self.sink.tx.clone(),
            scene_tx: self.sink.scene_tx.clone(),
            shared: self.shared.clone(),
            pending: None,
            lossless: self.sink.lossless,
        }
    }

    /// Starts an episode (from a non-real-time caller: may allocate to intern `task`).
    pub fn start_episode(&mut self, task: &str) {
        let id = self.intern_task(task);
        self.send_blocking(EpisodeCmd::Start(id));
    }

    /// Stops and saves the running episode.
    pub fn stop_episode(&mut self) {
        self.send_blocking(EpisodeCmd::Stop);
    }

    /// Stops and discards the running episode.
    pub fn discard_episode(&mut self) {
        self.send_blocking(EpisodeCmd::Discard);
    }

    fn send_blocking(&mut self, cmd: EpisodeCmd) {
        self.sink.flush_pending();
        if self.sink.tx.send(Msg::Episode(cmd)).is_err() {
            self.shared.lost_commands.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The counters now.
    pub fn status(&self) -> RecorderStatus {
        let mut s = self.shared.snapshot();
        s.cameras = camera_status(&self.tracks);
        s
    }

    /// Hands over the session's latency per stage (the summary's `latency_ns`, the follower's
    /// output stages included) for the raw log's [`crate::provenance::LATENCY_METADATA`] record;
    /// call it after the session, before [`Recorder::finish`].
    pub fn set_latency(&self, latency: &unibidex_runtime::stages::StageLatency) {
        match serde_json::to_string(latency) {
            Ok(json) => {
                if self.sink.tx.send(Msg::Latency(json)).is_err() {
                    tracing::debug!("the recorder's writer took no latency record");
                }
            }
            Err(e) => tracing::warn!(error = %e, "the latency record could not be encoded"),
        }
    }

    /// Saves a running episode, closes the raw log and stops the writer thread. Returns the final
    /// counters, or the error that stopped recording.
    pub fn finish(mut self) -> Result<RecorderStatus> {
        self.shutdown()?;
        Ok(self.status())
    }

    fn shutdown(&mut self) -> Result<()> {
        let Some(t) = self.thread.take() else {
            return Ok(());
        };
        self.sink.flush_pending();
        let _ = self.sink.tx.send(Msg::Shutdown);
        match t.join() {
            Ok(r) => r,
            Err(_) => Err(RecordError::WriterGone),
        }
    }
}

impl CycleSink for Recorder {
    fn push(&mut self, rec: &CycleRecord) {
        self.sink.push(rec);
    }
    fn episode(&mut self, cmd: EpisodeCmd) {
        self.sink.episode(cmd);
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.shutdown() {
            tracing::error!("recorder: {e}");
        }
    }
}

fn camera_status(tracks: &[Arc<VideoTrack>]) -> Vec<CameraStatus> {
    tracks
        .iter()
        .map(|t| {
            let c = t.counters();
            let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
            CameraStatus {
                name: t.name().to_string(),
                received: l(&c.received),
                rows: l(&c.rows),
                repeated: l(&c.repeated),
                driver_drops: l(&c.driver_drops),
                log_drops: l(&c.log_drops),
                disconnects: l(&c.disconnects),
                encode_s: l(&c.encode_ns) as f64 * 1e-9,
            }
        })
        .collect()
}

struct Worker {
    tracks: Vec<Arc<VideoTrack>>,
    log_rx: Receiver<LogFrame>,
    scene_rx: Receiver<unibidex_core::SceneState>,
    camera_channels: Vec<u16>,
    camera_names: Vec<String>,
    video_tmp: PathBuf,
    video_episodes: u64,
    start_event_tick: u64,
    session: crate::provenance::SessionInfo,
    keep_partial: bool,
    rx: Receiver<Msg>,
    shared: Arc<Shared>,
    tasks: Arc<RwLock<Vec<String>>>,
    builder: EpisodeBuilder,
    dataset: DatasetWriter,
    log: Option<RawLogWriter>,
    last: (u64, u64),
}

impl Worker {
    fn run(mut self) -> Result<()> {
        let mut last_flush = Instant::now();
        let mut failure: Option<RecordError> = None;
        loop {
            if failure.is_none()
                && let Err(e) = self.drain_log_frames(64)
            {
                failure = Some(self.fail(e));
            }
            if failure.is_none()
                && let Err(e) = self.drain_scene(16)
            {
                failure = Some(self.fail(e));
            }
            let msg = match self.rx.try_recv() {
                Ok(m) => m,
                Err(TryRecvError::Empty) => {
                    if failure.is_none() && last_flush.elapsed() >= Duration::from_secs(1) {
                        last_flush = Instant::now();
                        if let Some(log) = &mut self.log
                            && let Err(e) = log.flush()
                        {
                            failure = Some(self.fail(e));
                        }
                    }
                    // Polling (instead of a blocking receive) keeps the senders' path free of
                    // wake-ups and locks.
                    std::thread::sleep(Duration::from_millis(2));
                    continue;
                }
                Err(TryRecvError::Disconnected) => break,
            };
            if matches!(msg, Msg::Cycle(_)) {
                self.shared.processed.fetch_add(1, Ordering::Relaxed);
            }
            if failure.is_some() {
                if matches!(msg, Msg::Shutdown) {
                    break;
                }
                if matches!(msg, Msg::Cycle(_)) {
                    self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
                continue;
            }
            let r = match msg {
                Msg::Cycle(rec) => self.on_cycle(&rec),
                Msg::Episode(cmd) => self.on_command(cmd),
                Msg::Limiter(l) => match &mut self.log {
                    Some(log) => log.write_limiter(&l),
                    None => Ok(()),
                },
                Msg::Latency(json) => match &mut self.log {
                    Some(log) => log.write_latency(&json),
                    None => Ok(()),
                },
                Msg::Shutdown => break,
            };
            if let Err(e) = r {
                failure = Some(self.fail(e));
            }
        }
        if failure.is_none()
            && let Err(e) = self.drain_scene(SCENE_QUEUE)
        {
            failure = Some(self.fail(e));
        }
        if failure.is_none()
            && let Some(ep) = self.builder.stop()
        {
            // The recording ends inside an episode: it is cut off.
            self.shared.recording.store(false, Ordering::Relaxed);
            let r = self.log_event("stop", None, true).and_then(|()| {
                if self.keep_partial {
                    tracing::info!("the recording ends inside an episode: saving it (cut off)");
                    self.save(ep, true)
                } else {
                    for t in &self.tracks {
                        t.discard();
                    }
                    self.shared
                        .episodes_discarded
                        .fetch_add(1, Ordering::Relaxed);
                    tracing::info!(
                        frames = ep.frames.len(),
                        "the recording ends inside an episode: not saved (--drop-partial)"
                    );
                    Ok(())
                }
            });
            if let Err(e) = r {
                failure = Some(self.fail(e));
            }
        }
        if let Some(log) = self.log.take()
            && failure.is_none()
            && let Err(e) = log.finish()
        {
            failure = Some(self.fail(e));
        }
        // Empty once every episode is saved; a killed session leaves its partial videos here.
        let _ = std::fs::remove_dir(&self.video_tmp);
        failure.map_or(Ok(()), Err)
    }

    /// Notes an episode whose video could not be encoded in `raw/unsaved-episodes.jsonl`, for
    /// `dataset repair` to rebuild from the raw log.
    fn note_unsaved(&mut self, task: &str, reason: &str) -> Result<()> {
        let Some(log) = self.log.as_mut() else {
            return Ok(());
        };
        log.flush()?;
        let line = serde_json::json!({
            "raw_log": log.path(),
            "start_tick": self.start_event_tick,
            "task": task,
            "reason": reason,
        });
        let p = self.dataset.root().join("raw").join(UNSAVED_EPISODES);
        use std::io::Write;
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .and_then(|mut f| writeln!(f, "{line}"))
            .map_err(|e| RecordError::io("append", &p, e))
    }

    /// Writes up to `max` scene states waiting for the raw log.
    fn drain_scene(&mut self, max: usize) -> Result<()> {
        for _ in 0..max {
            let Ok(s) = self.scene_rx.try_recv() else {
                return Ok(());
            };
            if let Some(log) = self.log.as_mut() {
                log.write_scene_poses(&s)?;
            }
        }
        Ok(())
    }

    /// Writes up to `max` camera frames waiting for the raw log.
    fn drain_log_frames(&mut self, max: usize) -> Result<()> {
        for _ in 0..max {
            let Ok(f) = self.log_rx.try_recv() else {
                return Ok(());
            };
            if let (Some(log), Some(&ch), Some(name)) = (
                self.log.as_mut(),
                self.camera_channels.get(f.camera),
                self.camera_names.get(f.camera),
            ) {
                log.write_image(ch, name, &f.meta, &f.jpeg)?;
            }
        }
        Ok(())
    }

    /// Starts the running episode's videos.
    fn start_videos(&mut self) {
        self.video_episodes += 1;
        for t in &self.tracks {
            let p = self
                .video_tmp
                .join(format!("{}-{}.mp4", t.name(), self.video_episodes));
            t.start(p);
        }
    }

    /// Finishes the running episode's videos (waiting for every row's frame and the encoders),
    /// writing camera frames to the raw log meanwhile.
    fn stop_videos(&mut self) -> Result<Vec<TrackEpisode>> {
        let waits: Vec<_> = self.tracks.iter().map(|t| t.stop()).collect();
        let mut out: Vec<Option<TrackEpisode>> = vec![None; waits.len()];
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            for (i, w) in waits.iter().enumerate() {
                if out[i].is_none()
                    && let Ok(ep) = w.try_recv()
                {
                    out[i] = Some(ep);
                }
            }
            self.drain_log_frames(256)?;
            if out.iter().all(Option::is_some) {
                break;
            }
            if Instant::now() >= deadline {
                return Err(RecordError::Encoder(
                    "a camera's video did not finish within 60 s".into(),
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(out.into_iter().flatten().collect())
    }

    /// Stops recording after an error: the running episode is dropped, every saved one stays.
    fn fail(&mut self, e: RecordError) -> RecordError {
        let msg = if e.is_storage_full() {
            format!("recording stopped, disk full: {e}")
        } else {
            format!("recording stopped: {e}")
        };
        tracing::error!(
            episodes_saved = self.shared.episodes_saved.load(Ordering::Relaxed),
            "{msg}"
        );
        if let Ok(mut slot) = self.shared.error.lock() {
            *slot = Some(msg);
        }
        self.shared.failed.store(true, Ordering::Relaxed);
        self.shared.recording.store(false, Ordering::Relaxed);
        self.builder.discard();
        for t in &self.tracks {
            t.discard();
        }
        // The raw log stays as written so far (readable up to its last flushed chunk).
        if let Some(log) = self.log.take() {
            std::mem::forget(log);
        }
        e
    }

    fn on_cycle(&mut self, rec: &CycleRecord) -> Result<()> {
        self.last = (rec.tick, rec.stamp.0);
        if let Some(log) = &mut self.log {
            log.write_cycle(rec)?;
        }
        let rows = self.builder.push(rec);
        if !self.builder.is_recording() {
            for tr in &self.tracks {
                tr.watermark(rec.stamp);
            }
        }
        if !self.tracks.is_empty() {
            for k in rows {
                if let Some(t) = self.builder.row_instant(k) {
                    for tr in &self.tracks {
                        tr.row(t);
                    }
                }
            }
        }
        Ok(())
    }

    fn task_name(&self, id: TaskId) -> String {
        let t = match self.tasks.read() {
            Ok(t) => t,
            Err(p) => p.into_inner(),
        };
        t.get(id.0 as usize)
            .cloned()
            .unwrap_or_else(|| format!("task {}", id.0))
    }

    fn log_event(&mut self, event: &str, task: Option<&str>, cut_off: bool) -> Result<()> {
        if let Some(log) = &mut self.log {
            log.write_episode(&WireEpisode {
                tick: self.last.0,
                stamp_ns: self.last.1,
                event: event.to_string(),
                task: task.map(str::to_string),
                cut_off,
            })?;
        }
        Ok(())
    }

    fn on_command(&mut self, cmd: EpisodeCmd) -> Result<()> {
        match cmd {
            EpisodeCmd::Start(id) => {
                let task = self.task_name(id);
                if let Some(prev) = self.builder.stop() {
                    self.log_event("stop", None, false)?;
                    self.save(prev, false)?;
                }
                self.log_event("start", Some(&task), false)?;
                self.start_event_tick = self.last.0;
                tracing::info!(task = %task, "episode started");
                self.builder.start(&task);
                self.start_videos();
                self.shared.recording.store(true, Ordering::Relaxed);
            }
            EpisodeCmd::Stop => {
                self.shared.recording.store(false, Ordering::Relaxed);
                match self.builder.stop() {
                    Some(ep) => {
                        self.log_event("stop", None, false)?;
                        self.save(ep, false)?;
                    }
                    None => tracing::warn!("stop: no episode is being recorded"),
                }
            }
            EpisodeCmd::Discard => {
                self.shared.recording.store(false, Ordering::Relaxed);
                for t in &self.tracks {
                    t.discard();
                }
                if let Some(n) = self.builder.discard() {
                    self.log_event("discard", None, false)?;
                    self.shared
                        .episodes_discarded
                        .fetch_add(1, Ordering::Relaxed);
                    tracing::info!(frames = n, "episode discarded");
                }
            }
        }
        Ok(())
    }

    fn save(&mut self, ep: FinishedEpisode, cut_off: bool) -> Result<()> {
        // Flush the log first: the episode's raw data is on disk before the dataset claims it.
        if let Some(log) = &mut self.log {
            log.flush()?;
        }
        // A save's time runs from the stop: waiting for the last rows' frames and the encoders,
        // then the files.
        let t0 = Instant::now();
        let videos = if self.tracks.is_empty() {
            Vec::new()
        } else {
            self.stop_videos()?
        };
        if let Some(v) = videos.iter().find(|v| v.error.is_some()) {
            // The raw log holds every frame: the episode can be rebuilt from it.
            let reason = v.error.clone().unwrap_or_default();
            tracing::error!(
                "episode not saved: video incomplete ({reason}); the raw log keeps every frame: \
                 `unibidex dataset repair` rebuilds it"
            );
            self.note_unsaved(&ep.task, &reason)?;
            self.shared
                .episodes_video_failed
                .fetch_add(1, Ordering::Relaxed);
            for v in &videos {
                let _ = std::fs::remove_file(&v.path);
            }
            return Ok(());
        }
        let video_frames: u64 = videos.iter().map(|v| v.rows.len() as u64).sum();
        let source = crate::provenance::EpisodeSource {
            controller: self.session.controller.clone(),
            modality: self.session.modality.clone(),
            version: Some(self.session.version.clone()),
            source_log: Some(self.session.session_id.clone()),
            source_start_tick: i64::try_from(self.start_event_tick).ok(),
            cut_off: Some(cut_off),
        };
        match self
            .dataset
            .save_episode_from(&ep.task, &ep.frames, &videos, &source)?
        {
            Some(s) => {
                let ns = t0.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64;
                self.shared.episodes_saved.fetch_add(1, Ordering::Relaxed);
                self.shared
                    .frames_saved
                    .fetch_add(s.frames as u64, Ordering::Relaxed);
                self.shared
                    .video_frames_saved
                    .fetch_add(video_frames, Ordering::Relaxed);
                self.shared.last_save_ns.store(ns, Ordering::Relaxed);
                self.shared.max_save_ns.fetch_max(ns, Ordering::Relaxed);
                tracing::info!(
                    episode = s.episode_index,
                    frames = s.frames,
                    save_ms = ns as f64 * 1e-6,
                    "episode saved"
                );
            }
            None => tracing::warn!("episode had no frames; nothing saved"),
        }
        Ok(())
    }
}
