//! Evaluation suite: the paper's Table I reproduced in the simulated cell (`unibidex eval`).
//!
//! The five sequential subtasks of the kitchen-tidying routine ([`task`]) are staged in a fresh
//! [`unibidex_sim::SimCell`] each — the arms starting in the joints the previous subtask ended in
//! (one long-horizon session) —, with rigid items as physics bodies that the grippers really
//! grasp (friction between the finger pads and the item), carry and place. A simulated person
//! ([`operator`]) drives the control pipeline under test through the same input path a VR headset
//! or leader arms use; success is judged from the simulated world ([`trial`]); [`suite`] runs
//! the seeded trials of every (modality, controller) cell on worker threads and [`report`] writes
//! the Markdown table, the JSON and the SVG plots.
//!
//! # Operator model
//! See [`operator::OperatorParams`] for every parameter and its default. In short: reaction delay
//! 150–250 ms (drawn per trial), corrective minimum-jerk submovements removing 90 % of the seen
//! error with 4 % signal-dependent endpoint noise, Fitts'-law durations (0.12 s + 0.10 s/bit, and
//! no faster than the trial's peak hand speed, drawn in 0.5–1.5 m/s),
//! 9 Hz tremor of 0.8 mm, VR tracking noise 0.5 mm, VR glitches (0.05/s, 50–250 ms dropouts or
//! 5 cm jumps), clutch re-grips beyond 0.28 m of hand travel or 1.3 rad of wrist turn, leader arms
//! held toward a human-preferred posture (elbow and wrist offsets from the start pose) by the
//! operator's own IK, leader joint calibration offsets of up to ±3° (drawn per trial,
//! compensated by eye), and no building on a leader that leads the seen follower by more than 4 cm.
//! The same parameters are used for every controller.
//!
//! # Q_ref
//! As in the paper, before each task the simulated operator records that task's 10 reference
//! pairs with the leader arms, through the recorder `unibidex calibrate` uses ([`qref`] documents
//! the routine); the UniBiDex cells use that set (`QrefVariant::Task`, the default), the shipped
//! global set (`QrefVariant::Global`), or both side by side ([`SuiteOptions::qref`]).
//!
//! # Towel proxy
//! The simulator has no cloth. The towel is two stiff halves (blocks) for folding — folding means
//! both grippers bring the halves together at the midline — and one block (the folded towel) for
//! the placement subtask.

pub mod claims;
pub mod haptics;
pub mod ik;
pub mod judge;
pub mod live;
pub mod operator;
pub mod overshoot;
pub mod qref;
pub mod report;
pub mod sensitivity;
pub mod stats;
pub mod study;
pub mod suite;
pub mod task;
pub mod trial;

pub use qref::QrefVariant;
pub use suite::{CellResult, SuiteOptions, SuiteResult, run_suite, run_suite_until};
pub use task::Subtask;
pub use trial::{
    Probe, Sabotage, SubtaskOutcome, TrialOptions, run_subtask, run_subtask_from,
    run_subtask_probed, run_subtask_with,
};

/// Errors of the evaluation suite.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The simulated cell refused the scene.
    #[error("simulated cell: {0}")]
    Sim(#[from] unibidex_sim::SimError),
    /// The pipeline could not be built.
    #[error("pipeline: {0}")]
    Pipeline(#[from] unibidex_pipeline::PipelineError),
    /// The robot model could not be used.
    #[error("robot model: {0}")]
    Model(#[from] unibidex_model::ModelError),
    /// Something else about the scene went wrong.
    #[error("scene: {0}")]
    Scene(&'static str),
    /// A task's Q_ref set could not be recorded.
    #[error("recording Q_ref: {0}")]
    Qref(String),
    /// Writing the report failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being written.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The control session of a live run failed.
    #[error("session: {0}")]
    Runtime(#[from] unibidex_runtime::RuntimeError),
    /// A results file could not be read.
    #[error("{path}: {why}")]
    Results {
        /// The file.
        path: String,
        /// What is wrong with it.
        why: String,
    },
    /// A worker thread panicked.
    #[error("a trial worker thread panicked")]
    Worker,
    /// The run was stopped before any trial of every cell had finished.
    #[error("stopped before the first trial of every cell had finished: nothing to report")]
    Interrupted,
}
