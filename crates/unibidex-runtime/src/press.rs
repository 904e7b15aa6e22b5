//! The press scene's operator (`unibidex sim --scripted press`): both hands bring their tools
//! straight down onto the table and press it with a commanded force profile, by feel.
//!
//! A person who presses a tool onto a table to a given force does not aim for a depth: they push
//! until the push back feels right. This operator does the same with the simulated cell's contact
//! force ([`ContactFeed`], published by the cell after every physics step): for each level of
//! [`PRESS_FORCES_N`] it ramps the wanted force up ([`PRESS_RAMP_S`], minimum jerk), holds it
//! ([`PRESS_HOLD_S`]) and ramps it down, and moves its hand (VR: the controller; leader: the
//! joints whose tool is that far down) by a proportional-integral law on the force error `e`,
//! `h = ∫k_i·e dt + k_p·e` below the surface, with the hand's speed bounded; until it feels the
//! table it goes on down at 3 mm/s. The cell's servos wind up under a target past the surface,
//! so the force grows with the depth asked for, and a depth of a tenth of a millimetre is already
//! newtons: the gains (per input path, see `Gains::of`) were set on the default cell, and
//! `haptics check --scripted press` reports how closely the simulator's force follows the
//! profile.
//!
//! The wanted force is published on a second feed ([`PressOperator::goal_feed`]), which the
//! trace carries as `contact_force_goal` next to the simulator's `contact_force_true`.

use crate::scripted::{SampleGrid, ScriptedConfig, min_jerk, start_hands};
use nalgebra::{Translation3, Vector3};
use unibidex_core::{
    Arm, ArmSample, Bimanual, ContactFeed, JointVec, Modality, Nanos, Pose, Sample,
};
use unibidex_hal::{InputDevice, Poll};
use unibidex_model::{Data, Model, fk_and_jacobian, forward_kinematics};

/// The force levels the press script holds, N, one press each, on both arms at once.
pub const PRESS_FORCES_N: [f64; 3] = [5.0, 10.0, 20.0];

/// Duration of the wanted force's rise from 0 to a level, and of its fall back to 0, s.
pub const PRESS_RAMP_S: f64 = 1.0;

/// How long a level is held, s.
pub const PRESS_HOLD_S: f64 = 1.5;

/// The force law's gains and where it takes over, per input path.
#[derive(Debug, Clone, Copy)]
struct Gains {
    /// Proportional gain, m/N.
    k_p: f64,
    /// Integral gain, m/(N·s): removes the error a misjudged surface leaves.
    k_i: f64,
    /// Height above the table from which the law takes over, m.
    near_m: f64,
}

impl Gains {
    /// VR targets pass the pipeline's pose filter, which smooths the hand's small corrections:
    /// a higher gain, and the law takes over 0.3 mm above the table. Leader joints reach the
    /// servos unfiltered, so the same gain sets the contact chattering (a 4 N limit cycle at
    /// the tick rate): a third of it, with a faster integral, from 1 mm above.
    fn of(modality: Modality) -> Self {
        match modality {
            Modality::Vr => Gains {
                k_p: 1.0e-4,
                k_i: 4.0e-4,
                near_m: 0.0003,
            },
            Modality::Lf => Gains {
                k_p: 3.0e-5,
                k_i: 1.0e-3,
                near_m: 0.001,
            },
        }
    }
}

/// A contact is felt above this force, N.
const TOUCH_N: f64 = 0.5;

/// Speed at which a hand that feels nothing yet goes on down, m/s.
const SEEK_M_S: f64 = 0.003;

/// The hand's top speed under the force law, m/s.
const HAND_MAX_M_S: f64 = 0.05;

/// Height above the table from which each press starts, m.
const ABOVE_M: f64 = 0.02;

