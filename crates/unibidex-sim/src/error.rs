//! Errors of the simulated cell.

use crate::objects::ObjectHandle;

/// What can go wrong building or editing the simulated cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration value is out of range.
    #[error("invalid simulator configuration: {0}")]
    InvalidConfig(String),
    /// A setting is outside its stated range (the key is relative to the `[sim]` table).
    #[error("invalid simulator configuration: {0}")]
    Setting(#[from] unibidex_core::InvalidSetting),
    /// A joint vector is non-finite or outside the joint limits.
    #[error("invalid joint configuration: {0}")]
    InvalidJoints(String),
    /// An object spec is unusable (no parts, bad dimensions, bad mass or friction).
    #[error("invalid object {name:?}: {why}")]
    InvalidObject {
        /// The object's name.
        name: String,
        /// What is wrong.
        why: &'static str,
    },
    /// A pose has non-finite components or a non-unit rotation.
    #[error("invalid pose")]
    InvalidPose,
    /// No object has this handle.
    #[error("unknown object {0:?}")]
    UnknownObject(ObjectHandle),
    /// The physics engine did not build the arm as expected.
    #[error("physics setup failed: {0}")]
    Physics(&'static str),
}
