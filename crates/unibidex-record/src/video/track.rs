//! [`VideoTrack`]: one camera's thread on the recording side. It takes the camera's frames, and
//! from the recorder the instants of the running episode's rows; for each row it picks the newest
//! frame captured at or before the row's instant (zero-order hold, like every other stream),
//! streams it into the episode's encoder, and notes how old the frame was and whether it repeats
//! the previous row's. Every frame also goes to the raw log.
//!
//! A row is decided once a frame newer than its instant has arrived; for a live camera also once
//! `patience` has passed (a stalled or unplugged camera: the row repeats the last frame, flagged);
//! for a simulated camera, at the end of an episode, once every frame the control thread offered
//! has arrived.

use super::encoder::{EpisodeEncoder, VideoSettings};
use super::stats::ImageStatsAcc;
use crate::error::{RecordError, Result};
use crate::stats::FeatureStats;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use unibidex_camera::{CameraMsg, CameraRx, Frame};
use unibidex_core::{Nanos, monotonic_now};

/// What one row of an episode got from one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowFrame {
    /// The camera's sequence number of the frame used (`-1`: no frame had arrived yet; the row
    /// holds a black frame).
    pub seq: i64,
    /// Row instant minus the frame's capture stamp, s (negative only if the first frame came
    /// after the row's instant).
    pub age_s: f64,
    /// The frame is the same as the previous row's (a stalled camera, or a camera slower than
    /// the dataset).
    pub repeated: bool,
}

/// How a track knows that no older frame is still on its way.
#[derive(Debug, Clone)]
pub enum Feed {
    /// A live camera: a row is decided at the latest `patience` after its instant (on the
    /// control loop's clock, [`monotonic_now`]).
    Live {
        /// How long to wait for a frame newer than a row.
        patience: Duration,
    },
    /// A simulated camera: frames come only for the states the control thread offered, counted
    /// here.
    Sim {
        /// States offered to the camera so far.
        offered: Arc<AtomicU64>,
    },
}

/// A camera frame for the raw log.
#[derive(Debug)]
pub struct LogFrame {
    /// The camera's index in the recorder's camera list.
    pub camera: usize,
    /// The frame's metadata.
    pub meta: crate::rawlog::foxglove::ImageMeta,
    /// Its JPEG bytes.
    pub jpeg: Vec<u8>,
}

/// One finished episode of one camera.
#[derive(Debug, Clone)]
pub struct TrackEpisode {
    /// The episode's mp4 (to be appended to the dataset's video file).
    pub path: PathBuf,
    /// One entry per row.
    pub rows: Vec<RowFrame>,
    /// Image statistics over the rows' frames.
    pub stats: FeatureStats,
    /// Why the video is incomplete, if the encoder failed.
    pub error: Option<String>,
}

enum Cmd {
    Watermark(Nanos),
    Start(PathBuf),
    Row(Nanos),
    Stop(SyncSender<TrackEpisode>),
    Discard,
    Shutdown,
}

/// Counters of a track.
#[derive(Debug, Default)]
pub struct TrackCounters {
    /// Frames received from the camera.
    pub received: AtomicU64,
    /// Rows decided.
    pub rows: AtomicU64,
    /// Rows that repeated the previous row's frame.
    pub repeated: AtomicU64,
    /// Frames the driver dropped (sequence gaps).
    pub driver_drops: AtomicU64,
    /// Frames the raw log queue could not take.
    pub log_drops: AtomicU64,
    /// Times the camera was lost.
    pub disconnects: AtomicU64,
    /// Nanoseconds spent encoding (writing frames into the encoder).
    pub encode_ns: AtomicU64,
}

/// The recorder's handle on one camera's track thread.
#[derive(Debug)]
pub struct VideoTrack {
    tx: SyncSender<Cmd>,
    thread: Option<JoinHandle<()>>,
    counters: Arc<TrackCounters>,
    name: String,
}

