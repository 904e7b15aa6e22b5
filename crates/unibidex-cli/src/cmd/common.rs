//! What several subcommands share: the config file, building the pipeline, inputs and followers.

use anyhow::{Context, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use unibidex_core::{Bimanual, JointVec, Modality};
use unibidex_hal::InputDevice;
use unibidex_model::{Model, Xarm7Options, Xarm7Tip};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};

/// The leader start gate lives in the runtime (every front end gets the same one).
pub use unibidex_runtime::gate::GatedLeader;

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
    pub fn settings(&self) -> anyhow::Result<unibidex_record::video::VideoSettings> {
        use unibidex_record::video::{VideoCodec, VideoSettings};
        let codec = match self.codec.as_deref() {
            None => VideoCodec::H264,
            Some(c) => VideoCodec::from_name(c)
                .ok_or_else(|| anyhow::anyhow!("[video] codec `{c}`: use \"h264\" or \"av1\""))?,
        };
        let mut s = VideoSettings::for_codec(codec);
        if let Some(crf) = self.crf {
            let max = if codec == VideoCodec::H264 { 51 } else { 63 };
            if crf > max {
                bail!("[video] crf {crf} is outside 0..{max} for {}", codec.name());
            }
            s.crf = crf;
        }
        if let Some(p) = &self.preset {
            if p.is_empty() || !p.chars().all(|c| c.is_ascii_alphanumeric()) {
                bail!("[video] preset `{p}` is not a preset name");
            }
            s.preset = p.clone();
        }
        Ok(s)
    }
}