/// The leader configuration whose tool is `down` m below the tool of `q0` with the same
/// orientation (damped least squares on the model).
fn lowered(model: &Model, data: &mut Data<7>, q0: &JointVec, down: f64) -> JointVec {
    forward_kinematics(model, data, q0);
    let mut target = data.tip;
    target.translation.vector.z -= down;
    let mut q = *q0;
    for _ in 0..100 {
        fk_and_jacobian(model, data, &q);
        let dp = target.translation.vector - data.tip.translation.vector;
        let dr = (target.rotation * data.tip.rotation.inverse()).scaled_axis();
        let e = nalgebra::Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        if e.norm() < 1e-9 {
            break;
        }
        let j = data.jacobian;
        let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-6;
        let Some(c) = jjt.cholesky() else { break };
        q += j.transpose() * c.solve(&e);
    }
    q
}

/// One segment of the script.
#[derive(Debug, Clone, Copy)]
enum Segment {
    /// A minimum-jerk move of the hands to a height relative to the table surface, m (negative
    /// above it), in `dur` s.
    Move { dur: f64, to: f64 },
    /// A press to `peak` N under the force law.
    Force { peak: f64 },
}

impl Segment {
    fn dur(&self) -> f64 {
        match self {
            Segment::Move { dur, .. } => *dur,
            Segment::Force { .. } => 2.0 * PRESS_RAMP_S + PRESS_HOLD_S,
        }
    }
}

/// The wanted force `tau` s into a press to `peak` N.
fn profile(peak: f64, tau: f64) -> f64 {
    let fall = PRESS_RAMP_S + PRESS_HOLD_S;
    if tau < PRESS_RAMP_S {
        peak * min_jerk(tau / PRESS_RAMP_S)
    } else if tau < fall {
        peak
    } else {
        peak * (1.0 - min_jerk((tau - fall) / PRESS_RAMP_S))
    }
}

/// One hand's state.
#[derive(Debug, Clone, Copy, Default)]
struct Hand {
    /// Depth below the table surface, m (negative above it).
    h: f64,
    /// The force law's integral, m.
    integral: f64,
    /// `h` when the current segment began.
    h0: f64,
}

/// The press scene's operator (an [`InputDevice`]).
pub struct PressOperator {
    cfg: ScriptedConfig,
    gains: Gains,
    segments: Vec<Segment>,
    starts: Vec<f64>,
    total: f64,
    approach_m: f64,
    ready: Bimanual<JointVec>,
    model: Model,
    data: Data<7>,
    hands0: Bimanual<Pose>,
    feel: ContactFeed,
    goal: ContactFeed,
    hands: Bimanual<Hand>,
    segment: Option<usize>,
    last_t: f64,
    grid: SampleGrid,
    seq: u64,
    last: Sample,
}

impl PressOperator {
    /// The press operator. `approach_m` is the height of the tools' lowest point above the table
    /// at the start (`ready`, the leader's start configuration, for leader input); `feel` is
    /// where the cell publishes its contact forces.
    pub fn new(
        cfg: ScriptedConfig,
        model: Model,
        ready: Bimanual<JointVec>,
        approach_m: f64,
        feel: ContactFeed,
    ) -> Result<Self, unibidex_model::ModelError> {
        let gains = Gains::of(cfg.modality);
        let mut segments = vec![
            Segment::Move {
                dur: 0.5,
                to: -approach_m,
            },
            Segment::Move {
                dur: 1.5,
                to: -ABOVE_M,
            },
        ];
        for peak in PRESS_FORCES_N {
            segments.push(Segment::Move {
                dur: 0.5,
                to: -gains.near_m,
            });
            segments.push(Segment::Force { peak });
            segments.push(Segment::Move {
                dur: 0.6,
                to: -ABOVE_M,
            });
            segments.push(Segment::Move {
                dur: 0.3,
                to: -ABOVE_M,
            });
        }
        segments.push(Segment::Move {
            dur: 1.5,
            to: -approach_m,
        });
        let mut starts = Vec::with_capacity(segments.len());
        let mut t = 0.0;
        for s in &segments {
            starts.push(t);
            t += s.dur();
        }
        let data = Data::<7>::new(&model)?;
        let start = Hand {
            h: -approach_m,
            integral: 0.0,
            h0: -approach_m,
        };
        Ok(Self {
            cfg,
            gains,
            segments,
            starts,
            total: t,
            approach_m,
            ready,
            model,
            data,
            hands0: start_hands(),
            feel,
            goal: ContactFeed::new(),
            hands: Bimanual::splat(start),
            segment: None,
            last_t: 0.0,
            grid: SampleGrid::default(),
            seq: 0,
            last: Sample::default(),
        })
    }

