//! `unibidex leader` and `unibidex dxl-emulator`.

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use unibidex_dynamixel::calib::{self, ALL_IDS, CalibrationFile, JointMap, RawPose};
use unibidex_dynamixel::control_table::{self as ct, ServoModel};
use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, Faults, Motion, PtyPort};
use unibidex_dynamixel::leader::{adapter_id_for, probe_arm, read_raw_pose};
use unibidex_dynamixel::serial::SerialTransport;
use unibidex_dynamixel::{Bus, Transport};

/// Leader-arm subcommands.
#[derive(Debug, Subcommand)]
pub enum LeaderCmd {
    /// Find servos on a port: IDs, models, firmware and baud rate.
    Scan(ScanArgs),
    /// Calibrate a GELLO arm: hold the calibration pose, then the check pose.
    ///
    /// Calibration pose (xArm-7 joint angles): (0, 0, 0, 90°, 0, 90°, 0): arm upright, elbow and
    /// wrist bent 90°, roll joints at zero, gripper open. Check pose: (90°, 90°, 90°, 180°, 90°,
    /// 0, 90°): every joint a quarter turn on from the calibration pose (joint 6 back to
    /// straight), gripper closed. Offsets (multiples of 90°) and signs are stored per adapter
    /// serial number in the calibration file.
    Calibrate(CalibrateArgs),
    /// Check a stored calibration with the arm held in the check pose; with `--hold`, check that
    /// gravity compensation holds the released arm still.
    Check(CheckArgs),
    /// Stream calibrated joint angles, gripper and tool pose (FK of the xArm-7 model).
    Read(ReadArgs),
}

/// Arguments of `leader read`.
#[derive(Debug, Args)]
pub struct ReadArgs {
    /// Serial port.
    #[arg(long)]
    pub port: String,
    /// Calibration file.
    #[arg(long, default_value_os_t = default_calib_file())]
    pub calib: PathBuf,
    /// Number of samples.
    #[arg(long, default_value_t = 10, value_parser = super::settings::int_in::<u32>(1, 1_000_000, ""))]
    pub count: u32,
    /// Period between samples, ms.
    #[arg(long, default_value_t = 100, value_parser = super::settings::int_in::<u64>(1, 60_000, "ms"))]
    pub period_ms: u64,
    /// Print JSON lines.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `leader scan`.
#[derive(Debug, Args)]
pub struct ScanArgs {
    /// Serial port (a /dev/serial/by-id/… path survives re-plugging).
    #[arg(long)]
    pub port: String,
    /// Only try this baud rate (default: 57600, 1M, 2M, 3M, 4M, 115200, 9600).
    #[arg(long, value_parser = super::settings::int_in::<u32>(9600, 4_500_000, "baud"))]
    pub baud: Option<u32>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `leader calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Serial port.
    #[arg(long)]
    pub port: String,
    /// Baud rate of the servos.
    #[arg(long, default_value_t = 57_600, value_parser = super::settings::int_in::<u32>(9600, 4_500_000, "baud"))]
    pub baud: u32,
    /// Calibration file (TOML, one entry per adapter serial number).
    #[arg(long, default_value_os_t = default_calib_file())]
    pub calib: PathBuf,
}

/// Arguments of `leader check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Serial port (`EMULATED` with `--hold`: an emulated GELLO arm with gravity).
    #[arg(long)]
    pub port: String,
    /// Calibration file.
    #[arg(long, default_value_os_t = default_calib_file())]
    pub calib: PathBuf,
    /// Print the mapped joints (with `--hold`, the drift report) as JSON.
    #[arg(long)]
    pub json: bool,
    /// Check instead that gravity compensation holds the released arm still: the servos render
    /// the arm's `[leader_haptics.ARM]` table with gravity on; let go of the arm and press Enter;
    /// no joint may drift more than 1° over `--seconds`.
    #[arg(long)]
    pub hold: bool,
    /// With `--hold`: how long to measure, s.
    #[arg(long, default_value_t = 3.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(0.5, 60.0).unit("s")))]
    pub seconds: f64,
    /// With `--hold`: the config file whose `[leader_haptics.ARM]` table is checked.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With `--hold`: which arm's table.
    #[arg(long, value_enum, default_value_t = super::vr::Hand::Left)]
    pub arm: super::vr::Hand,
    /// With `--hold --port EMULATED`: the seed of the emulated arm's assembly errors.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// With `--hold --port EMULATED`: the largest assembly error of a joint servo, degrees (the
    /// emulator's GELLO build has up to 2°; the calibration cannot see them, so the model's
    /// gravity is computed at joints that far off; 0: an exact build).
    #[arg(long, default_value_t = 2.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(0.0, 2.0).unit("°")))]
    pub assembly_error_deg: f64,
}

/// Joint servo model of the emulated arm.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum JointModelArg {
    /// XL330-M288 (GELLO).
    Xl330M288,
    /// XM430-W350.
    Xm430W350,
}

