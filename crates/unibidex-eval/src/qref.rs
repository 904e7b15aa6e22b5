//! Per-task `Q_ref` sets: the simulated operator records each task's reference pairs before the
//! task's trials, as the paper's operator does ("a one-time calibration per manipulation task
//! […] records 8–12 canonical bimanual configurations (e.g., reaching, approaching, handover) as
//! joint-angle pairs on the followers"; the paper used 10).
//!
//! # The recording routine ([`record_task_qref`])
//! - **Device and controller:** leader arms (the paper's calibration uses them) driving the
//!   UniBiDex pipeline with the shipped global set (the set a fresh install calibrates with), in
//!   the task's staged scene (fixtures and items at their staged poses), arms starting at home.
//! - **Poses:** the task's key poses, taken from its scripted plan: every `Move` target of each
//!   hand (above the item, the pre-grasp hover, the grasp, the lift, above the goal, the
//!   pre-place hover, the placement), consecutive repeats dropped. Each hand's list is brought
//!   to [`RECORD_PAIRS`] poses: with fewer, the midpoint of the longest step between two
//!   consecutive poses (a transport) is added until there are enough; with more, evenly spaced
//!   ones are kept. A hand with no motion in the task holds where it starts. Pair `k` is both
//!   hands' `k`-th pose.
//! - **Taking a pair:** the operator moves both leader arms to pose `k` (the same person model
//!   as in the trials: reaction delay, submovements, tremor, calibration offsets, its own
//!   posture preference), the hands wait for each other, hold for [`HOLD_S`], and the pair is
//!   taken [`SETTLE_S`] into the hold from the followers' measured joints through
//!   [`unibidex_pipeline::control::qref_record::QRefRecorder`] — the same code
//!   `unibidex calibrate` takes a person's pairs with: only while both arms are engaged, each
//!   pair within the joint limits.
//! - **How long:** at most [`RECORD_LIMIT_S`] simulated seconds per task; it typically takes
//!   10–25 s simulated (see [`RecordedQref::sim_s`]), well under a second of wall time.
//!
//! The set is recorded once per task and suite seed and used by every UniBiDex cell (VR and
//! leader arms) of that task; the baselines use no `Q_ref`.

use crate::EvalError;
use crate::operator::{HumanOperator, Step};
use crate::task::{Subtask, scene};
use crate::trial::{Follower, TrialOptions, follower_model};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use unibidex_core::{Arm, JointVec, Modality, Nanos};
use unibidex_hal::{CommandLimiter, NoHaptics};
use unibidex_pipeline::control::qref_record::{QRefRecordError, QRefRecorder, qref_toml};
use unibidex_pipeline::{
    CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefFile, QRefSet,
};
use unibidex_runtime::{TickEnd, TickState};
use unibidex_sim::{SimCell, SimConfig};

/// Pairs recorded per task (the paper's 10, within its 8–12).
pub const RECORD_PAIRS: usize = 10;
/// How long the operator holds each pose, s.
pub const HOLD_S: f64 = 0.6;
/// When in the hold the pair is taken, s.
pub const SETTLE_S: f64 = 0.35;
/// Longest recording of one task, simulated s.
pub const RECORD_LIMIT_S: f64 = 90.0;
/// Position tolerance the operator reaches each pose with, m.
const POSE_TOL_M: f64 = 0.015;
/// Orientation tolerance, rad.
const POSE_TOL_RAD: f64 = 0.15;

/// Which `Q_ref` set the UniBiDex cells of a run use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum QrefVariant {
    /// Each task's own set, recorded before its trials ([`record_task_qref`]): the paper's
    /// protocol.
    Task,
    /// The shipped global set (`config/qref-xarm7-bimanual.toml`) for every task.
    Global,
}

impl QrefVariant {
    /// The name used in reports, the JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            QrefVariant::Task => "task",
            QrefVariant::Global => "global",
        }
    }
}

/// A task's recorded set.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedQref {
    /// The task.
    pub task: Subtask,
    /// The file form (what `unibidex calibrate` writes).
    pub file: QRefFile,
    /// The loaded set.
    pub set: QRefSet,
    /// Simulated time the recording took, s.
    pub sim_s: f64,
}

