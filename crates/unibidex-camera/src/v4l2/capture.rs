//! Opening a configured V4L2 camera (negotiation) and its capture thread.

use super::clock::ClockMap;
use super::convert;
use super::device::{
    Device, DeviceError, Fract, Opener, PixFormat, RealOpener, describe_offers, fourcc_str,
    fps_close, offers, open_hint,
};
use super::sys;
use crate::config::{CameraConfig, CameraSource, Exposure, PixelFormat};
use crate::error::CameraError;
use crate::frame::{CameraMsg, CameraTx, Frame, StampSource};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::TrySendError;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use unibidex_core::{Nanos, monotonic_now};

/// How the capture runs.
#[derive(Debug, Clone)]
pub struct CaptureOptions {
    /// Driver buffers to ask for.
    pub buffers: u32,
    /// How often to try reopening an unplugged device.
    pub reopen_every: Duration,
    /// No frame for this long counts as a lost device (reopened like an unplug); `None` waits
    /// for ever.
    pub stall_timeout: Option<Duration>,
    /// JPEG quality of YUYV frames encoded for the raw log.
    pub jpeg_quality: u8,
    /// How long one wait for a buffer may take (bounds how late `stop` is noticed).
    pub poll: Duration,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            buffers: 4,
            reopen_every: Duration::from_millis(500),
            stall_timeout: Some(Duration::from_secs(2)),
            jpeg_quality: 90,
            poll: Duration::from_millis(100),
        }
    }
}

/// What the camera agreed to.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Negotiated {
    /// The pixel format.
    pub format: PixelFormat,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes per line (uncompressed formats).
    pub bytesperline: u32,
    /// The frame rate read back, frames per second (`None`: the device cannot set or report
    /// it; the size offers the configured rate).
    pub fps: Option<f64>,
    /// The driver.
    pub driver: String,
    /// The device's name.
    pub card: String,
    /// Where it is attached.
    pub bus_info: String,
}

/// Counters of a capture thread (shared; read them at any time).
#[derive(Debug, Default)]
pub struct CaptureStats {
    /// Frames handed to the queue.
    pub frames: AtomicU64,
    /// Frames the driver dropped (gaps in the buffer sequence).
    pub drops: AtomicU64,
    /// Frames that did not fit the queue (the recorder was behind) and were dropped.
    pub queue_full: AtomicU64,
    /// Frames that failed to decode (or that the driver marked damaged) and were skipped.
    pub decode_errors: AtomicU64,
    /// Times the device was lost.
    pub disconnects: AtomicU64,
    /// Times it came back.
    pub reconnects: AtomicU64,
    /// Frames stamped on arrival instead of by the driver.
    pub arrival_stamps: AtomicU64,
}

/// A copy of [`CaptureStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct StatsSnapshot {
    /// See [`CaptureStats::frames`].
    pub frames: u64,
    /// See [`CaptureStats::drops`].
    pub drops: u64,
    /// See [`CaptureStats::queue_full`].
    pub queue_full: u64,
    /// See [`CaptureStats::decode_errors`].
    pub decode_errors: u64,
    /// See [`CaptureStats::disconnects`].
    pub disconnects: u64,
    /// See [`CaptureStats::reconnects`].
    pub reconnects: u64,
    /// See [`CaptureStats::arrival_stamps`].
    pub arrival_stamps: u64,
}

impl CaptureStats {
    /// The counters now.
    pub fn snapshot(&self) -> StatsSnapshot {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        StatsSnapshot {
            frames: l(&self.frames),
            drops: l(&self.drops),
            queue_full: l(&self.queue_full),
            decode_errors: l(&self.decode_errors),
            disconnects: l(&self.disconnects),
            reconnects: l(&self.reconnects),
            arrival_stamps: l(&self.arrival_stamps),
        }
    }
}

fn bump(a: &AtomicU64, n: u64) {
    a.fetch_add(n, Ordering::Relaxed);
}

/// The V4L2 settings of a camera config.
struct Wanted {
    name: String,
    device: PathBuf,
    format: PixelFormat,
    exposure: Exposure,
    width: u32,
    height: u32,
    fps: u32,
}

