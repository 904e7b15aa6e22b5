//! The simulated operator: a person model that closes the loop on the robot's tool.
//!
//! The operator works through a plan per hand ([`Step`]s: reach a tool pose, open or close the
//! gripper, wait, wait for the other hand). It sees the follower through
//! [`InputDevice::observe`] (the tool centre point from forward kinematics of the measured joints)
//! but only after a reaction delay, and moves in discrete minimum-jerk submovements: after each
//! one it looks again (delayed), and when the tool is not yet within its tolerance it plans a
//! corrective submovement of `gain ×` the seen error, with signal-dependent endpoint noise and a
//! Fitts'-law duration. On top ride physiological tremor and device tracking noise; in VR also
//! occasional tracking glitches (dropouts, jumps) and clutch re-grips when the hand leaves its
//! comfortable range; with leader arms the operator solves its own IK on the leader model with a
//! bias toward a human-preferred posture (not the robot's `Q_ref`). The same [`OperatorParams`]
//! are used for every controller.

use crate::ik::solve_with_posture;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use unibidex_core::{
    Arm, ArmSample, Bimanual, FollowerState, JointVec, Modality, Nanos, Pose, Sample,
};
use unibidex_hal::{InputDevice, Poll};
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, forward_kinematics};

/// Parameters of the person model (one set for every controller; see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OperatorParams {
    /// Visual-motor reaction delay range, s (drawn once per trial).
    pub reaction_s: [f64; 2],
    /// Fraction of the seen error each corrective submovement removes.
    pub gain: f64,
    /// Signal-dependent endpoint noise: standard deviation as a fraction of the movement length.
    pub endpoint_noise: f64,
    /// Fitts'-law intercept, s.
    pub fitts_a_s: f64,
    /// Fitts'-law slope, s/bit.
    pub fitts_b_s: f64,
    /// Physiological tremor amplitude (per axis), m.
    pub tremor_m: f64,
    /// Tremor frequency, Hz.
    pub tremor_hz: f64,
    /// VR tracking noise, standard deviation per axis, m.
    pub vr_noise_m: f64,
    /// Rate of VR tracking glitches, per second.
    pub glitch_rate_hz: f64,
    /// Length of a glitch, s (range).
    pub glitch_s: [f64; 2],
    /// Size of a tracking jump, m.
    pub glitch_jump_m: f64,
    /// Hand travel from the clutch point beyond which the VR operator re-grips, m.
    pub vr_reach_m: f64,
    /// Wrist rotation beyond which the VR operator re-grips, rad.
    pub vr_wrist_rad: f64,
    /// Time a clutch re-grip takes, s.
    pub regrip_s: f64,
    /// Leader-arm joint reading noise, rad.
    pub lf_noise_rad: f64,
    /// The posture offset (added to the start configuration) a person holds the leader toward.
    pub lf_posture_offset: [f64; 7],
    /// Null-space gain of that posture bias in the operator's own IK.
    pub lf_posture_gain: f64,
    /// VR controller sample rate, Hz.
    pub vr_rate_hz: f64,
    /// Leader-arm sample rate, Hz.
    pub lf_rate_hz: f64,
    /// How far the leader arm's tool may lead the seen follower tool before the person stops
    /// building on it: beyond this, the next correction starts from where the follower is seen,
    /// not from where the leader is (a person whose robot does not follow stops pushing), m. (In
    /// VR the clutch bounds the lead: every re-grip re-anchors the relative motion.)
    pub max_lead_m: f64,
    /// Peak hand speed of a submovement, m/s, drawn once per trial in this range (people reach at
    /// peak hand speeds of about 0.5–1.5 m/s; a person does not slow down to the robot's tool
    /// speed limit of 1 m/s): longer movements take longer than Fitts' law alone says (a
    /// minimum-jerk profile peaks at 1.875 × its mean speed).
    pub max_speed_m_s: [f64; 2],
    /// Leader-arm joint calibration error, rad: every leader joint reads its true angle plus an
    /// offset drawn once per trial, uniformly in ±this (a GELLO is a separate, 3D-printed device
    /// whose servo-horn offsets are calibrated by matching a reference pose by eye: a few
    /// degrees remain). The person aligns the leader so the follower starts where it is, then
    /// compensates the offsets visually, from the follower's tool.
    pub lf_calibration_rad: f64,
}

