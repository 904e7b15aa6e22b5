//! The last-line command limiter: a [`BimanualFollower`] wrapper that checks every command just
//! before it leaves, independently of whatever produced it.
//!
//! Each arm's command is checked against the follower model's limits ([`FollowerLimits`]):
//!
//! - **finite**: every velocity, position and gripper value is a finite number;
//! - **position**: every joint's position target lies within `[lower, upper]`;
//! - **velocity**: every joint's velocity is within `velocity · tolerance`;
//! - **acceleration**: every joint's velocity differs from the one last sent by at most
//!   `acceleration · dt · tolerance`, or lies between zero and the one last sent (slowing down
//!   toward a stop is never refused: the hold itself is such a command);
//! - **step**: every joint's position target differs from the reference position by at most
//!   `max_step_rad`. The reference is the position of the last command sent; after a hold from
//!   upstream (or before any command) it is the last measured position.
//!
//! A [`CommandMode::Hold`] from upstream always passes: stopping is the safe action. A command
//! that fails any check is replaced by a hold at the last good command's position and gripper
//! (the command last let through), and every failed check is counted per arm and per reason
//! ([`Intervention`]). The counts live in a shared [`LimiterCounts`] handle so that the caller
//! can read them while the follower is owned by the control loop; counting is lock-free and
//! allocates nothing.
//!
//! After an intervention the hold is what was sent, so the next command is checked against it:
//! in velocity mode the arm stays held until a command is again within the acceleration limit of
//! standing still (in practice: until the control law itself holds, e.g. when the operator
//! disengages, which resets the reference).

use crate::{BimanualFollower, DeviceError};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use unibidex_core::{
    Arm, ArmLimits, Bimanual, CommandMode, FollowerState, JointCommand, JointVec, SceneState,
};

/// Why a command was replaced by a hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Intervention {
    /// A value was not finite.
    NonFinite,
    /// A position target was outside the joint's range.
    Position,
    /// A velocity exceeded the joint's velocity limit.
    Velocity,
    /// The velocity changed faster than the joint's acceleration limit allows.
    Acceleration,
    /// The position target moved more than the largest step from the reference.
    Step,
}

impl Intervention {
    /// Every reason, in the order of [`InterventionCounts`]'s fields.
    pub const ALL: [Intervention; 5] = [
        Intervention::NonFinite,
        Intervention::Position,
        Intervention::Velocity,
        Intervention::Acceleration,
        Intervention::Step,
    ];

    /// A short name (for logs and summaries).
    pub fn name(self) -> &'static str {
        match self {
            Intervention::NonFinite => "non_finite",
            Intervention::Position => "position",
            Intervention::Velocity => "velocity",
            Intervention::Acceleration => "acceleration",
            Intervention::Step => "step",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The limits a command is checked against: the follower model's, not the control law's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerLimits {
    /// Joint position, velocity and acceleration limits of each arm.
    pub arms: Bimanual<ArmLimits>,
    /// Command period, s (the acceleration check compares consecutive commands).
    pub dt: f64,
    /// Largest change of a joint's position target from the reference, rad.
    pub max_step_rad: f64,
    /// Factor on the velocity and acceleration limits (≥ 1), so that a command exactly at a limit
    /// is not refused for a rounding error.
    pub tolerance: f64,
}

impl FollowerLimits {
    /// The default largest step of a position target per command, rad (at 250 Hz, four times the
    /// distance an xArm joint moves at its top speed).
    pub const DEFAULT_MAX_STEP_RAD: f64 = 0.05;
    /// The default tolerance on the velocity and acceleration limits.
    pub const DEFAULT_TOLERANCE: f64 = 1.01;

    /// Limits with the default step and tolerance.
    pub fn new(arms: Bimanual<ArmLimits>, dt: f64) -> Self {
        Self {
            arms,
            dt,
            max_step_rad: Self::DEFAULT_MAX_STEP_RAD,
            tolerance: Self::DEFAULT_TOLERANCE,
        }
    }
}

/// Interventions of one arm, per reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct InterventionCounts {
    /// Commands with a value that was not finite.
    pub non_finite: u64,
    /// Commands with a position target outside a joint's range.
    pub position: u64,
    /// Commands with a velocity beyond a joint's limit.
    pub velocity: u64,
    /// Commands whose velocity changed faster than a joint's acceleration limit allows.
    pub acceleration: u64,
    /// Commands whose position target moved more than the largest step.
    pub step: u64,
    /// Commands replaced by a hold (one command may fail several checks).
    pub held: u64,
}

impl InterventionCounts {
    /// The count of one reason.
    pub fn get(&self, why: Intervention) -> u64 {
        match why {
            Intervention::NonFinite => self.non_finite,
            Intervention::Position => self.position,
            Intervention::Velocity => self.velocity,
            Intervention::Acceleration => self.acceleration,
            Intervention::Step => self.step,
        }
    }
}

/// What the limiter did so far, per arm.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LimiterReport {
    /// Commands checked (per arm, holds from upstream included).
    pub checked: u64,
    /// Interventions of each arm.
    pub arms: Bimanual<InterventionCounts>,
}

