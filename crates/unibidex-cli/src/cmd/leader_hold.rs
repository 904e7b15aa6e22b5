//! `unibidex leader check --hold`: does the leader's gravity compensation hold the released arm
//! still? The servos go to current mode and render the compensation of the arm's
//! `[leader_haptics.ARM]` table (with `gravity` on whatever the table says: the check is what
//! tells whether to turn it on); once the operator has let go, the joints' drift from where they
//! were let go is measured for a few seconds. On `--port EMULATED` an emulated GELLO arm (with
//! the emulator's assembly errors of up to 2°, kept in the calibration as on a real one) is held,
//! calibrated and let go, once without compensation and once with it.

use anyhow::Context;
use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use unibidex_dynamixel::calib::{ALL_IDS, Calibration, JointMap};
use unibidex_dynamixel::compensation::{Compensator, LeaderCompensation};
use unibidex_dynamixel::control_table::{self as ct, ServoModel};
use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, EmulatedTransport, Motion};
use unibidex_dynamixel::leader::calibrate_emulated;
use unibidex_dynamixel::{Bus, Transport};

/// A held arm counts as still when no joint drifts more than this, degrees, over the window.
pub const HOLD_THRESHOLD_DEG: f64 = 1.0;
/// Time after the release before the drift is measured from, s (the hand's last push).
const SETTLE_S: f64 = 0.3;
/// The pose the emulated arm is let go in: upper arm forward, elbow bent (gravity pulls on
/// joints 2, 4 and 6).
pub const EMULATED_POSE: [f64; 7] = [0.3, 0.5, 0.0, 1.2, 0.0, 0.8, 0.0];

/// What one release measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Drift {
    /// Whether gravity compensation was rendered.
    pub compensated: bool,
    /// Each joint's largest distance from where it was after the settling time, degrees.
    pub drift_deg: [f64; 7],
    /// The largest of them, degrees.
    pub max_drift_deg: f64,
    /// Bus reads in the window.
    pub reads: u64,
    /// Share of the reads on which a joint's current was at the bound (the model asks for more
    /// than the servos may give).
    pub saturated_share: f64,
    /// The largest gravity torque the model asked for, N·m.
    pub max_gravity_nm: f64,
}

/// Renders `comp` on the arm for `settle + seconds` after `released` turns true, then turns the
/// torque off. The joints are read (Present Current, Velocity and Position, one Sync Read) and
/// the goal currents written after every read, as the session's reader thread does.
pub fn measure<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    comp: &mut Compensator,
    seconds: f64,
    released: &AtomicBool,
) -> anyhow::Result<Drift> {
    bus.set_torque(&ALL_IDS, false)?;
    for id in ALL_IDS {
        bus.write_u8(id, ct::OPERATING_MODE, ct::OperatingMode::Current as u8)?;
        bus.write(id, ct::GOAL_CURRENT, &0i16.to_le_bytes())?;
    }
    bus.set_torque(&ALL_IDS, true)?;
    let result = render_loop(bus, cal, comp, seconds, released);
    let off = bus.set_torque(&ALL_IDS, false);
    let d = result?;
    off.context("turning the torque off after the hold check")?;
    Ok(d)
}

