//! `unibidex haptics identify --xarm LEFT_IP,RIGHT_IP`: the free-space identification of
//! [`super::haptics`] on two xArm controllers (real arms or `unibidex xarm-emulator`) instead of
//! the simulated cell.
//!
//! Each arm in turn first moves slowly (at most [`APPROACH_RAD_S`] on the farthest joint) to the
//! config's home pose, then runs the same sweep as on the simulated cell, its amplitude ramped up
//! smoothly over 2 s (every joint both ways on its own frequency, about ±0.35–1.0 rad about home, up to about 1.7 rad/s on J7) in joint
//! velocity mode at 250 Hz, while the other arm holds. Every command passes the last-line
//! limiter. The estimator reads the controller's reported joint torques (see
//! [`super::haptics`]); the fit is the same: Coulomb and viscous friction, offsets, and a flange
//! payload beyond the configured one. Ctrl-C or SIGTERM stops both arms where they are and
//! writes nothing.
//!
//! The sweep moves every joint of a real arm through a wide range: the space around both arms
//! must be clear, which is why it refuses to start without `--confirm-motion`.

use anyhow::Context;
use std::net::IpAddr;
use std::time::{Duration, Instant};
use unibidex_core::{Arm, Bimanual, CommandMode, FollowerState, JointCommand, JointVec};
use unibidex_eval::haptics::{DT, smooth_ramp, sweep_with_ramp};
use unibidex_hal::BimanualFollower;
use unibidex_pipeline::haptics::Haptics;
use unibidex_pipeline::haptics::friction::Friction;
use unibidex_pipeline::haptics::identify::{PayloadFit, PayloadIdentifier, flange_jacobian};

/// Top joint speed of the move to the home pose, rad/s.
pub const APPROACH_RAD_S: f64 = 0.2;
/// Pull back onto the path, 1/s. Lower than on the simulated cell (5/s): the reported joints
/// change only with each 100 Hz report, and a stronger pull would step the commanded velocity
/// past the limiter's acceleration bound at every report.
const PULL: f64 = 1.0;
/// The sweep's amplitude ramps up over this long, s, smoothly in velocity and acceleration (the
/// simulated cell's linear one-second ramp steps the velocity, which the limiter refuses); only
/// the samples after it are fitted.
const RAMP_S: f64 = 2.0;
/// Gravity in an upright xArm base frame, m/s² (the cell's mounts turn about z only).
const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// Where the two controllers listen.
#[derive(Debug, Clone, Copy)]
pub struct XarmAddrs {
    /// The left arm's controller.
    pub left: IpAddr,
    /// The right arm's controller.
    pub right: IpAddr,
    /// Command port (502 on a real controller).
    pub port: u16,
    /// Real-time report port (30003 on a real controller).
    pub report_port: Option<u16>,
}

/// Connects to both controllers in joint-velocity mode and wraps them in the last-line limiter
/// of `pipeline`'s follower model.
pub fn connect(
    addrs: &XarmAddrs,
    pipeline: &unibidex_pipeline::Pipeline,
) -> anyhow::Result<Box<dyn BimanualFollower>> {
    unibidex_station::check_distinct(
        "xArm address",
        &addrs.left.to_string(),
        &addrs.right.to_string(),
    )?;
    let ep = |ip: IpAddr| {
        let mut e = unibidex_xarm::XarmEndpoint::new(ip);
        e.command_port = addrs.port;
        e.report_port = addrs.report_port;
        e
    };
    let opts = unibidex_xarm::XarmOptions {
        mode: CommandMode::JointVelocity,
        ..unibidex_xarm::XarmOptions::default()
    };
    let (l, r) = (addrs.left, addrs.right);
    let pair = unibidex_xarm::XarmPair::connect(ep(l), ep(r), &opts)
        .with_context(|| format!("connecting to the xArms at {l} and {r}"))?;
    if !pair.wait_online(Duration::from_secs(5)) {
        anyhow::bail!("the xArms at {l} and {r} sent no state report within 5 s");
    }
    let (limited, _) = super::limiter::wrap(Box::new(pair), pipeline)?;
    Ok(limited)
}