impl RecordedQref {
    /// The TOML text of the set (the format `unibidex calibrate` writes and `qref = …` loads).
    pub fn toml(&self, suite_seed: u64) -> Result<String, EvalError> {
        qref_toml(
            &self.file,
            &format!(
                "`unibidex eval` for {}, suite seed {suite_seed}",
                self.task.name()
            ),
        )
        .map_err(qref_error)
    }
}

fn qref_error(e: QRefRecordError) -> EvalError {
    EvalError::Qref(e.to_string())
}

/// A pose of a hand's recording plan: a reach target, or hold where the hand is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Key {
    At(Vector3<f64>, f64),
    Hold,
}

/// The key poses of one hand's task plan (its `Move` targets, consecutive repeats dropped),
/// brought to `n` poses (see the module docs).
fn key_poses(plan: &[Step], n: usize) -> Vec<Key> {
    let mut keys: Vec<(Vector3<f64>, f64)> = vec![];
    for s in plan {
        if let Step::Move { pos, yaw, .. } = *s
            && keys
                .last()
                .is_none_or(|(p, y)| (p - pos).norm() > 0.01 || (y - yaw).abs() > 0.05)
        {
            keys.push((pos, yaw));
        }
    }
    if keys.is_empty() || n == 0 {
        return vec![Key::Hold; n];
    }
    while keys.len() < n {
        let longest = keys
            .windows(2)
            .enumerate()
            .map(|(i, w)| (i, (w[1].0 - w[0].0).norm()))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match longest {
            Some((i, _)) => {
                let (a, b) = (keys[i], keys[i + 1]);
                keys.insert(i + 1, ((a.0 + b.0) * 0.5, 0.5 * (a.1 + b.1)));
            }
            // One pose only: hold it for every pair.
            None => keys.push(keys[0]),
        }
    }
    let m = keys.len();
    (0..n)
        .map(|i| {
            let j = if n > 1 {
                ((i * (m - 1)) as f64 / (n - 1) as f64).round() as usize
            } else {
                0
            };
            let (p, y) = keys[j.min(m - 1)];
            Key::At(p, y)
        })
        .collect()
}

/// One hand's recording plan: for each pose, reach it (or hold), wait for the other hand, hold.
fn recording_plan(keys: &[Key]) -> Vec<Step> {
    let mut plan = Vec::with_capacity(3 * keys.len());
    for (k, key) in keys.iter().enumerate() {
        plan.push(match *key {
            Key::At(pos, yaw) => Step::Move {
                pos,
                yaw,
                tol_m: POSE_TOL_M,
                tol_rad: POSE_TOL_RAD,
                tol_up_m: 0.0,
            },
            Key::Hold => Step::Wait(0.0),
        });
        plan.push(Step::Sync(k as u32 + 1));
        plan.push(Step::Wait(HOLD_S));
    }
    plan
}

/// The seed of task `task`'s recording in a suite with seed `suite_seed`.
pub fn record_seed(suite_seed: u64, task: Subtask) -> u64 {
    let n = Subtask::ALL.iter().position(|&t| t == task).unwrap_or(0) as u64;
    // Steps counted back from 0 (wrapping): never the step of a trial's seed.
    crate::suite::splitmix(suite_seed ^ 0x5152_4546_5245_4344, 0u64.wrapping_sub(n))
}

