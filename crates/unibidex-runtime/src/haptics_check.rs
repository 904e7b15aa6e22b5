//! The haptics estimate against the simulator's truth, in the session that produces it.
//!
//! [`HapticsCheck`] is a cycle observer: every tick it feeds each arm's measured state (the one the
//! pipeline's haptics stage used) to two estimators of its own, the session's (the
//! generalised-momentum observer with the same settings and identification) and the static
//! formula `τ − g(q)`, and compares both with the contact force the simulated cell's contact
//! solver reports ([`unibidex_hal::BimanualFollower::contact_force`]). It gathers:
//!
//! - free motion (ticks with a true force below [`FREE_N`] and none for [`SETTLE_S`]): RMS and maximum of the false external
//!   torque per joint, before the deadband (`raw`) and as recorded (after the deadband and the
//!   low-pass, `recorded`);
//! - contact (true force of at least [`CONTACT_N`]): the RMS error of the estimated tool force (the
//!   force at the tool tip that explains the joint estimate, [`Haptics::tool_force`]) along the
//!   true force against the true force (the simulator reports the normal force only, so the
//!   table's friction on the pads, which the estimate contains, is reported apart as the
//!   estimate's component across the true force), and the true force's RMS;
//! - detection: each true contact (the true force reaching [`CONTACT_N`] after being below
//!   [`FREE_N`]) and the time until the estimator's contact detector turned on; detector turn-ons
//!   with no true contact are counted as false.
//!
//! Everything is fixed-size: the observer allocates nothing on the control thread.

use crate::CycleObserver;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use unibidex_core::{Arm, Bimanual, CycleRecord, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_model::Model;
use unibidex_pipeline::HapticsEstimator;
use unibidex_pipeline::config::HapticsConfig;
use unibidex_pipeline::haptics::Haptics;
use unibidex_pipeline::haptics::contact::ContactEdge;
use unibidex_pipeline::haptics::store::ArmIdentification;

/// A tick is free motion when the true contact force is below this, N.
pub const FREE_N: f64 = 0.5;
/// A true contact begins when the true force reaches this, N.
pub const CONTACT_N: f64 = 2.0;
/// Free motion starts this long after a true contact ended, s (the estimate's decay: eight time
/// constants of the default observer).
pub const SETTLE_S: f64 = 0.25;
/// Latencies kept per estimator (the first ones; the count goes on).
const MAX_LATENCIES: usize = 64;

/// Per-joint RMS and maximum of |τ|.
#[derive(Debug, Clone, Copy, Default)]
struct JointStats {
    sum_sq: [f64; 7],
    max: [f64; 7],
    n: u64,
}

impl JointStats {
    fn push(&mut self, t: &JointVec) {
        for i in 0..7 {
            self.sum_sq[i] += t[i] * t[i];
            self.max[i] = self.max[i].max(t[i].abs());
        }
        self.n += 1;
    }
    fn rms(&self) -> [f64; 7] {
        std::array::from_fn(|i| (self.sum_sq[i] / self.n.max(1) as f64).sqrt())
    }
}

/// One estimator's running figures (both arms together).
#[derive(Debug, Clone, Copy)]
struct Figures {
    free_raw: JointStats,
    free_recorded: JointStats,
    force_err_sq: f64,
    tangential_sq: f64,
    force_true_sq: f64,
    force_n: u64,
    latencies: [f64; MAX_LATENCIES],
    latency_count: usize,
    latency_sum: f64,
    latency_max: f64,
    missed: u64,
    false_contacts: u64,
    onset: Bimanual<Option<f64>>,
}

impl Default for Figures {
    fn default() -> Self {
        Self {
            free_raw: JointStats::default(),
            free_recorded: JointStats::default(),
            force_err_sq: 0.0,
            tangential_sq: 0.0,
            force_true_sq: 0.0,
            force_n: 0,
            latencies: [0.0; MAX_LATENCIES],
            latency_count: 0,
            latency_sum: 0.0,
            latency_max: 0.0,
            missed: 0,
            false_contacts: 0,
            onset: Bimanual::default(),
        }
    }
}

/// One estimator's figures over the run.
#[derive(Debug, Clone, Serialize)]
pub struct EstimatorReport {
    /// `momentum` or `static`.
    pub estimator: &'static str,
    /// Free-motion ticks (both arms counted).
    pub free_ticks: u64,
    /// RMS of the false external torque in free motion before the deadband, per joint, N·m.
    pub free_raw_rms_nm: [f64; 7],
    /// Largest false external torque in free motion before the deadband, per joint, N·m.
    pub free_raw_max_nm: [f64; 7],
    /// RMS of the recorded `tau_ext` in free motion (after the deadband and the low-pass), N·m.
    pub free_recorded_rms_nm: [f64; 7],
    /// Largest recorded `tau_ext` in free motion, per joint, N·m.
    pub free_recorded_max_nm: [f64; 7],
    /// Contact ticks (true force of at least [`CONTACT_N`], both arms counted).
    pub contact_ticks: u64,
    /// RMS of the true contact force over the contact ticks, N.
    pub true_force_rms_n: f64,
    /// RMS error of the estimated tool force along the true force's direction against the true
    /// force's magnitude over the contact ticks, N.
    pub force_rms_error_n: f64,
    /// RMS of the estimated tool force across the true force's direction (the table's friction on
    /// the pads, which the true force leaves out, and estimation error), N.
    pub tangential_rms_n: f64,
    /// True contacts the detector found.
    pub detected: usize,
    /// True contacts the detector had not found when they ended (or at the end of the run).
    pub missed: u64,
    /// Detector turn-ons with no true contact.
    pub false_contacts: u64,
    /// Mean detection latency, ms.
    pub latency_mean_ms: f64,
    /// Largest detection latency, ms.
    pub latency_max_ms: f64,
}

/// The observer (see the module's documentation).
pub struct HapticsCheck {
    estimators: [Bimanual<Haptics>; 2],
    figures: [Figures; 2],
    base_rotation: Bimanual<UnitQuaternion<f64>>,
    truth_in_contact: Bimanual<bool>,
    last_truth_contact: Bimanual<Option<f64>>,
    truth_seen: bool,
}

fn estimator_name(k: usize) -> &'static str {
    if k == 0 { "momentum" } else { "static" }
}

