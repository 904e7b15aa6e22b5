//! Simulated cameras: one thread per camera renders the scene states the control thread offers
//! it and sends the frames (`RGB8` plus JPEG) on the camera's queue.
//!
//! ```text
//! control thread ──offer(&SceneState)──▶ [8 states] ─▶ camera thread: render → JPEG → CameraTx
//!                  (try_send, never blocks)   per camera
//! ```
//!
//! The control thread decides which ticks are rendered (a [`crate::FrameSchedule`] on the
//! dataset's frame grid) and calls [`SimTrigger::offer`] with those ticks' states; with pacing
//! on ([`SimTrigger::set_paced`]) the trigger instead takes every tick and paces each camera
//! itself, a frame every `1 / fps` of stamp time. `offer` hands a state to a camera's queue
//! with `try_send` — a `Copy` value into a preallocated slot, so it neither allocates nor
//! blocks; a state that does not fit is counted as dropped. An off-line simulation running faster than real time passes `wait = true`: the
//! trigger then waits (100 µs sleeps) until each camera has room, and no frame is lost.
//!
//! Frames are rendered deterministically: the same state gives the same bytes, whatever the
//! timing.

use crate::config::{CameraConfig, CameraSource};
use crate::error::CameraError;
use crate::frame::{CameraMsg, CameraTx, Frame, StampSource};
use crate::jpeg::encode_rgb_into;
use crate::render::{Renderer, SceneModel, camera_view};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use unibidex_core::SceneState;

/// Scene states each camera thread's queue holds.
pub const STATE_QUEUE: usize = 8;
/// How long [`SimTrigger::offer`] sleeps between retries when asked to wait.
const RETRY_SLEEP: Duration = Duration::from_micros(100);

/// What one camera thread did.
#[derive(Debug, Clone, PartialEq)]
pub struct SimCameraStats {
    /// The camera's name.
    pub name: String,
    /// Frames rendered and sent.
    pub frames: u64,
    /// States offered to this camera that did not fit its queue (or found it closed).
    pub dropped: u64,
    /// Mean render time, ms.
    pub render_ms_mean: f64,
    /// Median render time, ms.
    pub render_ms_median: f64,
    /// Mean JPEG encode time, ms.
    pub jpeg_ms_mean: f64,
    /// Frames that could not be rendered or encoded (logged; none expected).
    pub errors: u64,
}

/// One camera's side of the trigger.
#[derive(Debug)]
struct Slot {
    tx: SyncSender<SceneState>,
    /// Frame period, ns.
    period: u64,
    /// Stamp the next frame is due at (`None` until the first offer).
    next_due: Option<u64>,
    dropped: Arc<AtomicU64>,
}

/// The control-thread side of the simulated cameras: hands scene states to the camera threads.
#[derive(Debug)]
pub struct SimTrigger {
    slots: Vec<Slot>,
    paced: bool,
}

impl SimTrigger {
    /// Offers `state` to every camera (with pacing on, see [`SimTrigger::set_paced`], to every
    /// camera due a frame at `state.stamp`) and returns how many took it. With `wait = false`
    /// it never blocks or allocates: a camera whose queue is full drops the state (counted in
    /// [`SimTrigger::dropped`]). With `wait = true` it retries every 100 µs until each camera
    /// has room (a camera whose thread has ended counts a drop instead).
    pub fn offer(&mut self, state: &SceneState, wait: bool) -> usize {
        let stamp = state.stamp.0;
        let mut taken = 0;
        for slot in &mut self.slots {
            if self.paced {
                let due = *slot.next_due.get_or_insert(stamp);
                if stamp < due {
                    continue;
                }
                // The next frame is due one period later; after a jump, on the grid past now.
                let mut next = due.saturating_add(slot.period);
                if next <= stamp {
                    let behind = (stamp - next) / slot.period + 1;
                    next = next.saturating_add(behind.saturating_mul(slot.period));
                }
                slot.next_due = Some(next);
            }
            let mut st = *state;
            loop {
                match slot.tx.try_send(st) {
                    Ok(()) => {
                        taken += 1;
                        break;
                    }
                    Err(TrySendError::Full(back)) if wait => {
                        st = back;
                        std::thread::sleep(RETRY_SLEEP);
                    }
                    Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                        slot.dropped.fetch_add(1, Ordering::Relaxed);
                        break;
                    }
                }
            }
        }
        taken
    }

    /// Pacing off (the default): every offered state goes to every camera (the caller decides
    /// when frames are taken). On: each camera takes a state every `1 / fps` of stamp time, the
    /// first at the first state offered.
    pub fn set_paced(&mut self, paced: bool) {
        self.paced = paced;
    }

    /// States each camera dropped so far, in the order of the cameras.
    pub fn dropped(&self) -> impl Iterator<Item = u64> + '_ {
        self.slots.iter().map(|s| s.dropped.load(Ordering::Relaxed))
    }

    /// Number of cameras.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// `true` without cameras.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
}

