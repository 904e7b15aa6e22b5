//! Setting up the cameras of a recorded session: simulated cameras rendered from the simulated
//! cell (triggered from the control thread on the dataset's frame grid), and V4L2 cameras
//! capturing on their own threads. Both hand their frames to the recorder's video tracks and,
//! with `--view`, through a tee thread per camera to the live view's thumbnails
//! ([`SessionCameras::show_in_view`]). A session with `--view` that does not record still runs
//! its cameras for the view: simulated ones at most at the view's rate, and only while a viewer
//! asks for their frames.

use anyhow::{Context, bail};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use unibidex_camera::sim::{SimCameraStats, SimCameras, SimTrigger};
use unibidex_camera::{CameraConfig, FrameSchedule, camera_channel};
use unibidex_core::{CycleRecord, Nanos, SceneState};
use unibidex_record::RecorderCamera;
use unibidex_record::video::Feed;

/// Which configured cameras a session records (`--cameras`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraSelection {
    /// Every configured camera (the default).
    All,
    /// No camera.
    None,
    /// These, by name.
    Named(Vec<String>),
}

impl std::str::FromStr for CameraSelection {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "all" => Ok(CameraSelection::All),
            "none" => Ok(CameraSelection::None),
            "" => Err("give `all`, `none` or camera names separated by commas".into()),
            list => Ok(CameraSelection::Named(
                list.split(',').map(|n| n.trim().to_string()).collect(),
            )),
        }
    }
}