/// Arguments of `unibidex dxl-emulator`.
#[derive(Debug, Args)]
pub struct DxlEmulatorArgs {
    /// Baud rate the servos are set to.
    #[arg(long, default_value_t = 57_600, value_parser = super::settings::int_in::<u32>(9600, 4_500_000, "baud"))]
    pub baud: u32,
    /// Return Delay Time of every servo, µs (factory default 500; GELLO/FACTR setups use 0).
    #[arg(long, default_value_t = 500, value_parser = super::settings::int_in::<u32>(0, 508, "µs"))]
    pub return_delay_us: u32,
    /// Model of the joint servos (IDs 1–7); the gripper (ID 8) is an XL330-M288.
    #[arg(long, value_enum, default_value_t = JointModelArg::Xl330M288)]
    pub joint_model: JointModelArg,
    /// Operator motion: `script`, `hold-calib`, `hold-check`, `hold-work`, `release` (let go:
    /// the arm moves under its own gravity and the servos' current) or `replay:FILE` (rows
    /// `t q1..q7 gripper`).
    #[arg(long, default_value = "script")]
    pub motion: String,
    /// Seed of the scripted motion and of the arm's assembly errors.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Servo IDs that do not answer (repeatable).
    #[arg(long)]
    pub silent: Vec<u8>,
    /// Probability that a reply has a bad CRC.
    #[arg(long, default_value_t = 0.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(0.0, 1.0)))]
    pub crc_error_rate: f64,
    /// Probability that a reply loses a byte.
    #[arg(long, default_value_t = 0.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(0.0, 1.0)))]
    pub drop_rate: f64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

fn default_calib_file() -> PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("unibidex").join("leader_calibration.toml")
}

/// Runs a leader subcommand.
pub fn run(cmd: LeaderCmd) -> anyhow::Result<()> {
    match cmd {
        LeaderCmd::Scan(a) => scan(a),
        LeaderCmd::Calibrate(a) => calibrate(a),
        LeaderCmd::Check(a) => check(a),
        LeaderCmd::Read(a) => read(a),
    }
}

#[derive(Debug, serde::Serialize)]
struct ScannedServo {
    id: u8,
    baud: u32,
    model: u16,
    model_name: &'static str,
    firmware: u8,
    present_position: i32,
    present_velocity: i32,
    operating_mode: u8,
    torque_enable: bool,
    return_delay_us: u32,
    hardware_error: u8,
}

