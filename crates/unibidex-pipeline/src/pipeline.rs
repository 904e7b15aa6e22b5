//! The whole per-tick pipeline: preprocess → retarget → control → haptics.

use crate::PipelineError;
use crate::config::PipelineConfig;
use crate::control::inter_arm::ArmCapsules;
use crate::control::qref::QRefSet;
use crate::control::{ArmKinematics, BimanualController};
use crate::haptics::Haptics;
use crate::preprocess::{PreprocessStats, Preprocessor};
use crate::retarget::Retargeter;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{
    Arm, ArmLimits, Bimanual, CycleRecord, FollowerState, HapticCue, JointCommand, JointVec,
    Modality, Nanos, Pose, Sample,
};
use unibidex_model::{Data, Model, joint_kinematics_and_jacobian_pair};

/// Where the two arms stand in the world.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellGeometry {
    /// World position of the left arm's base, m.
    pub left_base_xyz: [f64; 3],
    /// World yaw of the left arm's base, degrees.
    pub left_base_yaw_deg: f64,
    /// World position of the right arm's base, m.
    pub right_base_xyz: [f64; 3],
    /// World yaw of the right arm's base, degrees.
    pub right_base_yaw_deg: f64,
}

impl Default for CellGeometry {
    /// [`unibidex_core::DEFAULT_MOUNTS`]: side by side, 0.6 m apart, both facing +x (the
    /// table).
    fn default() -> Self {
        Self::from_mounts(&unibidex_core::DEFAULT_MOUNTS)
    }
}

impl CellGeometry {
    /// Checks every setting against its stated range: base positions within `[-10, 10]` m,
    /// yaws within `[-360, 360]` degrees.
    pub fn validate(&self) -> Result<(), unibidex_core::InvalidSetting> {
        use unibidex_core::setting::{Range, check, check_each};
        let xyz = Range::closed(-10.0, 10.0).unit("m");
        let yaw = Range::closed(-360.0, 360.0).unit("degrees");
        check_each("left_base_xyz", &self.left_base_xyz, xyz)?;
        check("left_base_yaw_deg", self.left_base_yaw_deg, yaw)?;
        check_each("right_base_xyz", &self.right_base_xyz, xyz)?;
        check("right_base_yaw_deg", self.right_base_yaw_deg, yaw)
    }

    /// The layout in the form the config file gives (degrees).
    pub fn from_mounts(m: &Bimanual<unibidex_core::ArmMount>) -> Self {
        Self {
            left_base_xyz: m.left.position,
            left_base_yaw_deg: m.left.yaw_rad.to_degrees(),
            right_base_xyz: m.right.position,
            right_base_yaw_deg: m.right.yaw_rad.to_degrees(),
        }
    }

    /// Where the arms stand: what the simulated cell mounts its arms at and the bases are
    /// computed from.
    pub fn mounts(&self) -> Bimanual<unibidex_core::ArmMount> {
        let m = |position: [f64; 3], yaw_deg: f64| unibidex_core::ArmMount {
            position,
            yaw_rad: yaw_deg.to_radians(),
        };
        Bimanual::new(
            m(self.left_base_xyz, self.left_base_yaw_deg),
            m(self.right_base_xyz, self.right_base_yaw_deg),
        )
    }

    /// The world pose of each arm's base.
    pub fn bases(&self) -> Bimanual<Pose> {
        let m = self.mounts();
        Bimanual::new(m.left.pose(), m.right.pose())
    }
}

/// The control pipeline for a bimanual cell. Built once; [`Pipeline::step`] allocates nothing.
#[derive(Debug, Clone)]
pub struct Pipeline {
    config: PipelineConfig,
    model: Model,
    data: Bimanual<Data<7>>,
    bases: Bimanual<Pose>,
    /// The right arm's base in the left arm's base frame: the common frame of the capsules.
    right_in_left: Pose,
    pre: Preprocessor,
    retarget: Retargeter,
    control: BimanualController,
    haptics: Bimanual<Haptics>,
    last_good_q: Bimanual<Option<JointVec>>,
    last_q: Bimanual<JointVec>,
    /// Link capsules of both arms, in the left arm's base frame.
    capsules: Bimanual<ArmCapsules>,
    tools: Bimanual<Pose>,
    tick: u64,
}

/// Joint limits of a 7-DoF model, with the configured acceleration limit.
pub fn arm_limits(model: &Model, acceleration: f64) -> Result<ArmLimits, PipelineError> {
    if model.dof() != 7 {
        return Err(PipelineError::Config(
            "the follower model must have 7 joints",
        ));
    }
    let j = model.joints();
    let f = |g: &dyn Fn(usize) -> f64| JointVec::from_fn(|i, _| g(i));
    Ok(ArmLimits {
        lower: f(&|i| j[i].lower),
        upper: f(&|i| j[i].upper),
        velocity: f(&|i| j[i].velocity),
        acceleration: JointVec::repeat(acceleration),
        effort: f(&|i| j[i].effort),
    })
}