impl Wanted {
    fn of(cfg: &CameraConfig) -> Result<Self, CameraError> {
        match &cfg.source {
            CameraSource::V4l2 {
                device,
                format,
                exposure,
            } => Ok(Self {
                name: cfg.name.clone(),
                device: device.clone(),
                format: *format,
                exposure: *exposure,
                width: cfg.width,
                height: cfg.height,
                fps: cfg.fps,
            }),
            CameraSource::Sim { .. } => Err(CameraError::Config(format!(
                "camera `{}` is a simulated camera, not a V4L2 device",
                cfg.name
            ))),
        }
    }

    fn asked(&self) -> String {
        format!(
            "asked for {} {}×{} @ {} fps",
            fourcc_str(self.format.fourcc()),
            self.width,
            self.height,
            self.fps
        )
    }

    /// A device error as a camera error: busy, missing, forbidden and gone become
    /// [`CameraError::Open`] with what to check.
    fn err(&self, e: DeviceError) -> CameraError {
        match e.errno {
            libc::ENOENT
            | libc::EBUSY
            | libc::EACCES
            | libc::EPERM
            | libc::ENODEV
            | libc::ENXIO
            | libc::ENOTTY => CameraError::Open {
                name: self.name.clone(),
                device: self.device.clone(),
                reason: open_hint(&self.device, e.errno),
            },
            _ => CameraError::Io {
                name: self.name.clone(),
                call: e.call,
                source: e.io(),
            },
        }
    }

    fn unsupported(&self, what: String) -> CameraError {
        CameraError::Unsupported {
            name: self.name.clone(),
            what: format!("{}: {what}", self.device.display()),
        }
    }
}

/// Negotiates the format, size, rate and exposure on an open device and reads them back.
fn negotiate(dev: &mut dyn Device, w: &Wanted) -> Result<Negotiated, CameraError> {
    let caps = dev.capabilities().map_err(|e| w.err(e))?;
    if !caps.is_video_capture() {
        return Err(w.unsupported(format!(
            "not a video capture node ({}, {}): UVC cameras also have a metadata node; use the \
             other /dev/video* of this camera (see `unibidex camera list`)",
            caps.driver, caps.card
        )));
    }
    if !caps.can_stream() {
        return Err(w.unsupported(format!(
            "{} ({}) cannot stream (no V4L2_CAP_STREAMING)",
            caps.card, caps.driver
        )));
    }
    let offered = offers(dev).map_err(|e| w.err(e))?;
    let fourcc = w.format.fourcc();
    let Some(offer) = offered.iter().find(|o| o.format.fourcc == fourcc) else {
        return Err(w.unsupported(format!(
            "{}; the camera does not offer {}; it offers: {}",
            w.asked(),
            fourcc_str(fourcc),
            describe_offers(&offered)
        )));
    };
    let set = dev
        .set_format(fourcc, w.width, w.height)
        .map_err(|e| w.err(e))?;
    let got: PixFormat = dev.format().map_err(|e| w.err(e))?;
    if got.fourcc != fourcc || got.width != w.width || got.height != w.height {
        let shown = if got != set { got } else { set };
        return Err(w.unsupported(format!(
            "{}, the camera set {} {}×{}; it offers: {}",
            w.asked(),
            fourcc_str(shown.fourcc),
            shown.width,
            shown.height,
            describe_offers(&offered)
        )));
    }
    let size_rates = offer
        .sizes
        .iter()
        .find(|s| s.width == w.width && s.height == w.height);
    let want = w.fps as f64;
    dev.set_frame_interval(Fract::per_second(w.fps))
        .map_err(|e| w.err(e))?;
    let fps = match dev.frame_interval().map_err(|e| w.err(e))? {
        Some(f) => {
            if !fps_close(f.fps(), want) {
                let rates = size_rates
                    .map(super::device::describe_rates)
                    .unwrap_or_else(|| "? fps".into());
                return Err(w.unsupported(format!(
                    "{}, the camera set {:.2} fps ({}/{} s per frame); at {}×{} it offers {rates}; \
                     all it offers: {}",
                    w.asked(),
                    f.fps(),
                    f.num,
                    f.den,
                    w.width,
                    w.height,
                    describe_offers(&offered)
                )));
            }
            Some(f.fps())
        }
        None => {
            let listed = size_rates.is_some_and(|s| {
                s.fps.iter().any(|&r| fps_close(r, want))
                    || s.fps_range
                        .is_some_and(|[lo, hi]| want >= lo * 0.99 && want <= hi * 1.01)
            });
            if !listed {
                return Err(w.unsupported(format!(
                    "{}; the camera cannot set its frame rate and does not list {} fps at \
                     {}×{}; it offers: {}",
                    w.asked(),
                    w.fps,
                    w.width,
                    w.height,
                    describe_offers(&offered)
                )));
            }
            tracing::warn!(
                camera = %w.name,
                "{}: the camera cannot set its frame rate; {} fps is listed for this size",
                w.device.display(),
                w.fps
            );
            None
        }
    };
    set_exposure(dev, w)?;
    Ok(Negotiated {
        format: w.format,
        width: got.width,
        height: got.height,
        bytesperline: got.bytesperline,
        fps,
        driver: caps.driver,
        card: caps.card,
        bus_info: caps.bus_info,
    })
}

