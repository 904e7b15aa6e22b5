//! Dynamixel Protocol 2.0 codec and bus, GELLO leader arms, and a servo-bus emulator.
//!
//! * [`packet`] and [`crc`]: the wire format, no I/O.
//! * [`transport`], [`serial`], [`bus`]: talking to servos over a serial port (or any
//!   [`transport::Transport`], such as the emulator).
//! * [`emulator`]: virtual servos (XL330-M288, XM430-W350) on a pty or in-process.
//! * [`calib`]: GELLO offsets and signs from two known poses, stored per adapter.
//! * [`leader`]: two GELLO arms as an `InputDevice` (one reader thread per arm, lock-free
//!   [`slot`]s), [`haptic`] goal currents as a `HapticOutput` with the leader's own
//!   [`compensation`] (gravity, damping, limits), and the [`engage`] start gate.

// Joint loops index several fixed-size arrays at once; an index reads clearer there.
#![allow(clippy::needless_range_loop)]

pub mod bus;
pub mod calib;
pub mod compensation;
pub mod control_table;
pub mod crc;
pub mod emulator;
pub mod engage;
pub mod error;
pub mod haptic;
pub mod leader;
pub mod packet;
pub mod serial;
pub mod slot;
pub mod transport;

pub use bus::{Bus, BusConfig, PingInfo};
pub use calib::{Calibration, CalibrationFile};
pub use compensation::{LeaderCompensation, LeaderHapticsFile};
pub use engage::{EngageGate, GateOutput};
pub use error::DxlError;
pub use haptic::LeaderHaptics;
pub use leader::{HapticMode, LeaderInput, LeaderOptions};
pub use transport::Transport;
