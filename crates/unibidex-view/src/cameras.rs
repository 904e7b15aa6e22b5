//! Camera thumbnails: the newest JPEG of each camera, published from the camera side into a
//! latest-value store the view server serves (`GET /camera/<name>.jpg`, `GET /cameras.json`).
//!
//! ```text
//! camera thread ──CameraMsg──▶ tee thread ──(every frame)──▶ recorder's video track (if recording)
//!                                  └──(≤ 10 Hz: JPEG bytes)──▶ [CameraBoard: one slot per camera] ◀── viewers' GETs
//! ```
//!
//! Nothing here runs on, or waits for, the control thread: a camera's frames reach the board
//! through [`tee`], a thread of its own between the camera and whoever records it, which keeps
//! every frame flowing to the recorder as before and copies at most [`MAX_CAMERA_HZ`] JPEGs a
//! second per camera into the board. The board keeps one frame per camera (replacing it under
//! a short lock): a slow viewer fetches fewer frames, never a backlog. A viewer asks with the
//! `ETag` of the frame it has (`If-None-Match`) and gets `304` while there is nothing newer.
//!
//! A recorded session's frames ([`RecordedCameras`]) are kept at the same rate (and under a
//! memory budget) and served at the timeline's instant.

use axum::body::Bytes;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};
use unibidex_camera::{CameraMsg, CameraRx, CameraTx, Frame};

/// Most frames a second the view takes from one camera (and a page asks for).
pub const MAX_CAMERA_HZ: f64 = 10.0;

/// One camera frame as the view serves it.
#[derive(Debug, Clone)]
pub struct Thumb {
    /// The camera's sequence number of the frame.
    pub seq: u64,
    /// Capture stamp on the control loop's clock, ns.
    pub stamp_ns: u64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The JPEG bytes (shared: serving a frame copies nothing).
    pub jpeg: Bytes,
    /// When the board received it.
    pub received: Instant,
}

impl Thumb {
    /// A thumbnail of `f` (its JPEG bytes copied once).
    pub fn of(f: &Frame) -> Self {
        Self {
            seq: f.seq,
            stamp_ns: f.stamp.0,
            width: f.width,
            height: f.height,
            jpeg: Bytes::copy_from_slice(&f.jpeg),
            received: Instant::now(),
        }
    }

    /// The frame's `ETag` (its sequence number and stamp, quoted).
    pub fn etag(&self) -> String {
        format!("\"{}-{}\"", self.seq, self.stamp_ns)
    }
}

#[derive(Debug)]
struct Entry {
    name: String,
    latest: Mutex<Option<Arc<Thumb>>>,
    published: AtomicU64,
}

/// The latest-value store of every camera's newest frame, shared by the cameras' tee threads
/// and the view server. Cameras register by name ([`CameraBoard::publisher`]).
#[derive(Debug, Default)]
pub struct CameraBoard {
    entries: RwLock<Vec<Arc<Entry>>>,
    requests: AtomicU64,
}

impl CameraBoard {
    /// The publisher of camera `name` (registering it; a second publisher of the same name
    /// shares its slot).
    pub fn publisher(&self, name: &str) -> CameraPublisher {
        let entry = {
            let mut v = self.entries.write().unwrap_or_else(|p| p.into_inner());
            match v.iter().find(|e| e.name == name) {
                Some(e) => e.clone(),
                None => {
                    let e = Arc::new(Entry {
                        name: name.to_string(),
                        latest: Mutex::new(None),
                        published: AtomicU64::new(0),
                    });
                    v.push(e.clone());
                    e
                }
            }
        };
        CameraPublisher {
            entry,
            min_interval: Duration::from_secs_f64(1.0 / MAX_CAMERA_HZ),
            next: None,
        }
    }

    /// The registered cameras' names, in registration order.
    pub fn names(&self) -> Vec<String> {
        let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
        v.iter().map(|e| e.name.clone()).collect()
    }

    /// Whether a camera of that name is registered.
    pub fn has(&self, name: &str) -> bool {
        let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
        v.iter().any(|e| e.name == name)
    }

