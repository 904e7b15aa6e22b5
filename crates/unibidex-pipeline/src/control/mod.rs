//! Module 3, bimanual motion control.
//!
//! Per arm and tick, one of three control laws produces a joint increment `Δq` toward the target;
//! a PD law turns it into a joint velocity command; the same safety limits then clamp every
//! controller alike (joint position limits with a margin and braking distance, joint velocity and
//! acceleration limits, the inter-arm capsule distance), and an independent watchdog check can hold
//! both arms.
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
pub mod qref;

use crate::config::{ControlConfig, ControllerKind, JointMatching, SafetyConfig, WatchdogConfig};
use crate::preprocess::PreprocessedArm;
use dls::{Factor, Factors, Jacobian, Q};
use inter_arm::{ArmCapsules, DistanceTracker};
use nalgebra::{Vector3, Vector6};
use qref::{NearestTracker, QRefSet};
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
}

#[derive(Debug, Clone, Copy)]
struct ArmState {
    hold_q: Option<JointVec>,
    dq_prev: JointVec,
    v_prev: JointVec,
    q_prev: Option<JointVec>,
    lf_smoothed: Option<JointVec>,
    prev_target: Option<Pose>,
    ff: Vector6<f64>,
    ddq_f: JointVec,
    dq_meas_prev: JointVec,
}

impl Default for ArmState {
    fn default() -> Self {
        Self {
            hold_q: None,
            dq_prev: JointVec::zeros(),
            v_prev: JointVec::zeros(),
            q_prev: None,
            lf_smoothed: None,
            prev_target: None,
            ff: Vector6::zeros(),
            ddq_f: JointVec::zeros(),
            dq_meas_prev: JointVec::zeros(),
        }
    }
}

/// One arm's limits in the form the control step compares against, fixed when the controller is
/// built (they depend on the configuration only).
#[derive(Debug, Clone, Copy)]
struct JointBounds {
    /// Velocity limit, rad/s (the arm's, times the configured scale).
    vmax: [f64; 7],
    /// Largest velocity change per tick, rad/s.
    dv_max: [f64; 7],
    /// Twice the acceleration limit, rad/s² (for the braking distance).
    two_a: [f64; 7],
    /// Position limits with the margin, rad.
    lo: [f64; 7],
    hi: [f64; 7],
    /// Velocity beyond which the watchdog trips on a command, rad/s.
    trip_v: [f64; 7],
}

impl JointBounds {
    fn new(lim: &ArmLimits, s: &SafetyConfig, w: &WatchdogConfig, dt: f64) -> Self {
        let a = |i: usize| s.acceleration_limit.min(lim.acceleration[i]);
        Self {
            vmax: std::array::from_fn(|i| lim.velocity[i] * s.velocity_scale),
            dv_max: std::array::from_fn(|i| a(i) * dt),
            two_a: std::array::from_fn(|i| 2.0 * a(i)),
            lo: std::array::from_fn(|i| lim.lower[i] + s.joint_margin_rad),
            hi: std::array::from_fn(|i| lim.upper[i] - s.joint_margin_rad),
            trip_v: std::array::from_fn(|i| {
                lim.velocity[i] * s.velocity_scale * w.command_tolerance
            }),
        }
    }
}