impl Default for OperatorParams {
    fn default() -> Self {
        Self {
            reaction_s: [0.15, 0.25],
            gain: 0.9,
            endpoint_noise: 0.04,
            fitts_a_s: 0.12,
            fitts_b_s: 0.1,
            tremor_m: 0.0008,
            tremor_hz: 9.0,
            vr_noise_m: 0.0005,
            glitch_rate_hz: 0.05,
            glitch_s: [0.05, 0.25],
            glitch_jump_m: 0.05,
            vr_reach_m: 0.28,
            vr_wrist_rad: 1.3,
            regrip_s: 0.5,
            lf_noise_rad: 0.0005,
            lf_posture_offset: [0.05, 0.0, 0.25, 0.0, -0.2, 0.0, 0.15],
            lf_posture_gain: 0.15,
            vr_rate_hz: 90.0,
            lf_rate_hz: 500.0,
            max_lead_m: 0.04,
            max_speed_m_s: [0.5, 1.5],
            lf_calibration_rad: 3f64.to_radians(),
        }
    }
}

impl OperatorParams {
    /// The same person `speed` times as fast (the peak-hand-speed range multiplied, Fitts'-law
    /// intercept and slope divided by `speed`; reaction delay, noise, tremor and the clutch
    /// unchanged), with leader calibration offsets `calib` times as large. `(1, 1)` returns the
    /// parameters unchanged; non-finite or non-positive speeds and negative or non-finite
    /// calibration scales are treated as 1.
    pub fn scaled(mut self, speed: f64, calib: f64) -> Self {
        let speed = if speed.is_finite() && speed > 0.0 {
            speed
        } else {
            1.0
        };
        let calib = if calib.is_finite() && calib >= 0.0 {
            calib
        } else {
            1.0
        };
        if speed != 1.0 {
            self.max_speed_m_s = self.max_speed_m_s.map(|v| v * speed);
            self.fitts_a_s /= speed;
            self.fitts_b_s /= speed;
        }
        if calib != 1.0 {
            self.lf_calibration_rad *= calib;
        }
        self
    }
}

/// One step of a hand's plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Bring the tool centre point to `pos` (world, m) with the tool pointing down, turned by
    /// `yaw` (rad) about the vertical, within `tol_m` and `tol_rad`.
    Move {
        /// World position of the tool centre point, m.
        pos: Vector3<f64>,
        /// Yaw of the downward-pointing tool, rad.
        yaw: f64,
        /// Position tolerance, m.
        tol_m: f64,
        /// Orientation tolerance, rad.
        tol_rad: f64,
        /// Extra vertical tolerance while the tool is above the goal, m (an item resting on a
        /// surface, or fingers on the table, stop the descent: the person accepts that).
        tol_up_m: f64,
    },
    /// Set the gripper (0 open, 1 closed) and give it time to move.
    Grip(f64),
    /// Wait, s.
    Wait(f64),
    /// Wait until the other hand reaches its sync step with the same number.
    Sync(u32),
}

/// A tool-down orientation turned by `yaw` about world z.
pub fn tool_down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// A submovement of the hand (VR) or of the leader joints (LF).
#[derive(Debug, Clone, Copy)]
struct Submove {
    t0: f64,
    dur: f64,
    pos: [Vector3<f64>; 2],
    rot: [UnitQuaternion<f64>; 2],
    q: [JointVec; 2],
}

impl Submove {
    fn at(&self, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>, JointVec) {
        let s = if self.dur > 0.0 {
            min_jerk((t - self.t0) / self.dur)
        } else {
            1.0
        };
        (
            self.pos[0] + (self.pos[1] - self.pos[0]) * s,
            self.rot[0].slerp(&self.rot[1], s),
            self.q[0] + (self.q[1] - self.q[0]) * s,
        )
    }
    fn end(&self) -> f64 {
        self.t0 + self.dur
    }
}