    /// The newest frame of camera `name` (`None`: unknown camera, or no frame yet).
    pub fn latest(&self, name: &str) -> Option<Arc<Thumb>> {
        let e = {
            let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
            v.iter().find(|e| e.name == name)?.clone()
        };
        let g = e.latest.lock().unwrap_or_else(|p| p.into_inner());
        g.clone()
    }

    /// Frames published so far into camera `name`'s slot (0 for an unknown camera).
    pub fn published(&self, name: &str) -> u64 {
        let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
        v.iter()
            .find(|e| e.name == name)
            .map_or(0, |e| e.published.load(Ordering::Relaxed))
    }

    /// Camera requests viewers have made so far (frames and lists): whoever renders frames
    /// only for the view can tell whether anyone is watching.
    pub fn requests(&self) -> u64 {
        self.requests.load(Ordering::Relaxed)
    }

    pub(crate) fn note_request(&self) {
        self.requests.fetch_add(1, Ordering::Relaxed);
    }
}

/// One camera's side of the [`CameraBoard`]: takes at most [`MAX_CAMERA_HZ`] frames a second
/// (by the wall clock), each replacing the last.
#[derive(Debug)]
pub struct CameraPublisher {
    entry: Arc<Entry>,
    min_interval: Duration,
    next: Option<Instant>,
}

impl CameraPublisher {
    /// Offers frame `f`: published when it has JPEG bytes and is due: the publisher keeps a
    /// grid of 1/[`MAX_CAMERA_HZ`] s on the wall clock and takes the first frame at or after
    /// each instant of it, so on average it takes at most [`MAX_CAMERA_HZ`] frames a second
    /// (a 30 fps camera: every third frame). Returns whether it was published.
    pub fn offer(&mut self, f: &Frame) -> bool {
        if f.jpeg.is_empty() {
            return false;
        }
        let now = Instant::now();
        if self.next.is_some_and(|t| now < t) {
            return false;
        }
        // The next instant of the grid; after a pause, one interval from now.
        let next = self.next.map_or(now, |t| t + self.min_interval);
        self.next = Some(if next <= now {
            now + self.min_interval
        } else {
            next
        });
        self.publish(Thumb::of(f));
        true
    }

    /// Publishes `t` now, whatever the rate.
    pub fn publish(&self, t: Thumb) {
        let t = Arc::new(t);
        let old = {
            let mut g = self.entry.latest.lock().unwrap_or_else(|p| p.into_inner());
            g.replace(t)
        };
        // The old frame is freed outside the lock.
        drop(old);
        self.entry.published.fetch_add(1, Ordering::Relaxed);
    }

    /// The camera's name.
    pub fn name(&self) -> &str {
        &self.entry.name
    }
}

/// Starts the thread between a camera and its consumer: every message from `rx` goes on to
/// `forward` (if any, with the camera queue's own back-pressure: it waits for room, as the
/// consumer's queue did), and at most [`MAX_CAMERA_HZ`] frames a second go to `publisher`.
/// The thread ends when the camera's queue closes, and returns the frames it saw.
pub fn tee(
    rx: CameraRx,
    mut publisher: CameraPublisher,
    mut forward: Option<CameraTx>,
) -> std::io::Result<std::thread::JoinHandle<u64>> {
    let name = format!("view-{}", publisher.name());
    std::thread::Builder::new().name(name).spawn(move || {
        let mut frames = 0u64;
        while let Ok(m) = rx.recv() {
            if let CameraMsg::Frame(f) = &m {
                frames += 1;
                publisher.offer(f);
            }
            if let Some(tx) = &forward
                && tx.send(m).is_err()
            {
                // The recorder is gone: keep showing the frames.
                forward = None;
            }
        }
        frames
    })
}

/// A recorded session's camera frames, per camera in time order, at most
/// [`MAX_CAMERA_HZ`] a second of session time each, within a memory budget.
#[derive(Debug, Clone, Default)]
pub struct RecordedCameras {
    cams: Vec<(String, Vec<Arc<Thumb>>)>,
    min_interval_ns: u64,
    bytes: usize,
    budget: usize,
}