impl CameraSelection {
    /// The selected cameras of `all`; an unknown name is an error naming the configured ones.
    pub fn pick(&self, all: Vec<CameraConfig>) -> anyhow::Result<Vec<CameraConfig>> {
        match self {
            CameraSelection::All => Ok(all),
            CameraSelection::None => Ok(Vec::new()),
            CameraSelection::Named(names) => {
                let mut out = Vec::new();
                for n in names {
                    match all.iter().find(|c| &c.name == n) {
                        Some(c) => out.push(c.clone()),
                        None => bail!(
                            "--cameras: no camera named `{n}` (configured: {})",
                            all.iter()
                                .map(|c| c.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    }
                }
                Ok(out)
            }
        }
    }
}

/// Frames a camera's queue to the recorder holds (about 2 s at 30 fps).
const FRAME_QUEUE: usize = 64;
/// JPEG quality of simulated frames in the raw log.
const SIM_JPEG_QUALITY: u8 = 90;
/// How much later than one period a real-time tick may start and still be the next one.
const REALTIME_SLACK_NS: u64 = 200_000;
/// How long a live camera's row waits for a newer frame before it holds the last one.
const LIVE_PATIENCE: Duration = Duration::from_millis(250);

/// One simulated camera's control-thread side.
struct SimSlot {
    trigger: SimTrigger,
    schedule: FrameSchedule,
    offered: Arc<AtomicU64>,
}

/// The simulated cameras' trigger on the control thread: renders each camera's frames at the
/// ticks the dataset rows hold (the grid restarts with every episode).
pub struct SimFeed {
    slots: Vec<SimSlot>,
    scene: Box<SceneState>,
    period: Nanos,
    wait: bool,
    missing_scene: bool,
}

impl SimFeed {
    /// One tick: `episode_started` when an episode starts at this tick.
    pub fn on_tick(
        &mut self,
        rec: &CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
        episode_started: bool,
    ) {
        // Off-line the next tick is exactly one period later; in real time it may come a little
        // later, and a grid instant in that gap would otherwise fall between two ticks.
        let slack = if self.wait { 0 } else { REALTIME_SLACK_NS };
        let next = Nanos(rec.stamp.0.saturating_add(self.period.0 + slack));
        let mut have_scene = false;
        for slot in &mut self.slots {
            if episode_started {
                slot.schedule.rephase();
            }
            if !slot.schedule.due(rec.stamp, next) {
                continue;
            }
            if !have_scene {
                if !follower.scene_state(&mut self.scene) {
                    if !self.missing_scene {
                        tracing::warn!("the follower has no simulated scene: no camera frames");
                        self.missing_scene = true;
                    }
                    return;
                }
                self.scene.stamp = rec.stamp;
                self.scene.tick = rec.tick;
                have_scene = true;
            }
            if slot.trigger.offer(&self.scene, self.wait) > 0 {
                slot.offered.fetch_add(1, Ordering::Release);
            }
        }
    }
}

/// The cameras a session that does not record runs for its live view: `cams`, the simulated
/// ones at most at the view's camera rate (V4L2 ones keep their configured rate: a device
/// offers only some).
pub fn for_view(cams: Vec<CameraConfig>) -> Vec<CameraConfig> {
    let max = unibidex_view::MAX_CAMERA_HZ as u32;
    cams.into_iter()
        .map(|mut c| {
            if c.is_sim() {
                c.fps = c.fps.clamp(1, max);
            }
            c
        })
        .collect()
}

/// The control-thread side of cameras shown only in the view (a session that does not
/// record): triggers the simulated cameras while a viewer has asked for camera frames in the
/// last [`VIEW_WATCH_NS`] of session time. Allocation-free and never waits (the trigger drops
/// a state a busy camera cannot take).
pub struct ViewCameraFeed {
    feed: Option<SimFeed>,
    board: Arc<unibidex_view::CameraBoard>,
    requests_seen: u64,
    watched_until_ns: Option<u64>,
}

/// How long after a viewer's last camera request the view's simulated cameras keep rendering,
/// ns of session time.
pub const VIEW_WATCH_NS: u64 = 3_000_000_000;

impl unibidex_runtime::CycleObserver for ViewCameraFeed {
    fn on_cycle(&mut self, _rec: &CycleRecord) {}

    fn on_cycle_with(&mut self, rec: &CycleRecord, follower: &dyn unibidex_hal::BimanualFollower) {
        let Some(feed) = self.feed.as_mut() else {
            return;
        };
        let r = self.board.requests();
        if r != self.requests_seen {
            self.requests_seen = r;
            self.watched_until_ns = Some(rec.stamp.0.saturating_add(VIEW_WATCH_NS));
        }
        if self.watched_until_ns.is_some_and(|t| rec.stamp.0 <= t) {
            feed.on_tick(rec, follower, false);
        }
    }
}

type LiveHandle = std::thread::JoinHandle<Result<(), unibidex_camera::CameraError>>;

/// The cameras of a session.
#[derive(Default)]
pub struct SessionCameras {
    /// What the recorder records.
    pub recorder: Vec<RecorderCamera>,
    /// The simulated cameras' trigger (for the record observer).
    pub sim_feed: Option<SimFeed>,
    sim: Vec<SimCameras>,
    live: Vec<(String, LiveHandle, Arc<AtomicBool>)>,
    /// An off-line session: its recorder waits for room instead of dropping records.
    offline: bool,
    /// The simulated cell's geometry, for the raw log's `/scene/model`.
    scene: Option<Arc<unibidex_camera::render::SceneModel>>,
    /// The tee threads between the cameras and the recorder that feed the live view.
    tees: Vec<(String, std::thread::JoinHandle<u64>)>,
}

impl SessionCameras {
    /// Starts `cams`: simulated ones render `scene` (`None`: there is no simulated cell, and a
    /// simulated camera is an error); V4L2 ones are opened now, so a missing or busy device is
    /// refused before the session starts. `period` is the control period; `offline` sessions
    /// (simulated time, faster than real time) make the control thread wait for a camera that
    /// falls behind, so no frame is lost.
    pub fn start(
        cams: &[CameraConfig],
        scene: Option<Arc<unibidex_camera::render::SceneModel>>,
        period: Duration,
        offline: bool,
    ) -> anyhow::Result<Self> {
        let mut out = SessionCameras {
            offline,
            scene: scene.clone(),
            ..SessionCameras::default()
        };
        let mut slots = Vec::new();
        for c in cams {
            let (tx, rx) = camera_channel(FRAME_QUEUE);
            if c.is_sim() {
                let Some(model) = scene.clone() else {
                    bail!(
                        "camera `{}` is a simulated camera, and this session has no simulated \
                         cell (give V4L2 cameras with `device`, or --cameras none)",
                        c.name
                    );
                };
                let mut sc =
                    SimCameras::spawn(model, std::slice::from_ref(c), vec![tx], SIM_JPEG_QUALITY)
                        .with_context(|| format!("starting the simulated camera `{}`", c.name))?;
                let mut trigger = sc
                    .take_trigger()
                    .context("the simulated camera has no trigger")?;
                trigger.set_paced(false);
                let offered = Arc::new(AtomicU64::new(0));
                slots.push(SimSlot {
                    trigger,
                    schedule: FrameSchedule::new(c.fps),
                    offered: offered.clone(),
                });
                out.sim.push(sc);
                out.recorder.push(RecorderCamera {
                    name: c.name.clone(),
                    width: c.width,
                    height: c.height,
                    frames: rx,
                    feed: Feed::Sim { offered },
                });
            } else {
                let cam = unibidex_camera::v4l2::V4l2Camera::open(c)?;
                let stop = Arc::new(AtomicBool::new(false));
                let handle = cam.spawn(tx, stop.clone())?;
                out.live.push((c.name.clone(), handle, stop));
                out.recorder.push(RecorderCamera {
                    name: c.name.clone(),
                    width: c.width,
                    height: c.height,
                    frames: rx,
                    feed: Feed::Live {
                        patience: LIVE_PATIENCE,
                    },
                });
            }
        }
        if !slots.is_empty() {
            out.sim_feed = Some(SimFeed {
                slots,
                scene: Box::default(),
                period: Nanos(period.as_nanos() as u64),
                wait: offline,
                missing_scene: false,
            });
        }
        Ok(out)
    }

    /// Shows every camera in the live view: each camera's frames pass through a tee thread
    /// (never the control thread) that publishes its newest JPEG, at most
    /// [`unibidex_view::MAX_CAMERA_HZ`] a second, into `board`, and hands every message on
    /// to the recorder when `recording` (call this before [`SessionCameras::start_recorder`]).
    /// Without recording the frames go to the view only, and the returned observer (add it to
    /// the session's) triggers the simulated cameras while someone watches; when recording,
    /// the record observer triggers them and the returned one does nothing.
    pub fn show_in_view(
        &mut self,
        board: Arc<unibidex_view::CameraBoard>,
        recording: bool,
    ) -> anyhow::Result<ViewCameraFeed> {
        for cam in &mut self.recorder {
            let publisher = board.publisher(&cam.name);
            let (forward, rx) = if recording {
                let (tx, rx) = camera_channel(FRAME_QUEUE);
                (Some(tx), Some(rx))
            } else {
                (None, None)
            };
            let from_camera = match rx {
                Some(rx) => std::mem::replace(&mut cam.frames, rx),
                None => {
                    // The recorder never starts: the view takes the camera's queue.
                    let (_, dummy) = camera_channel(1);
                    std::mem::replace(&mut cam.frames, dummy)
                }
            };
            let h = unibidex_view::cameras::tee(from_camera, publisher, forward)
                .with_context(|| format!("starting the view's thread of camera `{}`", cam.name))?;
            self.tees.push((cam.name.clone(), h));
        }
        if !recording {
            self.recorder.clear();
        }
        Ok(ViewCameraFeed {
            feed: if recording {
                None
            } else {
                self.sim_feed.take()
            },
            board,
            requests_seen: 0,
            watched_until_ns: None,
        })
    }

    /// Starts the session's recorder into `dir` with these cameras and the config's `[video]`
    /// settings; `session` names what records it, `keep_partial` is the cut-off rule (an
    /// episode the session ends inside is saved, or dropped with `--drop-partial`).
    pub fn start_recorder(
        &mut self,
        dir: &std::path::Path,
        cfg: &unibidex_station::FileConfig,
        session: unibidex_record::SessionInfo,
        keep_partial: bool,
    ) -> anyhow::Result<unibidex_record::Recorder> {
        let mut rc = unibidex_record::RecorderConfig::new(dir);
        rc.dataset.video = cfg.video.settings()?;
        rc.cameras = std::mem::take(&mut self.recorder);
        rc.session = session;
        rc.keep_partial = keep_partial;
        rc.lossless = self.offline;
        rc.scene = self.scene.as_deref().cloned();
        unibidex_record::Recorder::start(rc)
            .with_context(|| format!("opening the dataset {}", dir.display()))
    }

    /// Stops every camera; returns the simulated cameras' render statistics.
    pub fn finish(mut self) -> Vec<SimCameraStats> {
        for (_, _, stop) in &self.live {
            stop.store(true, Ordering::Relaxed);
        }
        for (name, h, _) in self.live.drain(..) {
            match h.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::error!(camera = %name, "{e}"),
                Err(_) => tracing::error!(camera = %name, "camera thread panicked"),
            }
        }
        self.sim_feed = None;
        let stats = self.sim.drain(..).flat_map(SimCameras::finish).collect();
        // The cameras have closed their queues: the view's tee threads end.
        for (name, h) in self.tees.drain(..) {
            match h.join() {
                Ok(frames) => tracing::debug!(camera = %name, frames, "view: camera thread done"),
                Err(_) => tracing::error!(camera = %name, "the view's camera thread panicked"),
            }
        }
        stats
    }
}

/// Prints one line per camera: frames, repeated rows, drops, render and encode times.
pub fn print_camera_report(st: &unibidex_record::RecorderStatus, render: &[SimCameraStats]) {
    for c in &st.cameras {
        let r = render.iter().find(|r| r.name == c.name);
        let render = r.map_or(String::new(), |r| {
            format!(
                " · render {:.2} ms median, jpeg {:.2} ms mean",
                r.render_ms_median, r.jpeg_ms_mean
            )
        });
        let per_row = if c.rows > 0 {
            c.encode_s / c.rows as f64 * 1e3
        } else {
            0.0
        };
        eprintln!(
            "camera {}: {} frames, {} rows ({} repeated) · {} driver drops · {} lost · \
             encoder intake {:.2} ms/frame{render}",
            c.name, c.received, c.rows, c.repeated, c.driver_drops, c.disconnects, per_row
        );
    }
    if st.episodes_video_failed > 0 {
        eprintln!(
            "{} episodes were not saved: a camera's video could not be encoded (the raw log \
             keeps every frame)",
            st.episodes_video_failed
        );
    }
}
