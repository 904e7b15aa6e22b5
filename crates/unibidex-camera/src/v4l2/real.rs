//! [`Device`] on a real device node, through ioctls.

use super::device::{
    BufferMeta, Capabilities, Device, DeviceError, FormatDesc, Fract, FrameIntervals, FrameSizes,
    PixFormat,
};
use super::sys::{self, zeroed};
use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One mapped buffer.
struct Mapped {
    ptr: *mut libc::c_void,
    len: usize,
}

/// A V4L2 device node opened for capture.
pub struct RealDevice {
    path: PathBuf,
    fd: libc::c_int,
    buffers: Vec<Mapped>,
    streaming: bool,
}

// SAFETY: the mapped buffers are owned by this value alone and only touched through `&mut self`;
// the file descriptor may be used from any thread.
unsafe impl Send for RealDevice {}

fn errno() -> i32 {
    std::io::Error::last_os_error()
        .raw_os_error()
        .unwrap_or(libc::EIO)
}

impl RealDevice {
    /// Opens a device node (read-write, non-blocking).
    pub fn open(path: &Path) -> Result<Self, DeviceError> {
        let c = CString::new(path.as_os_str().as_bytes())
            .map_err(|_| DeviceError::new("open", libc::EINVAL))?;
        // SAFETY: a valid NUL-terminated path.
        let fd = unsafe {
            libc::open(
                c.as_ptr(),
                libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
            )
        };
        if fd < 0 {
            return Err(DeviceError::new("open", errno()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            fd,
            buffers: Vec::new(),
            streaming: false,
        })
    }

    /// One ioctl on a plain-data argument, retried on `EINTR`.
    fn ioctl<T>(&self, name: &'static str, req: u64, arg: &mut T) -> Result<(), DeviceError> {
        loop {
            // SAFETY: `req` is the ioctl whose argument type is `T` (see `sys`), and `arg` is a
            // valid, exclusive pointer to it for the duration of the call.
            let r = unsafe { libc::ioctl(self.fd, req as _, arg as *mut T) };
            if r >= 0 {
                return Ok(());
            }
            let e = errno();
            if e != libc::EINTR {
                return Err(DeviceError::new(name, e));
            }
        }
    }

    fn unmap_all(&mut self) {
        for b in self.buffers.drain(..) {
            // SAFETY: `ptr`/`len` came from a successful mmap and are unmapped once.
            unsafe { libc::munmap(b.ptr, b.len) };
        }
    }
}

impl Drop for RealDevice {
    fn drop(&mut self) {
        if self.streaming {
            let _ = self.stop();
        }
        self.unmap_all();
        // SAFETY: our own descriptor, closed once.
        unsafe { libc::close(self.fd) };
    }
}

fn pix_of(f: &sys::v4l2_format) -> PixFormat {
    // SAFETY: the format's type is video capture, whose union member is `pix`.
    let p = unsafe { f.fmt.pix };
    PixFormat {
        fourcc: p.pixelformat.to_le_bytes(),
        width: p.width,
        height: p.height,
        bytesperline: p.bytesperline,
        sizeimage: p.sizeimage,
    }
}

impl Device for RealDevice {
    fn path(&self) -> &Path {
        &self.path
    }

    fn capabilities(&mut self) -> Result<Capabilities, DeviceError> {
        let mut c: sys::v4l2_capability = zeroed();
        self.ioctl("VIDIOC_QUERYCAP", sys::VIDIOC_QUERYCAP, &mut c)?;
        let device_caps = if c.capabilities & sys::CAP_DEVICE_CAPS != 0 {
            c.device_caps
        } else {
            c.capabilities
        };
        Ok(Capabilities {
            driver: sys::cstr(&c.driver),
            card: sys::cstr(&c.card),
            bus_info: sys::cstr(&c.bus_info),
            device_caps,
        })
    }

