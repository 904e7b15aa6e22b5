//! A virtual Dynamixel bus: servos with real control tables (XL330-M288, XM430-W350), a GELLO
//! arm moved by an emulated operator, the bus timing of the configured baud rate, and fault
//! injection. Runs in-process ([`EmulatedTransport`]) or on a pseudo-terminal ([`PtyPort`]).

pub mod engine;
pub mod motion;
pub mod pty;
pub mod servo;
pub mod transport;

pub use engine::{ArmBuild, BusEmulator, EmulatorHandle, Faults, Reply};
pub use motion::{ArmFrame, Motion};
pub use pty::PtyPort;
pub use servo::{EmulatedServo, Mounting, Shaft};
pub use transport::EmulatedTransport;
