//! Demonstration recording: LeRobot v3 datasets, MCAP raw logs, readers for replay.
//!
//! - [`Recorder`] takes one [`CycleRecord`](unibidex_core::CycleRecord) per control tick through a
//!   bounded queue ([`CycleSink::push`] never blocks and never allocates) and does all the work on
//!   its own writer thread: the MCAP raw log of every stream at full rate, and the LeRobot v3.0
//!   dataset of the episodes, resampled onto the frame grid.
//! - [`dataset`] writes, reopens, repairs and describes LeRobot v3.0 datasets.
//! - [`rawlog`] writes and reads the MCAP raw log; [`McapInput`] replays its device samples as an
//!   [`InputDevice`](unibidex_hal::InputDevice); [`export_log`] turns a raw log into a dataset.

pub mod dataset;
pub mod episode;
pub mod error;
pub mod export;
pub mod features;
pub mod observer;
pub mod provenance;
pub mod quantile;
pub mod rawlog;
pub mod recorder;
pub mod replay;
pub mod resample;
pub mod stats;
pub mod storage;
pub mod synth;
pub mod video;

pub use dataset::{DatasetOptions, DatasetWriter};
pub use episode::{EpisodeAction, EpisodeCmd, TaskId};
pub use error::{RecordError, Result};
pub use export::{
    ExportReport, ExportRules, export_episodes, export_log, export_until, export_with,
};
pub use features::FeatureSet;
pub use observer::{FrameFeed, OnInterrupt, RecordObserver};
pub use provenance::{EpisodeSource, LogIdentity, SessionInfo};
pub use recorder::{
    CameraStatus, CycleSink, Recorder, RecorderCamera, RecorderConfig, RecorderSink, RecorderStatus,
};
pub use replay::{McapInput, ReplayEvent};
pub use storage::ByteBudget;
/// The foot-pedal driver lives with the input devices (`unibidex_hal::pedal`).
pub use unibidex_hal::pedal;
pub use unibidex_hal::pedal::{PedalConfig, PedalInput};
