//! Module 3, bimanual motion control.
//!
//! Per arm and tick, one of three control laws ([`law`]) produces a joint increment `Δq` toward
//! the target; a PD law turns it into a joint velocity; the safety layer ([`safety`]) then limits
//! every law's velocity alike (joint position limits with a margin and braking distance, joint
//! velocity and acceleration limits, the tool speed, the inter-arm capsule distance) and runs the
//! watchdog, which can hold both arms.
//!
//! The laws:
//! - **unibidex**: Eq. (1) (Cartesian tracking + joint matching + damping, see [`dls`]), then the
//!   null-space pull. Realisation of the paper's argmin: the nearest pair `(q_L*, q_R*)` is the
//!   exact joint-space argmin over `Q_ref` each tick ([`qref::QRefSet::nearest`], followed from
//!   tick to tick by [`qref::NearestTracker`] with the same result); the minimiser of
//!   `|q_i + Δq_null − q_i*|` over the null space of `J_i` is the orthogonal projection
//!   `N_i (q_i* − q_i)` with `N_i = I − J_i⁺ J_i`; we take the step `k_n · N_i (q_i* − q_i)` per tick
//!   (`k_n` ≤ 1, a fraction of the way, so the pull is smooth). Applying `N` to `Δq_task` as the
//!   paper writes would give (nearly) zero, since the damped least-squares solution lies in the row
//!   space of `J`.
//! - **naive-vr**: damped least squares to the target only (same damping, same error clipping):
//!   no joint matching, no null space, no `Q_ref`.
//! - **naive-lf**: 1:1 copy of the (lightly smoothed) leader joints; no IK. Without leader joints
//!   (a VR device) it holds.

pub mod dls;
pub mod inter_arm;
pub mod law;
pub mod qref;
pub mod qref_record;
pub mod safety;

use crate::config::{ControlConfig, ControllerKind, SafetyConfig, WatchdogConfig};
use crate::preprocess::PreprocessedArm;
use dls::Jacobian;
use inter_arm::ArmCapsules;
use law::{Increment, LawContext};
use nalgebra::{Vector3, Vector6};
use qref::{NearestTracker, QRefSet};
use safety::{LawStep, SafetyLayer};
use unibidex_core::{Arm, ArmLimits, Bimanual, CommandMode, JointCommand, JointVec, Pose};

/// What the controller needs to know about one arm this tick: a view of the pipeline's own
/// kinematics results (nothing is copied to build it).
#[derive(Debug, Clone, Copy)]
pub struct ArmKinematics<'a> {
    /// Measured joints.
    pub q: JointVec,
    /// Measured joint velocities.
    pub dq: JointVec,
    /// Tool pose (arm base frame).
    pub tool: &'a Pose,
    /// Geometric Jacobian of the tool (base axes, linear rows first).
    pub jacobian: &'a Jacobian,
    /// Capsules of the links (in the common frame of both arms, the left arm's base).
    pub capsules: &'a ArmCapsules,
}

/// Per-arm results of the control step besides the command.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArmOutput {
    /// `|J Δq − e|` of the least-squares step (0 for naive-lf).
    pub ik_residual: f64,
    /// Position error of the tool vs. the target, m.
    pub error_m: f64,
    /// Rotation error of the tool vs. the target, rad.
    pub error_rad: f64,
    /// Manipulability `sqrt(det(JJᵀ))`.
    pub manipulability: f64,
    /// Joints clamped at a position limit this tick.
    pub joint_limit_hits: u32,
    /// Joints clamped at a velocity limit this tick.
    pub velocity_limit_hits: u32,
    /// Joints clamped at an acceleration limit this tick.
    pub acceleration_limit_hits: u32,
}

/// Why the watchdog tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TripReason {
    /// A control law asked for a joint increment beyond the threshold.
    IkStep,
    /// A measured joint moved more than the threshold in one tick.
    MeasuredJump,
    /// A final command exceeded a velocity limit (a failure of the limits themselves).
    Command,
    /// A command was not finite.
    NonFinite,
}

impl TripReason {
    /// What happened, in words (for logs and messages).
    pub fn describe(self) -> &'static str {
        match self {
            TripReason::IkStep => "a control law asked for a joint step beyond max_ik_step_rad",
            TripReason::MeasuredJump => "a measured joint jumped more than max_measured_jump_rad",
            TripReason::Command => "a command exceeded a joint velocity limit",
            TripReason::NonFinite => "a command was not a finite number",
        }
    }
}

/// Results of one bimanual control step.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControlOutput {
    /// The commands.
    pub commands: Bimanual<JointCommand>,
    /// Per-arm details.
    pub arms: Bimanual<ArmOutput>,
    /// Index of the nearest Q_ref pair (unibidex only).
    pub qref_index: Option<u16>,
    /// Capsule distance between the arms, m.
    pub inter_arm_distance: f64,
    /// The watchdog holds the arms.
    pub watchdog: bool,
    /// The watchdog tripped this tick.
    pub watchdog_tripped: bool,
    /// The watchdog hold ended this tick: the retargeting must re-anchor.
    pub resume: bool,
    /// Why the watchdog last tripped.
    pub last_trip: Option<TripReason>,
    /// Watchdog trips so far.
    pub watchdog_trips: u32,
    /// The safety layer's time this step, ns, when the step was timed
    /// ([`Controller::set_timed`]); 0 otherwise.
    pub safety_ns: u32,
}