/// Render and encode times a camera thread collects.
#[derive(Debug, Default)]
struct Timing {
    frames: u64,
    errors: u64,
    render_ms: Vec<f32>,
    jpeg_ms_sum: f64,
}

struct Worker {
    name: String,
    handle: JoinHandle<Timing>,
    dropped: Arc<AtomicU64>,
}

/// The running simulated cameras: one thread each.
pub struct SimCameras {
    workers: Vec<Worker>,
    trigger: Option<SimTrigger>,
    closing: Arc<AtomicBool>,
}

impl std::fmt::Debug for SimCameras {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimCameras")
            .field(
                "cameras",
                &self
                    .workers
                    .iter()
                    .map(|w| w.name.as_str())
                    .collect::<Vec<_>>(),
            )
            .field("trigger_held", &self.trigger.is_some())
            .finish()
    }
}

impl SimCameras {
    /// Starts one thread per camera (`cams[i]` sends on `tx[i]`), rendering `model`.
    /// Every camera must be simulated ([`CameraSource::Sim`]); `jpeg_quality` is 1..=100.
    pub fn spawn(
        model: Arc<SceneModel>,
        cams: &[CameraConfig],
        tx: Vec<CameraTx>,
        jpeg_quality: u8,
    ) -> Result<SimCameras, CameraError> {
        if cams.len() != tx.len() {
            return Err(CameraError::Config(format!(
                "{} simulated cameras but {} frame queues",
                cams.len(),
                tx.len()
            )));
        }
        if !(1..=100).contains(&jpeg_quality) {
            return Err(CameraError::Config(format!(
                "jpeg quality {jpeg_quality} is outside 1..=100"
            )));
        }
        if let Some(c) = cams
            .iter()
            .find(|c| !matches!(c.source, CameraSource::Sim { .. }))
        {
            return Err(CameraError::Config(format!(
                "camera `{}` is not a simulated camera",
                c.name
            )));
        }
        let closing = Arc::new(AtomicBool::new(false));
        let mut cams_out = SimCameras {
            workers: Vec::with_capacity(cams.len()),
            trigger: None,
            closing: closing.clone(),
        };
        let mut slots = Vec::with_capacity(cams.len());
        for (cfg, frames_tx) in cams.iter().zip(tx) {
            let (state_tx, state_rx) = sync_channel::<SceneState>(STATE_QUEUE);
            let dropped = Arc::new(AtomicU64::new(0));
            let job = Job {
                cfg: cfg.clone(),
                model: model.clone(),
                rx: state_rx,
                tx: frames_tx,
                quality: jpeg_quality,
                closing: closing.clone(),
            };
            let handle = std::thread::Builder::new()
                .name(format!("cam-{}", cfg.name))
                .spawn(move || job.run())
                .map_err(|source| CameraError::Io {
                    name: cfg.name.clone(),
                    call: "spawn camera thread",
                    source,
                });
            let handle = match handle {
                Ok(h) => h,
                Err(e) => {
                    // Stop the threads already started.
                    drop(slots);
                    let _ = cams_out.finish();
                    return Err(e);
                }
            };
            cams_out.workers.push(Worker {
                name: cfg.name.clone(),
                handle,
                dropped: dropped.clone(),
            });
            slots.push(Slot {
                tx: state_tx,
                period: (1_000_000_000 / u64::from(cfg.fps.max(1))).max(1),
                next_due: None,
                dropped,
            });
        }
        cams_out.trigger = Some(SimTrigger {
            slots,
            paced: false,
        });
        tracing::info!(
            cameras = cams.len(),
            jpeg_quality,
            "simulated cameras started"
        );
        Ok(cams_out)
    }

    /// The trigger, while this handle holds it.
    pub fn trigger_mut(&mut self) -> Option<&mut SimTrigger> {
        self.trigger.as_mut()
    }

    /// Takes the trigger out (to move it to the control thread).
    pub fn take_trigger(&mut self) -> Option<SimTrigger> {
        self.trigger.take()
    }

