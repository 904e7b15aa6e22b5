//! USB/UVC camera capture through V4L2.
//!
//! The capture talks to the device through the [`Device`] trait: [`real::RealDevice`] does it
//! with ioctls on the device node (the structs of `linux/videodev2.h` are written out in
//! [`sys`]), [`fake::FakeCamera`] plays a script for tests. [`V4l2Camera::open`] negotiates the
//! configured format, size and rate before a session starts, and refuses a camera that does not
//! deliver them (saying what it offers); [`V4l2Camera::spawn`] runs the capture thread, which
//! stamps frames with the driver's `CLOCK_MONOTONIC` timestamps mapped onto the control loop's
//! clock, counts dropped frames, decodes to `RGB8` and survives unplugging.

pub mod capture;
pub mod clock;
pub mod convert;
pub mod device;
pub mod fake;
pub mod list;
pub mod real;
pub mod sys;

pub use capture::{CaptureOptions, CaptureStats, Negotiated, StatsSnapshot, V4l2Camera};
pub use clock::ClockMap;
pub use device::{
    BufferMeta, Capabilities, Device, DeviceError, FormatDesc, Fract, FrameIntervals, FrameSizes,
    Offer, Opener, PixFormat, RealOpener, SizeOffer,
};
pub use list::{Listed, Listing, list_devices};
