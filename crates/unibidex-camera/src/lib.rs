//! Cameras for unibidex: what a camera is configured with ([`config`]), the frames it delivers
//! ([`frame`]), USB/UVC capture through V4L2 ([`v4l2`]), and simulated cameras rendered on the CPU
//! from the simulated cell's own geometry ([`render`], [`sim`]).
//!
//! Every camera runs on a thread of its own and hands its frames over a bounded queue
//! ([`CameraTx`]); the control thread never waits on a camera.

pub mod config;
pub mod error;
pub mod frame;
pub mod jpeg;
pub mod render;
pub mod schedule;
pub mod sim;
pub mod v4l2;

pub use config::{CameraConfig, CameraSource, Mount, PixelFormat};
pub use error::CameraError;
pub use frame::{CameraMsg, CameraRx, CameraTx, Frame, StampSource, camera_channel};
pub use schedule::FrameSchedule;
