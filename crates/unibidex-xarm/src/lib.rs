//! UFACTORY xArm driver (TCP command and report sockets) and a protocol-faithful controller
//! emulator.
//!
//! * [`codec`]: the wire formats (command frames, typed registers, report frames, gripper RTU
//!   frames), without I/O.
//! * [`sim_arm`]: a compact simulated xArm-7 (joint integrator, limits, states, modes, error
//!   codes) that backs the emulator.
//! * [`emulator`]: a controller emulator serving the command socket and the four report sockets.
//! * [`driver`]: a follower connection to one arm ([`XarmArm`]) and the bimanual pair
//!   ([`XarmPair`], a [`unibidex_hal::BimanualFollower`]).

#![warn(missing_docs)]

pub mod codec;
pub mod driver;
pub mod emulator;
pub mod sim_arm;

pub use codec::CodecError;
pub use driver::{XarmArm, XarmEndpoint, XarmError, XarmOptions, XarmPair};
