//! `unibidex haptics`: identification of the followers' joint friction and torque offsets for the
//! external-torque estimator, and loading a stored identification into a session.
//!
//! `haptics identify` sweeps each follower in free space (every joint both ways on its own
//! frequency, up to about 1 rad/s on the large joints), runs the haptics estimator on it without
//! friction, and fits per joint `F_c tanh(q̇ / v_s) + F_v q̇ + c` to what the estimator reports
//! there (nothing touches the arm, so all of it is unmodelled torque). The result goes into an
//! identification file keyed by arm (`sim/left`, `sim/right`), like the leader calibration file
//! is keyed by adapter; the config key `haptics_identification = "FILE"` makes every session
//! load it into the estimator (absent: the `[pipeline.haptics]` friction and offsets).
//!
//! On a real xArm the estimator's measured torque is the controller's joint torque report: the
//! `joint torque` field of the 30001–30003 reports (offset 59, seven f32 N·m; the same as
//! `get_joints_torque`, register 55), or the `estimated joint torque` of the 30000 real-time report
//! (offset 228). Both are the controller's estimates from the motor currents, already in N·m at
//! the joint, so `torque_scale` stays 1 and the identification supplies `torque_offset` and the
//! friction. They are torques only while `report_tau_or_i` is 0 (the default); with 1 the same
//! fields carry currents in A, which the estimator would misread (no torque constant is
//! documented for the xArm's joints): the arm must report torques. `--xarm LEFT_IP,RIGHT_IP`
//! sweeps two xArms (real, or `unibidex xarm-emulator`) instead of the simulated cell
//! ([`super::haptics_xarm`]).

use anyhow::Context;
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use unibidex_core::{Arm, Bimanual, ContactFeed};
use unibidex_eval::haptics::{DT, drive, sweep};
use unibidex_pipeline::Pipeline;
use unibidex_pipeline::haptics::Haptics;
use unibidex_pipeline::haptics::friction::Friction;
use unibidex_pipeline::haptics::identify::{PayloadFit, PayloadIdentifier, flange_jacobian};
use unibidex_pipeline::haptics::store::{ArmIdentification, IdentificationFile};

use unibidex_core::Modality;
use unibidex_runtime::haptics_check::{CONTACT_N, EstimatorReport, FREE_N, HapticsCheck, SETTLE_S};
use unibidex_runtime::press::{PRESS_FORCES_N, PressOperator, ProfileCheck};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};
use unibidex_station::{FileConfig, OpenInput};

/// Haptics subcommands.
#[derive(Debug, Subcommand)]
pub enum HapticsCmd {
    /// Identify each follower's joint friction and torque offsets from free-space sweeps on the
    /// simulated cell, and store them per arm.
    Identify(IdentifyArgs),
    /// Run a scripted session in the simulated cell and compare the external-torque estimate
    /// (the session's observer and the static formula τ − g(q), on the same measurements) with
    /// the simulator's contact force: false torque in free motion, tool-force error and
    /// detection latency in contact.
    Check(CheckArgs),
}

/// The scripted motion of `haptics check` and `sim --scripted`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Script {
    /// The default scripted session (reaches, handover, circles, …; touches nothing).
    Default,
    /// Each tool pressed down onto the table to 4, 8 and 12 mm past the surface, with holds.
    Press,
}

/// Arguments of `haptics check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Config file (as for `sim`; its `haptics_identification` is loaded).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The scripted motion.
    #[arg(long, value_enum, default_value_t = Script::Default)]
    pub scripted: Script,
    /// Modality of the scripted operator.
    #[arg(long, value_enum, default_value_t = super::sim::ModalityArg::Vr)]
    pub modality: super::sim::ModalityArg,
    /// Random seed (default: the config's `sim.seed`, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print the figures as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `haptics identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Config file (the follower model, `[pipeline.haptics]`, `[sim]`, and the key
    /// `haptics_identification`, which names the file to write unless `--out` does).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Identification file to write (default: the config's `haptics_identification`, else
    /// `~/.config/unibidex/haptics_identification.toml`). Entries of other arms are kept.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Length of each arm's sweep, s (the first second is not fitted).
    #[arg(long, default_value_t = 20.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(3.0, 600.0).unit("s")))]
    pub duration: f64,
    /// Seed of the simulated cell's measurement noise.
    #[arg(long, default_value_t = 101)]
    pub seed: u64,
    /// Identify two xArms instead of the simulated cell: the left and the right controller's
    /// address (`--xarm 192.168.1.208,192.168.1.209`). Entries are named `xarm/IP`; `teleop
    /// --follower xarm` loads them.
    #[arg(long, value_delimiter = ',', value_name = "LEFT_IP,RIGHT_IP")]
    pub xarm: Option<Vec<std::net::IpAddr>>,
    /// The xArms' command port.
    #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
    pub port: u16,
    /// The xArms' real-time report port (30003 on a real controller).
    #[arg(long, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
    pub report_port: Option<u16>,
    /// With `--xarm`: confirms that both arms may move through their whole sweep (every joint
    /// about ±0.35–1.0 rad about the config's home pose) and that the space around them is clear.
    #[arg(long)]
    pub confirm_motion: bool,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The name of the simulated cell's `arm` in an identification file.
