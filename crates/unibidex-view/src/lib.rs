//! The live view of the cell: a page served by the binary that draws, in 3D and live, both arms
//! in their measured joints (the cell's own collider geometry), the grippers, each arm's target
//! pose and tracking error, the inter-arm distance against its stop distance, the engaged,
//! watchdog and recording state, the nearest Q_ref pair as ghost arms with the null-space
//! pull's size, the estimated external force at each tool as an arrow, and in the simulated cell
//! the table, fixtures and items.
//!
//! ```text
//! control thread ──ViewObserver (CycleObserver)──▶ Slot (latest value) ◀── one task per viewer ──WebSocket──▶ browser (three.js)
//! ```
//!
//! The control thread never waits on a viewer (see [`slot`]); any number of read-only viewers
//! (up to [`ViewConfig::max_viewers`]) may watch, each at its own rate. three.js 0.187.0 (MIT)
//! is embedded in the binary, so nothing is fetched from the internet.
//!
//! The same page plays a recorded session ([`ViewServer::start_playback`] with a [`Recording`]
//! built from its cycle records) with a timeline to play, pause, change speed and scrub.

pub mod assets;
pub mod cameras;
pub mod encode;
mod error;
mod kinematics;
pub mod playback;
pub mod scene;
mod server;
pub mod slot;
pub mod status;

pub use cameras::{CameraBoard, CameraPublisher, MAX_CAMERA_HZ, RecordedCameras, Thumb};
pub use error::ViewError;
pub use playback::{EpisodeMark, Recording, RecordingBuilder, Timeline};
pub use scene::{BodyDesc, BodyKind, MeshDesc, QrefGhost, SceneDesc};
pub use server::{MAX_RATE_HZ, ViewConfig, ViewServer};
pub use slot::{Snapshot, ViewObserver};
pub use status::{Status, StatusBoard, StatusObserver};