    fn formats(&mut self) -> Result<Vec<FormatDesc>, DeviceError> {
        let mut out = Vec::new();
        for index in 0..64 {
            let mut d: sys::v4l2_fmtdesc = zeroed();
            d.index = index;
            d.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
            match self.ioctl("VIDIOC_ENUM_FMT", sys::VIDIOC_ENUM_FMT, &mut d) {
                Ok(()) => out.push(FormatDesc {
                    fourcc: d.pixelformat.to_le_bytes(),
                    description: sys::cstr(&d.description),
                    compressed: d.flags & sys::FMT_FLAG_COMPRESSED != 0,
                    emulated: d.flags & sys::FMT_FLAG_EMULATED != 0,
                }),
                Err(e) if e.errno == libc::EINVAL => break,
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    }

    fn frame_sizes(&mut self, fourcc: [u8; 4]) -> Result<FrameSizes, DeviceError> {
        let mut list = Vec::new();
        for index in 0..256 {
            let mut s: sys::v4l2_frmsizeenum = zeroed();
            s.index = index;
            s.pixel_format = u32::from_le_bytes(fourcc);
            match self.ioctl(
                "VIDIOC_ENUM_FRAMESIZES",
                sys::VIDIOC_ENUM_FRAMESIZES,
                &mut s,
            ) {
                Ok(()) => {
                    if s.type_ == sys::FRM_TYPE_DISCRETE {
                        // SAFETY: the type says the union holds `discrete`.
                        let d = unsafe { s.u.discrete };
                        list.push((d.width, d.height));
                    } else {
                        // SAFETY: continuous and stepwise sizes fill `stepwise`.
                        let w = unsafe { s.u.stepwise };
                        let cont = s.type_ == sys::FRM_TYPE_CONTINUOUS;
                        return Ok(FrameSizes::Stepwise {
                            min_w: w.min_width,
                            max_w: w.max_width,
                            step_w: if cont { 1 } else { w.step_width.max(1) },
                            min_h: w.min_height,
                            max_h: w.max_height,
                            step_h: if cont { 1 } else { w.step_height.max(1) },
                        });
                    }
                }
                Err(e) if e.errno == libc::EINVAL => break,
                Err(e) => return Err(e),
            }
        }
        Ok(FrameSizes::Discrete(list))
    }

    fn frame_intervals(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<FrameIntervals, DeviceError> {
        let mut list = Vec::new();
        for index in 0..256 {
            let mut s: sys::v4l2_frmivalenum = zeroed();
            s.index = index;
            s.pixel_format = u32::from_le_bytes(fourcc);
            s.width = width;
            s.height = height;
            match self.ioctl(
                "VIDIOC_ENUM_FRAMEINTERVALS",
                sys::VIDIOC_ENUM_FRAMEINTERVALS,
                &mut s,
            ) {
                Ok(()) => {
                    let f = |x: sys::v4l2_fract| Fract {
                        num: x.numerator,
                        den: x.denominator,
                    };
                    if s.type_ == sys::FRM_TYPE_DISCRETE {
                        // SAFETY: the type says the union holds `discrete`.
                        list.push(f(unsafe { s.u.discrete }));
                    } else {
                        // SAFETY: continuous and stepwise intervals fill `stepwise`.
                        let w = unsafe { s.u.stepwise };
                        return Ok(FrameIntervals::Stepwise {
                            min: f(w.min),
                            max: f(w.max),
                            step: f(w.step),
                        });
                    }
                }
                Err(e) if e.errno == libc::EINVAL => break,
                Err(e) => return Err(e),
            }
        }
        Ok(FrameIntervals::Discrete(list))
    }

    fn set_format(
        &mut self,
        fourcc: [u8; 4],
        width: u32,
        height: u32,
    ) -> Result<PixFormat, DeviceError> {
        let mut f: sys::v4l2_format = zeroed();
        f.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        f.fmt.pix = sys::v4l2_pix_format {
            width,
            height,
            pixelformat: u32::from_le_bytes(fourcc),
            field: sys::FIELD_ANY,
            ..Default::default()
        };
        self.ioctl("VIDIOC_S_FMT", sys::VIDIOC_S_FMT, &mut f)?;
        Ok(pix_of(&f))
    }

    fn format(&mut self) -> Result<PixFormat, DeviceError> {
        let mut f: sys::v4l2_format = zeroed();
        f.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        self.ioctl("VIDIOC_G_FMT", sys::VIDIOC_G_FMT, &mut f)?;
        Ok(pix_of(&f))
    }

    fn set_frame_interval(&mut self, interval: Fract) -> Result<Option<Fract>, DeviceError> {
        let mut p: sys::v4l2_streamparm = zeroed();
        p.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        self.ioctl("VIDIOC_G_PARM", sys::VIDIOC_G_PARM, &mut p)?;
        // SAFETY: a capture stream's parameters are `capture`.
        if unsafe { p.parm.capture.capability } & sys::CAP_TIMEPERFRAME == 0 {
            return Ok(None);
        }
        let mut p: sys::v4l2_streamparm = zeroed();
        p.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        p.parm.capture.timeperframe = sys::v4l2_fract {
            numerator: interval.num,
            denominator: interval.den,
        };
        self.ioctl("VIDIOC_S_PARM", sys::VIDIOC_S_PARM, &mut p)?;
        // SAFETY: as above.
        let t = unsafe { p.parm.capture.timeperframe };
        Ok(Some(Fract {
            num: t.numerator,
            den: t.denominator,
        }))
    }

    fn frame_interval(&mut self) -> Result<Option<Fract>, DeviceError> {
        let mut p: sys::v4l2_streamparm = zeroed();
        p.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        self.ioctl("VIDIOC_G_PARM", sys::VIDIOC_G_PARM, &mut p)?;
        // SAFETY: a capture stream's parameters are `capture`.
        let c = unsafe { p.parm.capture };
        if c.capability & sys::CAP_TIMEPERFRAME == 0 || c.timeperframe.numerator == 0 {
            return Ok(None);
        }
        Ok(Some(Fract {
            num: c.timeperframe.numerator,
            den: c.timeperframe.denominator,
        }))
    }

    fn set_control(&mut self, id: u32, value: i32) -> Result<(), DeviceError> {
        let mut c = sys::v4l2_control { id, value };
        self.ioctl("VIDIOC_S_CTRL", sys::VIDIOC_S_CTRL, &mut c)
    }

    fn start(&mut self, count: u32) -> Result<u32, DeviceError> {
        if self.streaming {
            self.stop()?;
        }
        let mut req = sys::v4l2_requestbuffers {
            count,
            type_: sys::BUF_TYPE_VIDEO_CAPTURE,
            memory: sys::MEMORY_MMAP,
            ..Default::default()
        };
        self.ioctl("VIDIOC_REQBUFS", sys::VIDIOC_REQBUFS, &mut req)?;
        if req.count == 0 {
            return Err(DeviceError::new("VIDIOC_REQBUFS", libc::ENOMEM));
        }
        for index in 0..req.count {
            let mut b: sys::v4l2_buffer = zeroed();
            b.index = index;
            b.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
            b.memory = sys::MEMORY_MMAP;
            self.ioctl("VIDIOC_QUERYBUF", sys::VIDIOC_QUERYBUF, &mut b)?;
            // SAFETY: for mmap buffers the driver fills `offset`.
            let offset = unsafe { b.m.offset };
            let len = b.length as usize;
            // SAFETY: mapping the driver's buffer at the offset it gave, shared, read-only.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ,
                    libc::MAP_SHARED,
                    self.fd,
                    offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                let e = errno();
                self.unmap_all();
                return Err(DeviceError::new("mmap", e));
            }
            self.buffers.push(Mapped { ptr, len });
        }
        for index in 0..req.count {
            self.requeue(index)?;
        }
        let mut t: libc::c_int = sys::BUF_TYPE_VIDEO_CAPTURE as libc::c_int;
        self.ioctl("VIDIOC_STREAMON", sys::VIDIOC_STREAMON, &mut t)?;
        self.streaming = true;
        Ok(req.count)
    }

    fn dequeue(
        &mut self,
        timeout: Duration,
        out: &mut Vec<u8>,
    ) -> Result<Option<BufferMeta>, DeviceError> {
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = timeout.as_millis().min(i32::MAX as u128) as libc::c_int;
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, ms) };
        if r < 0 {
            let e = errno();
            return if e == libc::EINTR {
                Ok(None)
            } else {
                Err(DeviceError::new("poll", e))
            };
        }
        if r == 0 {
            return Ok(None);
        }
        let mut b: sys::v4l2_buffer = zeroed();
        b.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        b.memory = sys::MEMORY_MMAP;
        match self.ioctl("VIDIOC_DQBUF", sys::VIDIOC_DQBUF, &mut b) {
            Ok(()) => {}
            Err(e) if e.errno == libc::EAGAIN => {
                if pfd.revents & (libc::POLLERR | libc::POLLHUP) != 0 {
                    return Err(DeviceError::new("poll", libc::ENODEV));
                }
                return Ok(None);
            }
            Err(e) => return Err(e),
        }
        let Some(m) = self.buffers.get(b.index as usize) else {
            return Err(DeviceError::new("VIDIOC_DQBUF", libc::EINVAL));
        };
        let n = (b.bytesused as usize).min(m.len);
        out.clear();
        // SAFETY: the buffer is mapped for `m.len` bytes and dequeued (the driver does not
        // write it until it is queued again).
        out.extend_from_slice(unsafe { std::slice::from_raw_parts(m.ptr as *const u8, n) });
        let ts = b.timestamp;
        let timestamp_ns = (ts.tv_sec.max(0) as u64)
            .saturating_mul(1_000_000_000)
            .saturating_add((ts.tv_usec.max(0) as u64).saturating_mul(1000));
        Ok(Some(BufferMeta {
            index: b.index,
            sequence: b.sequence,
            timestamp_ns,
            flags: b.flags,
            bytesused: n as u32,
        }))
    }

    fn requeue(&mut self, index: u32) -> Result<(), DeviceError> {
        let mut b: sys::v4l2_buffer = zeroed();
        b.index = index;
        b.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        b.memory = sys::MEMORY_MMAP;
        self.ioctl("VIDIOC_QBUF", sys::VIDIOC_QBUF, &mut b)
    }

    fn stop(&mut self) -> Result<(), DeviceError> {
        let mut t: libc::c_int = sys::BUF_TYPE_VIDEO_CAPTURE as libc::c_int;
        let r = self.ioctl("VIDIOC_STREAMOFF", sys::VIDIOC_STREAMOFF, &mut t);
        self.streaming = false;
        self.unmap_all();
        let mut req = sys::v4l2_requestbuffers {
            count: 0,
            type_: sys::BUF_TYPE_VIDEO_CAPTURE,
            memory: sys::MEMORY_MMAP,
            ..Default::default()
        };
        let _ = self.ioctl("VIDIOC_REQBUFS", sys::VIDIOC_REQBUFS, &mut req);
        r
    }
}
