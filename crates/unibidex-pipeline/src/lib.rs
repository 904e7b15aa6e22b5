//! The four modules of the UniBiDex method, as pure stages with no allocation after construction.
//!
//! - [`preprocess`]: Module 1, input preprocessing (validation, spike/stale filtering, One-Euro
//!   smoothing, the virtual base frame).
//! - [`retarget`]: Module 2, relative motion retargeting (`ΔT = T_C0⁻¹ T_C`, `T_des = ΔT T_E0`).
//! - [`control`]: Module 3, bimanual motion control (Eq. (1), the null-space pull toward `Q_ref`,
//!   limits, inter-arm distance, watchdog, PD), and the paper's two baselines.
//! - [`haptics`]: Module 4, haptic feedback (`τ_ext = τ_meas − g(q)`).
//!
//! [`Pipeline`] chains them; one call of [`Pipeline::step`] is one control tick for both arms. VR
//! and leader-arm input go through the same `step`: they differ only in which sample fields the
//! device fills.

pub mod config;
pub mod control;
pub mod haptics;
pub mod pipeline;
pub mod preprocess;
pub mod retarget;

pub use config::{ControllerKind, HapticsEstimator, PipelineConfig};
pub use control::qref::{QRefFile, QRefPair, QRefSet};
pub use pipeline::{CellGeometry, Pipeline};

/// A seeded generator for the unit tests: uniform in [−0.5, 0.5), the same sequence for a seed.
#[cfg(test)]
pub(crate) fn test_rng(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }
}

/// Errors when building a pipeline.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(&'static str),
    /// A setting is outside its stated range (the key is relative to the `[pipeline]` table, or
    /// names the Q_ref pair).
    #[error(transparent)]
    Setting(#[from] unibidex_core::InvalidSetting),
    /// A Q_ref file could not be read.
    #[error("invalid Q_ref file: {0}")]
    QRef(String),
    /// The robot model does not fit the pipeline.
    #[error("robot model: {0}")]
    Model(#[from] unibidex_model::ModelError),
}
