//! The xArm follower driver.
//!
//! [`XarmArm`] is one controller connection: a command thread (latest-value commands, round-trip
//! statistics, stall detection, status-byte fault detection, reconnection with backoff) and a
//! report thread (joint states from the report socket). [`XarmPair`] joins a left and a right
//! arm behind [`unibidex_hal::BimanualFollower`].

mod arm;
mod client;
mod command_out;
mod command_task;
mod error;
pub mod follower;
mod options;
mod pair;
pub mod point_to_point;
mod report_task;
mod slot;
mod stats;

pub use arm::XarmArm;
pub use client::{Reply, XarmClient};
pub use command_out::{CommandOutStats, FollowerCounts};
pub use error::XarmError;
pub use options::{DEFAULT_COMMAND_PRIORITY, XarmEndpoint, XarmOptions};
pub use pair::XarmPair;
pub use report_task::read_one_report;
pub use slot::SeqSlot;
pub use stats::{DriverStats, LatencyHistogram};
