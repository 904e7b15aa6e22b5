//! Frames and how they travel from a camera thread to whoever records them.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use unibidex_core::Nanos;

/// Where a frame's stamp comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StampSource {
    /// The driver's buffer timestamp (V4L2, `CLOCK_MONOTONIC`, start of exposure), mapped onto
    /// the control loop's clock.
    Driver,
    /// The instant the frame reached the capture thread (the driver gave no usable timestamp).
    Arrival,
    /// The simulated instant the scene was rendered at (the control tick's stamp).
    Sim,
}

/// One captured or rendered frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Capture sequence number: the driver's buffer sequence (gaps are drops), or the render
    /// count of a simulated camera.
    pub seq: u64,
    /// Capture instant on the control loop's clock ([`unibidex_core::monotonic_now`], or
    /// simulated time in an off-line session).
    pub stamp: Nanos,
    /// Where `stamp` comes from.
    pub stamp_source: StampSource,
    /// When the frame was ready to hand over, on the same clock as `stamp` (`stamp` for
    /// simulated cameras).
    pub ready: Nanos,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Pixels, `RGB8`, row-major, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// The frame as JPEG: as captured (MJPEG cameras) or encoded from `rgb`.
    pub jpeg: Vec<u8>,
    /// The control tick a simulated frame was rendered from.
    pub tick: Option<u64>,
}

/// What a camera thread sends.
#[derive(Debug)]
pub enum CameraMsg {
    /// A new frame.
    Frame(Frame),
    /// The device was lost (unplugged, failed); frames stop until [`CameraMsg::Reconnected`].
    Disconnected {
        /// Why.
        reason: String,
    },
    /// The device is back and streaming again.
    Reconnected,
    /// Frames the driver dropped (gaps in the buffer sequence) since the last message.
    Dropped(u64),
}

/// The sending end of a camera's queue.
pub type CameraTx = SyncSender<CameraMsg>;
/// The receiving end of a camera's queue.
pub type CameraRx = Receiver<CameraMsg>;

/// A bounded queue for one camera (`capacity` messages; a frame that does not fit is dropped by
/// the camera thread and counted, never waited for).
pub fn camera_channel(capacity: usize) -> (CameraTx, CameraRx) {
    sync_channel(capacity.max(1))
}