/// Default memory budget of a recording's camera frames, bytes.
pub const RECORDED_BUDGET: usize = 256 << 20;

impl RecordedCameras {
    /// An empty set that keeps at most `budget` bytes of JPEG.
    pub fn with_budget(budget: usize) -> Self {
        Self {
            cams: Vec::new(),
            min_interval_ns: (1e9 / MAX_CAMERA_HZ) as u64,
            bytes: 0,
            budget,
        }
    }

    /// Adds a logged frame of camera `name`: kept when it is the first in its slot of the
    /// interval's grid (1/[`MAX_CAMERA_HZ`] s of session time; a 30 fps camera keeps every
    /// third frame), dropped when older than the camera's last kept frame. Past the budget
    /// every camera keeps every other frame and the interval doubles.
    pub fn push(&mut self, name: &str, seq: u64, stamp_ns: u64, size: (u32, u32), jpeg: Vec<u8>) {
        if jpeg.is_empty() {
            return;
        }
        let k = match self.cams.iter().position(|(n, _)| n == name) {
            Some(k) => k,
            None => {
                self.cams.push((name.to_string(), Vec::new()));
                self.cams.len() - 1
            }
        };
        if !self.wants(name, stamp_ns) {
            return;
        }
        let frames = &mut self.cams[k].1;
        self.bytes += jpeg.len();
        frames.push(Arc::new(Thumb {
            seq,
            stamp_ns,
            width: size.0,
            height: size.1,
            jpeg: Bytes::from(jpeg),
            received: Instant::now(),
        }));
        while self.bytes > self.budget && self.cams.iter().any(|(_, f)| f.len() > 1) {
            self.thin();
        }
    }

    /// Whether a frame of camera `name` at `stamp_ns` would be kept (so a caller decodes only
    /// those).
    pub fn wants(&self, name: &str, stamp_ns: u64) -> bool {
        let min = self.min_interval_ns.max(1);
        match self.cams.iter().find(|(n, _)| n == name) {
            Some((_, frames)) => frames
                .last()
                .is_none_or(|l| stamp_ns >= l.stamp_ns && stamp_ns / min > l.stamp_ns / min),
            None => true,
        }
    }

    fn thin(&mut self) {
        self.min_interval_ns = self.min_interval_ns.saturating_mul(2);
        let mut bytes = 0;
        for (_, frames) in &mut self.cams {
            let mut i = 0usize;
            frames.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            bytes += frames.iter().map(|f| f.jpeg.len()).sum::<usize>();
        }
        self.bytes = bytes;
    }

    /// The cameras' names, in the order they first appeared.
    pub fn names(&self) -> Vec<String> {
        self.cams.iter().map(|(n, _)| n.clone()).collect()
    }

    /// Frames kept of camera `name`.
    pub fn len(&self, name: &str) -> usize {
        self.cams
            .iter()
            .find(|(n, _)| n == name)
            .map_or(0, |(_, f)| f.len())
    }

    /// Whether no frame is kept.
    pub fn is_empty(&self) -> bool {
        self.cams.iter().all(|(_, f)| f.is_empty())
    }

    /// JPEG bytes kept.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// The frame of camera `name` shown at session time `t_ns`: the last one captured at or
    /// before it (`None` before the camera's first frame, or for an unknown camera).
    pub fn at(&self, name: &str, t_ns: u64) -> Option<Arc<Thumb>> {
        let (_, frames) = self.cams.iter().find(|(n, _)| n == name)?;
        let after = frames.partition_point(|f| f.stamp_ns <= t_ns);
        after.checked_sub(1).and_then(|i| frames.get(i)).cloned()
    }
}