/// What a track is set up with.
#[derive(Debug, Clone)]
pub struct TrackConfig {
    /// Camera name.
    pub name: String,
    /// Index in the recorder's camera list (for the raw log).
    pub index: usize,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Frames per second of the video (the dataset's fps).
    pub fps: u32,
    /// How rows are decided.
    pub feed: Feed,
    /// The encoder.
    pub video: VideoSettings,
}

impl VideoTrack {
    /// Starts the track thread for a camera whose frames arrive on `frames`; every frame is
    /// offered to `log` (never waited for).
    pub fn spawn(
        cfg: TrackConfig,
        frames: CameraRx,
        log: Option<SyncSender<LogFrame>>,
    ) -> Result<Self> {
        let (tx, rx) = sync_channel(1 << 16);
        let counters = Arc::new(TrackCounters::default());
        let name = cfg.name.clone();
        let worker = TrackWorker {
            black: vec![0; cfg.width as usize * cfg.height as usize * 3],
            cfg,
            frames,
            cmds: rx,
            log,
            counters: counters.clone(),
            recent: VecDeque::new(),
            pending: VecDeque::new(),
            episode: None,
            last_used: None,
            connected: true,
            last_seq: None,
        };
        let thread = std::thread::Builder::new()
            .name(format!("unibidex-video-{name}"))
            .spawn(move || worker.run())
            .map_err(|e| RecordError::io("spawn video thread", PathBuf::from(&name), e))?;
        Ok(Self {
            tx,
            thread: Some(thread),
            counters,
            name,
        })
    }

    /// The camera's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The track's counters.
    pub fn counters(&self) -> &TrackCounters {
        &self.counters
    }

    /// Starts an episode encoded into `path`.
    pub fn start(&self, path: PathBuf) {
        let _ = self.tx.send(Cmd::Start(path));
    }

    /// The running episode has a row at `instant`.
    pub fn row(&self, instant: Nanos) {
        let _ = self.tx.send(Cmd::Row(instant));
    }

    /// No row will ever be at or before `instant` any more (no episode runs, and the recorder
    /// has seen the control loop up to there): older frames can go.
    pub fn watermark(&self, instant: Nanos) {
        let _ = self.tx.try_send(Cmd::Watermark(instant));
    }

    /// Throws the running episode away (its file is removed).
    pub fn discard(&self) {
        let _ = self.tx.send(Cmd::Discard);
    }