/// The time from `a` to `b`, ns (0 when either was not taken; saturates at `u32::MAX`, 4.3 s).
#[inline]
fn span_ns(a: Option<std::time::Instant>, b: Option<std::time::Instant>) -> u32 {
    match (a, b) {
        (Some(a), Some(b)) => {
            u32::try_from(b.saturating_duration_since(a).as_nanos()).unwrap_or(u32::MAX)
        }
        _ => 0,
    }
}

/// The pose written into a cycle record for a tick on which it was not computed: every
/// component NaN.
fn unknown_pose() -> Pose {
    Pose::from_parts(
        Translation3::new(f64::NAN, f64::NAN, f64::NAN),
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            f64::NAN,
            f64::NAN,
            f64::NAN,
            f64::NAN,
        )),
    )
}

impl Pipeline {
    /// Builds the pipeline for two arms of `model` placed by `geometry`, fed by a device of the
    /// given modality.
    pub fn new(
        config: &PipelineConfig,
        model: Model,
        qref: QRefSet,
        geometry: &CellGeometry,
        modality: Modality,
    ) -> Result<Self, PipelineError> {
        config.validate()?;
        geometry.validate()?;
        let limits = arm_limits(&model, config.safety.acceleration_limit)?;
        qref.check_limits(&limits)?;
        let data = Bimanual::new(Data::<7>::new(&model)?, Data::<7>::new(&model)?);
        let bases = geometry.bases();
        let dt = config.dt();
        Ok(Self {
            config: config.clone(),
            data,
            bases,
            right_in_left: bases.left.inverse() * bases.right,
            pre: Preprocessor::new(&config.preprocess, modality),
            retarget: Retargeter::new(&config.retarget, &bases),
            control: BimanualController::new(
                config.controller,
                &config.control,
                &config.safety,
                &config.watchdog,
                dt,
                Bimanual::splat(limits),
                qref,
            ),
            haptics: Bimanual::splat(Haptics::new(&config.haptics, dt, &model)?),
            last_good_q: Bimanual::default(),
            last_q: Bimanual::default(),
            capsules: Bimanual::splat(ArmCapsules::new(
                [Point3::origin(); 7],
                [Vector3::z(); 7],
                Point3::origin(),
            )),
            tools: Bimanual::splat(Pose::identity()),
            tick: 0,
            model,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    /// The input modality the pipeline was built for.
    pub fn modality(&self) -> Modality {
        self.pre.modality()
    }

    /// The robot model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The Q_ref set the null-space term pulls toward.
    pub fn qref(&self) -> &QRefSet {
        self.control.qref()
    }

    /// World poses of the arm bases.
    pub fn bases(&self) -> &Bimanual<Pose> {
        &self.bases
    }

    /// What the preprocessing rejected or held so far.
    pub fn preprocess_stats(&self) -> PreprocessStats {
        self.pre.stats()
    }

    /// The controller (for its Q_ref set and counters).
    pub fn controller(&self) -> &BimanualController {
        &self.control
    }

    /// One control tick (Modules 1–3): from the newest device sample (`fresh` when it is new this
    /// tick) and the followers' state to the commands, written with everything else into `rec`.
    /// Call [`Pipeline::haptics_step`] after sending the commands for Module 4.
    pub fn step(
        &mut self,
        now: Nanos,
        sample: &Sample,
        fresh: bool,
        state: &Bimanual<FollowerState>,
        rec: &mut CycleRecord,
    ) -> Bimanual<JointCommand> {
        let dt = self.config.dt();
        // Stage timing on one tick in `STAGE_TIMING_EVERY`: one clock read per stage boundary.
        let timed = self
            .tick
            .is_multiple_of(unibidex_core::cycle::STAGE_TIMING_EVERY);
        let t_start = timed.then(std::time::Instant::now);
        let pre = self.pre.step(now, sample, fresh, dt);
        let t_pre = timed.then(std::time::Instant::now);
        rec.stages.step_timed = timed;
        rec.stages.preprocess_ns = span_ns(t_start, t_pre);
        rec.stages.kinematics_ns = 0;
        rec.stages.retarget_ns = 0;
        rec.stages.control_ns = 0;
        rec.stages.safety_ns = 0;
        if !(state.left.online && state.right.online) {
            // A follower is not reporting: hold both arms, forget the controller's history, and
            // re-anchor once both are back. The record of such a tick has no kinematics: its tool
            // and target poses, manipulability and inter-arm distance are NaN, its Q_ref index is
            // `None`, its tracking errors, IK residual and limit counts are 0, and
            // `state.online` of at least one arm is `false`.
            self.control.reset();
            self.retarget.request_reanchor();
            let hold = Bimanual::splat(JointCommand::hold());
            rec.tick = self.tick;
            self.tick += 1;
            rec.stamp = now;
            rec.sample = *sample;
            rec.input_fresh = pre.fresh;
            rec.watchdog = false;
            rec.watchdog_trips = self.control.watchdog_trips();
            // Nothing below was computed this tick: no value of an earlier tick is kept.
            rec.qref_index = None;
            rec.inter_arm_distance_m = f64::NAN;
            for arm in Arm::BOTH {
                let a = &mut rec.arms[arm];
                a.state = state[arm];
                a.command = hold[arm];
                a.tool = unknown_pose();
                a.target = unknown_pose();
                a.manipulability = f64::NAN;
                a.engaged = false;
                a.tracking_error_m = 0.0;
                a.tracking_error_rad = 0.0;
                a.ik_residual = 0.0;
                a.joint_limit_hits = 0;
                a.velocity_limit_hits = 0;
                a.acceleration_limit_hits = 0;
            }
            self.last_q = Bimanual::new(
                self.last_good_q.left.unwrap_or_else(JointVec::zeros),
                self.last_good_q.right.unwrap_or_else(JointVec::zeros),
            );
            return hold;
        }
        let mut q_now = Bimanual::splat(JointVec::zeros());
        let mut dq_now = Bimanual::splat(JointVec::zeros());
        for arm in Arm::BOTH {
            // A non-finite measurement never reaches the solver: use the last good one.
            let mut q = state[arm].q;
            if q.iter().all(|v| v.is_finite()) {
                self.last_good_q[arm] = Some(q);
            } else {
                q = self.last_good_q[arm].unwrap_or_else(JointVec::zeros);
            }
            q_now[arm] = q;
            dq_now[arm] = state[arm].dq.map(|v| if v.is_finite() { v } else { 0.0 });
        }
        // Both arms share the model: their kinematics run side by side in one pass.
        let Bimanual { left, right } = &mut self.data;
        joint_kinematics_and_jacobian_pair(&self.model, [left, right], [&q_now.left, &q_now.right]);
        for arm in Arm::BOTH {
            let d = &self.data[arm];
            let c = &mut self.capsules[arm];
            match arm {
                Arm::Left => c.set(&d.joint_frames, d.joint_axes(), &d.tip),
                Arm::Right => {
                    c.update(&self.right_in_left, &d.joint_frames, d.joint_axes(), &d.tip)
                }
            }
            self.tools[arm] = d.tip;
        }
        let t_kin = timed.then(std::time::Instant::now);
        let targets = *self.retarget.step(pre, &self.tools);
        let t_retarget = timed.then(std::time::Instant::now);
        let view = |arm: Arm| ArmKinematics {
            q: q_now[arm],
            dq: dq_now[arm],
            tool: &self.data[arm].tip,
            jacobian: &self.data[arm].jacobian,
            capsules: &self.capsules[arm],
        };
        let kin = Bimanual::new(view(Arm::Left), view(Arm::Right));
        self.control.set_timed(timed);
        let out = self.control.step(&kin, &pre.arms, &targets);
        let t_control = timed.then(std::time::Instant::now);
        rec.stages.kinematics_ns = span_ns(t_pre, t_kin);
        rec.stages.retarget_ns = span_ns(t_kin, t_retarget);
        // The law and PD apart from the safety layer, which the controller timed itself.
        rec.stages.safety_ns = out.safety_ns;
        rec.stages.control_ns = span_ns(t_retarget, t_control).saturating_sub(out.safety_ns);
        if out.resume {
            self.retarget.request_reanchor();
        }
        rec.tick = self.tick;
        self.tick += 1;
        rec.stamp = now;
        rec.sample = *sample;
        rec.input_fresh = pre.fresh;
        rec.qref_index = out.qref_index;
        rec.watchdog = out.watchdog;
        rec.watchdog_trips = out.watchdog_trips;
        rec.inter_arm_distance_m = out.inter_arm_distance;
        for arm in Arm::BOTH {
            let a = &mut rec.arms[arm];
            let o = &out.arms[arm];
            a.state = state[arm];
            a.command = out.commands[arm];
            a.tool = self.tools[arm];
            a.target = targets[arm];
            a.engaged = pre.arms[arm].engaged && !out.watchdog;
            a.ik_residual = o.ik_residual;
            a.tracking_error_m = o.error_m;
            a.tracking_error_rad = o.error_rad;
            a.manipulability = o.manipulability;
            a.joint_limit_hits = o.joint_limit_hits;
            a.velocity_limit_hits = o.velocity_limit_hits;
            a.acceleration_limit_hits = o.acceleration_limit_hits;
        }
        self.last_q = q_now;
        out.commands
    }

    /// Module 4 for the tick that [`Pipeline::step`] just ran: the external-torque estimate
    /// (see [`crate::haptics`]) and the haptic cues, written into `rec` and returned. Kept apart
    /// from `step` so the commands leave before the haptics are computed. While a follower is
    /// offline its estimate restarts.
    pub fn haptics_step(&mut self, rec: &mut CycleRecord) -> Bimanual<HapticCue> {
        let mut cues = Bimanual::<HapticCue>::default();
        for arm in Arm::BOTH {
            let state = &rec.arms[arm].state;
            let h = &mut self.haptics[arm];
            cues[arm] = if state.online {
                let q = self.last_q[arm];
                let dq = state.dq.map(|v| if v.is_finite() { v } else { 0.0 });
                h.step(&q, &dq, &state.tau)
            } else {
                h.reset();
                HapticCue::default()
            };
            rec.arms[arm].haptic = cues[arm];
        }
        cues
    }

    /// The haptics stage of `arm` (to set an identified friction model or a payload).
    pub fn haptics_mut(&mut self, arm: Arm) -> &mut Haptics {
        &mut self.haptics[arm]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_model::Xarm7Options;

    fn pipeline(kind: crate::ControllerKind) -> Pipeline {
        let cfg = PipelineConfig {
            controller: kind,
            ..PipelineConfig::default()
        };
        Pipeline::new(
            &cfg,
            Model::xarm7(&Xarm7Options::default()),
            QRefSet::default_xarm7(),
            &CellGeometry::default(),
            Modality::Vr,
        )
        .expect("default pipeline")
    }

    fn state(online: bool) -> FollowerState {
        FollowerState {
            q: JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]),
            online,
            ..FollowerState::default()
        }
    }

    fn all_nan(p: &Pose) -> bool {
        let t = p.translation.vector;
        let r = p.rotation.coords;
        t.iter().chain(r.iter()).all(|v| v.is_nan())
    }

    fn all_finite(p: &Pose) -> bool {
        let t = p.translation.vector;
        let r = p.rotation.coords;
        t.iter().chain(r.iter()).all(|v| v.is_finite())
    }

    #[test]
    fn an_offline_tick_keeps_nothing_of_the_tick_before() {
        for offline in [Arm::Left, Arm::Right] {
            let mut p = pipeline(crate::ControllerKind::Unibidex);
            let sample = Sample::default();
            let mut rec = CycleRecord::default();
            let both = Bimanual::splat(state(true));
            let dt = p.config().dt();
            let at = |k: u64| Nanos::from_secs_f64(k as f64 * dt);
            p.step(at(0), &sample, false, &both, &mut rec);
            // An online tick fills every field with this tick's values.
            assert!(rec.qref_index.is_some());
            assert!(rec.inter_arm_distance_m.is_finite());
            for arm in Arm::BOTH {
                let a = &rec.arms[arm];
                assert!(all_finite(&a.tool) && all_finite(&a.target));
                assert!(a.manipulability.is_finite() && a.manipulability > 0.0);
            }
            let mut half = both;
            half[offline].online = false;
            let cmds = p.step(at(1), &sample, false, &half, &mut rec);
            assert_eq!(rec.tick, 1);
            assert_eq!(rec.stamp, at(1));
            assert_eq!(rec.qref_index, None);
            assert!(rec.inter_arm_distance_m.is_nan());
            assert!(!rec.arms[offline].state.online);
            for arm in Arm::BOTH {
                let a = &rec.arms[arm];
                assert!(all_nan(&a.tool), "{arm:?} tool {:?}", a.tool);
                assert!(all_nan(&a.target), "{arm:?} target {:?}", a.target);
                assert!(a.manipulability.is_nan());
                assert!(!a.engaged);
                assert_eq!(a.tracking_error_m, 0.0);
                assert_eq!(a.tracking_error_rad, 0.0);
                assert_eq!(a.ik_residual, 0.0);
                assert_eq!(a.joint_limit_hits + a.velocity_limit_hits, 0);
                assert_eq!(a.acceleration_limit_hits, 0);
                assert_eq!(a.command, JointCommand::hold());
                assert_eq!(cmds[arm], JointCommand::hold());
                assert_eq!(a.state, half[arm]);
            }
            // Back online: this tick's values again.
            p.step(at(2), &sample, false, &both, &mut rec);
            assert!(rec.qref_index.is_some());
            assert!(rec.inter_arm_distance_m.is_finite());
            for arm in Arm::BOTH {
                assert!(all_finite(&rec.arms[arm].tool));
                assert!(rec.arms[arm].manipulability.is_finite());
            }
        }
    }
}
