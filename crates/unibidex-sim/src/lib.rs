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
//! # The cell
//!
//! - **World frame**: z up, gravity `(0, 0, −9.81)` m/s². The table top is the plane
//!   `z = table.height` (default 0, spanning x 0.12…0.95 m, y ±0.8 m); the arm bases stand on it.
//! - **Mounts** ([`SimConfig::mounts`]): position and yaw per arm; default left at
//!   `(0, +0.30, 0)`, right at `(0, −0.30, 0)`, both facing +x. [`SimCell::base_pose`] gives them.
//! - **Arms**: built from `unibidex_model::Model::xarm7` (joint placements with the literal 1.5708
//!   rpy, link masses, COMs and inertias, joint limits) as rapier reduced-coordinate multibodies,
//!   plus capsule colliders per link; self-collisions are off, arm–arm, arm–table and
//!   arm–object contacts are on. Mechanical stops sit 2 mrad past each position limit.
//! - **Gripper**: a body on the flange and two prismatic finger pads (stroke 85 mm), together
//!   the model's xArm Gripper payload (0.69156 kg at its COM). `JointCommand::gripper` 0..1 closes
//!   them at up to 0.15 m/s with at most 40 N per finger; [`unibidex_core::FollowerState::gripper`] reports the
//!   closure `1 − gap / stroke`. The TCP ([`SimCell::tool_pose`]) is 0.172 m along flange z.
//! - **Controller** (per arm, per physics step): the command mode produces a joint reference —
//!   mode 4 integrates the velocity command, mode 1 follows the servo target, hold decelerates
//!   to a stop — limited to the speed limit (π rad/s), an acceleration limit (20 rad/s²), and
//!   braking in time for the position limits. An implicit PD servo (rapier joint springs and
//!   damping) holds the reference, with the model's gravity torque g(q) and `kd · v_ref` as
//!   feed-forward; the reference never leads the arm by more than `effort / kp` (the servo's
//!   torque authority).
//! - **Measurements** ([`unibidex_hal::BimanualFollower::read`]): joint positions, velocities and the torque the
//!   servo applies, `g(q) + kd·v_ref + kp (q_ref − q) − kd q̇` — so a still arm reports ≈ g(q) and a
//!   contact force `f` at the tool adds `−Jᵀ f` — plus seeded Gaussian noise ([`NoiseConfig`]).
//! - **Physics**: 2 ms steps (`ceil(dt / 2 ms)` per `advance(dt)`), one rapier solver pass per
//!   step, 200 Hz contact stiffness, millimetre contact slop. Single-threaded and seeded: on a
//!   given build and machine, the same config, seed and command sequence give bit-identical
//!   states. (rapier's `enhanced-determinism` feature, for identical results across platforms,
//!   is left off: it would switch every crate's nalgebra maths to `libm` by feature
//!   unification.)
//! - **World API** for scenes: [`SimCell::add_object`] (boxes, cylinders — colliding as
//!   16-sided prisms —, balls; dynamic items or fixed multi-part fixtures),
//!   [`SimCell::object_pose`], [`SimCell::set_object_pose`], [`SimCell::objects`],
//!   [`SimCell::reset_joints`], [`SimCell::held_object`],
//!   [`SimCell::contacts`] (inter-arm and arm–environment contact counts), [`SimCell::time`],
//!   [`SimCell::set_flange_force`] (a known external force, for haptics tests).
//!
//! Real-time notes: `read` and `command` are allocation-free (tested); `advance` runs the
//! physics engine, which manages its own scratch memory.

mod arm;
mod cell;
mod config;
mod convert;
mod error;
mod noise;
mod objects;
pub mod scene;
mod servo;
pub mod spec;
mod tags;

pub use arm::arm_model;
pub use cell::{ContactReport, SimCell, SimCounters, SimOutput, at};
pub use config::{
    DEFAULT_HOME, GripperConfig, MountConfig, NoiseConfig, PhysicsConfig, ServoConfig, SimConfig,
    TableConfig,
};
pub use error::SimError;
pub use objects::{ObjectHandle, ObjectInfo, ObjectSpec, Part, Shape};
pub use servo::{ClampReport, Servo, ServoLimits};