fn scan(a: ScanArgs) -> anyhow::Result<()> {
    let bauds: Vec<u32> = match a.baud {
        Some(b) => vec![b],
        None => vec![
            57_600, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 115_200, 9_600,
        ],
    };
    let t =
        SerialTransport::open(&a.port, bauds[0]).with_context(|| format!("opening {}", a.port))?;
    let adapter = t.adapter_id();
    let mut bus = Bus::new(t);
    let mut found = Vec::new();
    for baud in bauds {
        bus.transport_mut().set_baud(baud)?;
        // Up to 16 servos answering in turn, plus margins.
        let wait = unibidex_dynamixel::transport::wire_time(16 * 14, baud)
            + Duration::from_micros(16 * 510)
            + Duration::from_millis(30);
        let pings = bus.broadcast_ping(wait)?;
        for p in pings {
            let info = read_details(&mut bus, p.id, baud, p.model, p.firmware);
            match info {
                Ok(s) => found.push(s),
                Err(e) => {
                    tracing::warn!(id = p.id, error = %e, "servo answered a ping but not a read")
                }
            }
        }
    }
    if a.json {
        let doc = serde_json::json!({
            "port": a.port,
            "adapter": adapter,
            "servos": found,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "port {} (adapter {adapter}): {} servo(s)",
            a.port,
            found.len()
        );
        println!(" id  baud      model        fw  position  mode  torque  rdt_us");
        for s in &found {
            println!(
                "{:>3}  {:<8}  {:<11}  {:>2}  {:>8}  {:>4}  {:>6}  {:>6}",
                s.id,
                s.baud,
                s.model_name,
                s.firmware,
                s.present_position,
                s.operating_mode,
                s.torque_enable,
                s.return_delay_us
            );
        }
    }
    if found.is_empty() {
        bail!(
            "no servo answered on {} at any baud rate tried: check power, cabling and the port",
            a.port
        );
    }
    Ok(())
}

fn read_details<T: Transport>(
    bus: &mut Bus<T>,
    id: u8,
    baud: u32,
    model: u16,
    firmware: u8,
) -> anyhow::Result<ScannedServo> {
    // Present Velocity and Position in one read.
    let mut pv = [0u8; 8];
    bus.read(id, ct::PRESENT_VELOCITY, &mut pv)?;
    Ok(ScannedServo {
        id,
        baud,
        model,
        model_name: ServoModel::from_number(model)
            .map(|m| m.name)
            .unwrap_or("unknown"),
        firmware,
        present_velocity: i32::from_le_bytes([pv[0], pv[1], pv[2], pv[3]]),
        present_position: i32::from_le_bytes([pv[4], pv[5], pv[6], pv[7]]),
        operating_mode: bus.read_u8(id, ct::OPERATING_MODE)?,
        torque_enable: bus.read_u8(id, ct::TORQUE_ENABLE)? != 0,
        return_delay_us: 2 * u32::from(bus.read_u8(id, ct::RETURN_DELAY)?),
        hardware_error: bus.read_u8(id, ct::HARDWARE_ERROR)?,
    })
}

/// Averages a few raw reads (the operator's hand trembles).
fn averaged_pose<T: Transport>(bus: &mut Bus<T>) -> anyhow::Result<RawPose> {
    let n = 10;
    let first = read_raw_pose(bus)?;
    let mut acc = first;
    for _ in 1..n {
        let p = read_raw_pose(bus)?;
        for j in 0..7 {
            // Average relative to the first read so a reading at a wrap does not average to half.
            acc.joints[j] += first.joints[j] + calib::wrap_pi(p.joints[j] - first.joints[j]);
        }
        acc.gripper += first.gripper + calib::wrap_pi(p.gripper - first.gripper);
        std::thread::sleep(Duration::from_millis(5));
    }
    for j in 0..7 {
        acc.joints[j] /= f64::from(n);
    }
    acc.gripper /= f64::from(n);
    Ok(acc)
}

fn prompt(text: &str) -> anyhow::Result<()> {
    println!("{text}");
    println!("Press Enter when ready.");
    std::io::stdout().flush()?;
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line)?;
    if n == 0 {
        bail!("standard input closed before the pose was confirmed");
    }
    Ok(())
}

fn open_arm(port: &str, baud: u32) -> anyhow::Result<Bus<SerialTransport>> {
    let t = SerialTransport::open(port, baud).with_context(|| format!("opening {port}"))?;
    let mut bus = Bus::new(t);
    probe_arm(&mut bus).with_context(|| {
        format!("not every servo 1–8 answers on {port} at {baud} baud (run `unibidex leader scan --port {port}`)")
    })?;
    bus.set_torque(&ALL_IDS, false)?;
    Ok(bus)
}

fn calibrate(a: CalibrateArgs) -> anyhow::Result<()> {
    let mut bus = open_arm(&a.port, a.baud)?;
    prompt(
        "Hold the leader in the CALIBRATION pose: joints (0, 0, 0, 90°, 0, 90°, 0), gripper open.",
    )?;
    let at_calib = averaged_pose(&mut bus)?;
    prompt("Now hold the CHECK pose: joints (90°, 90°, 90°, 180°, 90°, 0, 90°), gripper closed.")?;
    let at_check = averaged_pose(&mut bus)?;
    let adapter = adapter_id_for(&a.port);
    let cal = calib::solve(&adapter, &a.port, a.baud, &at_calib, &at_check)?;
    let mut file = CalibrationFile::load(&a.calib)?;
    file.adapters.insert(adapter.clone(), cal.clone());
    file.save(&a.calib)?;
    println!(
        "calibrated adapter {adapter}: offsets (×π/2) {:?}, signs {:?}, gripper open {:.1}° closed {:.1}°",
        cal.quarter_turns,
        cal.signs,
        cal.gripper_open_rad.to_degrees(),
        cal.gripper_closed_rad.to_degrees()
    );
    println!("saved to {}", a.calib.display());
    Ok(())
}

