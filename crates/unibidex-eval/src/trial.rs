//! One subtask trial: the staged scene in a fresh [`SimCell`], the pipeline under test, the
//! simulated operator, and the judge that reads the outcome from the simulated world.

use crate::EvalError;
use crate::operator::{HumanOperator, OperatorParams, OperatorStats};
use crate::overshoot::OvershootDetector;
use crate::task::Subtask;
use nalgebra::Vector3;
use serde::Serialize;
use unibidex_core::{
    Arm, Bimanual, CycleRecord, FollowerState, JointCommand, JointVec, Modality, Nanos,
};
use unibidex_hal::{BimanualFollower, CommandLimiter, DeviceError, NoHaptics};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::{TickEnd, TickState};
use unibidex_sim::SimCell;

/// A deliberately broken set-up, for the test that the success criterion can fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sabotage {
    /// Nothing broken.
    #[default]
    None,
    /// The follower wrapper drops every command (the arms hold where they are): a controller that
    /// ignores its targets.
    DropCommands,
}

/// Why a subtask trial failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum Failure {
    /// The time limit passed.
    Timeout,
    /// A follower joint reached its position limit.
    JointLimit,
    /// The two arms touched.
    InterArmContact,
    /// The pipeline's watchdog tripped.
    Watchdog,
    /// An item slipped out of a closed gripper or fell off the table.
    DroppedItem,
    /// The operator finished but an item is not where it belongs.
    Misplaced,
}

impl Failure {
    /// Name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Failure::Timeout => "timeout",
            Failure::JointLimit => "joint-limit",
            Failure::InterArmContact => "inter-arm-contact",
            Failure::Watchdog => "watchdog",
            Failure::DroppedItem => "dropped-item",
            Failure::Misplaced => "misplaced",
        }
    }
}

/// Per-trial metrics of the control stack (over engaged ticks).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TrialMetrics {
    /// Control ticks run.
    pub ticks: u64,
    /// Sum of the position tracking error over engaged arm-ticks, m.
    pub tracking_sum_m: f64,
    /// Engaged arm-ticks.
    pub tracking_n: u64,
    /// Largest position tracking error, m.
    pub tracking_max_m: f64,
    /// Sum of squared tool jerk samples, (m/s³)².
    pub jerk_sq_sum: f64,
    /// Jerk samples.
    pub jerk_n: u64,
    /// Sum of IK residuals over arm-ticks.
    pub ik_residual_sum: f64,
    /// Largest IK residual.
    pub ik_residual_max: f64,
    /// Smallest manipulability seen.
    pub min_manipulability: f64,
    /// Smallest inter-arm capsule distance, m.
    pub min_inter_arm_m: f64,
    /// Time an engaged arm was stalled (error > 1 cm, tool speed < 5 mm/s), s.
    pub stalled_s: f64,
    /// Smallest distance of a measured follower joint to its position limit, rad (over both
    /// arms, every joint and tick).
    pub min_limit_margin_rad: f64,
    /// Joint-ticks the safety layer clamped at a position limit (both arms).
    pub position_clamps: u64,
    /// Joint-ticks the safety layer clamped at a velocity limit.
    pub velocity_clamps: u64,
    /// Joint-ticks the safety layer clamped at an acceleration limit.
    pub acceleration_clamps: u64,
    /// Large-error events ([`crate::overshoot`]), both arms.
    pub overshoot_events: u32,
    /// The largest overshoot of those events, m (0 without any).
    pub overshoot_max_m: f64,
    /// Sum of the events' overshoots, m.
    pub overshoot_sum_m: f64,
    /// Commands the last-line limiter replaced by a hold (both arms; see
    /// [`unibidex_hal::limiter`]).
    pub limiter_held: u64,
}

/// One trace point (for the report plots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// Tracking error per arm, m.
    pub tracking_m: [f64; 2],
    /// Manipulability per arm.
    pub manipulability: [f64; 2],
}

/// The outcome of one subtask trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskOutcome {
    /// Which subtask.
    pub subtask: Subtask,
    /// Success from the simulated world.
    pub success: bool,
    /// Why not.
    pub failure: Option<Failure>,
    /// Time the operator needed, s (until the last release and retreat).
    pub time_s: f64,
    /// Control-stack metrics.
    pub metrics: TrialMetrics,
    /// What the operator did.
    pub operator: OperatorStats,
    /// Error of each goal's item at the end (horizontal, m).
    pub goal_errors_m: Vec<f64>,
    /// Decimated trace (every 25th tick), when asked for.
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
    /// The follower joints at the end (where the next subtask of the routine starts from).
    #[serde(skip)]
    pub final_q: Bimanual<JointVec>,
}