impl LimiterReport {
    /// Commands replaced by a hold, both arms.
    pub fn held(&self) -> u64 {
        self.arms.left.held + self.arms.right.held
    }
}

const REASONS: usize = Intervention::ALL.len();

#[derive(Debug, Default)]
struct ArmCounters {
    reasons: [AtomicU64; REASONS],
    held: AtomicU64,
}

/// The shared intervention counters of a [`CommandLimiter`] (cheap to clone; lock-free).
#[derive(Debug, Clone, Default)]
pub struct LimiterCounts {
    inner: Arc<(AtomicU64, [ArmCounters; 2])>,
}

impl LimiterCounts {
    /// A snapshot of the counts.
    pub fn report(&self) -> LimiterReport {
        let (checked, arms) = &*self.inner;
        let arm = |c: &ArmCounters| {
            let r = |why: Intervention| c.reasons[why.index()].load(Ordering::Relaxed);
            InterventionCounts {
                non_finite: r(Intervention::NonFinite),
                position: r(Intervention::Position),
                velocity: r(Intervention::Velocity),
                acceleration: r(Intervention::Acceleration),
                step: r(Intervention::Step),
                held: c.held.load(Ordering::Relaxed),
            }
        };
        LimiterReport {
            checked: checked.load(Ordering::Relaxed),
            arms: Bimanual::new(arm(&arms[0]), arm(&arms[1])),
        }
    }

    fn arm(&self, arm: Arm) -> &ArmCounters {
        &self.inner.1[match arm {
            Arm::Left => 0,
            Arm::Right => 1,
        }]
    }
}

/// The failed checks of one command, as a bit set over [`Intervention`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Failures(u8);

impl Failures {
    /// No check failed.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether `why` failed.
    pub fn contains(self, why: Intervention) -> bool {
        self.0 & (1 << why.index()) != 0
    }

    fn insert(&mut self, why: Intervention) {
        self.0 |= 1 << why.index();
    }
}

/// What the limiter remembers of one arm.
#[derive(Debug, Clone, Copy, Default)]
struct ArmMemory {
    /// The last command let through that was not a hold.
    last_good: Option<JointCommand>,
    /// Velocity of the command last sent (zero after a hold).
    v_sent: JointVec,
    /// Last finite measured position.
    q_meas: Option<JointVec>,
}

/// Checks one arm's command against `lim`; `v_sent` is the velocity last sent and `reference`
/// the position the step is measured from (if known). A hold always passes.
pub fn check_command(
    cmd: &JointCommand,
    lim: &ArmLimits,
    limits: &FollowerLimits,
    v_sent: &JointVec,
    reference: Option<&JointVec>,
) -> Failures {
    let mut f = Failures::default();
    if cmd.mode == CommandMode::Hold {
        return f;
    }
    let finite = cmd
        .velocity
        .iter()
        .chain(cmd.position.iter())
        .all(|v| v.is_finite())
        && cmd.gripper.is_finite();
    if !finite {
        f.insert(Intervention::NonFinite);
        return f;
    }
    let tol = limits.tolerance;
    let dv_max = limits.dt * tol;
    for i in 0..7 {
        let p = cmd.position[i];
        if p < lim.lower[i] || p > lim.upper[i] {
            f.insert(Intervention::Position);
        }
        let v = cmd.velocity[i];
        if v.abs() > lim.velocity[i] * tol {
            f.insert(Intervention::Velocity);
        }
        let vs = v_sent[i];
        let slowing = (vs >= 0.0 && v >= 0.0 && v <= vs) || (vs <= 0.0 && v <= 0.0 && v >= vs);
        if !slowing && (v - vs).abs() > lim.acceleration[i] * dv_max {
            f.insert(Intervention::Acceleration);
        }
        if let Some(r) = reference
            && (p - r[i]).abs() > limits.max_step_rad
        {
            f.insert(Intervention::Step);
        }
    }
    f
}

/// A follower behind the last-line limiter (see the module documentation).
pub struct CommandLimiter<F> {
    inner: F,
    limits: FollowerLimits,
    memory: Bimanual<ArmMemory>,
    counts: LimiterCounts,
    out: Bimanual<JointCommand>,
}