    /// Length of the whole script, s.
    pub fn duration(&self) -> f64 {
        self.total
    }

    /// Where the wanted force on each arm is published with every sample: along +z (the table
    /// pushing the tool up), N; zero outside the presses.
    pub fn goal_feed(&self) -> ContactFeed {
        self.goal.clone()
    }

    /// The force on each arm the operator feels, N (the size of the cell's contact force; 0
    /// before the cell has published one).
    fn felt(&self) -> Bimanual<f64> {
        self.feel
            .latest()
            .map(|f| f.map(|v| Vector3::from(v).norm()))
            .unwrap_or_default()
    }

    /// Advances the hands to time `t` and returns the wanted force.
    fn advance(&mut self, t: f64) -> f64 {
        let dt = (t - self.last_t).max(0.0);
        self.last_t = t;
        let Some(i) = self.starts.iter().rposition(|&s| s <= t) else {
            return 0.0;
        };
        if self.segment != Some(i) {
            self.segment = Some(i);
            for arm in Arm::BOTH {
                let hand = &mut self.hands[arm];
                hand.h0 = hand.h;
                hand.integral = hand.h;
            }
        }
        let tau = t - self.starts[i];
        match self.segments[i] {
            Segment::Move { dur, to } => {
                let a = min_jerk(if dur > 0.0 { tau / dur } else { 1.0 });
                for hand in [&mut self.hands.left, &mut self.hands.right] {
                    hand.h = hand.h0 + (to - hand.h0) * a;
                }
                0.0
            }
            Segment::Force { peak } => {
                let want = profile(peak, tau);
                let felt = self.felt();
                for arm in Arm::BOTH {
                    let f = felt[arm];
                    let e = want - f;
                    let hand = &mut self.hands[arm];
                    if f > TOUCH_N {
                        hand.integral += self.gains.k_i * e * dt;
                    } else if want > TOUCH_N {
                        hand.integral += SEEK_M_S * dt;
                    }
                    let target = hand.integral + self.gains.k_p * e;
                    let step = HAND_MAX_M_S * dt;
                    hand.h += (target - hand.h).clamp(-step, step);
                }
                want
            }
        }
    }

    fn sample_at(&mut self, t: f64) -> Sample {
        let want = self.advance(t);
        self.goal.publish(&Bimanual::splat([
            0.0,
            0.0,
            if t < self.total { want } else { 0.0 },
        ]));
        let mut s = Sample {
            stamp: Nanos::from_secs_f64(t),
            seq: self.seq,
            ..Sample::default()
        };
        for arm in Arm::BOTH {
            let down = self.approach_m + self.hands[arm].h;
            s.arms[arm] = match self.cfg.modality {
                Modality::Vr => {
                    let h0 = self.hands0[arm];
                    let off = Vector3::new(0.0, 0.0, -down);
                    let pos = h0.translation.vector + self.cfg.device_to_robot.inverse() * off;
                    ArmSample {
                        pose: Pose::from_parts(Translation3::from(pos), h0.rotation),
                        joints: None,
                        gripper: 0.0,
                        engaged: true,
                        tracked: true,
                    }
                }
                Modality::Lf => {
                    let q = lowered(&self.model, &mut self.data, &self.ready[arm], down);
                    forward_kinematics(&self.model, &mut self.data, &q);
                    ArmSample {
                        pose: self.data.tip,
                        joints: Some(q),
                        gripper: 0.0,
                        engaged: true,
                        tracked: true,
                    }
                }
            };
        }
        s
    }
}