/// One 250 Hz real-time pass: each tick reads the follower, asks `each` for `arm`'s joint
/// velocity and the position it leads to (the other arm holds) and sends them. Stops both arms and fails on a stop request or
/// a device error.
fn run_ticks(
    follower: &mut dyn BimanualFollower,
    arm: Arm,
    secs: f64,
    each: &mut dyn FnMut(f64, &FollowerState) -> (JointVec, JointVec),
) -> anyhow::Result<()> {
    let mut state = Bimanual::<FollowerState>::default();
    let n = (secs / DT).round() as u64;
    let start = Instant::now();
    let hold = Bimanual::splat(JointCommand::hold());
    for k in 0..n {
        let deadline = start + Duration::from_secs_f64(k as f64 * DT);
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        if unibidex_runtime::stop::stop_requested() {
            let _ = follower.command(&hold);
            anyhow::bail!("stopped: the arms hold where they are and nothing was written");
        }
        if let Err(e) = follower.read(&mut state) {
            let _ = follower.command(&hold);
            return Err(e).context("reading the arms");
        }
        let (velocity, position) = each(k as f64 * DT, &state[arm]);
        let mut cmd = hold;
        cmd[arm] = JointCommand {
            mode: CommandMode::JointVelocity,
            velocity,
            position,
            ..JointCommand::default()
        };
        if let Err(e) = follower.command(&cmd) {
            let _ = follower.command(&hold);
            return Err(e).context("commanding the arms");
        }
    }
    follower.command(&hold).context("holding the arms")?;
    Ok(())
}

/// Moves `arm` to `home` at [`APPROACH_RAD_S`] on the farthest joint (a smooth start and end),
/// then sweeps it for `secs` with the haptics estimator of `config` run without friction, and
/// fits friction, offsets and a payload to the samples after the sweep's ramp.
pub fn sweep_and_fit_xarm(
    follower: &mut dyn BimanualFollower,
    arm: Arm,
    config: &unibidex_pipeline::config::HapticsConfig,
    model: &unibidex_model::Model,
    home: JointVec,
    secs: f64,
) -> anyhow::Result<PayloadFit> {
    let mut state = Bimanual::<FollowerState>::default();
    follower.read(&mut state).context("reading the arms")?;
    let q0 = state[arm].q;
    if !q0.iter().all(|v| v.is_finite()) {
        anyhow::bail!("the {} arm reports non-finite joints", arm.name());
    }
    let far = (home - q0).amax();
    // Smoothstep s(u) = 3u² − 2u³ peaks at 1.5 / T in speed: T keeps that at the approach speed.
    let t_move = (1.5 * far / APPROACH_RAD_S).max(0.5);
    let approach = |t: f64| {
        let u = (t / t_move).clamp(0.0, 1.0);
        q0 + (home - q0) * (u * u * (3.0 - 2.0 * u))
    };
    tracing::info!(
        arm = arm.name(),
        seconds = t_move,
        "moving to the home pose before the sweep"
    );
    run_ticks(follower, arm, t_move + 0.5, &mut |t, s| {
        let next = approach(t + DT);
        ((next - approach(t)) / DT + (approach(t) - s.q) * PULL, next)
    })?;

    let mut h = Haptics::new(config, DT, model).context("the haptics estimator")?;
    let scale = config.friction_velocity_rad_s;
    h.set_friction(Friction {
        velocity_scale: scale,
        ..Friction::none()
    });
    let mut id = PayloadIdentifier::new(scale, nalgebra::Vector3::from(GRAVITY));
    let mut data = unibidex_model::Data::<7>::new(model)?;
    let motion = sweep_with_ramp(home, smooth_ramp(RAMP_S));
    tracing::info!(arm = arm.name(), seconds = secs, "sweeping");
    run_ticks(follower, arm, secs, &mut |t, s| {
        h.step(&s.q, &s.dq, &s.tau);
        if t > RAMP_S {
            let (flange, j) = flange_jacobian(model, &mut data, &s.q);
            id.push(&flange, &j, &s.dq, h.raw_estimate());
        }
        let (now, next) = (motion(t), motion(t + DT));
        ((next - now) / DT + (now - s.q) * PULL, next)
    })?;
    Ok(id.fit()?)
}

/// The name of an xArm's entry in an identification file: `xarm/IP`.
pub fn xarm_arm_name(ip: IpAddr) -> String {
    format!("xarm/{ip}")
}
