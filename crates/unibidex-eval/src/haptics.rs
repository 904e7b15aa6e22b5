//! The haptics estimator on the simulated cell: free-space sweeps that identify each joint's
//! friction and torque offset ([`identify_friction`]), and the servo motion the sweeps and the
//! haptics tests use ([`drive`]).

use unibidex_core::{Arm, Bimanual, CommandMode, FollowerState, HapticCue, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_pipeline::haptics::Haptics;
use unibidex_pipeline::haptics::friction::Friction;
use unibidex_pipeline::haptics::identify::{FrictionFit, FrictionIdentifier, IdentifyError};
use unibidex_sim::SimCell;

/// Period of the drive loop, s (the pipeline's 250 Hz).
pub const DT: f64 = 0.004;

/// Gain of the drive's pull back onto the path, 1/s.
const PULL: f64 = 5.0;

/// Drives `arm` along `q_of_t` with joint velocity commands (the other arm holds) for `secs` from time `t0`,
/// feeding the arm's measured state to `haptics` every tick and calling
/// `each(t, cell, state, estimate, cue)` with the estimate before the deadband and the cue (whose
/// `tau_ext` is what the pipeline records).
pub fn drive(
    cell: &mut SimCell,
    arm: Arm,
    haptics: &mut Haptics,
    secs: f64,
    t0: f64,
    q_of_t: &dyn Fn(f64) -> JointVec,
    each: &mut dyn FnMut(f64, &SimCell, &FollowerState, &JointVec, &HapticCue),
) -> Result<(), unibidex_hal::DeviceError> {
    let mut state = Bimanual::<FollowerState>::default();
    let n = (secs / DT).round() as usize;
    for k in 0..n {
        let t = t0 + k as f64 * DT;
        cell.read(&mut state)?;
        let s = state[arm];
        let cue = haptics.step(&s.q, &s.dq, &s.tau);
        let est = *haptics.raw_estimate();
        each(t, cell, &s, &est, &cue);
        // Joint velocity commands, as the pipeline sends them: the path's own velocity and a
        // light pull back onto the path.
        let velocity = (q_of_t(t + DT) - q_of_t(t)) / DT + (q_of_t(t) - s.q) * PULL;
        let mut cmd = Bimanual::splat(JointCommand::hold());
        cmd[arm] = JointCommand {
            mode: CommandMode::JointVelocity,
            velocity,
            ..JointCommand::default()
        };
        cell.command(&cmd)?;
        cell.advance(DT);
    }
    Ok(())
}

/// A free-space sweep around `home`: every joint swings both ways on its own frequency (so the
/// joints' motions are uncorrelated), through every speed up to about 1 rad/s on the large
/// joints, starting from rest.
pub fn sweep(home: JointVec) -> impl Fn(f64) -> JointVec {
    sweep_with_ramp(home, |t| t.min(1.0))
}

/// [`sweep`] with its amplitude scaled by `ramp(t)` (0 at the start, 1 once in full swing)
/// instead of the linear one-second ramp, whose kinks at 0 and 1 s are velocity steps: a real
/// arm behind an acceleration limit needs a ramp that is smooth in velocity, e.g.
/// [`smooth_ramp`].
pub fn sweep_with_ramp(home: JointVec, ramp: impl Fn(f64) -> f64) -> impl Fn(f64) -> JointVec {
    move |t: f64| {
        let ramp = ramp(t.max(0.0));
        JointVec::from_fn(|i, _| {
            let (amp, w) = [
                (0.9, 1.1),
                (0.35, 1.9),
                (0.6, 1.5),
                (0.45, 2.3),
                (0.8, 1.3),
                (0.5, 2.7),
                (1.0, 1.7),
            ][i];
            home[i] + ramp * amp * (w * t + 0.7 * i as f64).sin()
        })
    }
}

/// A ramp from 0 to 1 over `secs` that is smooth in its first two derivatives (quintic
/// smoothstep), 1 afterwards.
pub fn smooth_ramp(secs: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| {
        let u = (t / secs).clamp(0.0, 1.0);
        u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    }
}

/// Identifies `arm`'s friction and offsets on the cell: `secs` of [`sweep`] in free space, with
/// `haptics` estimating without friction; the samples after the first second (the ramp, the
/// observer's start) are fitted. `haptics` is left with its friction removed; apply the fit with
/// [`Haptics::apply_fit`].
pub fn identify_friction(
    cell: &mut SimCell,
    arm: Arm,
    haptics: &mut Haptics,
    home: JointVec,
    secs: f64,
) -> Result<FrictionFit, IdentifyFailure> {
    let scale = haptics.friction().velocity_scale;
    haptics.set_friction(Friction {
        velocity_scale: scale,
        ..Friction::none()
    });
    haptics.reset();
    let mut id = FrictionIdentifier::new(scale);
    let motion = sweep(home);
    drive(
        cell,
        arm,
        haptics,
        secs,
        0.0,
        &motion,
        &mut |t, _, s, est, _| {
            if t > 1.0 {
                id.push(&s.dq, est);
            }
        },
    )?;
    Ok(id.fit()?)
}

/// Why [`identify_friction`] failed.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyFailure {
    /// The cell refused a read or a command.
    #[error("simulated cell: {0}")]
    Device(#[from] unibidex_hal::DeviceError),
    /// The sweep does not determine the fit.
    #[error(transparent)]
    Fit(#[from] IdentifyError),
}