impl HapticsCheck {
    /// An observer for arms of `model` (the pipeline's follower model) run with `config` at
    /// period `dt`, each arm's estimator loaded with its identification (if any), the arms'
    /// bases turned by `base_yaw` (rad, about world z) in the world.
    pub fn new(
        config: &HapticsConfig,
        dt: f64,
        model: &Model,
        identification: &Bimanual<Option<ArmIdentification>>,
        base_yaw: Bimanual<f64>,
    ) -> Result<Self, unibidex_pipeline::PipelineError> {
        let momentum = HapticsConfig {
            estimator: HapticsEstimator::Momentum,
            ..config.clone()
        };
        let stat = HapticsConfig {
            estimator: HapticsEstimator::Static,
            ..config.clone()
        };
        let build =
            |c: &HapticsConfig| -> Result<Bimanual<Haptics>, unibidex_pipeline::PipelineError> {
                let mut h = Bimanual::new(Haptics::new(c, dt, model)?, Haptics::new(c, dt, model)?);
                for arm in Arm::BOTH {
                    if let Some(id) = &identification[arm] {
                        h[arm].apply_identification(id)?;
                    }
                }
                Ok(h)
            };
        Ok(Self {
            estimators: [build(&momentum)?, build(&stat)?],
            figures: [Figures::default(); 2],
            base_rotation: base_yaw.map(|y| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)),
            truth_in_contact: Bimanual::default(),
            last_truth_contact: Bimanual::default(),
            truth_seen: false,
        })
    }

    /// Whether the follower reported a true contact force (a simulated cell).
    pub fn has_truth(&self) -> bool {
        self.truth_seen
    }

    /// The figures of both estimators (the session's first).
    pub fn report(&self) -> [EstimatorReport; 2] {
        std::array::from_fn(|k| {
            let f = &self.figures[k];
            let pending = Arm::BOTH.iter().filter(|a| f.onset[**a].is_some()).count() as u64;
            EstimatorReport {
                estimator: estimator_name(k),
                free_ticks: f.free_raw.n,
                free_raw_rms_nm: f.free_raw.rms(),
                free_raw_max_nm: f.free_raw.max,
                free_recorded_rms_nm: f.free_recorded.rms(),
                free_recorded_max_nm: f.free_recorded.max,
                contact_ticks: f.force_n,
                true_force_rms_n: (f.force_true_sq / f.force_n.max(1) as f64).sqrt(),
                force_rms_error_n: (f.force_err_sq / f.force_n.max(1) as f64).sqrt(),
                tangential_rms_n: (f.tangential_sq / f.force_n.max(1) as f64).sqrt(),
                detected: f.latency_count,
                missed: f.missed + pending,
                false_contacts: f.false_contacts,
                latency_mean_ms: 1e3 * f.latency_sum / f.latency_count.max(1) as f64,
                latency_max_ms: 1e3 * f.latency_max,
            }
        })
    }

    /// The detection latencies measured (the first 64), s, per estimator.
    pub fn latencies(&self, k: usize) -> &[f64] {
        let f = &self.figures[k.min(1)];
        &f.latencies[..f.latency_count.min(MAX_LATENCIES)]
    }

    fn tick(&mut self, rec: &CycleRecord, truth: Option<Bimanual<[f64; 3]>>) {
        let t = rec.stamp.as_secs_f64();
        for arm in Arm::BOTH {
            let s = &rec.arms[arm].state;
            let f_true = truth.map(|f| self.base_rotation[arm].inverse() * Vector3::from(f[arm]));
            let true_n = f_true.map_or(0.0, |f| f.norm());
            // The truth's own contact state, with hysteresis.
            let was = self.truth_in_contact[arm];
            let now = if was {
                true_n >= FREE_N
            } else {
                true_n >= CONTACT_N
            };
            self.truth_in_contact[arm] = now;
            if true_n >= FREE_N {
                self.last_truth_contact[arm] = Some(t);
            }
            let free = self.last_truth_contact[arm].is_none_or(|l| t - l >= SETTLE_S);
            for k in 0..2 {
                let h = &mut self.estimators[k][arm];
                let fig = &mut self.figures[k];
                if !s.online {
                    h.reset();
                    continue;
                }
                let dq = s.dq.map(|v| if v.is_finite() { v } else { 0.0 });
                let cue = h.step(&s.q, &dq, &s.tau);
                let edge = h.contact_edge();
                if free {
                    fig.free_raw.push(h.raw_estimate());
                    fig.free_recorded.push(&cue.tau_ext);
                }
                if let Some(f) = f_true
                    && true_n >= CONTACT_N
                {
                    // Along the true force: the truth has the normal force only (the table's
                    // friction on the pads is not in it, the estimate has it).
                    let est = h.tool_force(&s.q);
                    let n = f / true_n;
                    let along = est.dot(&n);
                    fig.force_err_sq += (along - true_n).powi(2);
                    fig.tangential_sq += (est - n * along).norm_squared();
                    fig.force_true_sq += f.norm_squared();
                    fig.force_n += 1;
                }
                if now && !was {
                    // A true contact begins; one the detector already reports counts as found at
                    // once.
                    if h.in_contact() && edge != Some(ContactEdge::Began) {
                        push_latency(fig, 0.0);
                    } else {
                        fig.onset[arm] = Some(t);
                    }
                }
                if edge == Some(ContactEdge::Began) {
                    match fig.onset[arm].take() {
                        Some(t0) => push_latency(fig, t - t0),
                        None if !now => fig.false_contacts += 1,
                        None => {}
                    }
                }
                if !now && was && fig.onset[arm].take().is_some() {
                    fig.missed += 1;
                }
            }
        }
    }
}

fn push_latency(f: &mut Figures, l: f64) {
    if f.latency_count < MAX_LATENCIES {
        f.latencies[f.latency_count] = l;
    }
    f.latency_count += 1;
    f.latency_sum += l;
    f.latency_max = f.latency_max.max(l);
}

impl CycleObserver for HapticsCheck {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        self.tick(rec, None);
    }

    fn on_cycle_with(&mut self, rec: &CycleRecord, follower: &dyn BimanualFollower) {
        let truth = follower.contact_force();
        self.truth_seen |= truth.is_some();
        self.tick(rec, truth);
    }
}
