//! The MCAP raw log: every stream of a session at full rate, as JSON messages with JSON Schemas.
//!
//! | topic | message | when |
//! |---|---|---|
//! | `/input/sample` | [`wire::WireSample`] | each tick whose device sample was fresh |
//! | `/follower/state` | [`wire::WirePair`] of [`wire::WireFollower`] | each tick |
//! | `/follower/command` | [`wire::WirePair`] of [`wire::WireCommand`] | each tick |
//! | `/haptic` | [`wire::WirePair`] of [`wire::WireHaptic`] | each tick |
//! | `/control/cycle` | [`wire::WireCycle`] | each tick, last |
//! | `/recorder/episode` | [`wire::WireEpisode`] | each episode command |
//! | `/tf` | `foxglove.FrameTransforms` ([`foxglove::FrameTransforms`]): tool and target frames | ≤ 50 Hz |
//!
//! Every channel is `json` with a `jsonschema` schema, which Foxglove and the `mcap` tools
//! decode; `/tf` uses Foxglove's well-known schema name so its 3D panel shows the poses.
//!
//! Message log times are the control loop's stamps (publish time of a sample is the device's
//! stamp). Chunks are closed and flushed at least once per second, so after a crash a reader
//! gets everything up to the last second ([`reader`] reads truncated files).

pub mod foxglove;
pub mod reader;
pub mod schema;
pub mod wire;
pub mod writer;

/// Topic of device samples.
pub const TOPIC_SAMPLE: &str = "/input/sample";
/// Topic of follower states.
pub const TOPIC_FOLLOWER: &str = "/follower/state";
/// Topic of follower commands.
pub const TOPIC_COMMAND: &str = "/follower/command";
/// Topic of haptic cues.
pub const TOPIC_HAPTIC: &str = "/haptic";
/// Topic of controller internals.
pub const TOPIC_CYCLE: &str = "/control/cycle";
/// Topic of episode events.
pub const TOPIC_EPISODE: &str = "/recorder/episode";
/// The last-line limiter's counts, written on every tick it intervened (cumulative since the
/// start of the session, as the trace's `limiter_held`).
pub const TOPIC_LIMITER: &str = "/follower/limiter";
/// Topic of the tool and target frames for Foxglove's 3D panel.
pub const TOPIC_TF: &str = "/tf";
/// The simulated cell's geometry, once at the start: a mesh per posed body and the fixed meshes
/// (what the live view and the simulated cameras draw).
pub const TOPIC_SCENE_MODEL: &str = "/scene/model";
/// The cell's body poses (arms, grippers, table, items), at most [`SCENE_POSES_HZ`] a second.
pub const TOPIC_SCENE_POSES: &str = "/scene/poses";
/// Rate of `/scene/poses` messages, Hz.
pub const SCENE_POSES_HZ: f64 = 30.0;
/// Camera frames, one channel per camera: `/camera/<name>` (`foxglove.CompressedImage`, JPEG).
pub const TOPIC_CAMERA_PREFIX: &str = "/camera/";

pub use reader::{LogEvent, ReadReport, read_log, read_log_bytes};
pub use writer::RawLogWriter;
