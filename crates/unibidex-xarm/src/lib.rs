//! UFACTORY xArm driver (TCP command and report sockets) and a protocol-faithful controller
//! emulator.
//!
//! * [`codec`]: the wire formats (command frames with the 0x0002 → 0x0003 protocol switch and
//!   TID wrap-around, typed registers, report frames of 30000–30003, gripper RTU frames), with
//!   no I/O; property-tested to never panic.
//! * [`driver`]: a follower connection to one arm ([`XarmArm`]) and the bimanual pair
//!   ([`XarmPair`], a [`unibidex_hal::BimanualFollower`]). The control loop's calls only touch
//!   atomics; a command thread sends the latest command (mode 4 `vc_set_joint_velocity` with the
//!   `duration` deadman, or mode 1 `set_servo_angle_j`), measures round trips (p50/p99), logs
//!   stalls, latches controller errors and warnings until [`XarmArm::clear_fault`], and
//!   reconnects with backoff; a report thread reads joint states.
//! * [`emulator`]: a controller emulator serving the command socket and the four report sockets
//!   at their real rates and layouts, on any bind address, backed by [`emulator::sim_arm`]: a
//!   compact simulated xArm-7 (joint integrator at the real speed limit, π rad/s; position
//!   limits, states and modes, error 23 on a joint-limit violation, error 24 on a servo step
//!   above [`emulator::sim_arm::MAX_SERVO_STEP_RAD`], gravity torques and the TCP pose from
//!   `unibidex-model`, and the xArm Gripper on the tool RS485 bus).
//! * [`codec`]: the wire format and the protocol's constants (registers, motion states and
//!   modes, error codes).
//!
//! ```no_run
//! use unibidex_xarm::{XarmOptions, XarmPair};
//! let left: std::net::IpAddr = "192.168.1.208".parse().unwrap();
//! let right: std::net::IpAddr = "192.168.1.209".parse().unwrap();
//! let pair = XarmPair::connect(left, right, &XarmOptions::default())?;
//! # Ok::<(), unibidex_xarm::XarmError>(())
//! ```

#![warn(missing_docs)]

pub mod codec;
pub mod driver;
pub mod emulator;

pub use codec::CodecError;
pub use driver::{XarmArm, XarmEndpoint, XarmError, XarmOptions, XarmPair};