pub fn sim_arm_name(arm: Arm) -> String {
    format!("sim/{}", arm.name())
}

/// Where identifications are stored unless the config or `--out` says otherwise.
pub fn default_identification_file() -> PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("unibidex").join("haptics_identification.toml")
}

/// Runs a haptics subcommand.
pub fn run(cmd: HapticsCmd) -> anyhow::Result<()> {
    match cmd {
        HapticsCmd::Identify(a) => identify(a),
        HapticsCmd::Check(a) => check(a),
    }
}

fn identify(a: IdentifyArgs) -> anyhow::Result<()> {
    let cfg = FileConfig::load(a.config.as_deref())?;
    let out = a
        .out
        .clone()
        .or_else(|| cfg.haptics_identification.clone())
        .unwrap_or_else(default_identification_file);
    let hcfg = &cfg.pipeline.haptics;
    let model = cfg.follower_model();
    let home = cfg.home();
    let mut fits: Bimanual<Option<PayloadFit>> = Bimanual::default();
    let (names, source): (Bimanual<String>, Bimanual<String>) = match &a.xarm {
        Some(ips) => {
            let &[l, r] = ips.as_slice() else {
                anyhow::bail!("--xarm takes two addresses: LEFT_IP,RIGHT_IP");
            };
            if !a.confirm_motion {
                anyhow::bail!(
                    "haptics identify --xarm moves every joint of both arms about ±0.35–1.0 rad \
                     about the config's home pose, one arm at a time: clear the space around \
                     them and add --confirm-motion"
                );
            }
            unibidex_runtime::stop::set_stop_description("the arms hold, nothing is written");
            unibidex_runtime::stop::install_signal_handlers()
                .context("installing the stop signal handlers")?;
            let pipeline =
                unibidex_station::build_pipeline(&cfg, cfg.controller(None), Modality::Vr)?;
            let addrs = super::haptics_xarm::XarmAddrs {
                left: l,
                right: r,
                port: a.port,
                report_port: a.report_port,
            };
            let mut follower = super::haptics_xarm::connect(&addrs, &pipeline)?;
            for arm in Arm::BOTH {
                let fit = super::haptics_xarm::sweep_and_fit_xarm(
                    follower.as_mut(),
                    arm,
                    hcfg,
                    &model,
                    home[arm],
                    a.duration,
                )
                .with_context(|| format!("identifying the {} arm", arm.name()))?;
                fits[arm] = Some(identified(arm, fit));
            }
            let ip = Bimanual::new(l, r);
            (
                ip.map(super::haptics_xarm::xarm_arm_name),
                ip.map(|ip| format!("xArm at {ip}")),
            )
        }
        None => {
            for arm in Arm::BOTH {
                let mut cell = unibidex_sim::SimCell::new(free_space(&cfg, a.seed))
                    .context("building the simulated cell")?;
                let fit = sweep_and_fit(&mut cell, arm, hcfg, &model, home[arm], a.duration)
                    .with_context(|| format!("identifying the {} arm", arm.name()))?;
                fits[arm] = Some(identified(arm, fit));
            }
            (
                Bimanual::new(sim_arm_name(Arm::Left), sim_arm_name(Arm::Right)),
                Bimanual::splat("simulated cell".to_string()),
            )
        }
    };
    let mut file = IdentificationFile::load(&out)?;
    let mut entries = Vec::new();
    for arm in Arm::BOTH {
        let Some(fit) = &fits[arm] else { continue };
        let e = ArmIdentification::from_payload_fit(
            fit,
            &hcfg.torque_offset,
            hcfg.payload_mass_kg,
            &hcfg.payload_com_m,
            &source[arm],
        );
        e.validate()
            .map_err(|m| anyhow::anyhow!("the {} arm's fit is out of range: {m}", arm.name()))?;
        file.arms.insert(names[arm].clone(), e.clone());
        entries.push((arm, e));
    }
    file.save(&out)?;
    if a.json {
        let mut o = serde_json::Map::new();
        for (arm, e) in &entries {
            o.insert(names[*arm].clone(), serde_json::to_value(e)?);
        }
        o.insert("file".into(), out.display().to_string().into());
        println!("{}", serde_json::Value::Object(o));
    } else {
        for (arm, e) in &entries {
            print_entry(&names[*arm], e);
        }
        println!("saved to {}", out.display());
    }
    Ok(())
}