/// What one hand is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Following the plan.
    Plan,
    /// VR clutch re-grip: released at `t0`, hand returning, engaged again at the end.
    Regrip { t0: f64 },
}

#[derive(Debug, Clone)]
struct Hand {
    plan: Vec<Step>,
    idx: usize,
    step_t0: f64,
    mv: Submove,
    next_look: f64,
    mode: Mode,
    engaged: bool,
    gripper: f64,
    tremor_phase: [f64; 3],
    glitch_until: f64,
    glitch_kind_jump: bool,
    glitch_offset: Vector3<f64>,
    regrips: u32,
    corrections: u32,
    lead_resets: u32,
}

/// Counters of what the operator did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct OperatorStats {
    /// Corrective submovements planned.
    pub submovements: u32,
    /// VR clutch re-grips.
    pub regrips: u32,
    /// VR tracking glitches.
    pub glitches: u32,
    /// Leader-arm corrections started from the seen follower because the leader led it by more
    /// than [`OperatorParams::max_lead_m`].
    pub lead_resets: u32,
}

/// The simulated operator, an [`InputDevice`].
pub struct HumanOperator {
    modality: Modality,
    p: OperatorParams,
    reaction: f64,
    rng: ChaCha8Rng,
    device_to_robot: UnitQuaternion<f64>,
    bases: Bimanual<Pose>,
    hands: Bimanual<Hand>,
    hands0: Bimanual<Pose>,
    posture: Bimanual<JointVec>,
    /// Leader joint calibration offsets (reading minus true angle), per arm.
    calib: Bimanual<JointVec>,
    /// Peak hand speed drawn for this trial, m/s.
    speed: f64,
    tcp: Model,
    flange: Model,
    data: Data<7>,
    /// Seen tool poses (world), newest last, with their times.
    seen: Vec<(f64, Bimanual<Pose>)>,
    seen_head: usize,
    next_sample: f64,
    seq: u64,
    last: Sample,
    glitches: u32,
}

/// Length of the observation ring (enough for the longest reaction delay at the control rate).
const SEEN_LEN: usize = 128;