impl FileConfig {
    /// The configured cameras (the simulated cell's defaults when the config has none).
    pub fn camera_configs(&self) -> anyhow::Result<Vec<unibidex_camera::CameraConfig>> {
        match &self.cameras {
            None => Ok(unibidex_camera::CameraConfig::sim_defaults()),
            Some(t) => Ok(unibidex_camera::config::resolve_all(t)?),
        }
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
    /// Reads a config file, or the defaults.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the config file {}", path.display()))?;
        let mut c: FileConfig = super::settings::parse_toml(&text)
            .map_err(|e| anyhow::anyhow!("in the config file {}: {e}", path.display()))?;
        if let Some(q) = &c.qref
            && q.is_relative()
            && let Some(dir) = path.parent()
        {
            c.qref = Some(dir.join(q));
        }
        if let Some(p) = &c.pedal.path
            && p.is_relative()
            && let Some(dir) = path.parent()
        {
            c.pedal.path = Some(dir.join(p));
        }
        if let Some(p) = &c.haptics_identification
            && p.is_relative()
            && let Some(dir) = path.parent()
        {
            c.haptics_identification = Some(dir.join(p));
        }
        for t in [&mut c.leader_haptics.left, &mut c.leader_haptics.right] {
            if let Some(p) = &t.urdf
                && p.is_relative()
                && let Some(dir) = path.parent()
            {
                t.urdf = Some(dir.join(p));
            }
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
        c.validate()
            .with_context(|| format!("in the config file {}", path.display()))?;
        Ok(c)
    }

    /// The Q_ref set.
    pub fn qref_set(&self) -> anyhow::Result<QRefSet> {
        match &self.qref {
            None => Ok(QRefSet::default_xarm7()),
            Some(p) => {
                let t = std::fs::read_to_string(p)
                    .with_context(|| format!("reading the Q_ref file {}", p.display()))?;
                QRefSet::from_toml(&t).with_context(|| format!("in {}", p.display()))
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
}

impl FileConfig {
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
}

/// Builds the pipeline.
pub fn build_pipeline(
    cfg: &FileConfig,
    controller: ControllerKind,
    modality: Modality,
) -> anyhow::Result<Pipeline> {
    if controller == ControllerKind::NaiveLf && modality == Modality::Vr {
        bail!(
            "the naive-lf controller copies leader-arm joints, which VR input does not have: use \
             --controller unibidex or naive-vr, or leader-arm input"
        );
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
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "scripted" => InputSpec::Scripted,
            "vr" => InputSpec::Vr,
            _ => {
                if let Some(f) = s.strip_prefix("replay:") {
                    InputSpec::Replay(PathBuf::from(f))
                } else if let Some(p) = s.strip_prefix("leader:") {
                    InputSpec::Leader(p.to_string())
                } else {
                    return Err(format!(
                        "unknown input `{s}`: use scripted, replay:FILE, vr or leader:EMULATED|LEFT,RIGHT"
                    ));
                }
            }
        })
    }
}

/// The scripted operator for a modality.
pub fn scripted_operator(
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
    repeats: u32,
) -> anyhow::Result<ScriptedOperator> {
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

/// The scripted operator's settings for a modality.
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

/// Opens the named input for a modality (scripted input uses `modality`; others decide it).
pub fn open_input(
    spec: &InputSpec,
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
) -> anyhow::Result<OpenInput> {
    match spec {
        InputSpec::Scripted => Ok(scripted_input(scripted_operator(cfg, modality, seed, 1)?)),
        InputSpec::Replay(path) => {
            let r = unibidex_runtime::replay::ReplayInput::open(path)
                .with_context(|| format!("reading the input log {}", path.display()))?;
            if r.is_empty() {
                bail!("the input log {} has no usable sample", path.display());
            }
            if r.bad_timestamps() > r.len() as u64 {
                bail!(
                    "the input log {} has {} samples with timestamps out of order or outside \
                     [0, {:e}] s (first at line {}) against {} usable: `t` must count seconds \
                     from the start of the log, in order",
                    path.display(),
                    r.bad_timestamps(),
                    unibidex_runtime::replay::MAX_TIMESTAMP_S,
                    r.first_bad_timestamp_line().unwrap_or(0),
                    r.len()
                );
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
        InputSpec::Vr => {
            let (server, input, haptics) = unibidex_webxr::VrServer::start(&cfg.vr)?;
            super::vr::print_pairing(&server, false);
            Ok(OpenInput {
                device: Box::new(input),
                haptics: Box::new(haptics),
                keep: vec![Box::new(server)],
                duration_s: None,
                live: true,
                schedule: vec![],
            })
        }
        InputSpec::Leader(spec) => {
            let leader = if spec == "EMULATED" {
                unibidex_dynamixel::LeaderInput::emulated(seed)?
            } else {
                let Some((l, r)) = spec.split_once(',') else {
                    bail!(
                        "leader input wants leader:EMULATED or leader:LEFT_PORT,RIGHT_PORT, got `{spec}`"
                    );
                };
                super::settings::check_distinct("leader port", l, r)?;
                let calib = cfg
                    .leader_calibration
                    .clone()
                    .unwrap_or_else(default_calibration_file);
                let leader = unibidex_dynamixel::LeaderInput::open(l, r, &calib)
                    .with_context(|| format!("opening the leader arms on {l} and {r}"))?;
                leader.verify_check_pose().context(
                    "the leader calibration does not match the arms: hold the arms in the check \
                     pose, or run `unibidex leader calibrate --port PORT` again",
                )?;
                leader
            };
            let mut leader = leader;
            for arm in unibidex_core::Arm::BOTH {
                leader
                    .set_compensation(arm, &cfg.leader_haptics.arms()[arm])
                    .with_context(|| format!("[leader_haptics.{}]", arm.name()))?;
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
    }
}

/// Where leader calibrations are stored unless the config says otherwise.
pub fn default_calibration_file() -> PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("unibidex").join("leader_calibration.toml")
}

/// What records a session, for its raw log and episodes: a new session id, the controller,
/// the modality and this software's version.
pub fn session_info(
    controller: ControllerKind,
    modality: Modality,
) -> unibidex_record::SessionInfo {
    unibidex_record::SessionInfo::new(
        Some(controller.name().to_string()),
        Some(modality.name().to_string()),
    )
}

/// The valid range of `--duration`, as said in its error message.
const DURATION_RANGE: &str = "a finite number of seconds greater than 0, e.g. 30 or 1.5";

/// Parses `--duration`: a finite number of seconds greater than 0.
pub fn parse_duration(s: &str) -> Result<f64, String> {
    let d: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: use {DURATION_RANGE}"))?;
    if d.is_finite() && d > 0.0 {
        Ok(d)
    } else {
        Err(format!("out of range: use {DURATION_RANGE}"))
    }
}

/// Opens the episode pedal given by `--pedal PATH` (or, when recording, the config's
/// `[pedal] path`), if any. `--pedal` without `--record` is refused.
pub fn open_pedal(
    flag: Option<&Path>,
    cfg: &FileConfig,
    recording: bool,
) -> anyhow::Result<Option<unibidex_record::PedalInput>> {
    if flag.is_some() && !recording {
        bail!("--pedal starts and stops recorded episodes: add --record DIR");
    }
    let Some(path) = flag.or(cfg.pedal.path.as_deref()).filter(|_| recording) else {
        return Ok(None);
    };
    let pedal = unibidex_record::PedalInput::start(path, &cfg.pedal)?;
    eprintln!(
        "recording: pedal {}: {}",
        path.display(),
        cfg.pedal.keys().describe()
    );
    Ok(Some(pedal))
}

/// The recorder's episodes are driven in the record crate (every front end gets the same ones).
pub use unibidex_record::RecordObserver;

/// What a stop by a signal does with the episode being recorded (`--on-interrupt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OnInterrupt {
    /// Save it, as a normal stop does.
    #[default]
    Save,
    /// Discard it.
    Discard,
}

impl From<OnInterrupt> for unibidex_record::OnInterrupt {
    fn from(o: OnInterrupt) -> Self {
        match o {
            OnInterrupt::Save => Self::Save,
            OnInterrupt::Discard => Self::Discard,
        }
    }
}

impl OnInterrupt {
    /// The command that ends the episode in progress (see
    /// [`unibidex_record::OnInterrupt::final_command`]).
    pub fn final_command(self) -> unibidex_record::EpisodeCmd {
        unibidex_record::OnInterrupt::from(self).final_command()
    }
}

impl unibidex_record::FrameFeed for super::cameras::SimFeed {
    fn on_tick(
        &mut self,
        rec: &unibidex_core::CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
        episode_started: bool,
    ) {
        super::cameras::SimFeed::on_tick(self, rec, follower, episode_started);
    }
}
