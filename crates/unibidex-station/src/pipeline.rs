//! The control pipeline a config and a control law build.

use crate::config::FileConfig;
use crate::error::PipelineBuildError;
use unibidex_core::Modality;
use unibidex_pipeline::{ControllerKind, Pipeline};

/// Builds the pipeline of `controller` for input of `modality` from the config's
/// `[pipeline]`, `[cell]`, Q_ref set and follower model. The naive-lf law, a copy of leader-arm
/// joints, is refused for VR input.
pub fn build_pipeline(
    cfg: &FileConfig,
    controller: ControllerKind,
    modality: Modality,
) -> Result<Pipeline, PipelineBuildError> {
    if controller == ControllerKind::NaiveLf && modality == Modality::Vr {
        return Err(PipelineBuildError::NaiveLfWithVr);
    }
    let mut p = cfg.pipeline.clone();
    p.controller = controller;
    Ok(Pipeline::new(
        &p,
        cfg.follower_model(),
        cfg.qref_set()?,
        &cfg.cell,
        modality,
    )?)
}
