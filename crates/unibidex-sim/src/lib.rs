//! The simulated bimanual xArm-7 cell (rapier3d physics) behind the follower trait.
//!
//! [`SimCell`] puts two xArm-7 arms (reduced-coordinate multibodies with the real link masses and
//! inertias, a parallel-jaw gripper each), a table and any number of rigid objects into one
//! rapier world, and implements [`unibidex_hal::BimanualFollower`]: joint velocity (xArm mode 4),
//! servo joint (mode 1) and hold commands with the real arm's speed and position limits, and
//! joint positions, velocities and torques (gravity + dynamics + contact + seeded noise) back.
//!
//! ```no_run
//! use unibidex_core::{Arm, Bimanual, FollowerState, JointCommand};
//! use unibidex_hal::BimanualFollower;
//! use unibidex_sim::{SimCell, SimConfig};
//!
//! let mut cell = SimCell::new(SimConfig::default())?;
//! let mut state = Bimanual::<FollowerState>::default();
//! let mut cmd = Bimanual::splat(JointCommand::default());
//! cmd.left.velocity[0] = 0.2;
//! for _ in 0..250 {
//!     cell.command(&cmd)?;
//!     cell.advance(0.004);
//!     cell.read(&mut state)?;
//! }
//! println!("left tool at {}", cell.tool_pose(Arm::Left).translation.vector);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Real-time notes: `read` and `command` are allocation-free; `advance` runs the physics engine,
//! which manages its own scratch memory.

mod arm;
mod cell;
mod config;
mod convert;
mod error;
mod noise;
mod objects;
mod servo;
pub mod spec;
mod tags;

pub use arm::arm_model;
pub use cell::{ContactReport, SimCell, SimCounters, at};
pub use config::{
    DEFAULT_HOME, GripperConfig, MountConfig, NoiseConfig, PhysicsConfig, ServoConfig, SimConfig,
    TableConfig,
};
pub use error::SimError;
pub use objects::{ObjectHandle, ObjectInfo, ObjectSpec, Part, Shape};
pub use servo::{ClampReport, Servo, ServoLimits};
