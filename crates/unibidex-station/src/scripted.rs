//! The built-in scripted operator as a config sets it up.

use crate::config::FileConfig;
use crate::error::ScriptedError;
use crate::input::OpenInput;
use unibidex_core::Modality;
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};

/// The scripted operator for a modality: the config's `[scripted]` settings, follower model,
/// Q_ref set and start configuration; `repeats` times through its motions.
pub fn scripted_operator(
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
    repeats: u32,
) -> Result<ScriptedOperator, ScriptedError> {
    let qref = cfg.qref_set()?;
    let named = qref.named_pairs();
    let sc = scripted_config(cfg, modality, seed, repeats);
    Ok(ScriptedOperator::new(
        sc,
        cfg.follower_model(),
        &named,
        cfg.home(),
    )?)
}

/// The scripted operator's settings for a modality: the device rate and (VR only) the
/// tracking noise of `[scripted]`, and the device frame of `[pipeline.preprocess]`.
pub fn scripted_config(
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
    repeats: u32,
) -> ScriptedConfig {
    let pre = unibidex_pipeline::preprocess::Preprocessor::new(&cfg.pipeline.preprocess, modality);
    ScriptedConfig {
        modality,
        rate_hz: match modality {
            Modality::Vr => cfg.scripted.vr_rate_hz,
            Modality::Lf => cfg.scripted.lf_rate_hz,
        },
        device_to_robot: pre.device_to_robot(),
        noise_m: if modality == Modality::Vr {
            cfg.scripted.noise_m
        } else {
            0.0
        },
        seed,
        repeats,
    }
}

/// A scripted operator as the session's input: its own duration and episode schedule, no
/// haptics, simulated time.
pub fn scripted_input(op: ScriptedOperator) -> OpenInput {
    let d = op.duration();
    let schedule = op.schedule();
    OpenInput {
        device: Box::new(op),
        haptics: Box::new(unibidex_hal::NoHaptics),
        keep: vec![],
        duration_s: Some(d),
        live: false,
        schedule,
    }
}
