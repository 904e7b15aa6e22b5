//! The boundary between the capture and a V4L2 device: the operations the capture needs, as a
//! trait ([`Device`]), with the ioctl implementation in [`super::real`] and a scripted one for
//! tests in [`super::fake`].

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A failed device call: which call and the OS error number.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceError {
    /// The call (`open`, `VIDIOC_S_FMT`, …).
    pub call: &'static str,
    /// The `errno` it failed with.
    pub errno: i32,
}

impl DeviceError {
    /// A failed call.
    pub fn new(call: &'static str, errno: i32) -> Self {
        Self { call, errno }
    }

    /// The error as an [`std::io::Error`].
    pub fn io(&self) -> std::io::Error {
        std::io::Error::from_raw_os_error(self.errno)
    }

    /// `true` when the device has gone away (unplugged, or the USB link failed): `ENODEV`,
    /// `ENXIO`, `EIO`, `ESHUTDOWN`, `EPIPE`.
    pub fn is_gone(&self) -> bool {
        matches!(
            self.errno,
            libc::ENODEV | libc::ENXIO | libc::EIO | libc::ESHUTDOWN | libc::EPIPE
        )
    }
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.call, self.io())
    }
}

impl std::error::Error for DeviceError {}

/// What `VIDIOC_QUERYCAP` reports.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Capabilities {
    /// The driver (`uvcvideo`).
    pub driver: String,
    /// The device's name.
    pub card: String,
    /// Where it is attached (`usb-0000:00:14.0-2`).
    pub bus_info: String,
    /// The capabilities of this node (`device_caps`, or `capabilities` on old kernels).
    pub device_caps: u32,
}

impl Capabilities {
    /// `true` for a node that captures video frames (not a metadata-only node), by streaming.
    pub fn is_video_capture(&self) -> bool {
        self.device_caps & super::sys::CAP_VIDEO_CAPTURE != 0
    }

    /// `true` when the node can stream (mmap buffers).
    pub fn can_stream(&self) -> bool {
        self.device_caps & super::sys::CAP_STREAMING != 0
    }
}

/// A frame interval (seconds per frame as a fraction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Fract {
    /// Numerator.
    pub num: u32,
    /// Denominator.
    pub den: u32,
}

impl Fract {
    /// The interval of `fps` frames per second.
    pub fn per_second(fps: u32) -> Self {
        Self { num: 1, den: fps }
    }

    /// Frames per second (0 for a zero fraction).
    pub fn fps(self) -> f64 {
        if self.num == 0 {
            0.0
        } else {
            self.den as f64 / self.num as f64
        }
    }
}

/// One pixel format a device offers (`VIDIOC_ENUM_FMT`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FormatDesc {
    /// The fourcc.
    pub fourcc: [u8; 4],
    /// The driver's description.
    pub description: String,
    /// Compressed (MJPEG, H.264).
    pub compressed: bool,
    /// Converted in software by the driver or a library, not native.
    pub emulated: bool,
}

/// Frame sizes a device offers for one format (`VIDIOC_ENUM_FRAMESIZES`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameSizes {
    /// A list of sizes.
    Discrete(Vec<(u32, u32)>),
    /// Any size in a range, in steps (continuous: step 1).
    Stepwise {
        /// Smallest width.
        min_w: u32,
        /// Largest width.
        max_w: u32,
        /// Width step.
        step_w: u32,
        /// Smallest height.
        min_h: u32,
        /// Largest height.
        max_h: u32,
        /// Height step.
        step_h: u32,
    },
}

impl FrameSizes {
    /// `true` when `w`×`h` is one of them.
    pub fn contains(&self, w: u32, h: u32) -> bool {
        match self {
            FrameSizes::Discrete(v) => v.contains(&(w, h)),
            FrameSizes::Stepwise {
                min_w,
                max_w,
                step_w,
                min_h,
                max_h,
                step_h,
            } => {
                let on = |v: u32, lo: u32, hi: u32, step: u32| {
                    v >= lo && v <= hi && (v - lo).is_multiple_of(step.max(1))
                };
                on(w, *min_w, *max_w, *step_w) && on(h, *min_h, *max_h, *step_h)
            }
        }
    }
}

/// Frame intervals a device offers for one format and size (`VIDIOC_ENUM_FRAMEINTERVALS`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameIntervals {
    /// A list of intervals.
    Discrete(Vec<Fract>),
    /// Any interval in a range.
    Stepwise {
        /// Shortest interval (highest rate).
        min: Fract,
        /// Longest interval (lowest rate).
        max: Fract,
        /// Step.
        step: Fract,
    },
}