fn check_hold(a: &CheckArgs) -> anyhow::Result<()> {
    use super::leader_hold as hold;
    let cfg = unibidex_station::FileConfig::load(a.config.as_deref())?;
    cfg.validate()?;
    let arm: unibidex_core::Arm = a.arm.into();
    let table = cfg.leader_haptics.arms()[arm].clone();
    let runs = if a.port == "EMULATED" {
        let (without, with) = hold::emulated(&table, a.seconds, a.seed, a.assembly_error_deg)?;
        vec![without, with]
    } else {
        let file = CalibrationFile::load(&a.calib)?;
        let adapter = adapter_id_for(&a.port);
        let cal = file.get(&adapter, &a.port, &a.calib)?.clone();
        let mut bus = open_arm(&a.port, cal.baud)?;
        let joint_model = probe_arm(&mut bus)?;
        vec![hold::real(&mut bus, &cal, &table, joint_model, a.seconds)?]
    };
    let with = runs
        .last()
        .map(|d| d.max_drift_deg)
        .unwrap_or(f64::INFINITY);
    let holds = with <= hold::HOLD_THRESHOLD_DEG;
    let model = table
        .urdf
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "built-in GELLO xArm-7 estimate".into());
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "arm": arm.name(),
                "port": a.port,
                "model": model,
                "seconds": a.seconds,
                "threshold_deg": hold::HOLD_THRESHOLD_DEG,
                "holds": holds,
                "gravity_enabled_in_config": table.gravity,
                "runs": runs,
            })
        );
    } else {
        println!("{} leader on {} · model: {model}", arm.name(), a.port);
        for d in &runs {
            hold::print(d);
        }
        if holds {
            println!(
                "compensation holds the arm still (no joint drifts more than {}° in {:.1} s){}",
                hold::HOLD_THRESHOLD_DEG,
                a.seconds,
                if table.gravity {
                    ""
                } else {
                    "; turn it on with `gravity = true` in [leader_haptics.ARM]"
                }
            );
        } else {
            println!(
                "compensation does NOT hold the arm still: {with:.2}° drift in {:.1} s (at most {}°); \
                 calibrate the leader's model (its URDF's masses) and its joint offsets before enabling it",
                a.seconds,
                hold::HOLD_THRESHOLD_DEG
            );
        }
    }
    if !holds {
        bail!(
            "the released leader drifted {with:.2}° (at most {}°)",
            hold::HOLD_THRESHOLD_DEG
        );
    }
    Ok(())
}

fn check(a: CheckArgs) -> anyhow::Result<()> {
    if a.hold {
        return check_hold(&a);
    }
    if a.port == "EMULATED" {
        bail!("--port EMULATED is for `leader check --hold`");
    }
    let file = CalibrationFile::load(&a.calib)?;
    let adapter = adapter_id_for(&a.port);
    let cal = file.get(&adapter, &a.port, &a.calib)?.clone();
    let mut bus = open_arm(&a.port, cal.baud)?;
    let raw = averaged_pose(&mut bus)?;
    let mut map = JointMap::new(&cal);
    let q = map.map(&raw.joints);
    let g = cal.gripper(raw.gripper);
    if a.json {
        println!(
            "{}",
            serde_json::json!({"adapter": adapter, "q": q, "gripper": g})
        );
    }
    cal.check(&q, g)?;
    println!("calibration of adapter {adapter} matches the check pose");
    Ok(())
}

fn read(a: ReadArgs) -> anyhow::Result<()> {
    let file = CalibrationFile::load(&a.calib)?;
    let adapter = adapter_id_for(&a.port);
    let cal = file.get(&adapter, &a.port, &a.calib)?.clone();
    let mut bus = open_arm(&a.port, cal.baud)?;
    let mut map = JointMap::new(&cal);
    let start = std::time::Instant::now();
    for _ in 0..a.count {
        let raw = read_raw_pose(&mut bus)?;
        let q = map.map(&raw.joints);
        let g = cal.gripper(raw.gripper);
        let pose = unibidex_model::xarm7_tool_pose(&q)?;
        let p = pose.translation.vector;
        let t = start.elapsed().as_secs_f64();
        if a.json {
            println!(
                "{}",
                serde_json::json!({"t": t, "q": q, "gripper": g, "tool_xyz": [p.x, p.y, p.z]})
            );
        } else {
            let deg: Vec<String> = q
                .iter()
                .map(|v| format!("{:7.1}", v.to_degrees()))
                .collect();
            println!(
                "{t:7.3}s  q° [{}]  gripper {g:.2}  tool ({:.3}, {:.3}, {:.3}) m",
                deg.join(" "),
                p.x,
                p.y,
                p.z
            );
        }
        std::thread::sleep(Duration::from_millis(a.period_ms));
    }
    Ok(())
}

