//! The config file (`--config FILE`): its tables, reading it, and what it resolves to.

use crate::error::{ConfigError, QRefError, VideoError};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use unibidex_core::{Bimanual, JointVec};
use unibidex_model::{Model, Xarm7Options, Xarm7Tip};
use unibidex_pipeline::{CellGeometry, ControllerKind, PipelineConfig, QRefSet};

/// The scripted operator's settings in the config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScriptedSettings {
    /// VR device rate, Hz.
    pub vr_rate_hz: f64,
    /// Leader-arm device rate, Hz.
    pub lf_rate_hz: f64,
    /// VR tracking noise, m (standard deviation).
    pub noise_m: f64,
}

impl Default for ScriptedSettings {
    fn default() -> Self {
        Self {
            vr_rate_hz: 90.0,
            lf_rate_hz: 500.0,
            noise_m: 0.0005,
        }
    }
}

/// The whole config file (`--config FILE`); every table is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    /// The control pipeline.
    pub pipeline: PipelineConfig,
    /// Where the arms stand (also moves the simulated arms' mounts).
    pub cell: CellGeometry,
    /// The simulated cell.
    pub sim: unibidex_sim::SimConfig,
    /// The WebXR server.
    pub vr: unibidex_webxr::VrConfig,
    /// A Q_ref file (default: the shipped set for the dual-xArm7 cell).
    pub qref: Option<PathBuf>,
    /// The scripted operator.
    pub scripted: ScriptedSettings,
    /// The followers carry the xArm Gripper: control its TCP and model its mass.
    pub gripper: bool,
    /// Leader-arm calibration file (default: `~/.config/unibidex/leader_calibration.toml`).
    pub leader_calibration: Option<PathBuf>,
    /// Friction identification of the followers (`unibidex haptics identify`), loaded into the
    /// haptics estimator of each arm (absent: the `[pipeline.haptics]` friction and offsets).
    pub haptics_identification: Option<PathBuf>,
    /// Leader arms engage only within this joint distance of the followers, rad.
    pub engage_threshold_rad: f64,
    /// What each leader arm renders (`[leader_haptics.left]`, `[leader_haptics.right]`: gravity
    /// compensation of the leader itself, off by default; damping, contact scale, current bound,
    /// joint-limit margin, the leader's URDF).
    pub leader_haptics: unibidex_dynamixel::LeaderHapticsFile,
    /// A foot pedal for recorded episodes (`[pedal]`: `path`, `toggle`, `discard`, `next`,
    /// `debounce_ms`, `grab`).
    pub pedal: unibidex_record::PedalConfig,
    /// Cameras, one `[[cameras]]` table each (absent: the simulated cell's default scene and
    /// wrist cameras; `cameras = []`: none).
    pub cameras: Option<Vec<unibidex_camera::config::CameraToml>>,
    /// How camera videos are encoded (`[video]`: `codec` = "h264" or "av1", `crf`, `preset`).
    pub video: VideoToml,
    /// How a real-time session's control thread runs (`[loop]`: `priority`, `cpu`,
    /// `lock_memory`).
    #[serde(rename = "loop")]
    pub loop_settings: unibidex_runtime::rt::LoopSettings,
}

/// The `[video]` table.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VideoToml {
    /// `h264` (default) or `av1`.
    pub codec: Option<String>,
    /// Constant rate factor (default 23 for h264, 30 for av1).
    pub crf: Option<u32>,
    /// Encoder preset (default `superfast` for h264, `12` for av1).
    pub preset: Option<String>,
}

impl VideoToml {
    /// The encoder settings.
    pub fn settings(&self) -> Result<unibidex_record::video::VideoSettings, VideoError> {
        use unibidex_record::video::{VideoCodec, VideoSettings};
        let codec = match self.codec.as_deref() {
            None => VideoCodec::H264,
            Some(c) => VideoCodec::from_name(c).ok_or_else(|| VideoError::Codec(c.to_string()))?,
        };
        let mut s = VideoSettings::for_codec(codec);
        if let Some(crf) = self.crf {
            let max = if codec == VideoCodec::H264 { 51 } else { 63 };
            if crf > max {
                return Err(VideoError::Crf {
                    crf,
                    max,
                    codec: codec.name(),
                });
            }
            s.crf = crf;
        }
        if let Some(p) = &self.preset {
            if p.is_empty() || !p.chars().all(|c| c.is_ascii_alphanumeric()) {
                return Err(VideoError::Preset(p.clone()));
            }
            s.preset = p.clone();
        }
        Ok(s)
    }
}

impl Default for FileConfig {
    fn default() -> Self {
        Self {
            pipeline: PipelineConfig::default(),
            cell: CellGeometry::default(),
            sim: unibidex_sim::SimConfig {
                // Start in the first Q_ref pair ("ready": grippers pointing down, 0.2 m above
                // the table).
                home: {
                    let q = QRefSet::default_xarm7();
                    let (l, r) = q.pair(0);
                    Bimanual::new((*l).into(), (*r).into())
                },
                ..unibidex_sim::SimConfig::default()
            },
            vr: unibidex_webxr::VrConfig::default(),
            gripper: true,
            qref: None,
            scripted: ScriptedSettings::default(),
            leader_calibration: None,
            haptics_identification: None,
            engage_threshold_rad: 0.2,
            leader_haptics: unibidex_dynamixel::LeaderHapticsFile::default(),
            pedal: unibidex_record::PedalConfig::default(),
            cameras: None,
            video: VideoToml::default(),
            loop_settings: unibidex_runtime::rt::LoopSettings::default(),
        }
    }
}