    /// Asks the track to finish the running episode; the result arrives on the returned
    /// receiver once every row is decided and the encoder has closed its file.
    pub fn stop(&self) -> Receiver<TrackEpisode> {
        let (tx, rx) = sync_channel(1);
        let _ = self.tx.send(Cmd::Stop(tx));
        rx
    }
}

impl Drop for VideoTrack {
    fn drop(&mut self) {
        let _ = self.tx.send(Cmd::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Running {
    encoder: Option<EpisodeEncoder>,
    path: PathBuf,
    rows: Vec<RowFrame>,
    stats: ImageStatsAcc,
    error: Option<String>,
}

struct TrackWorker {
    cfg: TrackConfig,
    frames: CameraRx,
    cmds: Receiver<Cmd>,
    log: Option<SyncSender<LogFrame>>,
    counters: Arc<TrackCounters>,
    /// Frames kept for rows still to come, oldest first.
    recent: VecDeque<Frame>,
    /// Row instants not yet decided.
    pending: VecDeque<Nanos>,
    episode: Option<Running>,
    /// Sequence number of the frame the last row used.
    last_used: Option<i64>,
    connected: bool,
    last_seq: Option<u64>,
    black: Vec<u8>,
}

/// Most frames a track holds for rows still to come.
const MAX_RECENT: usize = 96;

impl TrackWorker {
    fn run(mut self) {
        loop {
            let mut busy = false;
            // Frames first: a row is decided from what has arrived. Past MAX_RECENT frames the
            // camera's queue is left to fill: a live camera then drops (counted), a simulated
            // one in an off-line session makes the simulation wait.
            while self.recent.len() < MAX_RECENT {
                match self.frames.try_recv() {
                    Ok(m) => {
                        busy = true;
                        self.on_camera(m);
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => {
                        self.connected = false;
                        break;
                    }
                }
            }
            loop {
                match self.cmds.try_recv() {
                    Ok(Cmd::Shutdown) | Err(TryRecvError::Disconnected) => {
                        if let Some(ep) = self.episode.take()
                            && let Some(enc) = ep.encoder
                        {
                            enc.abort();
                        }
                        return;
                    }
                    Ok(c) => {
                        busy = true;
                        self.on_cmd(c);
                    }
                    Err(TryRecvError::Empty) => break,
                }
            }
            if self.decide(false) > 0 {
                busy = true;
            }
            self.prune();
            if !busy {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    fn on_camera(&mut self, m: CameraMsg) {
        match m {
            CameraMsg::Frame(f) => {
                self.counters.received.fetch_add(1, Ordering::Relaxed);
                if let Some(last) = self.recent.back()
                    && f.stamp < last.stamp
                {
                    tracing::warn!(camera = %self.cfg.name, "frame stamp went backwards; frame skipped");
                    return;
                }
                self.connected = true;
                self.last_seq = Some(f.seq);
                if let Some(log) = &self.log {
                    let meta = crate::rawlog::foxglove::ImageMeta {
                        stamp_ns: f.stamp.0,
                        received_ns: match self.cfg.feed {
                            Feed::Sim { .. } => f.ready.0,
                            Feed::Live { .. } => monotonic_now().0.max(f.stamp.0),
                        },
                        seq: f.seq,
                        width: f.width,
                        height: f.height,
                        stamp_source: match f.stamp_source {
                            unibidex_camera::StampSource::Driver => "driver",
                            unibidex_camera::StampSource::Arrival => "arrival",
                            unibidex_camera::StampSource::Sim => "sim",
                        },
                    };
                    let lf = LogFrame {
                        camera: self.cfg.index,
                        meta,
                        jpeg: f.jpeg.clone(),
                    };
                    if log.try_send(lf).is_err() {
                        self.counters.log_drops.fetch_add(1, Ordering::Relaxed);
                    }
                }
                if f.width != self.cfg.width || f.height != self.cfg.height {
                    tracing::warn!(camera = %self.cfg.name, "frame of {}×{}, expected {}×{}; skipped", f.width, f.height, self.cfg.width, self.cfg.height);
                    return;
                }
                self.recent.push_back(f);
            }
            CameraMsg::Disconnected { reason } => {
                self.counters.disconnects.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(camera = %self.cfg.name, "camera lost ({reason}): its rows repeat the last frame until it is back");
                self.connected = false;
            }
            CameraMsg::Reconnected => {
                tracing::info!(camera = %self.cfg.name, "camera back");
                self.connected = true;
            }
            CameraMsg::Dropped(n) => {
                self.counters.driver_drops.fetch_add(n, Ordering::Relaxed);
            }
        }
    }

    fn on_cmd(&mut self, c: Cmd) {
        match c {
            Cmd::Start(path) => {
                self.abort_running();
                let encoder = EpisodeEncoder::start(
                    &self.cfg.video,
                    &path,
                    self.cfg.width,
                    self.cfg.height,
                    self.cfg.fps,
                );
                let (encoder, error) = match encoder {
                    Ok(e) => (Some(e), None),
                    Err(e) => {
                        tracing::error!(camera = %self.cfg.name, "{e}");
                        (None, Some(e.to_string()))
                    }
                };
                self.last_used = None;
                self.episode = Some(Running {
                    encoder,
                    path,
                    rows: Vec::new(),
                    stats: ImageStatsAcc::default(),
                    error,
                });
            }
            Cmd::Watermark(w) => {
                if self.episode.is_none() && self.pending.is_empty() {
                    // Keep the newest frame at or before w (a row just after w holds it) and
                    // everything newer.
                    if let Some(i) = self.recent.iter().rposition(|f| f.stamp <= w) {
                        self.recent.drain(..i);
                    }
                }
            }
            Cmd::Row(t) => {
                if self.episode.is_some() {
                    self.pending.push_back(t);
                }
            }
            Cmd::Discard => self.abort_running(),
            Cmd::Stop(reply) => {
                self.finish_rows();
                if let Some(ep) = self.episode.take() {
                    let mut error = ep.error;
                    if let Some(enc) = ep.encoder {
                        let n = enc.frames();
                        match enc.finish() {
                            Ok(_) if n as usize == ep.rows.len() => {}
                            Ok(_) => {
                                error.get_or_insert_with(|| {
                                    format!("{n} frames encoded for {} rows", ep.rows.len())
                                });
                            }
                            Err(e) => {
                                error.get_or_insert_with(|| e.to_string());
                            }
                        }
                    }
                    let _ = reply.send(TrackEpisode {
                        path: ep.path,
                        stats: ep.stats.finish(),
                        rows: ep.rows,
                        error,
                    });
                }
            }
            Cmd::Shutdown => {}
        }
    }

    fn abort_running(&mut self) {
        self.pending.clear();
        if let Some(ep) = self.episode.take()
            && let Some(enc) = ep.encoder
        {
            enc.abort();
        }
    }

    /// Decides every pending row that can be decided now (all of them with `force`). Returns
    /// the number decided.
    fn decide(&mut self, force: bool) -> usize {
        let mut n = 0;
        while let Some(&t) = self.pending.front() {
            let newer = self.recent.back().is_some_and(|f| f.stamp > t);
            let ready = newer
                || force
                || match &self.cfg.feed {
                    Feed::Live { patience } => {
                        !self.connected
                            || monotonic_now().0 >= t.0.saturating_add(patience.as_nanos() as u64)
                    }
                    Feed::Sim { .. } => false,
                };
            if !ready {
                break;
            }
            self.pending.pop_front();
            self.emit(t);
            n += 1;
        }
        n
    }

    /// Decides the rest of the episode's rows at its end.
    fn finish_rows(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            while let Ok(m) = self.frames.try_recv() {
                self.on_camera(m);
            }
            self.decide(false);
            if self.pending.is_empty() {
                return;
            }
            let all_in = match &self.cfg.feed {
                Feed::Sim { offered } => {
                    self.counters.received.load(Ordering::Relaxed)
                        >= offered.load(Ordering::Acquire)
                }
                Feed::Live { .. } => false,
            };
            if all_in || Instant::now() >= deadline {
                // Drain once more: a frame may have landed between the count and now.
                while let Ok(m) = self.frames.try_recv() {
                    self.on_camera(m);
                }
                self.decide(true);
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Encodes the frame of the row at `t`.
    fn emit(&mut self, t: Nanos) {
        // The newest frame at or before t, else the oldest one there is.
        let idx = self
            .recent
            .iter()
            .rposition(|f| f.stamp <= t)
            .or(if self.recent.is_empty() {
                None
            } else {
                Some(0)
            });
        let Some(ep) = self.episode.as_mut() else {
            return;
        };
        let (rgb, row) = match idx.and_then(|i| self.recent.get(i)) {
            Some(f) => {
                let seq = f.seq as i64;
                let row = RowFrame {
                    seq,
                    age_s: (t.0 as i128 - f.stamp.0 as i128) as f64 * 1e-9,
                    repeated: self.last_used == Some(seq),
                };
                (&f.rgb, row)
            }
            None => (
                &self.black,
                RowFrame {
                    seq: -1,
                    age_s: f64::NAN,
                    repeated: self.last_used == Some(-1),
                },
            ),
        };
        self.last_used = Some(row.seq);
        if row.repeated {
            self.counters.repeated.fetch_add(1, Ordering::Relaxed);
        }
        self.counters.rows.fetch_add(1, Ordering::Relaxed);
        ep.stats
            .add(rgb, self.cfg.width as usize, self.cfg.height as usize);
        if let Some(enc) = ep.encoder.as_mut() {
            let t0 = Instant::now();
            if let Err(e) = enc.push(rgb) {
                tracing::error!(camera = %self.cfg.name, "{e}; the raw log keeps every frame (rebuild with `unibidex dataset repair`)");
                ep.error = Some(e.to_string());
                if let Some(enc) = ep.encoder.take() {
                    enc.abort();
                }
            }
            self.counters
                .encode_ns
                .fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        }
        ep.rows.push(row);
        // Frames older than the one used can never be needed again.
        if let Some(i) = idx {
            self.recent.drain(..i);
        }
    }

    /// Keeps memory bounded for a live camera while no row is pending and the recorder is
    /// busy (simulated cameras are bounded by [`MAX_RECENT`] and the watermark).
    fn prune(&mut self) {
        if !self.pending.is_empty() || self.episode.is_some() {
            return;
        }
        if let Feed::Live { .. } = self.cfg.feed {
            let now = monotonic_now().0;
            while self.recent.len() > 1
                && self
                    .recent
                    .get(1)
                    .is_some_and(|f| f.stamp.0 + 1_000_000_000 < now)
            {
                self.recent.pop_front();
            }
        }
    }
}
