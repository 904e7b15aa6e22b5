//! The input devices a session reads ([`InputSpec`]) and opening them ([`open_input`]): leader
//! arms always behind the start gate ([`GatedLeader`]), so every front end engages them the same
//! way.

use crate::config::FileConfig;
use crate::error::{InputError, SameDevice, UnknownInput};
use crate::scripted::{scripted_input, scripted_operator};
use std::path::PathBuf;
use unibidex_core::Modality;
use unibidex_hal::InputDevice;
use unibidex_runtime::gate::GatedLeader;

/// The input source named on the command line.
#[derive(Debug, Clone, PartialEq)]
pub enum InputSpec {
    /// The built-in scripted operator.
    Scripted,
    /// A JSON-lines input log.
    Replay(PathBuf),
    /// The WebXR page (Meta Quest 3).
    Vr,
    /// GELLO leader arms: `EMULATED`, or `LEFT_PORT,RIGHT_PORT`.
    Leader(String),
}

impl std::str::FromStr for InputSpec {
    type Err = UnknownInput;
    fn from_str(s: &str) -> Result<Self, UnknownInput> {
        Ok(match s {
            "scripted" => InputSpec::Scripted,
            "vr" => InputSpec::Vr,
            _ => {
                if let Some(f) = s.strip_prefix("replay:") {
                    InputSpec::Replay(PathBuf::from(f))
                } else if let Some(p) = s.strip_prefix("leader:") {
                    InputSpec::Leader(p.to_string())
                } else {
                    return Err(UnknownInput(s.to_string()));
                }
            }
        })
    }
}