/// One camera's entry of `/cameras.json`: `age_s` is how old its newest frame is (see
/// [`frame_response`]); `seq` and the rest are `null` before its first frame.
pub(crate) fn list_entry(out: &mut String, name: &str, t: Option<&Thumb>, age_s: Option<f64>) {
    use std::fmt::Write;
    let _ = write!(out, "{{\"name\":{}", json_str(name));
    match t {
        Some(t) => {
            let _ = write!(
                out,
                ",\"seq\":{},\"stamp_s\":{:.3},\"width\":{},\"height\":{},\"bytes\":{},\"age_s\":",
                t.seq,
                t.stamp_ns as f64 * 1e-9,
                t.width,
                t.height,
                t.jpeg.len()
            );
            match age_s.filter(|a| a.is_finite()) {
                Some(a) => {
                    let _ = write!(out, "{a:.3}");
                }
                None => out.push_str("null"),
            }
        }
        None => out.push_str(",\"seq\":null,\"stamp_s\":null,\"width\":null,\"height\":null,\"bytes\":0,\"age_s\":null"),
    }
    out.push('}');
}

fn json_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

/// The answer to `GET /camera/<name>.jpg`: the frame's JPEG with its `ETag`, sequence number
/// (`X-Frame-Seq`), capture stamp (`X-Frame-Stamp-S`, s) and age (`X-Frame-Age-S`, s), or
/// `304 Not Modified` when the viewer already has it (`If-None-Match`).
pub(crate) fn frame_response(
    t: &Thumb,
    age_s: f64,
    if_none_match: Option<&str>,
) -> axum::response::Response {
    use axum::http::{StatusCode, header};
    use axum::response::IntoResponse;
    let etag = t.etag();
    let age = if age_s.is_finite() {
        format!("{:.3}", age_s.max(0.0))
    } else {
        "0".into()
    };
    let common = [
        (header::CACHE_CONTROL, "no-store".to_string()),
        (header::ETAG, etag.clone()),
        (
            header::HeaderName::from_static("x-frame-seq"),
            t.seq.to_string(),
        ),
        (
            header::HeaderName::from_static("x-frame-stamp-s"),
            format!("{:.3}", t.stamp_ns as f64 * 1e-9),
        ),
        (header::HeaderName::from_static("x-frame-age-s"), age),
        (
            header::HeaderName::from_static("x-frame-size"),
            format!("{}x{}", t.width, t.height),
        ),
    ];
    if if_none_match.is_some_and(|v| v.split(',').any(|e| e.trim() == etag)) {
        return (StatusCode::NOT_MODIFIED, common).into_response();
    }
    (
        common,
        [(header::CONTENT_TYPE, "image/jpeg")],
        t.jpeg.clone(),
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_camera::{StampSource, camera_channel};
    use unibidex_core::Nanos;

    fn frame(seq: u64, jpeg: &[u8]) -> Frame {
        Frame {
            seq,
            stamp: Nanos(seq * 1_000_000),
            stamp_source: StampSource::Sim,
            ready: Nanos(seq * 1_000_000),
            width: 4,
            height: 2,
            rgb: vec![0; 24],
            jpeg: jpeg.to_vec(),
            tick: None,
        }
    }

    #[test]
    fn the_board_keeps_the_newest_frame_at_most_at_its_rate() {
        let board = CameraBoard::default();
        let mut p = board.publisher("scene");
        assert!(board.has("scene"));
        assert!(board.latest("scene").is_none(), "no frame yet");
        assert!(p.offer(&frame(1, b"one")));
        // A second frame straight after is over the rate: not taken.
        assert!(!p.offer(&frame(2, b"two")));
        assert_eq!(board.latest("scene").map(|t| t.seq), Some(1));
        std::thread::sleep(Duration::from_secs_f64(1.0 / MAX_CAMERA_HZ + 0.01));
        assert!(p.offer(&frame(3, b"three")));
        let t = board.latest("scene").expect("a frame");
        assert_eq!((t.seq, &t.jpeg[..]), (3, &b"three"[..]));
        assert_eq!(board.published("scene"), 2);
        assert!(
            !p.offer(&frame(4, b"")),
            "a frame without JPEG is not shown"
        );
        assert!(board.latest("wrist").is_none());
        assert_eq!(board.names(), vec!["scene".to_string()]);
        // A second publisher of the same name shares the slot.
        board
            .publisher("scene")
            .publish(Thumb::of(&frame(9, b"nine")));
        assert_eq!(board.latest("scene").map(|t| t.seq), Some(9));
        assert_eq!(board.names().len(), 1);
    }

    #[test]
    fn the_tee_forwards_every_frame_and_shows_the_newest() {
        let board = CameraBoard::default();
        let (cam_tx, cam_rx) = camera_channel(4);
        let (rec_tx, rec_rx) = camera_channel(4);
        let h = tee(cam_rx, board.publisher("wrist"), Some(rec_tx)).expect("thread");
        let producer = std::thread::spawn(move || {
            for k in 1..=50 {
                if cam_tx.send(CameraMsg::Frame(frame(k, b"jpeg"))).is_err() {
                    break;
                }
            }
            let _ = cam_tx.send(CameraMsg::Dropped(3));
        });
        // The recorder side gets all 50 frames in order, then the drop count.
        let mut seqs = Vec::new();
        let mut dropped = 0;
        while let Ok(m) = rec_rx.recv() {
            match m {
                CameraMsg::Frame(f) => seqs.push(f.seq),
                CameraMsg::Dropped(n) => dropped += n,
                _ => {}
            }
        }
        assert!(producer.join().is_ok());
        assert_eq!(seqs, (1..=50).collect::<Vec<_>>());
        assert_eq!(dropped, 3);
        assert_eq!(h.join().ok(), Some(50));
        // Sent as fast as possible: the board took the first, and few others.
        let shown = board.published("wrist");
        assert!((1..50).contains(&shown), "{shown} frames shown");
        assert!(board.latest("wrist").is_some());
    }

    #[test]
    fn a_tee_without_recorder_keeps_showing_frames() {
        let board = CameraBoard::default();
        let (tx, rx) = camera_channel(2);
        let (rec_tx, rec_rx) = camera_channel(2);
        drop(rec_rx);
        let h = tee(rx, board.publisher("scene"), Some(rec_tx)).expect("thread");
        assert!(tx.send(CameraMsg::Frame(frame(1, b"a"))).is_ok());
        assert!(tx.send(CameraMsg::Frame(frame(2, b"b"))).is_ok());
        drop(tx);
        assert_eq!(h.join().ok(), Some(2));
        assert_eq!(board.latest("scene").map(|t| t.seq), Some(1));
    }

    #[test]
    fn a_recording_shows_the_last_frame_at_or_before_the_instant() {
        let mut r = RecordedCameras::with_budget(RECORDED_BUDGET);
        // 30 fps for 2 s: kept at 10 Hz.
        for k in 0..60u64 {
            r.push("scene", k, k * 33_333_333, (4, 2), vec![k as u8; 10]);
        }
        assert_eq!(r.len("scene"), 20);
        assert!(r.at("scene", 0).is_some());
        let f = r.at("scene", 1_000_000_000).expect("a frame");
        assert!(f.stamp_ns <= 1_000_000_000 && 1_000_000_000 - f.stamp_ns < 134_000_000);
        assert!(r.at("wrist", 1_000_000_000).is_none());
        // Before the first frame there is none.
        r.push("late", 0, 5_000_000_000, (4, 2), vec![1]);
        assert!(r.at("late", 4_000_000_000).is_none());
        assert_eq!(r.names(), vec!["scene".to_string(), "late".to_string()]);
    }

    #[test]
    fn a_recording_over_its_budget_thins_its_frames() {
        let mut r = RecordedCameras::with_budget(1000);
        for k in 0..100u64 {
            r.push("a", k, k * 100_000_000, (4, 2), vec![0; 50]);
        }
        assert!(r.bytes() <= 1000, "{} bytes", r.bytes());
        assert!(r.len("a") >= 10, "{} frames", r.len("a"));
        // The kept frames still span the session.
        assert!(
            r.at("a", 9_900_000_000)
                .is_some_and(|f| f.stamp_ns > 8_000_000_000)
        );
    }
}
