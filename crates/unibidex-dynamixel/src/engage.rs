//! Start safety for leader–follower teleoperation: do not engage while the leader and the
//! follower differ by more than a threshold; report the difference; ramp in once within it.

use unibidex_core::{JointVec, Nanos};

/// The gate's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GateState {
    /// Waiting for the operator to bring the leader to the follower's configuration.
    Waiting,
    /// Within the threshold: the command blends in from the follower's pose since `since`.
    Ramping {
        /// When the ramp started.
        since: Nanos,
    },
    /// Fully engaged (stays so until [`EngageGate::reset`]).
    Engaged,
}

/// What the gate says this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateOutput {
    /// `true` once the ramp has started: the follower may move.
    pub engaged: bool,
    /// Blend factor 0..1: command = follower + blend · (leader − follower) during the ramp.
    pub blend: f64,
    /// Largest joint difference |leader − follower|, rad.
    pub max_diff_rad: f64,
    /// The joint (0-based) with the largest difference.
    pub worst_joint: usize,
    /// The gate's state after this tick.
    pub state: GateState,
}

/// The start-safety gate of one arm. Call [`EngageGate::update`] every tick (allocation-free).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngageGate {
    /// Largest joint difference that allows engaging, rad.
    pub threshold_rad: f64,
    /// Ramp duration, s.
    pub ramp_s: f64,
    state: GateState,
}

impl Default for EngageGate {
    /// 0.2 rad (11.5°) and a 1 s ramp.
    fn default() -> Self {
        Self::new(0.2, 1.0)
    }
}

impl EngageGate {
    /// A gate with a threshold (rad) and a ramp time (s).
    pub fn new(threshold_rad: f64, ramp_s: f64) -> Self {
        Self {
            threshold_rad,
            ramp_s: ramp_s.max(0.0),
            state: GateState::Waiting,
        }
    }

    /// Back to waiting (after a disconnect, an e-stop or a watchdog hold).
    pub fn reset(&mut self) {
        self.state = GateState::Waiting;
    }

    /// The current state.
    pub fn state(&self) -> GateState {
        self.state
    }

    /// Advances the gate with this tick's leader and follower joints. Non-finite input keeps (or
    /// puts) the gate in `Waiting`.
    pub fn update(&mut self, now: Nanos, leader: &JointVec, follower: &JointVec) -> GateOutput {
        let mut max = 0.0;
        let mut worst = 0;
        let mut finite = true;
        for j in 0..leader.len() {
            let d = (leader[j] - follower[j]).abs();
            if !d.is_finite() {
                finite = false;
            } else if d > max {
                max = d;
                worst = j;
            }
        }
        if !finite {
            self.state = GateState::Waiting;
            return GateOutput {
                engaged: false,
                blend: 0.0,
                max_diff_rad: f64::INFINITY,
                worst_joint: worst,
                state: self.state,
            };
        }
        if self.state == GateState::Waiting && max <= self.threshold_rad {
            self.state = GateState::Ramping { since: now };
        }
        let blend = match self.state {
            GateState::Waiting => 0.0,
            GateState::Ramping { since } => {
                let t = now.saturating_sub(since).as_secs_f64();
                let b = if self.ramp_s > 0.0 {
                    (t / self.ramp_s).min(1.0)
                } else {
                    1.0
                };
                if b >= 1.0 {
                    self.state = GateState::Engaged;
                }
                // Smoothstep: zero velocity at both ends of the ramp.
                b * b * (3.0 - 2.0 * b)
            }
            GateState::Engaged => 1.0,
        };
        GateOutput {
            engaged: self.state != GateState::Waiting,
            blend,
            max_diff_rad: max,
            worst_joint: worst,
            state: self.state,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_then_ramps_then_engages() {
        let mut g = EngageGate::new(0.1, 1.0);
        let f = JointVec::zeros();
        let mut l = JointVec::zeros();
        l[3] = 0.5;
        let o = g.update(Nanos(0), &l, &f);
        assert!(!o.engaged && o.worst_joint == 3 && (o.max_diff_rad - 0.5).abs() < 1e-12);
        l[3] = 0.05;
        let o = g.update(Nanos::from_secs_f64(1.0), &l, &f);
        assert!(o.engaged && o.blend == 0.0);
        let o = g.update(Nanos::from_secs_f64(1.5), &l, &f);
        assert!((o.blend - 0.5).abs() < 1e-12);
        // Once ramping, a larger difference does not disengage.
        l[3] = 0.5;
        let o = g.update(Nanos::from_secs_f64(2.5), &l, &f);
        assert!(o.engaged && o.blend == 1.0 && o.state == GateState::Engaged);
        l[0] = f64::NAN;
        assert!(!g.update(Nanos::from_secs_f64(3.0), &l, &f).engaged);
    }
}
