//! The simulated xArm joint controller: turns a [`JointCommand`] into a joint reference
//! (position and velocity) with the real arm's speed and position limits.
//!
//! Pure math, no physics: the cell feeds the reference to an implicit PD servo in the physics
//! engine. Everything here is fixed-size and allocation-free.

use unibidex_core::{CommandMode, DOF, JointCommand, JointVec};

/// Limits the simulated controller enforces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoLimits {
    /// Lower position limit, rad.
    pub lower: JointVec,
    /// Upper position limit, rad.
    pub upper: JointVec,
    /// Speed limit, rad/s.
    pub velocity: JointVec,
    /// Largest allowed `|q_ref − q|` per joint, rad (effort / kp: the servo's torque authority).
    pub max_lag: JointVec,
}

/// What the last tick's limit enforcement did (per joint counts are summed into the cell's
/// counters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClampReport {
    /// Joints whose commanded speed exceeded the speed limit.
    pub velocity: u32,
    /// Joints whose reference was stopped at a position limit.
    pub position: u32,
}

/// The controller state of one arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// Active command mode.
    pub mode: CommandMode,
    /// Position reference, rad.
    pub q_ref: JointVec,
    /// Velocity reference for the current tick, rad/s.
    pub v_ref: JointVec,
    /// Last accepted joint velocity command (mode 4), rad/s.
    pub velocity_cmd: JointVec,
    /// Last accepted servo target (mode 1), rad.
    pub target: JointVec,
    /// Gripper command, 0 = open, 1 = closed.
    pub gripper: f64,
}

impl Servo {
    /// A controller holding `q`.
    pub fn holding(q: JointVec) -> Self {
        Self {
            mode: CommandMode::Hold,
            q_ref: q,
            v_ref: JointVec::zeros(),
            velocity_cmd: JointVec::zeros(),
            target: q,
            gripper: 0.0,
        }
    }

    /// Accepts a command (latest-value semantics). Returns `false` and switches to hold when the
    /// command contains a non-finite value for its mode.
    pub fn accept(&mut self, cmd: &JointCommand) -> bool {
        if cmd.gripper.is_finite() {
            self.gripper = cmd.gripper.clamp(0.0, 1.0);
        }
        let ok = match cmd.mode {
            CommandMode::JointVelocity => cmd.velocity.iter().all(|v| v.is_finite()),
            CommandMode::ServoJoint => cmd.position.iter().all(|v| v.is_finite()),
            CommandMode::Hold => true,
        };
        if !ok {
            self.hold();
            return false;
        }
        self.mode = cmd.mode;
        match cmd.mode {
            CommandMode::JointVelocity => self.velocity_cmd = cmd.velocity,
            CommandMode::ServoJoint => self.target = cmd.position,
            CommandMode::Hold => self.hold(),
        }
        true
    }

    /// Stops: hold the current reference.
    pub fn hold(&mut self) {
        self.mode = CommandMode::Hold;
        self.velocity_cmd = JointVec::zeros();
        self.v_ref = JointVec::zeros();
    }

    /// Starts a control tick of length `dt`: computes this tick's velocity reference from the
    /// mode, clamped to the speed limit.
    pub fn begin_tick(&mut self, dt: f64, limits: &ServoLimits) -> ClampReport {
        let mut report = ClampReport::default();
        let desired = match self.mode {
            CommandMode::JointVelocity => self.velocity_cmd,
            CommandMode::ServoJoint => {
                // The servo interpolates toward the (limit-clamped) target at up to full speed.
                let mut v = JointVec::zeros();
                if dt > 0.0 {
                    for i in 0..DOF {
                        let t = self.target[i].clamp(limits.lower[i], limits.upper[i]);
                        if t != self.target[i] {
                            report.position += 1;
                        }
                        v[i] = (t - self.q_ref[i]) / dt;
                    }
                }
                v
            }
            CommandMode::Hold => JointVec::zeros(),
        };
        for i in 0..DOF {
            let vmax = limits.velocity[i];
            let v = desired[i];
            if v.abs() > vmax * (1.0 + 1e-9) {
                report.velocity += 1;
            }
            self.v_ref[i] = v.clamp(-vmax, vmax);
        }
        report
    }

    /// Advances the reference by one physics substep `h`, given the measured positions `q`.
    /// Position limits stop the reference (and zero its velocity); the reference never runs
    /// ahead of the arm by more than the servo's torque authority.
    pub fn substep(&mut self, h: f64, q: &JointVec, limits: &ServoLimits) -> ClampReport {
        let mut report = ClampReport::default();
        for i in 0..DOF {
            let mut r = self.q_ref[i] + self.v_ref[i] * h;
            if r < limits.lower[i] {
                r = limits.lower[i];
                if self.v_ref[i] < 0.0 {
                    self.v_ref[i] = 0.0;
                    report.position += 1;
                }
            } else if r > limits.upper[i] {
                r = limits.upper[i];
                if self.v_ref[i] > 0.0 {
                    self.v_ref[i] = 0.0;
                    report.position += 1;
                }
            }
            let lag = limits.max_lag[i];
            r = r.clamp(q[i] - lag, q[i] + lag);
            self.q_ref[i] = r;
        }
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ServoLimits {
        ServoLimits {
            lower: JointVec::repeat(-1.0),
            upper: JointVec::repeat(1.0),
            velocity: JointVec::repeat(std::f64::consts::PI),
            max_lag: JointVec::repeat(10.0),
        }
    }

    #[test]
    fn velocity_is_clamped_to_the_speed_limit() {
        let mut s = Servo::holding(JointVec::zeros());
        let mut cmd = JointCommand::default();
        cmd.velocity[0] = 10.0;
        cmd.velocity[1] = -1.0;
        assert!(s.accept(&cmd));
        let r = s.begin_tick(0.004, &limits());
        assert_eq!(r.velocity, 1);
        assert!((s.v_ref[0] - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(s.v_ref[1], -1.0);
    }

    #[test]
    fn reference_stops_at_position_limits() {
        let mut s = Servo::holding(JointVec::repeat(0.99));
        let cmd = JointCommand {
            velocity: JointVec::repeat(1.0),
            ..JointCommand::default()
        };
        s.accept(&cmd);
        s.begin_tick(0.1, &limits());
        let q = s.q_ref;
        let r = s.substep(0.1, &q, &limits());
        assert_eq!(r.position, DOF as u32);
        assert!(s.q_ref.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn non_finite_commands_hold() {
        let mut s = Servo::holding(JointVec::zeros());
        let mut cmd = JointCommand::default();
        cmd.velocity[3] = f64::NAN;
        assert!(!s.accept(&cmd));
        assert_eq!(s.mode, CommandMode::Hold);
        cmd.mode = CommandMode::ServoJoint;
        cmd.position[0] = f64::INFINITY;
        assert!(!s.accept(&cmd));
        assert_eq!(s.mode, CommandMode::Hold);
    }

    #[test]
    fn servo_moves_toward_the_target_at_most_at_full_speed() {
        let mut s = Servo::holding(JointVec::zeros());
        let cmd = JointCommand {
            mode: CommandMode::ServoJoint,
            position: JointVec::repeat(5.0),
            ..JointCommand::default()
        };
        s.accept(&cmd);
        let r = s.begin_tick(0.004, &limits());
        assert_eq!(r.velocity, DOF as u32);
        let q = s.q_ref;
        s.substep(0.004, &q, &limits());
        assert!((s.q_ref[0] - std::f64::consts::PI * 0.004).abs() < 1e-12);
    }
}