impl HumanOperator {
    /// An operator for the modality, with one plan per hand. `bases` are the arms' world poses,
    /// `home` the arms' home joints (the person's preferred leader posture is set from them),
    /// `start` the joints the follower starts this subtask in (LF: the person aligns the leader so
    /// its readings match them), `device_to_robot` the pipeline's VR device rotation.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        modality: Modality,
        params: OperatorParams,
        plans: Bimanual<Vec<Step>>,
        bases: Bimanual<Pose>,
        home: Bimanual<JointVec>,
        start: Bimanual<JointVec>,
        device_to_robot: UnitQuaternion<f64>,
        seed: u64,
    ) -> Result<Self, unibidex_model::ModelError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let [r0, r1] = params.reaction_s;
        let reaction = r0 + (r1 - r0).max(0.0) * rng.random::<f64>();
        let [s0, s1] = params.max_speed_m_s;
        let speed = (s0 + (s1 - s0).max(0.0) * rng.random::<f64>()).max(1e-3);
        let c = params.lf_calibration_rad.max(0.0);
        let mut draw = || JointVec::from_fn(|_, _| (rng.random::<f64>() * 2.0 - 1.0) * c);
        let calib = Bimanual::new(draw(), draw());
        let tcp = Model::xarm7(&Xarm7Options {
            tip: Xarm7Tip::Tcp,
            gripper_payload: true,
        });
        let flange = Model::xarm7(&Xarm7Options::default());
        let data = Data::<7>::new(&tcp)?;
        let hold = UnitQuaternion::from_euler_angles(-0.6, 0.0, 0.0);
        let hands0 = Bimanual::new(
            Pose::from_parts(Translation3::new(-0.22, 1.05, -0.35), hold),
            Pose::from_parts(Translation3::new(0.22, 1.05, -0.35), hold),
        );
        let off = JointVec::from(params.lf_posture_offset);
        let mirror = JointVec::from_fn(|i, _| if i % 2 == 0 { -off[i] } else { off[i] });
        let posture = Bimanual::new(home.left + off, home.right + mirror);
        let mut mk = |plan: Vec<Step>, q: JointVec| Hand {
            plan,
            idx: 0,
            step_t0: 0.0,
            mv: Submove {
                t0: 0.0,
                dur: 0.0,
                pos: [Vector3::zeros(); 2],
                rot: [UnitQuaternion::identity(); 2],
                q: [q; 2],
            },
            next_look: reaction,
            mode: Mode::Plan,
            engaged: true,
            gripper: 0.0,
            tremor_phase: [
                rng.random::<f64>() * std::f64::consts::TAU,
                rng.random::<f64>() * std::f64::consts::TAU,
                rng.random::<f64>() * std::f64::consts::TAU,
            ],
            glitch_until: -1.0,
            glitch_kind_jump: false,
            glitch_offset: Vector3::zeros(),
            regrips: 0,
            corrections: 0,
            lead_resets: 0,
        };
        let Bimanual { left, right } = plans;
        // The physical leader starts where its readings match the follower's start joints.
        let hands = Bimanual::new(
            mk(left, start.left - calib.left),
            mk(right, start.right - calib.right),
        );
        Ok(Self {
            modality,
            p: params,
            reaction,
            rng,
            device_to_robot,
            bases,
            hands,
            hands0,
            posture,
            calib,
            speed,
            tcp,
            flange,
            data,
            seen: Vec::with_capacity(SEEN_LEN),
            seen_head: 0,
            next_sample: 0.0,
            seq: 0,
            last: Sample::default(),
            glitches: 0,
        })
    }

    /// The reaction delay drawn for this trial, s.
    pub fn reaction_s(&self) -> f64 {
        self.reaction
    }

    /// The peak hand speed drawn for this trial, m/s.
    pub fn peak_speed_m_s(&self) -> f64 {
        self.speed
    }

    /// The leader joint calibration offsets drawn for this trial (reading minus true angle), rad.
    pub fn calibration(&self, arm: Arm) -> JointVec {
        self.calib[arm]
    }

    /// `true` when both hands finished their plans.
    pub fn done(&self) -> bool {
        self.hands.left.idx >= self.hands.left.plan.len()
            && self.hands.right.idx >= self.hands.right.plan.len()
    }

    /// The gripper each hand commands (0 open, 1 closed).
    pub fn gripper(&self, arm: Arm) -> f64 {
        self.hands[arm].gripper
    }

    /// Whether each hand engages its arm now.
    pub fn engaged(&self, arm: Arm) -> bool {
        self.hands[arm].engaged
    }

    /// The index of the plan step each hand is on (the plan's length when done).
    pub fn step_index(&self, arm: Arm) -> usize {
        self.hands[arm].idx
    }

    /// What the operator did so far.
    pub fn stats(&self) -> OperatorStats {
        OperatorStats {
            submovements: self.hands.left.corrections + self.hands.right.corrections,
            regrips: self.hands.left.regrips + self.hands.right.regrips,
            glitches: self.glitches,
            lead_resets: self.hands.left.lead_resets + self.hands.right.lead_resets,
        }
    }

    /// The newest seen tool poses at least one reaction delay old.
    fn seen_at(&self, t: f64) -> Option<Bimanual<Pose>> {
        let n = self.seen.len();
        let mut best: Option<(f64, Bimanual<Pose>)> = None;
        for k in 0..n {
            let (ts, p) = self.seen[(self.seen_head + k) % n];
            if ts <= t - self.reaction && best.is_none_or(|(bt, _)| ts > bt) {
                best = Some((ts, p));
            }
        }
        best.map(|b| b.1)
    }

    fn gauss(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    fn leader_tool(&mut self, q: &JointVec) -> Pose {
        forward_kinematics(&self.tcp, &mut self.data, q);
        self.data.tip
    }

    /// Advances one hand's plan at time `t`.
    fn think(&mut self, arm: Arm, t: f64, seen: Option<&Bimanual<Pose>>, other_sync: Option<u32>) {
        let other = match arm {
            Arm::Left => Arm::Right,
            Arm::Right => Arm::Left,
        };
        let _ = other;
        // Clutch re-grip in progress (VR).
        if let Mode::Regrip { t0 } = self.hands[arm].mode {
            let h = &mut self.hands[arm];
            if t >= t0 + self.p.regrip_s {
                h.engaged = true;
                h.mode = Mode::Plan;
                h.next_look = t + self.reaction;
            } else if t >= t0 + 0.1 && h.mv.end() <= t0 {
                // Hand released: bring it back toward the middle of its comfortable range.
                let (p, r, q) = h.mv.at(t);
                h.mv = Submove {
                    t0: t,
                    dur: (self.p.regrip_s - 0.2).max(0.1),
                    pos: [p, p * 0.1],
                    rot: [r, UnitQuaternion::identity().slerp(&r, 0.1)],
                    q: [q, q],
                };
            }
            return;
        }
        let Some(step) = self.hands[arm].plan.get(self.hands[arm].idx).copied() else {
            return;
        };
        let step_t0 = self.hands[arm].step_t0;
        let mut advance = false;
        match step {
            Step::Grip(g) => {
                self.hands[arm].gripper = g;
                if t - step_t0 >= 0.3 {
                    advance = true;
                }
            }
            Step::Wait(s) => advance = t - step_t0 >= s,
            Step::Sync(k) => advance = other_sync.is_some_and(|o| o >= k),
            Step::Move {
                pos,
                yaw,
                tol_m,
                tol_rad,
                tol_up_m,
            } => {
                let h = &self.hands[arm];
                if t < h.mv.end() || t < h.next_look {
                    return;
                }
                let Some(seen) = seen else { return };
                let tool = seen[arm];
                let goal_rot = tool_down(yaw);
                let e = pos - tool.translation.vector;
                let er = (goal_rot * tool.rotation.inverse()).scaled_axis();
                let exy = (e.x * e.x + e.y * e.y).sqrt();
                let above = e.z < 0.0 && -e.z < tol_up_m + tol_m && exy < tol_m;
                if (e.norm() < tol_m || above) && er.norm() < tol_rad {
                    advance = true;
                } else {
                    self.plan_correction(arm, t, &tool, e, er, tol_m);
                }
            }
        }
        if advance {
            let h = &mut self.hands[arm];
            h.idx += 1;
            h.step_t0 = t;
            h.next_look = t;
        }
    }

    fn plan_correction(
        &mut self,
        arm: Arm,
        t: f64,
        seen: &Pose,
        e: Vector3<f64>,
        er: Vector3<f64>,
        tol: f64,
    ) {
        let gain = self.p.gain;
        let dist = e.norm();
        let noise = Vector3::new(self.gauss(), self.gauss(), self.gauss())
            * (self.p.endpoint_noise * dist * gain);
        let base_rot = self.bases[arm].rotation;
        // World error into the arm's base axes (the frame both mappings move the tool in).
        let d = base_rot.inverse() * (e * gain + noise);
        let dr = UnitQuaternion::from_scaled_axis(base_rot.inverse() * er * gain);
        let bits = (1.0 + dist / tol.max(1e-3)).log2() + (1.0 + er.norm() / 0.05).log2() * 0.5;
        let dur =
            (self.p.fitts_a_s + self.p.fitts_b_s * bits).max(1.875 * dist * gain / self.speed);
        let (p0, r0, q0) = self.hands[arm].mv.at(t);
        let (p1, r1, q1) = match self.modality {
            Modality::Vr => {
                let reach = self.p.vr_reach_m;
                let wrist = self.p.vr_wrist_rad;
                // (A VR hand's lead over the robot is bounded by the clutch: every re-grip
                // re-anchors the relative motion.)
                let mut p1 = p0 + d;
                let mut r1 = dr * r0;
                let out_p = p1.norm() > reach && p0.norm() > 0.8 * reach;
                let out_r = r1.angle() > wrist && r0.angle() > 0.8 * wrist;
                if out_p || out_r {
                    // At the edge of the comfortable range and the goal is further out: release
                    // the clutch, bring the hand back, engage again (the arm stays put).
                    let h = &mut self.hands[arm];
                    h.engaged = false;
                    h.mode = Mode::Regrip { t0: t };
                    h.regrips += 1;
                    h.mv = Submove {
                        t0: t,
                        dur: 0.0,
                        pos: [p0, p0],
                        rot: [r0, r0],
                        q: [q0, q0],
                    };
                    return;
                }
                // Otherwise move as far as the comfortable range allows.
                if p1.norm() > reach {
                    p1 *= reach / p1.norm();
                }
                if r1.angle() > wrist
                    && let Some((axis, _)) = r1.axis_angle()
                {
                    r1 = UnitQuaternion::from_axis_angle(&axis, wrist);
                }
                (p1, r1, q0)
            }
            Modality::Lf => {
                // The leader stands in for the follower (same base, nominally the same
                // kinematics): the person moves the physical leader, the follower goes where the
                // leader's readings (true angles + calibration offsets) say.
                let mut cur = self.leader_tool(&q0);
                let read = self.leader_tool(&(q0 + self.calib[arm]));
                let seen_base = self.bases[arm].inverse() * seen;
                // The lead the person feels: the follower lagging behind (or blocked short of)
                // where the leader sends it, not the steady calibration offset.
                let lead = read.translation.vector - seen_base.translation.vector;
                if lead.norm() > self.p.max_lead_m {
                    // The follower did not follow: aim from where it is, not from the leader
                    // (the leader pulled back by the lead, in its own coordinates).
                    cur = Pose::from_parts(
                        Translation3::from(cur.translation.vector - lead),
                        seen_base.rotation * read.rotation.inverse() * cur.rotation,
                    );
                    self.hands[arm].lead_resets += 1;
                }
                let want = Pose::from_parts(
                    Translation3::from(cur.translation.vector + d),
                    dr * cur.rotation,
                );
                let posture = self.posture[arm];
                let q1 = solve_with_posture(
                    &self.tcp,
                    &mut self.data,
                    &want,
                    &q0,
                    &posture,
                    self.p.lf_posture_gain,
                );
                (p0, r0, q1)
            }
        };
        let reaction = self.reaction;
        let h = &mut self.hands[arm];
        h.corrections += 1;
        h.mv = Submove {
            t0: t,
            dur,
            pos: [p0, p1],
            rot: [r0, r1],
            q: [q0, q1],
        };
        h.next_look = t + dur + reaction;
    }

    fn sync_of(&self, arm: Arm) -> Option<u32> {
        let h = &self.hands[arm];
        match h.plan.get(h.idx) {
            Some(Step::Sync(k)) => Some(*k),
            None => Some(u32::MAX),
            Some(_) => h.plan[..h.idx].iter().rev().find_map(|s| {
                if let Step::Sync(k) = s {
                    Some(*k)
                } else {
                    None
                }
            }),
        }
    }

    fn sample_at(&mut self, t: f64) -> Sample {
        let seen = self.seen_at(t);
        for arm in Arm::BOTH {
            let other = if arm == Arm::Left {
                Arm::Right
            } else {
                Arm::Left
            };
            let os = self.sync_of(other);
            self.think(arm, t, seen.as_ref(), os);
        }
        let mut s = Sample {
            stamp: Nanos::from_secs_f64(t),
            seq: self.seq,
            ..Sample::default()
        };
        for arm in Arm::BOTH {
            let (p, r, q) = self.hands[arm].mv.at(t);
            let tremor = {
                let h = &self.hands[arm];
                let w = 2.0 * std::f64::consts::PI * self.p.tremor_hz * t;
                Vector3::new(
                    (w + h.tremor_phase[0]).sin(),
                    (w * 1.07 + h.tremor_phase[1]).sin(),
                    (w * 0.93 + h.tremor_phase[2]).sin(),
                ) * self.p.tremor_m
            };
            match self.modality {
                Modality::Vr => {
                    let noise =
                        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * self.p.vr_noise_m;
                    // Tracking glitches.
                    let dt = 1.0 / self.p.vr_rate_hz;
                    if t >= self.hands[arm].glitch_until
                        && self.rng.random::<f64>() < self.p.glitch_rate_hz * dt
                    {
                        let [g0, g1] = self.p.glitch_s;
                        let len = g0 + (g1 - g0).max(0.0) * self.rng.random::<f64>();
                        let jump = self.rng.random::<bool>();
                        let dir = Vector3::new(self.gauss(), self.gauss(), self.gauss());
                        let off = dir.try_normalize(1e-9).unwrap_or_else(Vector3::x)
                            * self.p.glitch_jump_m;
                        let h = &mut self.hands[arm];
                        h.glitch_until = t + len;
                        h.glitch_kind_jump = jump;
                        h.glitch_offset = off;
                        self.glitches += 1;
                    }
                    let h = &self.hands[arm];
                    let glitching = t < h.glitch_until;
                    let jump = if glitching && h.glitch_kind_jump {
                        h.glitch_offset
                    } else {
                        Vector3::zeros()
                    };
                    let rr = self.device_to_robot;
                    let h0 = self.hands0[arm];
                    let pos = h0.translation.vector + rr.inverse() * (p + tremor + noise + jump);
                    let ori = rr.inverse() * r * rr * h0.rotation;
                    s.arms[arm] = ArmSample {
                        pose: Pose::from_parts(Translation3::from(pos), ori),
                        joints: None,
                        gripper: h.gripper,
                        engaged: h.engaged,
                        tracked: !glitching || h.glitch_kind_jump,
                    };
                }
                Modality::Lf => {
                    let n = self.p.lf_noise_rad;
                    let mut qn = q + self.calib[arm];
                    for i in 0..7 {
                        qn[i] += self.gauss() * n;
                    }
                    // Tremor reaches the leader through the hand: a small shoulder/elbow wobble.
                    qn[1] += tremor.x * 1.5;
                    qn[3] += tremor.z * 1.5;
                    forward_kinematics(&self.flange, &mut self.data, &qn);
                    let pose = self.data.tip;
                    s.arms[arm] = ArmSample {
                        pose,
                        joints: Some(qn),
                        gripper: self.hands[arm].gripper,
                        engaged: true,
                        tracked: true,
                    };
                }
            }
        }
        s
    }
}

