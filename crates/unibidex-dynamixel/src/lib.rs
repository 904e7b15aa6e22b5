//! Dynamixel Protocol 2.0 codec and bus, GELLO leader arms, and a servo-bus emulator.
//!
//! * [`packet`] and [`crc`]: the wire format, no I/O.
//! * [`transport`], [`serial`], [`bus`]: talking to servos over a serial port (or any
//!   [`transport::Transport`], such as the emulator).
//! * [`emulator`]: virtual servos (XL330-M288, XM430-W350) on a pty or in-process.

pub mod bus;
pub mod control_table;
pub mod crc;
pub mod error;
pub mod packet;
pub mod serial;
pub mod transport;

pub use bus::{Bus, BusConfig, PingInfo};
pub use error::DxlError;
pub use transport::Transport;
