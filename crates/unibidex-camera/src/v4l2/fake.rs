//! A scripted [`Device`] for tests: the formats it offers, what it negotiates (which may differ
//! from the request), a stream of buffers with chosen sequences, timestamps and flags, unplugs and
//! a device that comes back.
//!
//! One [`FakeCamera`] is the hardware; [`FakeCamera::device`] opens a handle on it and
//! [`FakeCamera::opener`] reopens it (as the capture thread does after an unplug). Handles opened
//! before an unplug stay dead (`ENODEV`), as real ones do.

use super::device::{
    BufferMeta, Capabilities, Device, DeviceError, FormatDesc, Fract, FrameIntervals, FrameSizes,
    Opener, PixFormat,
};
use super::sys;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// One format the fake offers.
#[derive(Debug, Clone)]
pub struct FakeFormat {
    /// The fourcc.
    pub fourcc: [u8; 4],
    /// Its description.
    pub description: String,
    /// Sizes, each with its rates (frames per second).
    pub sizes: Vec<(u32, u32, Vec<u32>)>,
}

/// One buffer the fake delivers.
#[derive(Debug, Clone)]
pub struct FakeFrame {
    /// The driver sequence.
    pub sequence: u32,
    /// The timestamp, ns (`CLOCK_MONOTONIC` when `flags` says so).
    pub timestamp_ns: u64,
    /// `V4L2_BUF_FLAG_*`.
    pub flags: u32,
    /// The frame's bytes.
    pub data: Vec<u8>,
}

/// What happens next on the stream.
#[derive(Debug, Clone)]
pub enum FakeEvent {
    /// A buffer is filled.
    Frame(FakeFrame),
    /// The camera is unplugged: the open handle fails with `ENODEV`, and the next `absent_opens`
    /// opens fail with `ENOENT` before it is back.
    Unplug {
        /// Opens that fail before the device reappears.
        absent_opens: u32,
    },
    /// A call fails once with this errno (while streaming; the device stays).
    Fail(i32),
}

/// The fake hardware's state (public so tests can script and inspect it).
#[derive(Debug)]
pub struct FakeState {
    /// What `VIDIOC_QUERYCAP` reports.
    pub caps: Capabilities,
    /// Offered formats.
    pub formats: Vec<FakeFormat>,
    /// `S_FMT` answers with this size whatever is asked.
    pub force_size: Option<(u32, u32)>,
    /// `S_PARM` answers with this interval whatever is asked.
    pub force_interval: Option<Fract>,
    /// The device can set its frame interval (`V4L2_CAP_TIMEPERFRAME`).
    pub timeperframe: bool,
    /// Opens fail with this errno (e.g. `EBUSY`, `EACCES`).
    pub open_error: Option<i32>,
    /// The stream script.
    pub script: VecDeque<FakeEvent>,
    /// Controls set, in order.
    pub controls: Vec<(u32, i32)>,
    /// Successful opens.
    pub opens: u32,
    /// Streams started.
    pub starts: u32,
    /// Buffers given back.
    pub requeued: u32,
    present: bool,
    absent_opens: u32,
    generation: u64,
    format: PixFormat,
    interval: Fract,
    streaming: bool,
}

/// The fake camera (cheap to clone; clones share the hardware).
#[derive(Debug, Clone)]
pub struct FakeCamera {
    path: PathBuf,
    state: Arc<Mutex<FakeState>>,
}

fn bytesperline(fourcc: [u8; 4], w: u32) -> u32 {
    if &fourcc == b"YUYV" { w * 2 } else { 0 }
}

impl FakeCamera {
    /// A camera at `path` offering `formats`.
    pub fn new(path: impl Into<PathBuf>, formats: Vec<FakeFormat>) -> Self {
        let first = formats
            .first()
            .and_then(|f| f.sizes.first().map(|s| (f.fourcc, s.0, s.1)))
            .unwrap_or((*b"MJPG", 640, 480));
        let state = FakeState {
            caps: Capabilities {
                driver: "uvcvideo".into(),
                card: "Fake UVC Camera".into(),
                bus_info: "usb-fake-1".into(),
                device_caps: sys::CAP_VIDEO_CAPTURE | sys::CAP_STREAMING,
            },
            formats,
            force_size: None,
            force_interval: None,
            timeperframe: true,
            open_error: None,
            script: VecDeque::new(),
            controls: Vec::new(),
            opens: 0,
            starts: 0,
            requeued: 0,
            present: true,
            absent_opens: 0,
            generation: 0,
            format: PixFormat {
                fourcc: first.0,
                width: first.1,
                height: first.2,
                bytesperline: bytesperline(first.0, first.1),
                sizeimage: first.1 * first.2 * 2,
            },
            interval: Fract::per_second(30),
            streaming: false,
        };
        Self {
            path: path.into(),
            state: Arc::new(Mutex::new(state)),
        }
    }