/// Settings of a trial.
#[derive(Debug, Clone, Copy)]
pub struct TrialOptions {
    /// The person model.
    pub operator: OperatorParams,
    /// A test-only sabotage.
    pub sabotage: Sabotage,
    /// Keep a trace for the plots.
    pub trace: bool,
    /// Scale of every subtask's time limit (1 = the documented limits).
    pub time_limit_scale: f64,
}

impl Default for TrialOptions {
    fn default() -> Self {
        Self {
            operator: OperatorParams::default(),
            sabotage: Sabotage::None,
            trace: false,
            time_limit_scale: 1.0,
        }
    }
}

/// The simulated cell as the trial's follower, with the test-only sabotage
/// ([`Sabotage::DropCommands`]) in front of it.
pub(crate) struct Follower<'a> {
    cell: &'a mut SimCell,
    sabotage: Sabotage,
}

impl<'a> Follower<'a> {
    /// The cell as it is, without sabotage.
    pub(crate) fn new(cell: &'a mut SimCell) -> Self {
        Self {
            cell,
            sabotage: Sabotage::None,
        }
    }
}

impl BimanualFollower for Follower<'_> {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        self.cell.read(out)
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        let r = match self.sabotage {
            Sabotage::None => self.cell.command(cmd),
            Sabotage::DropCommands => self.cell.command(&Bimanual::splat(JointCommand::hold())),
        };
        if r.is_err() {
            tracing::debug!("the simulated cell rejected a command");
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) {
        self.cell.advance(dt);
    }

    fn hold(&mut self) {
        self.cell.hold();
    }

    fn estop(&mut self) {
        self.cell.estop();
    }

    fn scene_state(&self, out: &mut unibidex_core::SceneState) -> bool {
        self.cell.scene_state(out)
    }

    fn contact_force(&self) -> Option<Bimanual<[f64; 3]>> {
        self.cell.contact_force()
    }
}

/// Counts one large-error event's overshoot, m.
fn add_event(m: &mut TrialMetrics, o: f64) {
    m.overshoot_events += 1;
    m.overshoot_max_m = m.overshoot_max_m.max(o);
    m.overshoot_sum_m += o;
}

/// The follower model the pipeline uses (flange tip).
pub fn follower_model() -> Model {
    Model::xarm7(&Xarm7Options::default())
}

/// The pipeline the suite runs a controller with: the default settings, the follower model
/// ([`follower_model`]), the default cell geometry and the `Q_ref` set `qref`.
pub fn suite_pipeline(
    controller: ControllerKind,
    modality: Modality,
    qref: &QRefSet,
) -> Result<Pipeline, EvalError> {
    let cfg = PipelineConfig {
        controller,
        ..PipelineConfig::default()
    };
    Ok(Pipeline::new(
        &cfg,
        follower_model(),
        qref.clone(),
        &CellGeometry::default(),
        modality,
    )?)
}

/// What a [`Probe`] sees after every control tick: the pipeline's cycle record, the simulated
/// world and the operator.
pub type Probe<'p> = dyn FnMut(&CycleRecord, &SimCell, &HumanOperator) + 'p;

/// Runs one subtask trial for a controller and modality, the arms starting at home.
pub fn run_subtask(
    task: Subtask,
    modality: Modality,
    controller: ControllerKind,
    seed: u64,
    opts: &TrialOptions,
) -> Result<SubtaskOutcome, EvalError> {
    run_subtask_probed(task, modality, controller, seed, opts, &mut |_, _, _| {})
}

/// [`run_subtask`] with a probe called after every control tick (for diagnosis).
pub fn run_subtask_probed(
    task: Subtask,
    modality: Modality,
    controller: ControllerKind,
    seed: u64,
    opts: &TrialOptions,
    probe: &mut Probe<'_>,
) -> Result<SubtaskOutcome, EvalError> {
    run_subtask_from(task, modality, controller, seed, opts, None, probe)
}