/// The commands `dxl-emulator` reads on stdin (`help` prints this list).
const EMULATOR_COMMANDS: &str = "commands: motion script|hold-calib|hold-check|hold-work|release|replay:FILE · \
silent ID… (no IDs: all answer) · crc RATE · drop RATE (0–1) · clear · power-cycle · help";

fn parse_motion(s: &str, seed: u64) -> anyhow::Result<Motion> {
    Ok(match s {
        "script" => Motion::Script { seed },
        "hold-calib" => Motion::Hold {
            q: calib::CALIB_POSE,
            gripper: 0.0,
        },
        "hold-check" => Motion::Hold {
            q: calib::CHECK_POSE,
            gripper: 1.0,
        },
        "hold-work" => Motion::Hold {
            q: unibidex_dynamixel::emulator::motion::WORK_POSE,
            gripper: 0.0,
        },
        "release" => Motion::Released { gripper: 0.0 },
        other => match other.strip_prefix("replay:") {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading motion file {path}"))?;
                Motion::parse_replay(&text).map_err(|e| anyhow::anyhow!("{path}: {e}"))?
            }
            None => bail!(
                "unknown motion {other:?}: use script, hold-calib, hold-check, hold-work, release or replay:FILE"
            ),
        },
    })
}

/// Runs the Dynamixel bus emulator.
///
/// The first line printed is the pty's device path. Lines on standard input change it while it
/// runs: `motion NAME`, `silent ID…`, `crc RATE`, `drop RATE`, `clear`, `power-cycle`.
pub fn run_emulator(a: DxlEmulatorArgs) -> anyhow::Result<()> {
    if ct::baud_index(a.baud).is_none() {
        bail!(
            "baud {} is not a Dynamixel baud rate ({:?})",
            a.baud,
            ct::BAUD_RATES
        );
    }
    let mut build = ArmBuild::gello_xarm7(a.seed);
    build.joint_model = match a.joint_model {
        JointModelArg::Xl330M288 => ct::XL330_M288,
        JointModelArg::Xm430W350 => ct::XM430_W350,
    };
    let motion = parse_motion(&a.motion, a.seed)?;
    let bus = BusEmulator::gello(&build, a.baud, a.return_delay_us, motion);
    let handle = bus.handle();
    handle.set_faults(Faults {
        silent: a.silent.clone(),
        crc_error_rate: a.crc_error_rate,
        drop_rate: a.drop_rate,
    });
    let pty = PtyPort::open()?;
    println!("{}", pty.path());
    eprintln!(
        "dxl-emulator: GELLO arm (IDs 1-7 {}, 8 XL330-M288) at {} baud on {}",
        build.joint_model.name,
        a.baud,
        pty.path()
    );
    std::io::stdout().flush()?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        // A stop signal ends the emulator (exit status 128 + the signal).
        let s = stop.clone();
        std::thread::spawn(move || {
            while !unibidex_runtime::stop::stop_requested() {
                std::thread::sleep(Duration::from_millis(50));
            }
            s.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    if let Some(d) = a.duration_s {
        let s = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d.max(0.0)));
            s.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    let h = handle.clone();
    let seed = a.seed;
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            let mut words = line.split_whitespace();
            let reply = match (words.next(), words.next()) {
                (Some("motion"), Some(m)) => match parse_motion(m, seed) {
                    Ok(m) => {
                        h.set_motion(m);
                        "ok".to_string()
                    }
                    Err(e) => format!("error: {e}"),
                },
                (Some("silent"), first) => {
                    let mut f = h.faults();
                    f.silent = first
                        .into_iter()
                        .chain(words)
                        .filter_map(|w| w.parse().ok())
                        .collect();
                    h.set_faults(f);
                    "ok".into()
                }
                (Some("crc"), Some(r)) | (Some("drop"), Some(r)) => match r.parse::<f64>() {
                    Ok(v) => {
                        let mut f = h.faults();
                        if line.starts_with("crc") {
                            f.crc_error_rate = v;
                        } else {
                            f.drop_rate = v;
                        }
                        h.set_faults(f);
                        "ok".into()
                    }
                    Err(e) => format!("error: {e}"),
                },
                (Some("clear"), _) => {
                    h.set_faults(Faults::default());
                    "ok".into()
                }
                (Some("power-cycle"), _) => {
                    h.power_cycle();
                    "ok".into()
                }
                (Some("help"), _) => EMULATOR_COMMANDS.to_string(),
                (None, _) => continue,
                _ => format!("error: unknown command {line:?}"),
            };
            eprintln!("dxl-emulator: {reply}");
        }
    });
    pty.serve(bus, stop)?;
    Ok(())
}