fn set_exposure(dev: &mut dyn Device, w: &Wanted) -> Result<(), CameraError> {
    // A fixed frame rate matters here: auto-exposure priority lets the camera stretch frames
    // in a dim scene.
    let no_priority = |dev: &mut dyn Device| {
        if let Err(e) = dev.set_control(sys::CID_EXPOSURE_AUTO_PRIORITY, 0) {
            tracing::debug!(camera = %w.name, "exposure_auto_priority off: {e}");
        }
    };
    match w.exposure {
        Exposure::Default => {}
        Exposure::Auto => {
            if let Err(e) = dev.set_control(sys::CID_EXPOSURE_AUTO, sys::EXPOSURE_APERTURE_PRIORITY)
            {
                if e.is_gone() {
                    return Err(w.err(e));
                }
                tracing::warn!(camera = %w.name, "auto exposure could not be set: {e}");
            }
            no_priority(dev);
        }
        Exposure::Manual { us } => {
            let units = (us / 100).max(1) as i32;
            dev.set_control(sys::CID_EXPOSURE_AUTO, sys::EXPOSURE_MANUAL)
                .and_then(|()| dev.set_control(sys::CID_EXPOSURE_ABSOLUTE, units))
                .map_err(|e| {
                    if e.is_gone() {
                        w.err(e)
                    } else {
                        w.unsupported(format!(
                            "manual exposure of {us} µs could not be set ({e}); use \
                             exposure = \"auto\" or leave it out"
                        ))
                    }
                })?;
            no_priority(dev);
        }
    }
    Ok(())
}

/// A configured V4L2 camera, negotiated and ready to stream.
pub struct V4l2Camera {
    wanted: Wanted,
    device: Option<Box<dyn Device>>,
    opener: Box<dyn Opener>,
    negotiated: Negotiated,
    stats: Arc<CaptureStats>,
    opts: CaptureOptions,
}

impl std::fmt::Debug for V4l2Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Camera")
            .field("name", &self.wanted.name)
            .field("device", &self.wanted.device)
            .field("negotiated", &self.negotiated)
            .finish_non_exhaustive()
    }
}

impl V4l2Camera {
    /// Opens the camera's device node and negotiates its settings. A missing, busy or forbidden
    /// device is [`CameraError::Open`] (naming what to check); a camera that does not offer the
    /// settings is [`CameraError::Unsupported`] (listing what it offers).
    pub fn open(cfg: &CameraConfig) -> Result<V4l2Camera, CameraError> {
        Self::open_via(cfg, Box::new(RealOpener), CaptureOptions::default())
    }

    /// [`V4l2Camera::open`] through `opener` (which also reopens the device after an unplug).
    pub fn open_via(
        cfg: &CameraConfig,
        mut opener: Box<dyn Opener>,
        opts: CaptureOptions,
    ) -> Result<V4l2Camera, CameraError> {
        let wanted = Wanted::of(cfg)?;
        let device = opener.open(&wanted.device).map_err(|e| wanted.err(e))?;
        Self::open_with(cfg, device, opener, opts)
    }