    /// A typical UVC webcam: MJPEG 1280×720 and 640×480 at 30/15 fps, YUYV 640×480 at 30/15 and
    /// 1280×720 at 10/5.
    pub fn uvc_like(path: impl Into<PathBuf>) -> Self {
        Self::new(
            path,
            vec![
                FakeFormat {
                    fourcc: *b"MJPG",
                    description: "Motion-JPEG".into(),
                    sizes: vec![(1280, 720, vec![30, 15]), (640, 480, vec![30, 15])],
                },
                FakeFormat {
                    fourcc: *b"YUYV",
                    description: "YUYV 4:2:2".into(),
                    sizes: vec![(640, 480, vec![30, 15]), (1280, 720, vec![10, 5])],
                },
            ],
        )
    }

    /// The hardware's state, to script or inspect.
    pub fn state(&self) -> MutexGuard<'_, FakeState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Appends events to the script.
    pub fn push(&self, events: impl IntoIterator<Item = FakeEvent>) {
        self.state().script.extend(events);
    }

    /// Events not yet played.
    pub fn remaining(&self) -> usize {
        self.state().script.len()
    }

    /// Opens a handle (as `open(2)` would).
    pub fn device(&self) -> Result<Box<dyn Device>, DeviceError> {
        let mut s = self.state();
        if let Some(e) = s.open_error {
            return Err(DeviceError::new("open", e));
        }
        if !s.present {
            if s.absent_opens > 0 {
                s.absent_opens -= 1;
                return Err(DeviceError::new("open", libc::ENOENT));
            }
            s.present = true;
        }
        s.opens += 1;
        Ok(Box::new(FakeDevice {
            path: self.path.clone(),
            state: self.state.clone(),
            generation: s.generation,
        }))
    }

    /// An [`Opener`] that opens this camera at its path (and fails with `ENOENT` elsewhere).
    pub fn opener(&self) -> Box<dyn Opener> {
        Box::new(self.clone())
    }
}

impl Opener for FakeCamera {
    fn open(&mut self, path: &Path) -> Result<Box<dyn Device>, DeviceError> {
        if path != self.path {
            return Err(DeviceError::new("open", libc::ENOENT));
        }
        self.device()
    }
}

/// An open handle on a [`FakeCamera`].
struct FakeDevice {
    path: PathBuf,
    state: Arc<Mutex<FakeState>>,
    generation: u64,
}

impl FakeDevice {
    fn live(&self, call: &'static str) -> Result<MutexGuard<'_, FakeState>, DeviceError> {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if !s.present || s.generation != self.generation {
            return Err(DeviceError::new(call, libc::ENODEV));
        }
        Ok(s)
    }
}

impl Device for FakeDevice {
    fn path(&self) -> &Path {
        &self.path
    }

    fn capabilities(&mut self) -> Result<Capabilities, DeviceError> {
        Ok(self.live("VIDIOC_QUERYCAP")?.caps.clone())
    }

    fn formats(&mut self) -> Result<Vec<FormatDesc>, DeviceError> {
        let s = self.live("VIDIOC_ENUM_FMT")?;
        Ok(s.formats
            .iter()
            .map(|f| FormatDesc {
                fourcc: f.fourcc,
                description: f.description.clone(),
                compressed: &f.fourcc == b"MJPG",
                emulated: false,
            })
            .collect())
    }

    fn frame_sizes(&mut self, fourcc: [u8; 4]) -> Result<FrameSizes, DeviceError> {
        let s = self.live("VIDIOC_ENUM_FRAMESIZES")?;
        let f = s
            .formats
            .iter()
            .find(|f| f.fourcc == fourcc)
            .ok_or(DeviceError::new("VIDIOC_ENUM_FRAMESIZES", libc::EINVAL))?;
        Ok(FrameSizes::Discrete(
            f.sizes.iter().map(|(w, h, _)| (*w, *h)).collect(),
        ))
    }