/// Records `task`'s `Q_ref` set with the simulated operator (see the module docs for the
/// routine). `opts.operator` is the person model (the same one the trials use).
pub fn record_task_qref(
    task: Subtask,
    seed: u64,
    opts: &TrialOptions,
) -> Result<RecordedQref, EvalError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sc = scene(task, &mut rng);
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::default()
    };
    let home = sim_cfg.home.map(JointVec::from);
    let mut cell = SimCell::new(sim_cfg)?;
    for f in &sc.fixtures {
        cell.add_object(f.clone())?;
    }
    for it in &sc.items {
        cell.add_object(it.clone())?;
    }
    let modality = Modality::Lf;
    let cfg = PipelineConfig {
        controller: ControllerKind::Unibidex,
        ..PipelineConfig::default()
    };
    let geometry = CellGeometry::default();
    let model = follower_model();
    let limits = unibidex_pipeline::pipeline::arm_limits(&model, cfg.safety.acceleration_limit)?;
    let mut pipeline = Pipeline::new(&cfg, model, QRefSet::default_xarm7(), &geometry, modality)?;
    let d2r = unibidex_pipeline::preprocess::Preprocessor::new(&cfg.preprocess, modality)
        .device_to_robot();
    let keys = sc.plans.as_ref().map(|p| key_poses(p, RECORD_PAIRS));
    let plans = keys.as_ref().map(|k| recording_plan(k));
    let mut op = HumanOperator::new(
        modality,
        opts.operator,
        plans,
        geometry.bases(),
        home,
        home,
        d2r,
        seed ^ 0x9e37_79b9_7f4a_7c15,
    )?;
    let mut recorder = QRefRecorder::new(limits, RECORD_PAIRS);
    let dt = cfg.dt();
    let settle_ticks = (SETTLE_S / dt).round() as u32;
    let max_ticks = (RECORD_LIMIT_S / dt).round() as u64;
    // The loop body every session runs, with the last-line limiter, as `unibidex calibrate`.
    let mut follower = CommandLimiter::new(
        Follower::new(&mut cell),
        unibidex_runtime::tick::follower_limits(&pipeline)?,
    );
    let mut st = TickState::new(false);
    // The pose both hands hold now, and for how many ticks.
    let mut held: Option<(usize, u32)> = None;
    let mut tick: u64 = 0;
    while tick < max_ticks && !recorder.is_full() && !op.done() {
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
            break;
        }
        tick += 1;
        let rec = &st.record;
        // Both hands on pose k's hold step (index 3k + 2 of their plans).
        let (il, ir) = (op.step_index(Arm::Left), op.step_index(Arm::Right));
        let holding = (il == ir && il % 3 == 2).then_some(il / 3);
        held = match (holding, held) {
            (Some(k), Some((h, n))) if h == k => Some((k, n.saturating_add(1))),
            (Some(k), _) => Some((k, 1)),
            (None, _) => None,
        };
        if let Some((k, n)) = held
            && n == settle_ticks
            && recorder.len() <= k
        {
            match recorder.take(rec, format!("{}-{}", task.name(), k + 1), true) {
                Ok(_) => {}
                Err(e) => tracing::warn!(task = task.name(), pair = k + 1, "not taken: {e}"),
            }
        }
    }
    let file = recorder.finish().map_err(qref_error)?;
    let set = QRefSet::from_file(&file)?;
    let sim_s = tick as f64 * dt;
    tracing::info!(
        task = task.name(),
        pairs = file.pairs.len(),
        sim_s,
        "task Q_ref recorded"
    );
    Ok(RecordedQref {
        task,
        file,
        set,
        sim_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_poses_are_brought_to_n() {
        let mv = |x: f64| Step::Move {
            pos: Vector3::new(x, 0.0, 0.0),
            yaw: 0.0,
            tol_m: 0.01,
            tol_rad: 0.1,
            tol_up_m: 0.0,
        };
        let plan = [mv(0.0), Step::Grip(1.0), mv(0.0), mv(1.0), mv(0.2)];
        let k = key_poses(&plan, 10);
        assert_eq!(k.len(), 10);
        assert_eq!(k[0], Key::At(Vector3::zeros(), 0.0));
        assert_eq!(k[9], Key::At(Vector3::new(0.2, 0.0, 0.0), 0.0));
        assert_eq!(key_poses(&[Step::Wait(1.0)], 3), vec![Key::Hold; 3]);
        let many: Vec<Step> = (0..20).map(|i| mv(i as f64)).collect();
        let k = key_poses(&many, 10);
        assert_eq!(k[0], Key::At(Vector3::zeros(), 0.0));
        assert_eq!(k[9], Key::At(Vector3::new(19.0, 0.0, 0.0), 0.0));
    }
}