/// The bimanual controller: configuration, limits, Q_ref, and per-arm state.
#[derive(Debug, Clone)]
pub struct BimanualController {
    kind: ControllerKind,
    c: ControlConfig,
    s: SafetyConfig,
    w: WatchdogConfig,
    dt: f64,
    inv_dt: f64,
    bounds: Bimanual<JointBounds>,
    qref: QRefSet,
    state: Bimanual<ArmState>,
    hold_until: f64,
    time: f64,
    trips: u32,
    distance: DistanceTracker,
    nearest: NearestTracker,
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
            s: safety.clone(),
            w: watchdog.clone(),
            dt,
            inv_dt: 1.0 / dt,
            bounds: limits.map(|l| JointBounds::new(&l, safety, watchdog, dt)),
            qref,
            state: Bimanual::default(),
            hold_until: 0.0,
            time: 0.0,
            trips: 0,
            distance: DistanceTracker::default(),
            nearest: NearestTracker::default(),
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
        self.trips
    }

    /// Forgets the per-arm history (after a follower dropped out): the next tick starts from the
    /// measured state as if the session had just begun.
    pub fn reset(&mut self) {
        self.state = Bimanual::default();
        self.distance.reset();
        self.nearest.reset();
    }

    /// Why the watchdog last tripped.
    pub fn last_trip(&self) -> Option<TripReason> {
        self.out.last_trip
    }

    /// One control step for both arms.
    pub fn step(
        &mut self,
        kin: &Bimanual<ArmKinematics<'_>>,
        input: &Bimanual<PreprocessedArm>,
        targets: &Bimanual<Pose>,
    ) -> &ControlOutput {
        self.time += self.dt;
        let qref_index = match self.kind {
            ControllerKind::Unibidex => {
                Some(self.nearest.nearest(&self.qref, &kin.left.q, &kin.right.q))
            }
            _ => None,
        };
        self.out.qref_index = qref_index.map(|k| k as u16);
        let mut ik_step_max: f64 = 0.0;
        let mut v = Bimanual::splat(JointVec::zeros());
        for arm in Arm::BOTH {
            let (vel, o, step) =
                self.arm_law(arm, &kin[arm], &input[arm], &targets[arm], qref_index);
            v[arm] = vel;
            self.out.arms[arm] = o;
            ik_step_max = ik_step_max.max(step);
        }
        // Inter-arm distance: slow, then stop, motion that brings the arms closer.
        let closest =
            self.distance
                .closest(kin.left.capsules, kin.right.capsules, self.s.link_radius_m);
        self.out.inter_arm_distance = closest.distance;
        if closest.distance < self.s.inter_arm_slow_m {
            let vl: [f64; 7] = v.left.into();
            let vr: [f64; 7] = v.right.into();
            let rate =
                inter_arm::distance_rate(&closest, kin.left.capsules, kin.right.capsules, &vl, &vr);
            if rate < 0.0 {
                let k = inter_arm::approach_scale(
                    closest.distance,
                    self.s.inter_arm_slow_m,
                    self.s.inter_arm_stop_m,
                );
                v.left *= k;
                v.right *= k;
            }
        }
        // Independent watchdog check on what is about to be sent and on what was measured.
        self.out.watchdog_tripped = false;
        self.out.resume = false;
        if self.w.enabled {
            let mut reason = (ik_step_max > self.w.max_ik_step_rad).then_some(TripReason::IkStep);
            for arm in Arm::BOTH {
                let st = &self.state[arm];
                if let Some(qp) = st.q_prev
                    && (kin[arm].q - qp).amax() > self.w.max_measured_jump_rad
                {
                    reason = Some(TripReason::MeasuredJump);
                }
                let trip_v = &self.bounds[arm].trip_v;
                if v[arm].iter().zip(trip_v).any(|(x, t)| x.abs() > *t) {
                    reason = Some(TripReason::Command);
                }
                if !v[arm].iter().all(|x| x.is_finite()) {
                    reason = Some(TripReason::NonFinite);
                }
            }
            let trip = reason.is_some();
            if trip {
                self.out.last_trip = reason;
            }
            let holding = self.time < self.hold_until;
            if trip && !holding {
                self.trips += 1;
                self.out.watchdog_tripped = true;
                self.hold_until = self.time + self.w.hold_s;
                tracing::warn!(
                    trips = self.trips,
                    reason = reason.map_or("", TripReason::describe),
                    "watchdog tripped: holding both arms"
                );
            }
            self.out.watchdog_trips = self.trips;
            let was = self.out.watchdog;
            self.out.watchdog = self.time < self.hold_until;
            if was && !self.out.watchdog {
                self.out.resume = true;
            }
        }
        for arm in Arm::BOTH {
            let st = &mut self.state[arm];
            st.q_prev = Some(kin[arm].q);
            let cmd = &mut self.out.commands[arm];
            cmd.gripper = input[arm].gripper;
            if self.out.watchdog || self.out.resume {
                // Hold where the arm is; forget the history so resuming is smooth.
                st.hold_q = Some(kin[arm].q);
                st.v_prev = JointVec::zeros();
                st.dq_prev = JointVec::zeros();
                st.lf_smoothed = None;
                st.prev_target = None;
                st.ff = Vector6::zeros();
                st.ddq_f = JointVec::zeros();
                cmd.mode = CommandMode::Hold;
                cmd.velocity = JointVec::zeros();
                cmd.position = kin[arm].q;
            } else {
                st.v_prev = v[arm];
                cmd.mode = CommandMode::JointVelocity;
                cmd.velocity = v[arm];
                cmd.position = kin[arm].q + v[arm] * self.dt;
            }
        }
        &self.out
    }

    /// One arm's control law and limits: returns the velocity, the details, and the largest IK
    /// joint increment (for the watchdog).
    fn arm_law(
        &mut self,
        arm: Arm,
        k: &ArmKinematics<'_>,
        input: &PreprocessedArm,
        target: &Pose,
        qref_index: Option<usize>,
    ) -> (JointVec, ArmOutput, f64) {
        let c = &self.c;
        let mut o = ArmOutput::default();
        let j = k.jacobian;
        let wr = c.rotation_weight;
        // The rotation-weighted Jacobian W J, W = diag(1, 1, 1, wr, wr, wr), and its Gram matrix
        // W J Jᵀ W, whose determinant is wr⁶ det(JJᵀ): that gives the (unweighted) manipulability.
        // (Built in one pass over J, not as a copy scaled afterwards.)
        let w6 = [1.0, 1.0, 1.0, wr, wr, wr];
        let jw = Jacobian::from_fn(|r, col| j[(r, col)] * w6[r]);
        // The lower triangle is all the factorisations read.
        let jwjt = dls::gram_lower(&jw);
        let manipulability_of = |sqrt_det: f64| sqrt_det / (wr * wr * wr);
        let mut manipulability = None;
        let e_full = pose_error(k.tool, target);
        o.error_m = e_full.fixed_rows::<3>(0).norm();
        o.error_rad = e_full.fixed_rows::<3>(3).norm();
        let st = &mut self.state[arm];
        let following = input.engaged && !input.dropout;
        if following {
            st.hold_q = None;
            // Target velocity, low-passed (zero on the first tick after an anchor).
            let raw = match st.prev_target {
                Some(p) => pose_error(&p, target) * self.inv_dt,
                None => Vector6::zeros(),
            };
            let a = self.dt / (c.feedforward_smoothing_s + self.dt);
            st.ff += (raw - st.ff) * a;
            st.prev_target = Some(*target);
        } else {
            st.prev_target = None;
            st.ff = Vector6::zeros();
            if st.hold_q.is_none() {
                st.hold_q = Some(k.q);
            }
        }
        let mut ik_step = 0.0;
        // Every law yields the joint increment for this tick, Δq (rad per tick).
        let kp_dt = c.kp * self.dt;
        let dq: Q = match (self.kind, st.hold_q) {
            (_, Some(hq)) => (hq - k.q) * kp_dt,
            (ControllerKind::NaiveLf, None) => match input.joints {
                Some(lj) => {
                    let a = self.dt / (c.naive_lf_smoothing_s + self.dt);
                    let s = st.lf_smoothed.get_or_insert(k.q);
                    let prev = *s;
                    *s += (lj - *s) * a;
                    // P on the joint error plus the smoothed leader's own increment.
                    (*s - k.q) * kp_dt + (*s - prev)
                }
                None => JointVec::zeros(),
            },
            (kind, None) => {
                // Weighted, clipped Cartesian error.
                let ep = clip_norm(e_full.fixed_rows::<3>(0).into(), c.max_position_error_m);
                let er = clip_norm(e_full.fixed_rows::<3>(3).into(), c.max_rotation_error_rad);
                // The Cartesian increment wanted this tick: P on the pose error plus the target's
                // own motion (feed-forward).
                let mut e = Vector6::new(ep.x, ep.y, ep.z, er.x * wr, er.y * wr, er.z * wr) * kp_dt;
                if c.feedforward {
                    let ff = st.ff * self.dt;
                    e += Vector6::new(ff[0], ff[1], ff[2], ff[3] * wr, ff[4] * wr, ff[5] * wr);
                }
                let unibidex = kind == ControllerKind::Unibidex;
                let (w_q, dq_c) = match (unibidex, input.joints) {
                    (true, Some(lj)) => (
                        c.joint_matching_weight,
                        match c.joint_matching {
                            JointMatching::Increment => input.joint_increment,
                            JointMatching::Absolute => lj - k.q,
                        },
                    ),
                    _ => (0.0, JointVec::zeros()),
                };
                // Two factorisations in one interleaved pass: J Jᵀ itself (its determinant is the
                // manipulability, and it gives the exact projector N = I − J⁺J of the null-space
                // pull) and J Jᵀ + (μ² + w_q) I, the task step of Eq. (1).
                let mu2 = (c.damping * c.damping).max(1e-9);
                let mut fs = Factors::factor(&jwjt, [0.0, mu2 + w_q]);
                let exact = fs.is_spd(dls::PROJECTOR);
                let w = if exact {
                    manipulability_of(fs.sqrt_det_of(dls::PROJECTOR))
                } else {
                    0.0
                };
                manipulability = Some(w);
                // Near a singularity the task step's damping rises: factorise it again.
                if w < c.manipulability_threshold && c.manipulability_threshold > 0.0 {
                    let r = 1.0 - w / c.manipulability_threshold;
                    let lambda = mu2 + c.singular_damping * r * r;
                    fs = Factors::factor(&jwjt, [0.0, lambda + w_q]);
                }
                if !fs.is_spd(dls::TASK) {
                    o.manipulability = w;
                    return (JointVec::zeros(), o, f64::INFINITY);
                }
                // The pull moves only in the null space of J: with the exact pseudo-inverse the
                // tool does not move (J N = 0). At a singularity (J Jᵀ not invertible) there is
                // no well-defined projector this tick, and no pull.
                let pull = match (unibidex, qref_index, exact) {
                    (true, Some(kidx), true) => {
                        let (ql, qr) = self.qref.pair(kidx);
                        let q_star = if arm == Arm::Left { ql } else { qr };
                        Some((q_star - k.q) * c.nullspace_gain)
                    }
                    _ => None,
                };
                let (dq, residual) = dls::eq1_with_pull(&jw, &e, &dq_c, w_q, &fs, pull.as_ref());
                o.ik_residual = residual;
                ik_step = dq.amax();
                dq
            }
        };
        o.manipulability = manipulability.unwrap_or_else(|| {
            Factor::new(&jwjt, 0.0).map_or(0.0, |f| manipulability_of(f.sqrt_det()))
        });
        // PD law: the increment as a velocity, plus a low-passed derivative term.
        let a = self.dt / (c.kd_smoothing_s + self.dt);
        let v_p = dq * self.inv_dt;
        st.ddq_f += ((v_p - st.dq_prev) * self.inv_dt - st.ddq_f) * a;
        let mut v = v_p + st.ddq_f * c.kd;
        st.dq_prev = v_p;
        // Safety limits, the same for every law.
        let b = &self.bounds[arm];
        let mut vel_hits = 0;
        let mut acc_hits = 0;
        let mut pos_hits = 0;
        // Every value here is finite (non-finite ones are zeroed first), so plain comparisons
        // replace `f64::min`/`max` and their NaN handling.
        let clamp = |v: f64, lo: f64, hi: f64| {
            if v < lo {
                lo
            } else if v > hi {
                hi
            } else {
                v
            }
        };
        for i in 0..7 {
            let vmax = b.vmax[i];
            let v0 = if v[i].is_finite() { v[i] } else { 0.0 };
            // Acceleration, then velocity.
            let vp = st.v_prev[i];
            let va = clamp(v0, vp - b.dv_max[i], vp + b.dv_max[i]);
            acc_hits += u32::from(va != v0);
            let vv = clamp(va, -vmax, vmax);
            vel_hits += u32::from(vv != va);
            // Position, with room to brake at the acceleration limit: the largest velocity toward
            // each limit that still stops inside it is min(room / dt, sqrt(2 a room)), never
            // asked to exceed vmax backwards. The square root is only taken when the braking
            // bound is the one that binds (rarely).
            let room_hi = b.hi[i] - k.q[i];
            let room_lo = k.q[i] - b.lo[i];
            let mut v_hi = room_hi * self.inv_dt;
            let mut v_lo = -room_lo * self.inv_dt;
            if vv > 0.0 {
                let r2 = b.two_a[i] * if room_hi > 0.0 { room_hi } else { 0.0 };
                if vv * vv > r2 && v_hi > r2.sqrt() {
                    v_hi = r2.sqrt();
                }
            } else if vv < 0.0 {
                let r2 = b.two_a[i] * if room_lo > 0.0 { room_lo } else { 0.0 };
                if vv * vv > r2 && v_lo < -r2.sqrt() {
                    v_lo = -r2.sqrt();
                }
            }
            let v_hi = if v_hi < -vmax { -vmax } else { v_hi };
            let v_lo = if v_lo > vmax { vmax } else { v_lo };
            v[i] = if vv > v_hi {
                v_hi
            } else if vv < v_lo {
                v_lo
            } else {
                vv
            };
            pos_hits += u32::from(v[i] != vv);
        }
        // Tool speed: scale the whole command (direction kept) so that the tool itself stays
        // within the Cartesian speed limit. A follower does not move exactly as commanded: one
        // that lags its command catches up faster than commanded afterwards (on a fast replay
        // the command held 1.00 m/s while the simulated tool moved at 1.16 m/s over 40 ms). So
        // besides the command's own tool speed `|J v|`, the tool's next velocity is predicted
        // as the command plus the follower's deviation from the last command, extrapolated one
        // tick with its measured acceleration, `d = J (dq + (dq − dq_before) − v_prev)`, and
        // the scale `s` is also kept where `|s J v + d| ≤ limit`. A follower that does what it
        // is told has `d ≈ 0`, and then only the command's own speed counts.
        let lim = self.s.max_tool_speed_m_s;
        let jp = j.fixed_rows::<3>(0);
        let u: Vector3<f64> = jp * v;
        let tool_speed = u.norm();
        let dq_before = st.dq_meas_prev;
        st.dq_meas_prev = k.dq;
        if tool_speed > 0.0 && tool_speed.is_finite() {
            let mut s = if tool_speed > lim {
                lim / tool_speed
            } else {
                1.0
            };
            let d: Vector3<f64> = jp * (k.dq * 2.0 - dq_before - st.v_prev);
            if d.iter().all(|x| x.is_finite()) && (u * s + d).norm() > lim {
                // The largest s' ≤ s with |s' u + d| ≤ lim: the positive root of
                // |u|² s'² + 2 (u·d) s' + |d|² − lim² = 0; when the follower alone is already
                // too fast (|d| ≥ lim), the s' that brings the tool nearest to rest.
                let a = tool_speed * tool_speed;
                let b = u.dot(&d);
                let c = d.norm_squared() - lim * lim;
                let s_pred = if c < 0.0 {
                    (-b + (b * b - a * c).sqrt()) / a
                } else {
                    -b / a
                };
                s = if s_pred < 0.0 {
                    0.0
                } else if s_pred < s {
                    s_pred
                } else {
                    s
                };
            }
            if s < 1.0 {
                v *= s;
                vel_hits += 1;
            }
        }
        o.joint_limit_hits = pos_hits;
        o.velocity_limit_hits = vel_hits;
        o.acceleration_limit_hits = acc_hits;
        (v, o, ik_step)
    }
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