/// Logs that `arm` was identified and returns its fit.
fn identified(arm: Arm, fit: PayloadFit) -> PayloadFit {
    tracing::info!(
        arm = arm.name(),
        samples = fit.friction.samples,
        "identified"
    );
    fit
}

/// `secs` of free-space sweep of `arm` on `cell` (every joint both ways, from rest), with a
/// haptics stage of `config` run without friction; the samples after the first second (the ramp,
/// the observer's start) are fitted for friction, offsets and a payload beyond the configured one.
pub fn sweep_and_fit(
    cell: &mut unibidex_sim::SimCell,
    arm: Arm,
    config: &unibidex_pipeline::config::HapticsConfig,
    model: &unibidex_model::Model,
    home: unibidex_core::JointVec,
    secs: f64,
) -> anyhow::Result<PayloadFit> {
    let mut h = Haptics::new(config, DT, model).context("the haptics estimator")?;
    let scale = config.friction_velocity_rad_s;
    h.set_friction(Friction {
        velocity_scale: scale,
        ..Friction::none()
    });
    let mut id = PayloadIdentifier::new(scale, cell.gravity_in_base(arm));
    let mut data = unibidex_model::Data::<7>::new(model)?;
    let motion = sweep(home);
    drive(
        cell,
        arm,
        &mut h,
        secs,
        0.0,
        &motion,
        &mut |t, _, s, est, _| {
            if t > 1.0 {
                let (flange, j) = flange_jacobian(model, &mut data, &s.q);
                id.push(&flange, &j, &s.dq, est);
            }
        },
    )?;
    Ok(id.fit()?)
}

/// The session's cell without the table, the arms 3 m apart: nothing touches them.
fn free_space(cfg: &FileConfig, seed: u64) -> unibidex_sim::SimConfig {
    let mut s = cfg.sim_config(seed);
    s.table.enabled = false;
    s.mounts.left.position = [0.0, 1.5, 0.0];
    s.mounts.right.position = [0.0, -1.5, 0.0];
    s
}

fn print_entry(name: &str, e: &ArmIdentification) {
    println!(
        "{name}: {} samples, payload {:.3} kg at ({:.3}, {:.3}, {:.3}) m (flange frame), fit \
         residual (RMS of the free-space estimate before → after the fit)",
        e.samples, e.payload_mass_kg, e.payload_com_m[0], e.payload_com_m[1], e.payload_com_m[2]
    );
    println!("  joint   Coulomb N·m   viscous N·m·s/rad   offset N·m   RMS before → after N·m");
    for i in 0..7 {
        println!(
            "  {:>5}   {:>11.3}   {:>17.3}   {:>10.3}   {:>8.3} → {:.3}",
            i + 1,
            e.friction_coulomb_nm[i],
            e.friction_viscous_nm_s[i],
            e.torque_offset[i],
            e.rms_before_nm[i],
            e.rms_after_nm[i]
        );
    }
}

/// Loads the config's `haptics_identification` (if any) into the estimator of each arm, the
/// entries named `names` (e.g. [`sim_arm_name`]). A missing file or entry is an error: the
/// config asked for it.
pub fn apply_stored(
    cfg: &FileConfig,
    pipeline: &mut Pipeline,
    names: &Bimanual<String>,
) -> anyhow::Result<()> {
    let Some(path) = &cfg.haptics_identification else {
        return Ok(());
    };
    apply_file(path, pipeline, names)
}

