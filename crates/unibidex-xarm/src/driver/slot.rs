//! The latest-value slot the driver threads and the control loop share (from `unibidex-core`).

pub use unibidex_core::slot::SeqSlot;