impl<F: BimanualFollower> CommandLimiter<F> {
    /// Wraps `inner`, checking every command against `limits`.
    pub fn new(inner: F, limits: FollowerLimits) -> Self {
        Self {
            inner,
            limits,
            memory: Bimanual::default(),
            counts: LimiterCounts::default(),
            out: Bimanual::default(),
        }
    }

    /// The shared counters (read them while the limiter is owned elsewhere).
    pub fn counts(&self) -> LimiterCounts {
        self.counts.clone()
    }

    /// The wrapped follower.
    pub fn inner(&self) -> &F {
        &self.inner
    }

    /// The commands last sent to the wrapped follower.
    pub fn last_sent(&self) -> &Bimanual<JointCommand> {
        &self.out
    }

    /// After a hold: the next command's references are standing still at the measured position.
    fn forget(&mut self) {
        for arm in Arm::BOTH {
            let m = &mut self.memory[arm];
            m.last_good = None;
            m.v_sent = JointVec::zeros();
        }
    }

    /// The hold that replaces a refused command of `arm`.
    fn hold_for(&self, arm: Arm) -> JointCommand {
        let m = &self.memory[arm];
        match (m.last_good, m.q_meas) {
            (Some(g), _) => JointCommand {
                mode: CommandMode::Hold,
                velocity: JointVec::zeros(),
                position: g.position,
                gripper: g.gripper,
            },
            (None, Some(q)) => JointCommand {
                position: q,
                ..JointCommand::hold()
            },
            (None, None) => JointCommand::hold(),
        }
    }
}

impl<F: BimanualFollower> BimanualFollower for CommandLimiter<F> {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        let r = self.inner.read(out);
        if r.is_ok() {
            for arm in Arm::BOTH {
                let s = &out[arm];
                if s.online && s.q.iter().all(|v| v.is_finite()) {
                    self.memory[arm].q_meas = Some(s.q);
                }
            }
        }
        r
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        self.counts.inner.0.fetch_add(1, Ordering::Relaxed);
        for arm in Arm::BOTH {
            let c = &cmd[arm];
            let m = &self.memory[arm];
            let reference = m.last_good.map(|g| g.position).or(m.q_meas);
            let failed = check_command(
                c,
                &self.limits.arms[arm],
                &self.limits,
                &m.v_sent,
                reference.as_ref(),
            );
            let sent = if failed.is_empty() {
                let m = &mut self.memory[arm];
                if c.mode == CommandMode::Hold {
                    m.last_good = None;
                    m.v_sent = JointVec::zeros();
                } else {
                    m.last_good = Some(*c);
                    m.v_sent = c.velocity;
                }
                *c
            } else {
                let counters = self.counts.arm(arm);
                let first = counters.held.fetch_add(1, Ordering::Relaxed) == 0;
                for why in Intervention::ALL {
                    if failed.contains(why) {
                        counters.reasons[why.index()].fetch_add(1, Ordering::Relaxed);
                    }
                }
                if first {
                    tracing::warn!(
                        arm = arm.name(),
                        non_finite = failed.contains(Intervention::NonFinite),
                        position = failed.contains(Intervention::Position),
                        velocity = failed.contains(Intervention::Velocity),
                        acceleration = failed.contains(Intervention::Acceleration),
                        step = failed.contains(Intervention::Step),
                        "command limiter: a command past a follower limit was replaced by a hold"
                    );
                }
                let hold = self.hold_for(arm);
                self.memory[arm].v_sent = JointVec::zeros();
                hold
            };
            self.out[arm] = sent;
        }
        self.inner.command(&self.out)
    }

    fn advance(&mut self, dt: f64) {
        self.inner.advance(dt);
    }

    fn hold(&mut self) {
        self.forget();
        self.inner.hold();
    }

    fn estop(&mut self) {
        self.forget();
        self.inner.estop();
    }

    fn interventions(&self) -> Option<LimiterReport> {
        Some(self.counts.report())
    }

    fn scene_state(&self, out: &mut SceneState) -> bool {
        self.inner.scene_state(out)
    }

    fn contact_force(&self) -> Option<unibidex_core::Bimanual<[f64; 3]>> {
        self.inner.contact_force()
    }

    fn output_stages(&self) -> Option<std::sync::Arc<dyn crate::OutputStages>> {
        self.inner.output_stages()
    }

    /// The command that follows reaches the wrapped follower's wire, held or not.
    fn wire_origin(&mut self, origin: Option<unibidex_core::Nanos>) -> bool {
        self.inner.wire_origin(origin)
    }
}