impl InputDevice for HumanOperator {
    fn modality(&self) -> Modality {
        self.modality
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let t = now.as_secs_f64();
        if t + 1e-12 < self.next_sample {
            *out = self.last;
            return Poll::Stale;
        }
        let rate = match self.modality {
            Modality::Vr => self.p.vr_rate_hz,
            Modality::Lf => self.p.lf_rate_hz,
        };
        let period = 1.0 / rate.max(1.0);
        let ts = (t / period).floor() * period;
        self.next_sample = ts + period;
        self.seq += 1;
        self.last = self.sample_at(ts);
        *out = self.last;
        Poll::Fresh
    }

    fn observe(&mut self, now: Nanos, state: &Bimanual<FollowerState>) {
        let mut poses = Bimanual::splat(Pose::identity());
        for arm in Arm::BOTH {
            let q = state[arm].q;
            if !q.iter().all(|v| v.is_finite()) {
                return;
            }
            forward_kinematics(&self.tcp, &mut self.data, &q);
            poses[arm] = self.bases[arm] * self.data.tip;
        }
        let item = (now.as_secs_f64(), poses);
        if self.seen.len() < SEEN_LEN {
            self.seen.push(item);
        } else {
            self.seen[self.seen_head] = item;
            self.seen_head = (self.seen_head + 1) % SEEN_LEN;
        }
    }
}