    /// [`V4l2Camera::open`] on a device already open; `opener` reopens it after an unplug.
    pub fn open_with(
        cfg: &CameraConfig,
        mut device: Box<dyn Device>,
        opener: Box<dyn Opener>,
        opts: CaptureOptions,
    ) -> Result<V4l2Camera, CameraError> {
        let wanted = Wanted::of(cfg)?;
        let negotiated = negotiate(device.as_mut(), &wanted)?;
        Ok(V4l2Camera {
            wanted,
            device: Some(device),
            opener,
            negotiated,
            stats: Arc::new(CaptureStats::default()),
            opts,
        })
    }

    /// What the camera agreed to.
    pub fn negotiated(&self) -> &Negotiated {
        &self.negotiated
    }

    /// The camera's name.
    pub fn name(&self) -> &str {
        &self.wanted.name
    }

    /// Its device node.
    pub fn device_path(&self) -> &Path {
        &self.wanted.device
    }

    /// The capture counters (the same ones the thread updates).
    pub fn stats(&self) -> Arc<CaptureStats> {
        self.stats.clone()
    }

    /// Starts the capture thread: frames go to `tx` (never waited for: what does not fit is
    /// counted in [`CaptureStats::queue_full`]); an unplug sends [`CameraMsg::Disconnected`] and
    /// the thread reopens the device every [`CaptureOptions::reopen_every`] until it is back
    /// ([`CameraMsg::Reconnected`]). It ends when `stop` is set or the receiver is gone, with an
    /// error only when streaming cannot start for a reason other than a lost device.
    pub fn spawn(
        self,
        tx: CameraTx,
        stop: Arc<AtomicBool>,
    ) -> Result<JoinHandle<Result<(), CameraError>>, CameraError> {
        let name = format!("camera-{}", self.wanted.name);
        let cam_name = self.wanted.name.clone();
        std::thread::Builder::new()
            .name(name)
            .spawn(move || Capture::new(self, tx, stop).run())
            .map_err(|source| CameraError::Io {
                name: cam_name,
                call: "spawn capture thread",
                source,
            })
    }
}

/// The capture thread's state.
struct Capture {
    cam: V4l2Camera,
    device: Option<Box<dyn Device>>,
    tx: CameraTx,
    stop: Arc<AtomicBool>,
    clock: ClockMap,
    pending: VecDeque<CameraMsg>,
    last_seq: Option<u32>,
    seq_base: u64,
    next_seq: u64,
    last_frame_at: Instant,
    warned_arrival: bool,
    warned_implausible: bool,
    decode_warned: u64,
    receiver_gone: bool,
    buf: Vec<u8>,
}

enum Step {
    Continue,
    Lost(String),
}

impl Capture {
    fn new(mut cam: V4l2Camera, tx: CameraTx, stop: Arc<AtomicBool>) -> Self {
        let device = cam.device.take();
        Self {
            cam,
            device,
            tx,
            stop,
            clock: ClockMap::measure(),
            pending: VecDeque::new(),
            last_seq: None,
            seq_base: 0,
            next_seq: 0,
            last_frame_at: Instant::now(),
            warned_arrival: false,
            warned_implausible: false,
            decode_warned: 0,
            receiver_gone: false,
            buf: Vec::new(),
        }
    }

    fn stopped(&self) -> bool {
        self.receiver_gone || self.stop.load(Ordering::Relaxed)
    }

    fn run(mut self) -> Result<(), CameraError> {
        let mut started = false;
        if let Some(dev) = self.device.as_mut() {
            match dev.start(self.cam.opts.buffers) {
                Ok(_) => started = true,
                Err(e) if e.is_gone() => {}
                Err(e) => {
                    let err = self.cam.wanted.err(e);
                    self.push(CameraMsg::Disconnected {
                        reason: err.to_string(),
                    });
                    self.flush();
                    return Err(err);
                }
            }
        }
        if !started {
            self.lost("the device was lost before streaming started".into());
        }
        self.last_frame_at = Instant::now();
        while !self.stopped() {
            self.flush();
            match self.step() {
                Step::Continue => {}
                Step::Lost(reason) => self.lost(reason),
            }
        }
        if let Some(mut dev) = self.device.take() {
            let _ = dev.stop();
        }
        self.flush();
        Ok(())
    }