/// What the laws and the PD term remember of one arm (the safety layer keeps its own).
#[derive(Debug, Clone, Copy)]
struct ArmState {
    /// Where a disengaged arm is held.
    hold_q: Option<JointVec>,
    /// The PD term's last proportional velocity.
    dq_prev: JointVec,
    /// naive-lf: the smoothed leader joints.
    lf_smoothed: Option<JointVec>,
    /// The last target (for the feed-forward).
    prev_target: Option<Pose>,
    /// The low-passed target velocity.
    ff: Vector6<f64>,
    /// The PD term's low-passed derivative.
    ddq_f: JointVec,
}

impl Default for ArmState {
    fn default() -> Self {
        Self {
            hold_q: None,
            dq_prev: JointVec::zeros(),
            lf_smoothed: None,
            prev_target: None,
            ff: Vector6::zeros(),
            ddq_f: JointVec::zeros(),
        }
    }
}

/// The bimanual controller: the law, its configuration, Q_ref, per-arm state and the safety
/// layer.
#[derive(Debug, Clone)]
pub struct BimanualController {
    kind: ControllerKind,
    c: ControlConfig,
    dt: f64,
    inv_dt: f64,
    qref: QRefSet,
    state: Bimanual<ArmState>,
    nearest: NearestTracker,
    safety: SafetyLayer,
    /// Time the safety layer on the next steps ([`Controller::set_timed`]).
    timed: bool,
    out: ControlOutput,
}

/// The SE(3) error of `tool` toward `target` in base axes: `[p_des − p; log(R_des Rᵀ)]`.
pub fn pose_error(tool: &Pose, target: &Pose) -> Vector6<f64> {
    let ep = target.translation.vector - tool.translation.vector;
    let er = rotation_log(&(target.rotation * tool.rotation.inverse()));
    Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z)
}

/// The rotation vector (axis × angle, angle in [0, π]) of a unit quaternion, the same as
/// `UnitQuaternion::scaled_axis`. With `q = ±(cos θ/2, sin θ/2 · a)` taken with `w ≥ 0` and
/// `n = |v| = sin θ/2`, it is `v · 2 atan2(n, w) / n`; for `n < 10⁻³` (θ below about 0.11°, most
/// ticks' tracking errors and every tick's target motion) the factor is its series
/// `(2/w)(1 − t/3 + t²/5 − t³/7)`, `t = n²/w²`, whose next term is below 10⁻²³: no inverse
/// trigonometry on those ticks.
pub fn rotation_log(q: &nalgebra::UnitQuaternion<f64>) -> Vector3<f64> {
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n2 = v.norm_squared();
    let factor = if n2 < 1e-6 && w > 0.5 {
        let t = n2 / (w * w);
        (2.0 / w) * (1.0 - t * (1.0 / 3.0 - t * (1.0 / 5.0 - t * (1.0 / 7.0))))
    } else {
        let n = n2.sqrt();
        if n > 0.0 { 2.0 * n.atan2(w) / n } else { 0.0 }
    };
    v * factor
}

fn clip_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