fn render_loop<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    comp: &mut Compensator,
    seconds: f64,
    released: &AtomicBool,
) -> anyhow::Result<Drift> {
    let mut map = JointMap::new(cal);
    let mut buf = [0u8; 80];
    let mut out = [0u8; 16];
    let mut raw = [0.0; 7];
    let mut dq = [0.0; 7];
    let bound = comp.current_bound() as i16;
    let mut since: Option<Instant> = None;
    let mut q0: Option<[f64; 7]> = None;
    let mut drift = [0.0f64; 7];
    let (mut reads, mut saturated) = (0u64, 0u64);
    let mut max_gravity = 0.0f64;
    let waiting_since = Instant::now();
    loop {
        bus.sync_read(ct::PRESENT_CURRENT, 10, &ALL_IDS, &mut buf)?;
        for k in 0..7 {
            let b = &buf[10 * k..10 * k + 10];
            let v = i32::from_le_bytes([b[2], b[3], b[4], b[5]]);
            let p = i32::from_le_bytes([b[6], b[7], b[8], b[9]]);
            raw[k] = ct::ticks_to_rad(p);
            dq[k] = cal.signs[k] * ct::velocity_to_rad_s(v);
        }
        let q = map.map(&raw);
        let r = comp.currents(&q, &dq, &[0.0; 7]);
        for k in 0..8 {
            let c = r.currents[k].to_le_bytes();
            out[2 * k] = c[0];
            out[2 * k + 1] = c[1];
        }
        bus.sync_write(ct::GOAL_CURRENT, 2, &ALL_IDS, &out)?;
        if since.is_none() && released.load(Ordering::Acquire) {
            since = Some(Instant::now());
        }
        if let Some(t) = since {
            let el = t.elapsed().as_secs_f64();
            if el >= SETTLE_S {
                let base = *q0.get_or_insert(q);
                for j in 0..7 {
                    drift[j] = drift[j].max((q[j] - base[j]).abs());
                }
                reads += 1;
                if r.currents[..7].iter().any(|c| c.abs() >= bound) {
                    saturated += 1;
                }
                max_gravity = r.gravity.iter().fold(max_gravity, |m, g| m.max(g.abs()));
            }
            if el >= SETTLE_S + seconds {
                break;
            }
        } else if waiting_since.elapsed() > Duration::from_secs(600) {
            anyhow::bail!("nobody let go of the arm within 10 minutes");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let drift_deg = drift.map(f64::to_degrees);
    Ok(Drift {
        compensated: comp.config().gravity,
        max_drift_deg: drift_deg.iter().fold(0.0, |m, v| m.max(*v)),
        drift_deg,
        reads,
        saturated_share: if reads > 0 {
            saturated as f64 / reads as f64
        } else {
            0.0
        },
        max_gravity_nm: max_gravity,
    })
}

/// A compensator for `cfg` with gravity on (or off) on an arm of `joint_model`.
pub fn compensator(
    cfg: &LeaderCompensation,
    gravity: bool,
    joint_model: ServoModel,
    cal: &Calibration,
    current_limit: u16,
) -> anyhow::Result<Compensator> {
    let cfg = LeaderCompensation {
        gravity,
        ..cfg.clone()
    };
    let model = cfg.model()?;
    Ok(Compensator::new(
        &cfg,
        model,
        joint_model,
        cal.signs,
        current_limit,
    )?)
}

/// The check on an emulated GELLO arm (seed `seed`) whose servos are mounted off their nominal
/// quarter turns by the emulator's assembly errors (up to 2°, drawn from the seed) scaled to at
/// most `assembly_error_deg` (0: an exact build, so the calibration is exact): held at
/// [`EMULATED_POSE`], calibrated, then let go once without compensation and once with it.
pub fn emulated(
    cfg: &LeaderCompensation,
    seconds: f64,
    seed: u64,
    assembly_error_deg: f64,
) -> anyhow::Result<(Drift, Drift)> {
    let mut build = ArmBuild::gello_xarm7(seed);
    let scale = (assembly_error_deg / 2.0).max(0.0);
    for m in &mut build.mountings {
        let nominal = (m.offset / FRAC_PI_2).round() * FRAC_PI_2;
        m.offset = nominal + scale * (m.offset - nominal);
    }
    let hold = Motion::Hold {
        q: EMULATED_POSE,
        gripper: 0.0,
    };
    let emu = BusEmulator::gello(&build, 4_000_000, 0, hold.clone());
    let t = EmulatedTransport::new(emu, true, "emulated");
    let h = t.handle();
    let mut bus = Bus::new(t);
    let cal = calibrate_emulated(&mut bus, &h)?;
    let limit = bus.read_u16(1, ct::CURRENT_LIMIT)?;
    let mut run = |gravity: bool| -> anyhow::Result<Drift> {
        h.set_motion(hold.clone());
        std::thread::sleep(Duration::from_millis(50));
        let mut comp = compensator(cfg, gravity, build.joint_model, &cal, limit)?;
        let released = AtomicBool::new(false);
        let (flag, hh) = (&released, h.clone());
        std::thread::scope(|s| {
            // The emulated operator lets go 0.2 s after the servos are on.
            s.spawn(move || {
                std::thread::sleep(Duration::from_millis(200));
                hh.set_motion(Motion::Released { gripper: 0.0 });
                flag.store(true, Ordering::Release);
            });
            measure(&mut bus, &cal, &mut comp, seconds, flag)
        })
    };
    let without = run(false)?;
    let with = run(true)?;
    Ok((without, with))
}

/// The check on a real arm: compensation on at once; the operator puts the arm in a pose, lets
/// go and presses Enter.
pub fn real<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    cfg: &LeaderCompensation,
    joint_model: ServoModel,
    seconds: f64,
) -> anyhow::Result<Drift> {
    let limit = bus.read_u16(1, ct::CURRENT_LIMIT)?;
    let mut comp = compensator(cfg, true, joint_model, cal, limit)?;
    let released = Arc::new(AtomicBool::new(false));
    let r2 = released.clone();
    println!(
        "Gravity compensation is on. Put the arm in a pose (upper arm forward, elbow bent), \
         let go of it, and press Enter; the drift is measured for {seconds:.1} s."
    );
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::stdin().read_line(&mut line);
        r2.store(true, Ordering::Release);
    });
    measure(bus, cal, &mut comp, seconds, &released)
}

/// One line per release.
pub fn print(d: &Drift) {
    let what = if d.compensated {
        "with gravity compensation"
    } else {
        "without compensation    "
    };
    let joints = d
        .drift_deg
        .iter()
        .map(|v| format!("{v:.2}"))
        .collect::<Vec<_>>()
        .join(" ");
    println!(
        "{what}: drift joints 1–7 {joints}° (max {:.2}°), {} reads, current at the bound on {:.0} % of them, model gravity up to {:.3} N·m",
        d.max_drift_deg,
        d.reads,
        100.0 * d.saturated_share,
        d.max_gravity_nm
    );
}