fn apply_file(
    path: &Path,
    pipeline: &mut Pipeline,
    names: &Bimanual<String>,
) -> anyhow::Result<()> {
    if !path.exists() {
        anyhow::bail!(
            "haptics identification file {} does not exist: run `unibidex haptics identify` first",
            path.display()
        );
    }
    let file = IdentificationFile::load(path)?;
    for arm in Arm::BOTH {
        let e = file.get(&names[arm], path)?;
        pipeline.haptics_mut(arm).apply_identification(e)?;
        tracing::info!(arm = arm.name(), entry = %names[arm], "haptics identification loaded");
    }
    Ok(())
}

/// The height of the tools' lowest point above the table in the cell's start pose, m (the lower
/// of the two arms): the TCP, between the finger tips, less the finger pads' half thickness.
fn approach_height(cfg: &FileConfig, seed: u64) -> anyhow::Result<f64> {
    let sim = cfg.sim_config(seed);
    if !sim.table.enabled {
        anyhow::bail!("the press script needs the table: [sim.table] enabled = false");
    }
    let cell = unibidex_sim::SimCell::new(sim).context("building the simulated cell")?;
    let h = Arm::BOTH
        .iter()
        .map(|a| cell.tool_pose(*a).translation.z)
        .fold(f64::INFINITY, f64::min)
        - sim.table.height
        - PAD_HALF_M;
    if !(h.is_finite() && h > 0.0 && h < 0.6) {
        anyhow::bail!(
            "the press script needs the tools above the table at the start: the lowest is {h:.3} m above it"
        );
    }
    Ok(h)
}

/// Half the thickness of the finger pads below the TCP, m.
const PAD_HALF_M: f64 = 0.005;

/// The press script as the session's input (`sim --scripted press`): the operator presses by the
/// contact force the cell publishes on `feel`. Returns the input and the feed of the force it
/// wants.
pub fn press_input(
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
    feel: ContactFeed,
) -> anyhow::Result<(OpenInput, ContactFeed)> {
    let approach = approach_height(cfg, seed)?;
    // Without tracking noise: a tenth of a millimetre past the surface is already tens of newtons.
    let mut sc = unibidex_station::scripted_config(cfg, modality, seed, 1);
    sc.noise_m = 0.0;
    let op = PressOperator::new(sc, cfg.follower_model(), cfg.home(), approach, feel)?;
    tracing::info!(approach_m = approach, forces_n = ?PRESS_FORCES_N, "press script");
    let goal = op.goal_feed();
    let d = op.duration();
    let input = OpenInput {
        device: Box::new(op),
        haptics: Box::new(unibidex_hal::NoHaptics),
        keep: vec![],
        duration_s: Some(d),
        live: false,
        schedule: vec![(0.0, d, "press")],
    };
    Ok((input, goal))
}

/// Still time at each end of the press script on emulated leader arms, s: the session starts a
/// moment after the emulated operators do.
const LEADER_PRESS_PAD_S: f64 = 2.0;

/// The press script on emulated GELLO arms (`sim --scripted press --input leader:EMULATED`): one
/// thread plays the press operator ([`PressOperator`], leader joints at 250 Hz, pressing by the
/// contact force the cell publishes on `feel`) in real time and moves both emulated leaders with
/// it ([`Motion::Live`]; the start pose held for [`LEADER_PRESS_PAD_S`] at each end; the arms
/// assembled without errors), and the session reads the leaders through their buses and renders
/// the haptic cue on them with the config's `[leader_haptics.ARM]` tables (the `leader bus
/// rendering` log line at the end says what the buses were given in free motion and in contact).
/// Returns the input and the feed of the force the operator wants.
///
/// [`Motion::Live`]: unibidex_dynamixel::emulator::Motion::Live
pub fn press_leader_input(
    cfg: &FileConfig,
    seed: u64,
    feel: ContactFeed,
) -> anyhow::Result<(OpenInput, ContactFeed)> {
    use unibidex_dynamixel::emulator::{LiveArm, Motion};
    let approach = approach_height(cfg, seed)?;
    let mut sc = unibidex_station::scripted_config(cfg, Modality::Lf, seed, 1);
    sc.noise_m = 0.0;
    sc.rate_hz = 250.0;
    let op = PressOperator::new(sc, cfg.follower_model(), cfg.home(), approach, feel)?;
    let d = op.duration();
    let goal = op.goal_feed();
    let hands = Bimanual::new(LiveArm::new(), LiveArm::new());
    let player = LivePress::start(op, hands.clone())?;
    let motions = hands.map(|feed| Motion::Live { feed });
    // Built without assembly errors: a servo 2° off its quarter turn moves the tool by
    // millimetres, and a press of 20 N asks for a fraction of one.
    let mut leader = unibidex_dynamixel::LeaderInput::emulated_following(seed, motions, true)
        .context("starting the emulated leader arms")?;
    for arm in Arm::BOTH {
        leader
            .set_compensation(arm, &cfg.leader_haptics.arms()[arm])
            .with_context(|| format!("[leader_haptics.{}]", arm.name()))?;
    }
    tracing::info!(
        approach_m = approach,
        forces_n = ?PRESS_FORCES_N,
        "press script on emulated leader arms"
    );
    let haptics = leader.haptics(unibidex_dynamixel::HapticMode::Current);
    let input = OpenInput {
        device: Box::new(unibidex_runtime::gate::GatedLeader::new(
            leader,
            cfg.engage_threshold_rad,
        )),
        haptics: Box::new(haptics),
        keep: vec![Box::new(player)],
        duration_s: Some(d + LEADER_PRESS_PAD_S),
        live: true,
        schedule: vec![],
    };
    Ok((input, goal))
}

