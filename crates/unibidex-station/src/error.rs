//! The typed errors of resolving a station. Each message is one clause a front end prints
//! with its causes (`what: why: …`).

use std::path::PathBuf;
use unibidex_core::InvalidSetting;
use unibidex_dynamixel::DxlError;
use unibidex_pipeline::PipelineError;

/// Why a config file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading the config file {}", path.display())]
    Read {
        /// The config file.
        path: PathBuf,
        /// What reading it said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML, or not of the config's shape (unknown key, wrong type).
    #[error("in the config file {}: {message}", path.display())]
    Parse {
        /// The config file.
        path: PathBuf,
        /// Where and what, in one line (see [`crate::toml_text::parse_toml`]).
        message: String,
    },
    /// A setting is out of its range or disagrees with another.
    #[error("in the config file {}", path.display())]
    Invalid {
        /// The config file.
        path: PathBuf,
        /// The setting.
        #[source]
        source: Box<SettingsError>,
    },
}

/// A setting of the config out of its range, or settings that disagree.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// A numeric setting out of its stated range.
    #[error(transparent)]
    Setting(#[from] InvalidSetting),
    /// A `[leader_haptics.ARM]` table the leader arms refuse.
    #[error(transparent)]
    LeaderHaptics(#[from] DxlError),
    /// A `[vr]` setting the server refuses.
    #[error("{0}")]
    Vr(String),
    /// One pedal key listed under two actions.
    #[error("pedal.{first} and pedal.{second} both list {key}: give each pedal key one action")]
    PedalKeyTwice {
        /// The first action (`toggle`, `discard` or `next`).
        first: &'static str,
        /// The second action.
        second: &'static str,
        /// The key's name.
        key: String,
    },
    /// `sim.mounts` is set, which `[cell]` sets.
    #[error(
        "sim.mounts is not used: the arm bases are set in [cell] (left_base_xyz, \
         left_base_yaw_deg, right_base_xyz, right_base_yaw_deg)"
    )]
    SimMounts,
    /// `sim.gripper.enabled` disagrees with the top-level `gripper`.
    #[error(
        "sim.gripper.enabled = {sim} disagrees with gripper = {gripper}: set the top-level \
         `gripper` key only"
    )]
    GripperDisagrees {
        /// `sim.gripper.enabled`.
        sim: bool,
        /// `gripper`.
        gripper: bool,
    },
    /// The Q_ref set could not be read.
    #[error(transparent)]
    QRef(#[from] QRefError),
    /// The follower model's limits could not be taken.
    #[error(transparent)]
    Model(#[from] PipelineError),
    /// A Q_ref joint outside the follower's joint limits.
    #[error("in {file}")]
    QRefLimits {
        /// `the Q_ref file FILE` or `the shipped Q_ref set`.
        file: String,
        /// The joint.
        #[source]
        source: InvalidSetting,
    },
}

/// Why the Q_ref file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum QRefError {
    /// The file could not be read.
    #[error("reading the Q_ref file {}", path.display())]
    Read {
        /// The Q_ref file.
        path: PathBuf,
        /// What reading it said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a Q_ref set.
    #[error("in {}", path.display())]
    Parse {
        /// The Q_ref file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: PipelineError,
    },
}

/// A `[video]` table the encoder cannot use.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// An unknown codec.
    #[error("[video] codec `{0}`: use \"h264\" or \"av1\"")]
    Codec(String),
    /// A constant rate factor outside the codec's range.
    #[error("[video] crf {crf} is outside 0..{max} for {codec}")]
    Crf {
        /// The value.
        crf: u32,
        /// The codec's largest.
        max: u32,
        /// The codec's name.
        codec: &'static str,
    },
    /// A preset that is not a name.
    #[error("[video] preset `{0}` is not a preset name")]
    Preset(String),
}

/// Why the pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineBuildError {
    /// The naive-lf law with VR input.
    #[error(
        "the naive-lf controller copies leader-arm joints, which VR input does not have: use \
         --controller unibidex or naive-vr, or leader-arm input"
    )]
    NaiveLfWithVr,
    /// The Q_ref set could not be read.
    #[error(transparent)]
    QRef(#[from] QRefError),
    /// The pipeline refused its settings.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// Why the scripted operator could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ScriptedError {
    /// The Q_ref set could not be read.
    #[error(transparent)]
    QRef(#[from] QRefError),
    /// The operator's motions could not be planned on the follower model.
    #[error(transparent)]
    Model(#[from] unibidex_model::ModelError),
}

/// The same device given for both arms.
#[derive(Debug, thiserror::Error)]
#[error("both arms are given the same {what} ({device}): each arm needs its own")]
pub struct SameDevice {
    /// What the device is (`leader port`, `xArm address`).
    pub what: String,
    /// The device.
    pub device: String,
}

/// An input name that is none of the inputs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown input `{0}`: use scripted, replay:FILE, vr or leader:EMULATED|LEFT,RIGHT")]
pub struct UnknownInput(pub String);

/// Why an input could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The scripted operator could not be set up.
    #[error(transparent)]
    Scripted(#[from] ScriptedError),
    /// The input log could not be read.
    #[error("reading the input log {}", path.display())]
    ReadLog {
        /// The log.
        path: PathBuf,
        /// What reading it said.
        #[source]
        source: std::io::Error,
    },
    /// The input log has nothing to replay.
    #[error("the input log {} has no usable sample", path.display())]
    EmptyLog {
        /// The log.
        path: PathBuf,
    },
    /// More of the input log's samples have bad timestamps than good ones.
    #[error(
        "the input log {} has {bad} samples with timestamps out of order or outside \
         [0, {max_s:e}] s (first at line {first_line}) against {usable} usable: `t` must count \
         seconds from the start of the log, in order",
        path.display()
    )]
    BadTimestamps {
        /// The log.
        path: PathBuf,
        /// Samples with a bad timestamp.
        bad: u64,
        /// The largest timestamp, s.
        max_s: f64,
        /// The line of the first.
        first_line: u64,
        /// Usable samples.
        usable: usize,
    },
    /// The WebXR server could not start.
    #[error(transparent)]
    Vr(#[from] unibidex_webxr::WebXrError),
    /// The emulated leader arms could not start.
    #[error(transparent)]
    Leader(#[from] DxlError),
    /// A leader input that names no ports.
    #[error("leader input wants leader:EMULATED or leader:LEFT_PORT,RIGHT_PORT, got `{0}`")]
    LeaderSpec(String),
    /// The same port for both leader arms.
    #[error(transparent)]
    SamePort(#[from] SameDevice),
    /// The leader arms could not be opened.
    #[error("opening the leader arms on {left} and {right}")]
    OpenLeader {
        /// The left arm's port.
        left: String,
        /// The right arm's port.
        right: String,
        /// What opening them said.
        #[source]
        source: DxlError,
    },
    /// The leader arms are not in their check pose with their calibration.
    #[error(
        "the leader calibration does not match the arms: hold the arms in the check pose, or run \
         `unibidex leader calibrate --port PORT` again"
    )]
    CheckPose(#[source] DxlError),
    /// A `[leader_haptics.ARM]` table the arm refuses.
    #[error("[leader_haptics.{arm}]")]
    Compensation {
        /// The arm's name.
        arm: &'static str,
        /// What the arm said.
        #[source]
        source: DxlError,
    },
}