impl FrameIntervals {
    /// `true` when `fps` (within 1%) is offered.
    pub fn offers_fps(&self, fps: f64) -> bool {
        match self {
            FrameIntervals::Discrete(v) => v.iter().any(|f| fps_close(f.fps(), fps)),
            FrameIntervals::Stepwise { min, max, .. } => {
                fps <= min.fps() * 1.01 && fps >= max.fps() * 0.99
            }
        }
    }
}

/// Two rates within 1% of each other.
pub fn fps_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.01 * b.abs().max(1e-9)
}

/// A format as set or read back (`S_FMT` / `G_FMT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct PixFormat {
    /// The fourcc.
    pub fourcc: [u8; 4],
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes per line (uncompressed formats; 0 when the driver leaves it out).
    pub bytesperline: u32,
    /// The largest size of one frame, bytes.
    pub sizeimage: u32,
}

/// One dequeued buffer (its bytes have been copied out).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferMeta {
    /// The buffer's index (pass to [`Device::requeue`]).
    pub index: u32,
    /// The driver's frame counter (gaps are dropped frames).
    pub sequence: u32,
    /// The driver's timestamp, ns (of the clock named by `flags`).
    pub timestamp_ns: u64,
    /// `V4L2_BUF_FLAG_*`.
    pub flags: u32,
    /// Bytes of frame data.
    pub bytesused: u32,
}

impl BufferMeta {
    /// `true` when the timestamp is `CLOCK_MONOTONIC`.
    pub fn is_monotonic(&self) -> bool {
        self.flags & super::sys::BUF_FLAG_TIMESTAMP_MASK == super::sys::BUF_FLAG_TIMESTAMP_MONOTONIC
    }

    /// `true` when the driver marked the frame damaged.
    pub fn is_error(&self) -> bool {
        self.flags & super::sys::BUF_FLAG_ERROR != 0
    }
}

/// The V4L2 operations the capture needs. Every call may fail with an OS error; one for which
/// [`DeviceError::is_gone`] holds means the device was unplugged.
pub trait Device: Send {
    /// The device node this is.
    fn path(&self) -> &Path;
    /// `VIDIOC_QUERYCAP`.
    fn capabilities(&mut self) -> Result<Capabilities, DeviceError>;
    /// `VIDIOC_ENUM_FMT` for video capture, all of them.
    fn formats(&mut self) -> Result<Vec<FormatDesc>, DeviceError>;
    /// `VIDIOC_ENUM_FRAMESIZES` for a format.
    fn frame_sizes(&mut self, fourcc: [u8; 4]) -> Result<FrameSizes, DeviceError>;
    /// `VIDIOC_ENUM_FRAMEINTERVALS` for a format and size.
    fn frame_intervals(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<FrameIntervals, DeviceError>;
    /// `VIDIOC_S_FMT`: returns what the driver chose (it may differ from the request).
    fn set_format(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<PixFormat, DeviceError>;
    /// `VIDIOC_G_FMT`.
    fn format(&mut self) -> Result<PixFormat, DeviceError>;
    /// `VIDIOC_S_PARM`: returns the interval the driver chose, or `None` when the device cannot
    /// set its frame interval (no `V4L2_CAP_TIMEPERFRAME`).
    fn set_frame_interval(&mut self, interval: Fract) -> Result<Option<Fract>, DeviceError>;
    /// `VIDIOC_G_PARM`: the current interval, `None` when the device does not say.
    fn frame_interval(&mut self) -> Result<Option<Fract>, DeviceError>;
    /// `VIDIOC_S_CTRL`.
    fn set_control(&mut self, id: u32, value: i32) -> Result<(), DeviceError>;
    /// Requests `count` mmap buffers, maps and queues them and starts streaming; returns how
    /// many buffers the driver gave.
    fn start(&mut self, count: u32) -> Result<u32, DeviceError>;
    /// Waits up to `timeout` for a filled buffer and copies its bytes into `out` (replacing what
    /// was there); `Ok(None)` when none came in time. The buffer stays with the caller until
    /// [`Device::requeue`].
    fn dequeue(
        &mut self,
        timeout: Duration,
        out: &mut Vec<u8>,
    ) -> Result<Option<BufferMeta>, DeviceError>;
    /// Gives a dequeued buffer back to the driver.
    fn requeue(&mut self, index: u32) -> Result<(), DeviceError>;
    /// Stops streaming and frees the buffers.
    fn stop(&mut self) -> Result<(), DeviceError>;
}

/// Opens a device node; the capture thread reopens through it after an unplug.
pub trait Opener: Send {
    /// Opens `path`.
    fn open(&mut self, path: &Path) -> Result<Box<dyn Device>, DeviceError>;
}

/// Opens real device nodes ([`super::real::RealDevice`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct RealOpener;

impl Opener for RealOpener {
    fn open(&mut self, path: &Path) -> Result<Box<dyn Device>, DeviceError> {
        Ok(Box::new(super::real::RealDevice::open(path)?))
    }
}

/// Everything a device offers, for listings and error messages.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Offer {
    /// The format.
    pub format: FormatDesc,
    /// Its fourcc as text (`MJPG`).
    pub fourcc: String,
    /// Its sizes, each with its rates.
    pub sizes: Vec<SizeOffer>,
    /// Stepwise sizes, when the device offers a range instead of a list.
    pub stepwise: Option<FrameSizes>,
}

/// One offered size with its rates.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SizeOffer {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Frame rates, frames per second (highest first), or empty when unknown.
    pub fps: Vec<f64>,
    /// A rate range (`[lowest, highest]`), when the device offers one instead of a list.
    pub fps_range: Option<[f64; 2]>,
}

