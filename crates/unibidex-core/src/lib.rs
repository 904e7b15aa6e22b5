//! Shared vocabulary of unibidex.
//!
//! Everything the devices, the control pipeline, the followers and the recorder exchange is defined
//! here, as fixed-size `Copy` types, so that the real-time path never allocates and no crate needs
//! to depend on another crate's internals. This crate does no I/O.

pub mod arm;
pub mod command;
pub mod contact;
pub mod cycle;
pub mod haptic;
pub mod limits;
pub mod mount;
pub mod sample;
pub mod scene;
pub mod setting;
pub mod slot;
pub mod time;

pub use arm::{Arm, Bimanual};
pub use command::{CommandMode, FollowerState, JointCommand};
pub use contact::ContactFeed;
pub use cycle::{ArmRecord, CycleRecord};
pub use haptic::HapticCue;
pub use limits::ArmLimits;
pub use mount::{ArmMount, DEFAULT_MOUNTS};
pub use sample::{ArmSample, Buttons, Modality, Sample};
pub use scene::{MAX_SCENE_BODIES, ScenePose, SceneState};
pub use setting::InvalidSetting;
pub use time::{Nanos, monotonic_now};

/// Degrees of freedom of one follower arm (UFACTORY xArm-7).
pub const DOF: usize = 7;

/// A joint-space vector of one arm.
pub type JointVec = nalgebra::SVector<f64, DOF>;

/// A rigid transform (rotation + translation), in metres.
pub type Pose = nalgebra::Isometry3<f64>;

/// Returns `true` when every component of the pose is finite and the rotation is a unit quaternion
/// within `1e-6`.
pub fn pose_is_valid(p: &Pose) -> bool {
    let q = p.rotation.quaternion();
    p.translation.vector.iter().all(|v| v.is_finite())
        && q.coords.iter().all(|v| v.is_finite())
        && (q.norm() - 1.0).abs() < 1e-6
}
