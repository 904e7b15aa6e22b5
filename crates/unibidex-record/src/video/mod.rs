//! Video features: camera frames streamed into one encoder per camera while an episode runs,
//! aligned one frame per dataset row, and appended to the dataset's mp4 files when it is saved.

pub mod encoder;
pub mod stats;
pub mod track;
pub mod yuv;

pub use encoder::{EpisodeEncoder, VideoCodec, VideoSettings};
pub use track::{Feed, LogFrame, RowFrame, TrackConfig, TrackEpisode, VideoTrack};