/// Enumerates every format, size and rate a device offers.
pub fn offers(dev: &mut dyn Device) -> Result<Vec<Offer>, DeviceError> {
    let mut out = Vec::new();
    for format in dev.formats()? {
        let sizes = dev.frame_sizes(format.fourcc)?;
        let (list, stepwise) = match &sizes {
            FrameSizes::Discrete(v) => (v.clone(), None),
            FrameSizes::Stepwise { .. } => (Vec::new(), Some(sizes.clone())),
        };
        let mut size_offers = Vec::new();
        for (w, h) in list {
            let (fps, fps_range) = match dev.frame_intervals(format.fourcc, w, h) {
                Ok(FrameIntervals::Discrete(v)) => {
                    let mut f: Vec<f64> = v.iter().map(|i| round2(i.fps())).collect();
                    f.sort_by(|a, b| b.total_cmp(a));
                    f.dedup();
                    (f, None)
                }
                Ok(FrameIntervals::Stepwise { min, max, .. }) => {
                    (Vec::new(), Some([round2(max.fps()), round2(min.fps())]))
                }
                Err(e) if e.is_gone() => return Err(e),
                Err(_) => (Vec::new(), None),
            };
            size_offers.push(SizeOffer {
                width: w,
                height: h,
                fps,
                fps_range,
            });
        }
        out.push(Offer {
            fourcc: fourcc_str(format.fourcc),
            format,
            sizes: size_offers,
            stepwise,
        });
    }
    Ok(out)
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A fourcc as text.
pub fn fourcc_str(f: [u8; 4]) -> String {
    f.iter()
        .map(|&c| if c.is_ascii_graphic() { c as char } else { '?' })
        .collect::<String>()
        .trim_end()
        .to_string()
}

/// The offers as one line each: `MJPG 1280×720 @ 30/15 fps; 640×480 @ 30/15 fps`.
pub fn describe_offers(offers: &[Offer]) -> String {
    if offers.is_empty() {
        return "no capture formats".into();
    }
    offers
        .iter()
        .map(|o| {
            let sizes = if let Some(FrameSizes::Stepwise {
                min_w,
                max_w,
                min_h,
                max_h,
                ..
            }) = &o.stepwise
            {
                format!("{min_w}×{min_h} .. {max_w}×{max_h}")
            } else {
                o.sizes
                    .iter()
                    .map(|s| format!("{}×{} @ {}", s.width, s.height, describe_rates(s)))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!("{} ({}): {sizes}", o.fourcc, o.format.description)
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// A size's rates as text: `30/15/5 fps`.
pub fn describe_rates(s: &SizeOffer) -> String {
    if let Some([lo, hi]) = s.fps_range {
        format!("{lo}..{hi} fps")
    } else if s.fps.is_empty() {
        "? fps".into()
    } else {
        let r: Vec<String> = s.fps.iter().map(|f| format!("{f}")).collect();
        format!("{} fps", r.join("/"))
    }
}

/// A hint for an open that failed: what to check.
pub fn open_hint(path: &Path, errno: i32) -> String {
    let p = path.display();
    match errno {
        libc::ENOENT => String::from(
            "no such device (is the camera plugged in? `unibidex camera list` shows the \
             cameras there with their /dev/v4l/by-id names)",
        ),
        libc::EBUSY => format!(
            "device busy (another program is using it: check `fuser {p}`; close other capture \
             programs)"
        ),
        libc::EACCES | libc::EPERM => format!(
            "permission denied (is your user in the `video` group? check `ls -l {p}`; log out \
             and in after `sudo usermod -aG video $USER`)"
        ),
        libc::ENOTTY => "not a V4L2 device (it does not answer video ioctls; see `unibidex \
                         camera list`)"
            .into(),
        libc::ENODEV | libc::ENXIO => {
            "the device is gone (was it unplugged? replug it and check `dmesg`)".into()
        }
        e => format!("{}", std::io::Error::from_raw_os_error(e)),
    }
}

/// The canonical path of a device node (symlinks such as `/dev/v4l/by-id/…` resolved).
pub fn resolved(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}