impl BimanualController {
    /// A controller of the given kind.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        kind: ControllerKind,
        control: &ControlConfig,
        safety: &SafetyConfig,
        watchdog: &WatchdogConfig,
        dt: f64,
        limits: Bimanual<ArmLimits>,
        qref: QRefSet,
    ) -> Self {
        Self {
            kind,
            c: control.clone(),
            dt,
            inv_dt: 1.0 / dt,
            qref,
            state: Bimanual::default(),
            nearest: NearestTracker::default(),
            safety: SafetyLayer::new(safety, watchdog, dt, limits),
            timed: false,
            out: ControlOutput::default(),
        }
    }

    /// The control law in use.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The Q_ref set.
    pub fn qref(&self) -> &QRefSet {
        &self.qref
    }

    /// Watchdog trips so far.
    pub fn watchdog_trips(&self) -> u32 {
        self.safety.watchdog_trips()
    }

    /// Forgets the per-arm history (after a follower dropped out): the next tick starts from the
    /// measured state as if the session had just begun.
    pub fn reset(&mut self) {
        self.state = Bimanual::default();
        self.safety.reset();
        self.nearest.reset();
    }

    /// Whether the next steps time their safety layer (`ControlOutput::safety_ns`): the
    /// pipeline sets it on the ticks whose stages it times.
    pub fn set_timed(&mut self, timed: bool) {
        self.timed = timed;
    }

    /// Why the watchdog last tripped.
    pub fn last_trip(&self) -> Option<TripReason> {
        self.out.last_trip
    }

    /// One control step for both arms: the law and the PD term per arm, then the safety layer.
    pub fn step(
        &mut self,
        kin: &Bimanual<ArmKinematics<'_>>,
        input: &Bimanual<PreprocessedArm>,
        targets: &Bimanual<Pose>,
    ) -> &ControlOutput {
        let qref_index = match self.kind {
            ControllerKind::Unibidex => {
                Some(self.nearest.nearest(&self.qref, &kin.left.q, &kin.right.q))
            }
            _ => None,
        };
        self.out.qref_index = qref_index.map(|k| k as u16);
        let cx = LawContext {
            kind: self.kind,
            c: &self.c,
            dt: self.dt,
            inv_dt: self.inv_dt,
            qref: &self.qref,
            qref_index,
        };
        let mut v = Bimanual::splat(JointVec::zeros());
        let mut steps = Bimanual::splat(LawStep {
            step: 0.0,
            valid: true,
        });
        for arm in Arm::BOTH {
            let st = &mut self.state[arm];
            let inc = law::increment(&cx, arm, st, &kin[arm], &input[arm], &targets[arm]);
            let Increment { dq, out, step } = inc;
            self.out.arms[arm] = out;
            steps[arm] = LawStep {
                step,
                valid: dq.is_some(),
            };
            if let Some(dq) = dq {
                v[arm] = pd(&self.c, self.dt, self.inv_dt, st, &dq);
            }
        }
        let t_safety = self.timed.then(std::time::Instant::now);
        let so = self.safety.apply(kin, &mut v, &steps);
        self.out.safety_ns = t_safety.map_or(0, |t| {
            u32::try_from(t.elapsed().as_nanos()).unwrap_or(u32::MAX)
        });
        for arm in Arm::BOTH {
            let o = &mut self.out.arms[arm];
            o.joint_limit_hits = so.hits[arm].position;
            o.velocity_limit_hits = so.hits[arm].velocity;
            o.acceleration_limit_hits = so.hits[arm].acceleration;
        }
        self.out.inter_arm_distance = so.inter_arm_distance;
        let wd = so.watchdog;
        self.out.watchdog_tripped = wd.tripped;
        self.out.resume = wd.resume;
        self.out.last_trip = wd.last_trip;
        self.out.watchdog_trips = wd.trips;
        self.out.watchdog = wd.holding;
        let holding = self.out.watchdog || self.out.resume;
        for arm in Arm::BOTH {
            self.safety.commit(arm, &kin[arm].q, &v[arm], holding);
            let st = &mut self.state[arm];
            let cmd = &mut self.out.commands[arm];
            cmd.gripper = input[arm].gripper;
            if holding {
                // Hold where the arm is; forget the history so resuming is smooth.
                st.hold_q = Some(kin[arm].q);
                st.dq_prev = JointVec::zeros();
                st.lf_smoothed = None;
                st.prev_target = None;
                st.ff = Vector6::zeros();
                st.ddq_f = JointVec::zeros();
                cmd.mode = CommandMode::Hold;
                cmd.velocity = JointVec::zeros();
                cmd.position = kin[arm].q;
            } else {
                cmd.mode = CommandMode::JointVelocity;
                cmd.velocity = v[arm];
                cmd.position = kin[arm].q + v[arm] * self.dt;
            }
        }
        &self.out
    }
}

/// The PD law, the same for every control law: the increment as a velocity, plus a low-passed
/// derivative term.
fn pd(c: &ControlConfig, dt: f64, inv_dt: f64, st: &mut ArmState, dq: &JointVec) -> JointVec {
    let a = dt / (c.kd_smoothing_s + dt);
    let v_p = dq * inv_dt;
    st.ddq_f += ((v_p - st.dq_prev) * inv_dt - st.ddq_f) * a;
    let v = v_p + st.ddq_f * c.kd;
    st.dq_prev = v_p;
    v
}

#[cfg(test)]
mod tests {
    use super::rotation_log;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn rotation_log_equals_the_scaled_axis_at_every_size() {
        let mut rnd = crate::test_rng(3);
        for k in 0..20_000 {
            let axis = Vector3::new(rnd(), rnd(), rnd()).normalize();
            // Angles from 1e-12 rad to π, both quaternion signs.
            let angle = std::f64::consts::PI * 10f64.powf(-12.0 * (k % 97) as f64 / 96.0);
            let mut q = UnitQuaternion::from_scaled_axis(axis * angle);
            if k % 2 == 1 {
                q = UnitQuaternion::new_unchecked(-q.into_inner());
            }
            let want = q.scaled_axis();
            let got = rotation_log(&q);
            assert!(
                (got - want).norm() <= 1e-15 * (1.0 + want.norm()),
                "angle {angle:e}: {got:?} vs {want:?}"
            );
        }
        assert_eq!(rotation_log(&UnitQuaternion::identity()), Vector3::zeros());
    }
}