impl FileConfig {
    /// Reads a config file, or the defaults. Paths in the file are taken relative to the file's
    /// directory; the whole file is validated ([`FileConfig::validate`]) before it is returned.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut c: FileConfig =
            crate::toml_text::parse_toml(&text).map_err(|message| ConfigError::Parse {
                path: path.to_path_buf(),
                message,
            })?;
        if let Some(dir) = path.parent() {
            c.resolve_paths(dir);
        }
        // A [sim] table without `home` keeps the default start configuration (the first Q_ref
        // pair), not the simulator crate's own default.
        if let Ok(t) = text.parse::<toml::Table>()
            && !t
                .get("sim")
                .and_then(toml::Value::as_table)
                .is_some_and(|s| s.contains_key("home"))
        {
            c.sim.home = Self::default().sim.home;
        }
        c.validate().map_err(|source| ConfigError::Invalid {
            path: path.to_path_buf(),
            source: Box::new(source),
        })?;
        Ok(c)
    }

    /// Takes the file's relative paths (Q_ref, pedal, haptics identification, leader URDFs)
    /// relative to `dir`, the config file's directory.
    fn resolve_paths(&mut self, dir: &Path) {
        let relative_to_dir = |p: &mut Option<PathBuf>| {
            if let Some(q) = p
                && q.is_relative()
            {
                *p = Some(dir.join(&*q));
            }
        };
        relative_to_dir(&mut self.qref);
        relative_to_dir(&mut self.pedal.path);
        relative_to_dir(&mut self.haptics_identification);
        for t in [
            &mut self.leader_haptics.left,
            &mut self.leader_haptics.right,
        ] {
            relative_to_dir(&mut t.urdf);
        }
    }

    /// The Q_ref set.
    pub fn qref_set(&self) -> Result<QRefSet, QRefError> {
        match &self.qref {
            None => Ok(QRefSet::default_xarm7()),
            Some(p) => {
                let t = std::fs::read_to_string(p).map_err(|source| QRefError::Read {
                    path: p.clone(),
                    source,
                })?;
                QRefSet::from_toml(&t).map_err(|source| QRefError::Parse {
                    path: p.clone(),
                    source,
                })
            }
        }
    }

    /// The simulated cell config with the mounts taken from `[cell]`.
    pub fn sim_config(&self, seed: u64) -> unibidex_sim::SimConfig {
        let mut s = self.sim.with_mounts(&self.cell.mounts());
        s.seed = seed;
        s.gripper.enabled = self.gripper;
        s
    }

    /// The configuration the arms start in.
    pub fn home(&self) -> Bimanual<JointVec> {
        self.sim.home.map(JointVec::from)
    }

    /// The follower model: the xArm-7, with the gripper's TCP as the tool and its mass as a payload
    /// when the gripper is mounted (the default), else the flange.
    pub fn follower_model(&self) -> Model {
        Model::xarm7(&Xarm7Options {
            tip: if self.gripper {
                Xarm7Tip::Tcp
            } else {
                Xarm7Tip::Flange
            },
            gripper_payload: self.gripper,
        })
    }

    /// The configured cameras (the simulated cell's defaults when the config has none).
    pub fn camera_configs(
        &self,
    ) -> Result<Vec<unibidex_camera::CameraConfig>, unibidex_camera::CameraError> {
        match &self.cameras {
            None => Ok(unibidex_camera::CameraConfig::sim_defaults()),
            Some(t) => unibidex_camera::config::resolve_all(t),
        }
    }

    /// The control law: the `--controller` flag if given, else the file's
    /// `pipeline.controller` (default `unibidex`).
    pub fn controller(&self, flag: Option<ControllerKind>) -> ControllerKind {
        flag.unwrap_or(self.pipeline.controller)
    }

    /// The random seed: the `--seed` flag if given, else the file's `sim.seed` (default 0).
    pub fn seed(&self, flag: Option<u64>) -> u64 {
        flag.unwrap_or(self.sim.seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("unibidex-station-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let f = dir.join("config.toml");
        std::fs::write(&f, text).expect("write");
        f
    }

    #[test]
    fn relative_paths_are_taken_from_the_file_s_directory() {
        let f = write("paths", "haptics_identification = \"friction.toml\"\n");
        let c = FileConfig::load(Some(&f)).expect("load");
        let dir = f.parent().expect("dir");
        assert_eq!(
            c.haptics_identification.as_deref(),
            Some(dir.join("friction.toml").as_path())
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let f = write("bad", "engage_threshold_rad = 9.0\n");
        let e = FileConfig::load(Some(&f)).expect_err("out of range");
        let line = format!("{e}: {}", std::error::Error::source(&e).expect("cause"));
        assert!(line.starts_with("in the config file "), "{line}");
        assert!(line.contains("engage_threshold_rad = 9"), "{line}");
        let f = write("unknown", "no_such_key = 1\n");
        let e = FileConfig::load(Some(&f))
            .expect_err("unknown key")
            .to_string();
        assert!(e.contains("line 1, column 1"), "{e}");
        for f in ["bad", "unknown"] {
            let _ = std::fs::remove_dir_all(write(f, "").parent().expect("dir"));
        }
    }
}