impl InputDevice for PressOperator {
    fn modality(&self) -> Modality {
        self.cfg.modality
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let t = now.as_secs_f64();
        if t >= self.total {
            *out = self.last;
            return Poll::Ended;
        }
        // The newest device sample at or before `now`, on the device's own clock grid.
        let Some(ts) = self.grid.due(t, self.cfg.rate_hz) else {
            *out = self.last;
            return Poll::Stale;
        };
        self.seq += 1;
        self.last = self.sample_at(ts);
        *out = self.last;
        Poll::Fresh
    }
}

/// How closely the simulator's contact force followed the press operator's wanted force.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ProfileReport {
    /// Arm-ticks with a wanted force above 0.5 N (both arms counted).
    pub press_ticks: u64,
    /// RMS of the true force's size minus the wanted force over those ticks, N.
    pub rms_error_n: f64,
    /// The same over the holds only (the wanted force at a level of [`PRESS_FORCES_N`]), N.
    pub hold_rms_error_n: f64,
    /// Mean of the true force minus the wanted one over the holds, N.
    pub hold_mean_error_n: f64,
    /// Largest error over the press ticks, N (the first touch of each press).
    pub max_error_n: f64,
}

/// A [`CycleObserver`](crate::CycleObserver) comparing the follower's true contact force
/// ([`unibidex_hal::BimanualFollower::contact_force`]) with the press operator's wanted force,
/// tick by tick.
#[derive(Debug)]
pub struct ProfileCheck {
    goal: ContactFeed,
    sq: f64,
    n: u64,
    hold_sq: f64,
    hold_sum: f64,
    hold_n: u64,
    max: f64,
}

impl ProfileCheck {
    /// A check of the wanted force published on `goal` ([`PressOperator::goal_feed`]).
    pub fn new(goal: ContactFeed) -> Self {
        Self {
            goal,
            sq: 0.0,
            n: 0,
            hold_sq: 0.0,
            hold_sum: 0.0,
            hold_n: 0,
            max: 0.0,
        }
    }

    /// The figures so far.
    pub fn report(&self) -> ProfileReport {
        let rms = |sq: f64, n: u64| if n > 0 { (sq / n as f64).sqrt() } else { 0.0 };
        ProfileReport {
            press_ticks: self.n,
            rms_error_n: rms(self.sq, self.n),
            hold_rms_error_n: rms(self.hold_sq, self.hold_n),
            hold_mean_error_n: if self.hold_n > 0 {
                self.hold_sum / self.hold_n as f64
            } else {
                0.0
            },
            max_error_n: self.max,
        }
    }
}

impl crate::CycleObserver for ProfileCheck {
    fn on_cycle(&mut self, _rec: &unibidex_core::CycleRecord) {}

    fn on_cycle_with(
        &mut self,
        _rec: &unibidex_core::CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
    ) {
        let (Some(goal), Some(truth)) = (self.goal.latest(), follower.contact_force()) else {
            return;
        };
        for arm in Arm::BOTH {
            let want = goal[arm][2];
            if want <= TOUCH_N {
                continue;
            }
            let e = Vector3::from(truth[arm]).norm() - want;
            self.sq += e * e;
            self.n += 1;
            self.max = self.max.max(e.abs());
            if PRESS_FORCES_N.contains(&want) {
                self.hold_sq += e * e;
                self.hold_sum += e;
                self.hold_n += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_rises_holds_and_falls_back_to_zero() {
        assert_eq!(profile(10.0, 0.0), 0.0);
        assert!((profile(10.0, PRESS_RAMP_S / 2.0) - 5.0).abs() < 1e-12);
        assert_eq!(profile(10.0, PRESS_RAMP_S + 0.1), 10.0);
        assert_eq!(profile(10.0, 2.0 * PRESS_RAMP_S + PRESS_HOLD_S), 0.0);
    }
}