/// The press operator moving emulated leaders in real time, on a thread of its own; stopped and
/// joined when dropped.
struct LivePress {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LivePress {
    /// Publishes the operator's leader joints on `hands` every 4 ms: the start pose for
    /// [`LEADER_PRESS_PAD_S`], then the script in real time, then its last frame.
    fn start(
        mut op: PressOperator,
        hands: Bimanual<unibidex_dynamixel::emulator::LiveArm>,
    ) -> anyhow::Result<Self> {
        use std::sync::atomic::Ordering;
        use unibidex_core::{Nanos, Sample};
        use unibidex_dynamixel::emulator::ArmFrame;
        use unibidex_hal::InputDevice;
        let mut s = Sample::default();
        let mut last = Bimanual::splat(ArmFrame::default());
        let mut publish = move |op: &mut PressOperator, t: f64, dt: f64| {
            op.poll(Nanos::from_secs_f64(t), &mut s);
            for arm in Arm::BOTH {
                let Some(q) = s.arms[arm].joints else {
                    continue;
                };
                let mut f = ArmFrame {
                    gripper: s.arms[arm].gripper,
                    ..ArmFrame::default()
                };
                for j in 0..7 {
                    f.q[j] = q[j];
                    f.dq[j] = if dt > 0.0 {
                        (q[j] - last[arm].q[j]) / dt
                    } else {
                        0.0
                    };
                }
                hands[arm].publish(&f);
                last[arm] = f;
            }
        };
        publish(&mut op, 0.0, 0.0);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let end = op.duration();
        let thread = std::thread::Builder::new()
            .name("unibidex-press-operator".into())
            .spawn(move || {
                let t0 = std::time::Instant::now();
                let period = std::time::Duration::from_millis(4);
                let mut prev = 0.0;
                while !flag.load(Ordering::Relaxed) {
                    let t = (t0.elapsed().as_secs_f64() - LEADER_PRESS_PAD_S).clamp(0.0, end);
                    if t > prev {
                        publish(&mut op, t, t - prev);
                        prev = t;
                    }
                    std::thread::sleep(period);
                }
            })
            .context("starting the press operator's thread")?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for LivePress {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn check(a: CheckArgs) -> anyhow::Result<()> {
    let cfg = FileConfig::load(a.config.as_deref())?;
    let seed = cfg.seed(a.seed);
    let modality = super::sim::default_modality(
        unibidex_pipeline::ControllerKind::Unibidex,
        Some(a.modality),
    );
    let controller = cfg.controller(None);
    let feel = ContactFeed::new();
    let mut profile = None;
    let input = match a.scripted {
        Script::Default => {
            super::common::open_input(&unibidex_station::InputSpec::Scripted, &cfg, modality, seed)?
        }
        Script::Press => {
            let (input, goal) = press_input(&cfg, modality, seed, feel.clone())?;
            profile = Some(ProfileCheck::new(goal));
            input
        }
    };
    let mut pipeline = unibidex_station::build_pipeline(&cfg, controller, modality)?;
    let names = Bimanual::new(sim_arm_name(Arm::Left), sim_arm_name(Arm::Right));
    let ids = match &cfg.haptics_identification {
        Some(path) => {
            apply_file(path, &mut pipeline, &names)?;
            let f = IdentificationFile::load(path)?;
            Bimanual::new(
                Some(f.get(&names.left, path)?.clone()),
                Some(f.get(&names.right, path)?.clone()),
            )
        }
        None => Bimanual::default(),
    };
    let yaw = Bimanual::new(
        cfg.cell.left_base_yaw_deg.to_radians(),
        cfg.cell.right_base_yaw_deg.to_radians(),
    );
    let mut obs = HapticsCheck::new(
        &cfg.pipeline.haptics,
        pipeline.config().dt(),
        &cfg.follower_model(),
        &ids,
        yaw,
    )?;
    let (follower, _) =
        super::sim::build_follower_feeling(super::sim::FollowerKind::Sim, &cfg, seed, Some(feel))?;
    let (follower, _) = super::limiter::wrap(follower, &pipeline)?;
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    let mut observers: Vec<&mut dyn CycleObserver> = vec![&mut obs];
    if let Some(p) = profile.as_mut() {
        observers.push(p);
    }
    let (summary, _) = session.run(
        SessionOptions {
            realtime: false,
            duration_s: input.duration_s,
        },
        &mut observers,
        &mut |_| {},
    )?;
    drop(input.keep);
    let configured = match cfg.pipeline.haptics.estimator {
        unibidex_pipeline::HapticsEstimator::Momentum => "momentum",
        unibidex_pipeline::HapticsEstimator::Static => "static",
    };
    let reports = obs.report();
    if a.json {
        let v = serde_json::json!({
            "script": format!("{:?}", a.scripted).to_lowercase(),
            "modality": modality.name(),
            "duration_s": summary.duration_s,
            "session_estimator": configured,
            "contact_events": summary.contact_events,
            "free_below_n": FREE_N,
            "contact_from_n": CONTACT_N,
            "estimators": reports,
            "press_profile": profile.as_ref().map(ProfileCheck::report),
        });
        println!("{v}");
    } else {
        println!(
            "{:?} script · {} · {:.2} s · session estimator {configured} · contacts detected by the session: left {}, right {}",
            a.scripted,
            modality.name(),
            summary.duration_s,
            summary.contact_events.left,
            summary.contact_events.right
        );
        if let Some(p) = profile.as_ref().map(ProfileCheck::report) {
            println!(
                "press profile {:?} N: true force against the wanted one, RMS {:.2} N (holds {:.2} N, mean {:+.2} N), max {:.1} N over {} arm-ticks",
                PRESS_FORCES_N,
                p.rms_error_n,
                p.hold_rms_error_n,
                p.hold_mean_error_n,
                p.max_error_n,
                p.press_ticks
            );
        }
        for r in &reports {
            print_check(r);
        }
    }
    Ok(())
}

fn joints(v: &[f64; 7]) -> String {
    v.iter()
        .map(|x| format!("{x:.2}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn print_check(r: &EstimatorReport) {
    println!("{}:", r.estimator);
    println!(
        "  free motion ({} arm-ticks, true force < {FREE_N} N for {SETTLE_S} s), joints 1–7, N·m",
        r.free_ticks
    );
    println!("    before deadband  RMS {}", joints(&r.free_raw_rms_nm));
    println!("                     max {}", joints(&r.free_raw_max_nm));
    println!(
        "    recorded tau_ext RMS {}",
        joints(&r.free_recorded_rms_nm)
    );
    println!(
        "                     max {}",
        joints(&r.free_recorded_max_nm)
    );
    if r.contact_ticks > 0 {
        println!(
            "  contact ({} arm-ticks, true force ≥ {CONTACT_N} N): true force RMS {:.1} N, error of the tool force along it RMS {:.1} N ({:.1}%), across it (friction) RMS {:.1} N",
            r.contact_ticks,
            r.true_force_rms_n,
            r.force_rms_error_n,
            100.0 * r.force_rms_error_n / r.true_force_rms_n.max(1e-9),
            r.tangential_rms_n
        );
        println!(
            "  detection: {} found (latency mean {:.1} ms, max {:.1} ms), {} missed, {} false",
            r.detected, r.latency_mean_ms, r.latency_max_ms, r.missed, r.false_contacts
        );
    } else {
        println!(
            "  no contact in this run; false contacts detected: {}",
            r.false_contacts
        );
    }
}