    fn frame_intervals(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<FrameIntervals, DeviceError> {
        let s = self.live("VIDIOC_ENUM_FRAMEINTERVALS")?;
        let rates = s
            .formats
            .iter()
            .find(|f| f.fourcc == fourcc)
            .and_then(|f| f.sizes.iter().find(|z| z.0 == width && z.1 == height))
            .ok_or(DeviceError::new("VIDIOC_ENUM_FRAMEINTERVALS", libc::EINVAL))?;
        Ok(FrameIntervals::Discrete(
            rates.2.iter().map(|&r| Fract::per_second(r)).collect(),
        ))
    }

    fn set_format(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<PixFormat, DeviceError> {
        let mut s = self.live("VIDIOC_S_FMT")?;
        if s.streaming {
            return Err(DeviceError::new("VIDIOC_S_FMT", libc::EBUSY));
        }
        // Like a driver: an unknown format becomes the first one, a size the nearest offered.
        let Some(f) = s
            .formats
            .iter()
            .find(|f| f.fourcc == fourcc)
            .or(s.formats.first())
            .cloned()
        else {
            return Err(DeviceError::new("VIDIOC_S_FMT", libc::EINVAL));
        };
        let (w, h) = s.force_size.unwrap_or_else(|| {
            f.sizes
                .iter()
                .min_by_key(|(w, h, _)| {
                    (*w as i64 - width as i64).abs() + (*h as i64 - height as i64).abs()
                })
                .map(|(w, h, _)| (*w, *h))
                .unwrap_or((width, height))
        });
        s.format = PixFormat {
            fourcc: f.fourcc,
            width: w,
            height: h,
            bytesperline: bytesperline(f.fourcc, w),
            sizeimage: w * h * 2,
        };
        Ok(s.format)
    }

    fn format(&mut self) -> Result<PixFormat, DeviceError> {
        Ok(self.live("VIDIOC_G_FMT")?.format)
    }

    fn set_frame_interval(&mut self, interval: Fract) -> Result<Option<Fract>, DeviceError> {
        let mut s = self.live("VIDIOC_S_PARM")?;
        if !s.timeperframe {
            return Ok(None);
        }
        let want = interval.fps();
        let fmt = s.format;
        let chosen = s.force_interval.unwrap_or_else(|| {
            s.formats
                .iter()
                .find(|f| f.fourcc == fmt.fourcc)
                .and_then(|f| {
                    f.sizes
                        .iter()
                        .find(|z| z.0 == fmt.width && z.1 == fmt.height)
                })
                .and_then(|z| {
                    z.2.iter()
                        .min_by(|a, b| {
                            (**a as f64 - want)
                                .abs()
                                .total_cmp(&(**b as f64 - want).abs())
                        })
                        .map(|&r| Fract::per_second(r))
                })
                .unwrap_or(interval)
        });
        s.interval = chosen;
        Ok(Some(chosen))
    }

    fn frame_interval(&mut self) -> Result<Option<Fract>, DeviceError> {
        let s = self.live("VIDIOC_G_PARM")?;
        Ok(s.timeperframe.then_some(s.interval))
    }

    fn set_control(&mut self, id: u32, value: i32) -> Result<(), DeviceError> {
        self.live("VIDIOC_S_CTRL")?.controls.push((id, value));
        Ok(())
    }

    fn start(&mut self, count: u32) -> Result<u32, DeviceError> {
        let mut s = self.live("VIDIOC_STREAMON")?;
        s.streaming = true;
        s.starts += 1;
        Ok(count.max(2))
    }

    fn dequeue(
        &mut self,
        timeout: Duration,
        out: &mut Vec<u8>,
    ) -> Result<Option<BufferMeta>, DeviceError> {
        let mut s = self.live("VIDIOC_DQBUF")?;
        if !s.streaming {
            return Err(DeviceError::new("VIDIOC_DQBUF", libc::EINVAL));
        }
        match s.script.pop_front() {
            Some(FakeEvent::Frame(f)) => {
                out.clear();
                out.extend_from_slice(&f.data);
                Ok(Some(BufferMeta {
                    index: f.sequence % 4,
                    sequence: f.sequence,
                    timestamp_ns: f.timestamp_ns,
                    flags: f.flags,
                    bytesused: f.data.len() as u32,
                }))
            }
            Some(FakeEvent::Unplug { absent_opens }) => {
                s.present = false;
                s.absent_opens = absent_opens;
                s.generation += 1;
                s.streaming = false;
                Err(DeviceError::new("VIDIOC_DQBUF", libc::ENODEV))
            }
            Some(FakeEvent::Fail(e)) => Err(DeviceError::new("VIDIOC_DQBUF", e)),
            None => {
                drop(s);
                std::thread::sleep(timeout.min(Duration::from_millis(5)));
                Ok(None)
            }
        }
    }

    fn requeue(&mut self, _index: u32) -> Result<(), DeviceError> {
        self.live("VIDIOC_QBUF")?.requeued += 1;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DeviceError> {
        self.live("VIDIOC_STREAMOFF")?.streaming = false;
        Ok(())
    }
}