    fn step(&mut self) -> Step {
        let Some(dev) = self.device.as_mut() else {
            return Step::Lost("no device".into());
        };
        match dev.dequeue(self.cam.opts.poll, &mut self.buf) {
            Ok(None) => {
                if let Some(t) = self.cam.opts.stall_timeout
                    && self.last_frame_at.elapsed() > t
                {
                    return Step::Lost(format!("no frames for {:.1} s", t.as_secs_f64()));
                }
                Step::Continue
            }
            Ok(Some(meta)) => {
                let arrival = monotonic_now();
                self.last_frame_at = Instant::now();
                let requeued = dev.requeue(meta.index);
                let data = std::mem::take(&mut self.buf);
                self.frame(meta, &data, arrival);
                self.buf = data;
                match requeued {
                    Ok(()) => Step::Continue,
                    Err(e) => Step::Lost(e.to_string()),
                }
            }
            Err(e) => Step::Lost(e.to_string()),
        }
    }

    /// Handles one dequeued buffer.
    fn frame(&mut self, meta: super::device::BufferMeta, data: &[u8], arrival: Nanos) {
        let stats = self.cam.stats.clone();
        match self.last_seq {
            Some(last) if meta.sequence > last => {
                let gap = (meta.sequence - last - 1) as u64;
                if gap > 0 {
                    bump(&stats.drops, gap);
                    self.push(CameraMsg::Dropped(gap));
                }
            }
            Some(_) => {
                // The counter went back (a restarted stream): start counting from here.
                self.seq_base = self.next_seq;
            }
            None => {
                self.seq_base = self.next_seq;
            }
        }
        self.last_seq = Some(meta.sequence);
        let seq = self.seq_base + meta.sequence as u64;
        self.next_seq = self.next_seq.max(seq + 1);
        if meta.is_error() || data.is_empty() {
            bump(&stats.decode_errors, 1);
            self.decode_warn("the driver marked the frame damaged".into());
            return;
        }
        let (stamp, stamp_source) = self.stamp(&meta, arrival);
        let n = &self.cam.negotiated;
        let (w, h) = (n.width, n.height);
        let pixels = match n.format {
            PixelFormat::Mjpeg => match convert::decode_mjpeg(data) {
                Ok((rgb, dw, dh)) if dw == w && dh == h => Ok((rgb, data.to_vec())),
                Ok((_, dw, dh)) => Err(format!("MJPEG frame is {dw}×{dh}, not {w}×{h}")),
                Err(e) => Err(e.to_string()),
            },
            PixelFormat::Yuyv => convert::yuyv_to_rgb(data, w, h, n.bytesperline).and_then(|rgb| {
                convert::encode_jpeg(&rgb, w, h, self.cam.opts.jpeg_quality)
                    .map(|jpeg| (rgb, jpeg))
                    .map_err(|e| e.to_string())
            }),
        };
        let (rgb, jpeg) = match pixels {
            Ok(p) => p,
            Err(e) => {
                bump(&stats.decode_errors, 1);
                self.decode_warn(e);
                return;
            }
        };
        if stamp_source == StampSource::Arrival {
            bump(&stats.arrival_stamps, 1);
        }
        let frame = Frame {
            seq,
            stamp,
            stamp_source,
            ready: arrival,
            width: w,
            height: h,
            rgb,
            jpeg,
            tick: None,
        };
        self.flush();
        if !self.pending.is_empty() {
            // Messages first, in order: a frame that cannot follow them now is dropped.
            bump(&stats.queue_full, 1);
            return;
        }
        match self.tx.try_send(CameraMsg::Frame(frame)) {
            Ok(()) => bump(&stats.frames, 1),
            Err(TrySendError::Full(_)) => bump(&stats.queue_full, 1),
            Err(TrySendError::Disconnected(_)) => self.receiver_gone = true,
        }
    }

