//! A virtual Dynamixel bus: servos with real control tables (XL330-M288, XM430-W350), a GELLO
//! arm moved by an emulated operator, the bus timing of the configured baud rate, and fault
//! injection. Runs in-process ([`EmulatedTransport`]) or on a pseudo-terminal ([`PtyPort`]).
//!
//! What the emulated servos do with each Protocol 2.0 instruction (ROBOTIS e-Manual):
//!
//! | instruction | emulated |
//! |---|---|
//! | Ping 0x01 (also broadcast) | model number and firmware |
//! | Read 0x02, Write 0x03 | the model's control table: read-only fields, EEPROM locked while the torque is on, whole fields only, range checks; past the table's end Access Error 0x07 |
//! | Reg Write 0x04, Action 0x05 | the write is checked, held (Registered Instruction = 1) and applied at Action; Action without one is Instruction Error 0x02 |
//! | Factory Reset 0x06 | option 0xFF everything (ID 1, 57 600 bps), 0x01 all but the ID, 0x02 all but ID and baud rate; other options Data Range Error 0x04; a broadcast 0xFF is not executed; the status comes from the old ID at the old baud rate |
//! | Reboot 0x08 | power cycle: RAM back to defaults, position within one turn |
//! | Clear 0x10 | option 0x01 (multi-turn): Present Position within one turn, Goal Position moved by the same turns; Result Fail 0x01 while moving; other options Instruction Error 0x02 |
//! | Sync Read 0x82, Bulk Read 0x92 | one status packet per servo, in order |
//! | Fast Sync Read 0x8A, Fast Bulk Read 0x9A | one packet from 0xFE, `[ERR ID DATA CRC]` per servo |
//! | Sync Write 0x83, Bulk Write 0x93 | applied with the Write rules (no status, as on the bus) |
//! | Control Table Backup 0x20, anything else | Instruction Error 0x02 |
//!
//! Indirect addressing follows each model's table: XL330-M288 Indirect Address 1–20 at 168–206
//! with Indirect Data 1–20 at 208–227; XM430-W350 Indirect Address 1–28 at 168–222 with Data at
//! 224–251, and 29–56 at 578–632 with Data at 634–661. Position moves (modes 3, 4, 5) follow the
//! velocity-based or time-based profile (Profile Velocity, Profile Acceleration, Drive Mode bit
//! 2), within the Velocity Limit and the model's no-load speed (XL330-M288 103 rpm at 5 V, so a
//! full turn at the factory profile takes about 0.6 s; XM430-W350 46 rpm at 12 V, 1.3 s).
//! Velocity mode ramps to Goal Velocity; PWM mode turns at the duty times the no-load speed. In
//! current mode the shaft follows the emulated operator's hand (the leader is held; the current
//! is what the hand feels). When the operator lets go ([`Motion::Released`]), a GELLO arm moves
//! under its own gravity and the servos' current instead ([`gravity`]).

pub mod engine;
pub mod gravity;
pub mod motion;
pub mod pty;
pub mod servo;
pub mod transport;

pub use engine::{ArmBuild, BusEmulator, EmulatorHandle, Faults, Reply};
pub use gravity::LeaderGravity;
pub use motion::{ArmFrame, LiveArm, Motion};
pub use pty::PtyPort;
pub use servo::{EmulatedServo, Mounting, Shaft};
pub use transport::EmulatedTransport;