/// [`run_subtask_probed`] with the arms starting at `start` (the joints the previous subtask of
/// the routine ended in; `None`: at home). The routine is one long-horizon session: the arms are
/// not reset between subtasks, only the scene is staged.
pub fn run_subtask_from(
    task: Subtask,
    modality: Modality,
    controller: ControllerKind,
    seed: u64,
    opts: &TrialOptions,
    start: Option<&Bimanual<JointVec>>,
    probe: &mut Probe<'_>,
) -> Result<SubtaskOutcome, EvalError> {
    run_subtask_with(
        task,
        modality,
        controller,
        seed,
        opts,
        start,
        &QRefSet::default_xarm7(),
        probe,
    )
}

/// [`run_subtask_from`] with the pipeline using the `Q_ref` set `qref` (a task's recorded set,
/// [`crate::qref::record_task_qref`]; the baselines do not use it).
#[allow(clippy::too_many_arguments)]
pub fn run_subtask_with(
    task: Subtask,
    modality: Modality,
    controller: ControllerKind,
    seed: u64,
    opts: &TrialOptions,
    start: Option<&Bimanual<JointVec>>,
    qref: &QRefSet,
    probe: &mut Probe<'_>,
) -> Result<SubtaskOutcome, EvalError> {
    let cfg = PipelineConfig {
        controller,
        ..PipelineConfig::default()
    };
    let dt = cfg.dt();
    let staged = crate::judge::stage(task, seed, start, dt)?;
    let mut judge = crate::judge::Judge::new(&staged);
    let crate::judge::Staged {
        mut cell,
        scene: sc,
        home,
        start,
        ..
    } = staged;
    let geometry = CellGeometry::default();
    let mut pipeline = suite_pipeline(controller, modality, qref)?;
    let d2r = unibidex_pipeline::preprocess::Preprocessor::new(&cfg.preprocess, modality)
        .device_to_robot();
    let mut op = HumanOperator::new(
        modality,
        opts.operator,
        sc.plans.clone(),
        geometry.bases(),
        home,
        start,
        d2r,
        seed ^ 0x9e37_79b9_7f4a_7c15,
    )?;
    let limit = task.time_limit_s() * opts.time_limit_scale.clamp(0.01, 100.0);
    let max_ticks = (limit / dt).round() as u64;
    let settle_ticks = (0.4 / dt).round() as u64;
    // The loop body is the one every session runs ([`unibidex_runtime::tick`]): haptics, the
    // e-stop path and the last-line limiter in front of the (possibly sabotaged) cell, as on
    // real arms.
    let limits = unibidex_runtime::tick::follower_limits(&pipeline)?;
    let mut follower = CommandLimiter::new(
        Follower {
            cell: &mut cell,
            sabotage: opts.sabotage,
        },
        limits,
    );
    let mut st = TickState::new(false);
    let mut m = TrialMetrics {
        min_manipulability: f64::INFINITY,
        min_inter_arm_m: f64::INFINITY,
        min_limit_margin_rad: f64::INFINITY,
        ..TrialMetrics::default()
    };
    let limits: Vec<(f64, f64)> = follower_model()
        .joints()
        .iter()
        .map(|j| (j.lower, j.upper))
        .collect();
    let mut overshoot: Bimanual<OvershootDetector> = Bimanual::default();

    let mut trace = Vec::new();
    let mut failure: Option<Failure> = None;
    let mut done_at: Option<u64> = None;
    let mut jerk_hist: Bimanual<[Vector3<f64>; 4]> = Bimanual::splat([Vector3::zeros(); 4]);
    let mut jerk_fill = 0usize;
    let jerk_every = 10u64;
    let mut prev_flange: Bimanual<Option<Vector3<f64>>> = Bimanual::default();
    let mut tick: u64 = 0;
    while tick < max_ticks {
        let now = Nanos((tick as f64 * dt * 1e9).round() as u64);
        let out = unibidex_runtime::tick(
            &mut st,
            now,
            &mut pipeline,
            &mut op,
            &mut follower,
            &mut NoHaptics,
            &mut [],
        );
        if out.read_failed {
            return Err(EvalError::Scene("the simulated cell did not report"));
        }
        if out.end == TickEnd::Estop {
            // The operator model never asks for one; should it, the trial ends there and is
            // judged as it stands.
            break;
        }
        tick += 1;
        let rec = &st.record;
        let cell: &SimCell = follower.inner().cell;
        probe(rec, cell, &op);

        // Metrics.
        m.ticks += 1;
        for arm in Arm::BOTH {
            let a = &rec.arms[arm];
            if a.engaged {
                m.tracking_sum_m += a.tracking_error_m;
                m.tracking_n += 1;
                m.tracking_max_m = m.tracking_max_m.max(a.tracking_error_m);
            }
            m.ik_residual_sum += a.ik_residual;
            m.ik_residual_max = m.ik_residual_max.max(a.ik_residual);
            if a.manipulability.is_finite() {
                m.min_manipulability = m.min_manipulability.min(a.manipulability);
            }
            let p = a.tool.translation.vector;
            if let Some(pp) = prev_flange[arm] {
                let speed = (p - pp).norm() / dt;
                if a.engaged && a.tracking_error_m > 0.01 && speed < 0.005 {
                    m.stalled_s += dt;
                }
            }
            prev_flange[arm] = Some(p);
            m.position_clamps += u64::from(a.joint_limit_hits);
            m.velocity_clamps += u64::from(a.velocity_limit_hits);
            m.acceleration_clamps += u64::from(a.acceleration_limit_hits);
            if a.state.online {
                for (q, &(lo, hi)) in a.state.q.iter().zip(&limits) {
                    let margin = (q - lo).min(hi - q);
                    if margin.is_finite() {
                        m.min_limit_margin_rad = m.min_limit_margin_rad.min(margin);
                    }
                }
            }
            if let Some(o) = overshoot[arm].step(a.engaged, &p, &a.target.translation.vector, dt) {
                add_event(&mut m, o);
            }
        }
        if rec.inter_arm_distance_m.is_finite() {
            m.min_inter_arm_m = m.min_inter_arm_m.min(rec.inter_arm_distance_m);
        }
        if tick.is_multiple_of(jerk_every) {
            let h = jerk_every as f64 * dt;
            for arm in Arm::BOTH {
                let w = &mut jerk_hist[arm];
                w.rotate_left(1);
                w[3] = cell.tool_pose(arm).translation.vector;
            }
            jerk_fill += 1;
            if jerk_fill >= 4 {
                for arm in Arm::BOTH {
                    let w = &jerk_hist[arm];
                    let j = (w[3] - w[2] * 3.0 + w[1] * 3.0 - w[0]) / (h * h * h);
                    m.jerk_sq_sum += j.norm_squared();
                    m.jerk_n += 1;
                }
            }
        }
        if opts.trace && tick.is_multiple_of(25) {
            trace.push(TracePoint {
                t: tick as f64 * dt,
                tracking_m: [
                    rec.arms.left.tracking_error_m,
                    rec.arms.right.tracking_error_m,
                ],
                manipulability: [rec.arms.left.manipulability, rec.arms.right.manipulability],
            });
        }

        // Safety, from the world and the stack's own counters.
        let closed = Bimanual::new(op.gripper(Arm::Left) > 0.5, op.gripper(Arm::Right) > 0.5);
        failure = judge.check(cell, rec, closed);
        if failure.is_some() {
            break;
        }
        if done_at.is_none() && op.done() {
            done_at = Some(tick);
        }
        if done_at.is_some_and(|d| tick >= d + settle_ticks) {
            break;
        }
    }
    let held = follower.counts().report();
    m.limiter_held = held.held();
    if m.limiter_held > 0 {
        tracing::info!(
            task = task.name(),
            modality = modality.name(),
            controller = controller.name(),
            seed,
            left = ?held.arms.left,
            right = ?held.arms.right,
            "the last-line limiter held commands"
        );
    }
    for arm in Arm::BOTH {
        if let Some(o) = overshoot[arm].finish() {
            add_event(&mut m, o);
        }
    }
    if !m.min_limit_margin_rad.is_finite() {
        m.min_limit_margin_rad = 0.0;
    }
    let (all_met, goal_errors) = judge.goals(follower.inner().cell);
    if failure.is_none() {
        if done_at.is_none() {
            failure = Some(Failure::Timeout);
        } else if !all_met {
            failure = Some(Failure::Misplaced);
        }
    }
    if !m.min_manipulability.is_finite() {
        m.min_manipulability = 0.0;
    }
    let time_s = done_at.unwrap_or(tick) as f64 * dt;
    let final_q = Bimanual::new(
        follower.inner().cell.joint_positions(Arm::Left),
        follower.inner().cell.joint_positions(Arm::Right),
    );
    Ok(SubtaskOutcome {
        subtask: task,
        success: failure.is_none(),
        failure,
        time_s,
        metrics: m,
        operator: op.stats(),
        goal_errors_m: goal_errors,
        trace,
        final_q,
    })
}