    /// The frame's stamp on the loop's clock: the driver's when it is monotonic and plausible,
    /// else the arrival time.
    fn stamp(&mut self, meta: &super::device::BufferMeta, arrival: Nanos) -> (Nanos, StampSource) {
        let name = &self.cam.wanted.name;
        if !meta.is_monotonic() {
            if !self.warned_arrival {
                self.warned_arrival = true;
                tracing::warn!(
                    camera = %name,
                    flags = format_args!("{:#x}", meta.flags),
                    "buffer timestamps are not CLOCK_MONOTONIC: stamping frames on arrival"
                );
            }
            return (arrival, StampSource::Arrival);
        }
        match self.clock.map(meta.timestamp_ns) {
            // Start of exposure: before arrival, and not by seconds.
            Some(t) if t.0 <= arrival.0 + 5_000_000 && t.0 + 2_000_000_000 >= arrival.0 => {
                (t, StampSource::Driver)
            }
            _ => {
                if !self.warned_implausible {
                    self.warned_implausible = true;
                    tracing::warn!(
                        camera = %name,
                        "a driver timestamp is more than 2 s before or after the frame's arrival: \
                         stamping such frames on arrival"
                    );
                }
                (arrival, StampSource::Arrival)
            }
        }
    }

    fn decode_warn(&mut self, e: String) {
        self.decode_warned += 1;
        let n = self.decode_warned;
        if n <= 3 || n.is_power_of_two() {
            tracing::warn!(camera = %self.cam.wanted.name, count = n, "frame skipped: {e}");
        }
    }

    /// Queues a message for the receiver (coalescing drop counts).
    fn push(&mut self, msg: CameraMsg) {
        if let CameraMsg::Dropped(n) = msg
            && let Some(CameraMsg::Dropped(m)) = self.pending.back_mut()
        {
            *m += n;
            return;
        }
        self.pending.push_back(msg);
    }

    /// Sends queued messages while they fit.
    fn flush(&mut self) {
        while let Some(msg) = self.pending.pop_front() {
            match self.tx.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(msg)) => {
                    self.pending.push_front(msg);
                    return;
                }
                Err(TrySendError::Disconnected(_)) => {
                    self.receiver_gone = true;
                    self.pending.clear();
                    return;
                }
            }
        }
    }

    /// The device is lost: tell the receiver, then reopen it until it is back or `stop`.
    fn lost(&mut self, reason: String) {
        let w = &self.cam.wanted;
        tracing::warn!(
            camera = %w.name,
            "{} lost ({reason}); reopening every {:.1} s",
            w.device.display(),
            self.cam.opts.reopen_every.as_secs_f64()
        );
        bump(&self.cam.stats.disconnects, 1);
        self.push(CameraMsg::Disconnected { reason });
        if let Some(mut dev) = self.device.take() {
            let _ = dev.stop();
        }
        let mut last_err = String::new();
        while !self.stopped() {
            self.flush();
            match self.reopen() {
                Ok(dev) => {
                    self.device = Some(dev);
                    self.last_seq = None;
                    self.last_frame_at = Instant::now();
                    bump(&self.cam.stats.reconnects, 1);
                    tracing::info!(
                        camera = %self.cam.wanted.name,
                        "{} is back and streaming",
                        self.cam.wanted.device.display()
                    );
                    self.push(CameraMsg::Reconnected);
                    self.flush();
                    return;
                }
                Err(e) => {
                    let msg = e.to_string();
                    if msg != last_err {
                        tracing::debug!(camera = %self.cam.wanted.name, "reopen: {msg}");
                        if !last_err.is_empty() {
                            tracing::warn!(camera = %self.cam.wanted.name, "reopen: {msg}");
                        }
                        last_err = msg;
                    }
                }
            }
            let until = Instant::now() + self.cam.opts.reopen_every;
            while !self.stopped() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10).min(self.cam.opts.reopen_every));
                self.flush();
            }
        }
    }

    fn reopen(&mut self) -> Result<Box<dyn Device>, CameraError> {
        let w = &self.cam.wanted;
        let mut dev = self.cam.opener.open(&w.device).map_err(|e| w.err(e))?;
        let n = negotiate(dev.as_mut(), w)?;
        if n.width != self.cam.negotiated.width || n.height != self.cam.negotiated.height {
            return Err(w.unsupported(format!(
                "came back at {}×{}, not {}×{}",
                n.width, n.height, self.cam.negotiated.width, self.cam.negotiated.height
            )));
        }
        dev.start(self.cam.opts.buffers).map_err(|e| w.err(e))?;
        self.cam.negotiated = n;
        Ok(dev)
    }
}