    /// [`SimTrigger::offer`] through the held trigger (0 when it was taken).
    pub fn offer(&mut self, state: &SceneState, wait: bool) -> usize {
        self.trigger
            .as_mut()
            .map(|t| t.offer(state, wait))
            .unwrap_or(0)
    }

    /// Closes the queues and joins the threads: every state already queued is still rendered
    /// and sent. A trigger taken out keeps working until then; states it offers afterwards
    /// count as dropped.
    pub fn finish(mut self) -> Vec<SimCameraStats> {
        self.trigger = None;
        self.closing.store(true, Ordering::Release);
        let mut out = Vec::with_capacity(self.workers.len());
        for w in self.workers.drain(..) {
            let t = match w.handle.join() {
                Ok(t) => t,
                Err(_) => {
                    tracing::error!(camera = %w.name, "simulated camera thread panicked");
                    Timing::default()
                }
            };
            let mut sorted = t.render_ms.clone();
            sorted.sort_by(f32::total_cmp);
            let median = match sorted.len() {
                0 => 0.0,
                n if n % 2 == 1 => f64::from(sorted[n / 2]),
                n => 0.5 * (f64::from(sorted[n / 2 - 1]) + f64::from(sorted[n / 2])),
            };
            let n = t.render_ms.len().max(1) as f64;
            out.push(SimCameraStats {
                name: w.name,
                frames: t.frames,
                dropped: w.dropped.load(Ordering::Relaxed),
                render_ms_mean: t.render_ms.iter().map(|&v| f64::from(v)).sum::<f64>() / n,
                render_ms_median: median,
                jpeg_ms_mean: t.jpeg_ms_sum / n,
                errors: t.errors,
            });
        }
        out
    }
}

impl Drop for SimCameras {
    fn drop(&mut self) {
        // Dropped without `finish`: the threads render what is queued and end on their own,
        // even while a taken trigger still exists (its later offers count as dropped).
        self.closing.store(true, Ordering::Release);
    }
}

/// One camera thread's work.
struct Job {
    cfg: CameraConfig,
    model: Arc<SceneModel>,
    rx: Receiver<SceneState>,
    tx: CameraTx,
    quality: u8,
    closing: Arc<AtomicBool>,
}

impl Job {
    fn run(self) -> Timing {
        let (w, h) = (self.cfg.width, self.cfg.height);
        let mut renderer = Renderer::new(w, h);
        let mut timing = Timing::default();
        let mut seq = 0u64;
        let mut jpeg_cap = 64 * 1024;
        loop {
            let state = match self.rx.recv_timeout(Duration::from_millis(20)) {
                Ok(s) => s,
                Err(RecvTimeoutError::Timeout) => {
                    if self.closing.load(Ordering::Acquire) {
                        break;
                    }
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => break,
            };
            let Some(view) = camera_view(&self.cfg, &state) else {
                timing.errors += 1;
                continue;
            };
            let mut rgb = vec![0u8; renderer.rgb_len()];
            let t0 = Instant::now();
            if let Err(e) = renderer.render(&self.model, &state, &view, &mut rgb) {
                tracing::error!(camera = %self.cfg.name, error = %e, "render failed");
                timing.errors += 1;
                continue;
            }
            let t1 = Instant::now();
            let mut jpeg = Vec::with_capacity(jpeg_cap);
            if let Err(e) = encode_rgb_into(&rgb, w, h, self.quality, &mut jpeg) {
                tracing::error!(camera = %self.cfg.name, error = %e, "jpeg encode failed");
                timing.errors += 1;
                continue;
            }
            let t2 = Instant::now();
            timing.render_ms.push((t1 - t0).as_secs_f32() * 1e3);
            timing.jpeg_ms_sum += (t2 - t1).as_secs_f64() * 1e3;
            jpeg_cap = jpeg_cap.max(jpeg.len() + jpeg.len() / 4);
            let frame = Frame {
                seq,
                stamp: state.stamp,
                stamp_source: StampSource::Sim,
                ready: state.stamp,
                width: w,
                height: h,
                rgb,
                jpeg,
                tick: Some(state.tick),
            };
            seq += 1;
            if self.tx.send(CameraMsg::Frame(frame)).is_err() {
                tracing::debug!(camera = %self.cfg.name, "frame receiver gone: camera stops");
                break;
            }
            timing.frames += 1;
        }
        timing
    }
}