/// An input device that owns what keeps it alive (a server, reader threads).
pub struct OpenInput {
    /// The device.
    pub device: Box<dyn InputDevice>,
    /// Haptic output paired with the device, if any.
    pub haptics: Box<dyn unibidex_hal::HapticOutput>,
    /// Whatever must live as long as the device.
    pub keep: Vec<Box<dyn std::any::Any>>,
    /// Length of the input if it is finite (scripted, replayed), s.
    pub duration_s: Option<f64>,
    /// Whether the device needs wall-clock time.
    pub live: bool,
    /// For a scripted operator: its motions as `(start s, end s, name)` (one episode each when
    /// recording).
    pub schedule: Vec<(f64, f64, &'static str)>,
}

impl OpenInput {
    /// The WebXR server behind VR input (for its pairing links), if this is VR input.
    pub fn vr_server(&self) -> Option<&unibidex_webxr::VrServer> {
        self.keep.iter().find_map(|k| k.downcast_ref())
    }
}

/// Opens the named input for a modality (scripted input uses `modality`; others decide it).
/// `seed` seeds the scripted operator and the emulated leader arms.
pub fn open_input(
    spec: &InputSpec,
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
) -> Result<OpenInput, InputError> {
    match spec {
        InputSpec::Scripted => Ok(scripted_input(scripted_operator(cfg, modality, seed, 1)?)),
        InputSpec::Replay(path) => open_log(path),
        InputSpec::Vr => {
            let (server, input, haptics) = unibidex_webxr::VrServer::start(&cfg.vr)?;
            Ok(OpenInput {
                device: Box::new(input),
                haptics: Box::new(haptics),
                keep: vec![Box::new(server)],
                duration_s: None,
                live: true,
                schedule: vec![],
            })
        }
        InputSpec::Leader(spec) => open_leader(spec, cfg, seed),
    }
}

/// A JSON-lines input log, refused if it has no usable sample or more samples with bad
/// timestamps than good ones.
fn open_log(path: &std::path::Path) -> Result<OpenInput, InputError> {
    let r = unibidex_runtime::replay::ReplayInput::open(path).map_err(|source| {
        InputError::ReadLog {
            path: path.to_path_buf(),
            source,
        }
    })?;
    if r.is_empty() {
        return Err(InputError::EmptyLog {
            path: path.to_path_buf(),
        });
    }
    if r.bad_timestamps() > r.len() as u64 {
        return Err(InputError::BadTimestamps {
            path: path.to_path_buf(),
            bad: r.bad_timestamps(),
            max_s: unibidex_runtime::replay::MAX_TIMESTAMP_S,
            first_line: r.first_bad_timestamp_line().unwrap_or(0),
            usable: r.len(),
        });
    }
    if r.parse_errors() > 0 {
        tracing::warn!(
            lines = r.parse_errors(),
            "input log: skipped lines that do not parse"
        );
    }
    if r.bad_timestamps() > 0 {
        tracing::warn!(
            samples = r.bad_timestamps(),
            first_line = r.first_bad_timestamp_line().unwrap_or(0),
            "input log: skipped samples whose timestamp is out of order or out of range"
        );
    }

    let d = r.duration();
    Ok(OpenInput {
        device: Box::new(r),
        haptics: Box::new(unibidex_hal::NoHaptics),
        keep: vec![],
        duration_s: Some(d + 0.5),
        live: false,
        schedule: vec![],
    })
}

/// GELLO leader arms (`EMULATED`, or `LEFT_PORT,RIGHT_PORT` with the config's calibration,
/// checked against the check pose), with the config's `[leader_haptics.ARM]` compensation and
/// behind the start gate of `engage_threshold_rad`.
fn open_leader(spec: &str, cfg: &FileConfig, seed: u64) -> Result<OpenInput, InputError> {
    let mut leader = if spec == "EMULATED" {
        unibidex_dynamixel::LeaderInput::emulated(seed)?
    } else {
        let Some((l, r)) = spec.split_once(',') else {
            return Err(InputError::LeaderSpec(spec.to_string()));
        };
        check_distinct("leader port", l, r)?;
        let calib = cfg
            .leader_calibration
            .clone()
            .unwrap_or_else(default_calibration_file);
        let leader = unibidex_dynamixel::LeaderInput::open(l, r, &calib).map_err(|source| {
            InputError::OpenLeader {
                left: l.to_string(),
                right: r.to_string(),
                source,
            }
        })?;
        leader.verify_check_pose().map_err(InputError::CheckPose)?;
        leader
    };
    for arm in unibidex_core::Arm::BOTH {
        leader
            .set_compensation(arm, &cfg.leader_haptics.arms()[arm])
            .map_err(|source| InputError::Compensation {
                arm: arm.name(),
                source,
            })?;
    }
    let haptics = leader.haptics(unibidex_dynamixel::HapticMode::Current);
    Ok(OpenInput {
        device: Box::new(GatedLeader::new(leader, cfg.engage_threshold_rad)),
        haptics: Box::new(haptics),
        keep: vec![],
        duration_s: None,
        live: true,
        schedule: vec![],
    })
}

/// Where leader calibrations are stored unless the config says otherwise:
/// `$XDG_CONFIG_HOME/unibidex/leader_calibration.toml`, else under `~/.config`.
pub fn default_calibration_file() -> PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("unibidex").join("leader_calibration.toml")
}

/// Refuses the same device for both arms (`--left-ip A --right-ip A`, `leader:P,P`).
pub fn check_distinct(what: &str, left: &str, right: &str) -> Result<(), SameDevice> {
    if left == right {
        return Err(SameDevice {
            what: what.to_string(),
            device: left.to_string(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_names_parse_and_unknown_ones_say_what_to_use() {
        assert_eq!("scripted".parse(), Ok(InputSpec::Scripted));
        assert_eq!("vr".parse(), Ok(InputSpec::Vr));
        assert_eq!(
            "replay:a.jsonl".parse(),
            Ok(InputSpec::Replay(PathBuf::from("a.jsonl")))
        );
        assert_eq!(
            "leader:/dev/a,/dev/b".parse(),
            Ok(InputSpec::Leader("/dev/a,/dev/b".into()))
        );
        let e = "quest".parse::<InputSpec>().unwrap_err().to_string();
        assert!(e.contains("unknown input `quest`"), "{e}");
    }

    #[test]
    fn one_port_for_both_leader_arms_is_refused() {
        let Err(e) = open_input(
            &InputSpec::Leader("/dev/x,/dev/x".into()),
            &FileConfig::default(),
            Modality::Lf,
            0,
        ) else {
            panic!("the same port twice was accepted");
        };
        assert_eq!(
            e.to_string(),
            "both arms are given the same leader port (/dev/x): each arm needs its own"
        );
    }
}
