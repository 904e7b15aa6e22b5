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
    /// Acceleration limit of the reference, rad/s².
    pub acceleration: JointVec,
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
    /// Velocity reference, rad/s.
    pub v_ref: JointVec,
    /// Desired velocity of the current tick (mode 4), rad/s.
    pub v_des: JointVec,
    /// Length of the current tick, s.
    pub tick: f64,
    /// Velocity of the servo target over the last tick (mode 1), rad/s.
    pub target_vel: JointVec,
    /// The (clamped) servo target of the previous tick.
    pub last_target: JointVec,
    /// `true` when `last_target` belongs to an uninterrupted run of servo ticks.
    pub last_target_valid: bool,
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
            v_des: JointVec::zeros(),
            tick: 0.004,
            target_vel: JointVec::zeros(),
            last_target: q,
            last_target_valid: false,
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

    /// Emergency stop: the reference jumps to the measured position `q` with zero velocity (no
    /// braking ramp).
    pub fn stop_at(&mut self, q: &JointVec) {
        self.hold();
        self.q_ref = *q;
        self.v_ref = JointVec::zeros();
        self.last_target_valid = false;
    }

    /// Stops: hold the current reference.
    pub fn hold(&mut self) {
        self.mode = CommandMode::Hold;
        self.velocity_cmd = JointVec::zeros();
        self.v_des = JointVec::zeros();
    }

    /// Starts a control tick of length `dt`: latches this tick's desired velocity (mode 4: the
    /// command clamped to the speed limit; mode 1: toward the target, recomputed every substep).
    pub fn begin_tick(&mut self, dt: f64, limits: &ServoLimits) -> ClampReport {
        let mut report = ClampReport::default();
        self.tick = dt.max(1e-6);
        self.last_target_valid &= self.mode == CommandMode::ServoJoint;
        match self.mode {
            CommandMode::JointVelocity => {
                for i in 0..DOF {
                    let vmax = limits.velocity[i];
                    let v = self.velocity_cmd[i];
                    if v.abs() > vmax * (1.0 + 1e-9) {
                        report.velocity += 1;
                    }
                    self.v_des[i] = v.clamp(-vmax, vmax);
                }
            }
            CommandMode::ServoJoint => {
                let fresh = self.last_target_valid;
                for i in 0..DOF {
                    let t = self.target[i].clamp(limits.lower[i], limits.upper[i]);
                    self.target_vel[i] = if fresh {
                        ((t - self.last_target[i]) / self.tick)
                            .clamp(-limits.velocity[i], limits.velocity[i])
                    } else {
                        0.0
                    };
                    self.last_target[i] = t;
                    if t != self.target[i] {
                        report.position += 1;
                    }
                    if ((t - self.q_ref[i]) / self.tick).abs() > limits.velocity[i] * (1.0 + 1e-9) {
                        report.velocity += 1;
                    }
                }
            }
            CommandMode::Hold => self.v_des = JointVec::zeros(),
        }
        self.last_target_valid = self.mode == CommandMode::ServoJoint;
        report
    }

    /// Advances the reference by one physics substep `h`, given the measured positions `q`.
    ///
    /// The reference velocity slews toward the desired one at no more than the acceleration
    /// limit, and brakes in time to stop at the position limits (and, in servo mode, at the
    /// target); the reference never runs ahead of the arm by more than the servo's torque
    /// authority.
    pub fn substep(&mut self, h: f64, q: &JointVec, limits: &ServoLimits) -> ClampReport {
        let mut report = ClampReport::default();
        for i in 0..DOF {
            let a = limits.acceleration[i];
            let vmax = limits.velocity[i];
            let r = self.q_ref[i];
            let mut v_des = match self.mode {
                CommandMode::ServoJoint => {
                    // Follow the target's own motion, and close the remaining gap no faster
                    // than it can be braked to zero.
                    let t = self.target[i].clamp(limits.lower[i], limits.upper[i]);
                    let e = t - r;
                    let brake = brake_speed(a, h, e.abs());
                    let v = self.target_vel[i] + e.signum() * (e.abs() / self.tick).min(brake);
                    v.clamp(-vmax, vmax)
                }
                _ => self.v_des[i],
            };
            // Brake for the position limits.
            let up = brake_speed(a, h, (limits.upper[i] - r).max(0.0));
            let down = brake_speed(a, h, (r - limits.lower[i]).max(0.0));
            if v_des > up {
                v_des = up;
                report.position += 1;
            } else if v_des < -down {
                v_des = -down;
                report.position += 1;
            }
            // Speeding up is limited to `a`; braking may use up to 4a so that a reference
            // that meets its braking curve late still stops on time.
            let dv = a * h;
            let v0 = self.v_ref[i];
            let braking = v_des.abs() < v0.abs() && v_des * v0 >= 0.0;
            let allowed = if braking { 4.0 * dv } else { dv };
            let v = v0 + (v_des - v0).clamp(-allowed, allowed);
            let mut next = r + v * h;
            let mut v = v;
            if next > limits.upper[i] {
                next = limits.upper[i];
                v = 0.0;
            } else if next < limits.lower[i] {
                next = limits.lower[i];
                v = 0.0;
            }
            // Lag is measured against where the arm will be at the end of the step if it moves
            // with the reference.
            let lag = limits.max_lag[i];
            let ahead = q[i] + v * h;
            self.q_ref[i] = next.clamp(ahead - lag, ahead + lag);
            self.v_ref[i] = v;
        }
        report
    }
}

/// The highest speed from which a reference stepping by `h` and decelerating at `a` stops within
/// `d` (the discrete-time version of `sqrt(2 a d)`).
fn brake_speed(a: f64, h: f64, d: f64) -> f64 {
    let ah = a * h;
    if ah <= 0.0 {
        return 0.0;
    }
    ah * ((0.25 + 2.0 * d / (ah * h)).sqrt() - 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PI: f64 = std::f64::consts::PI;

    fn limits() -> ServoLimits {
        ServoLimits {
            lower: JointVec::repeat(-1.0),
            upper: JointVec::repeat(1.0),
            velocity: JointVec::repeat(PI),
            acceleration: JointVec::repeat(20.0),
            max_lag: JointVec::repeat(10.0),
        }
    }

    fn run(s: &mut Servo, ticks: usize) {
        let l = limits();
        for _ in 0..ticks {
            s.begin_tick(0.004, &l);
            for _ in 0..2 {
                let q = s.q_ref;
                s.substep(0.002, &q, &l);
            }
        }
    }

    #[test]
    fn velocity_is_clamped_to_the_speed_limit_and_ramped() {
        let mut s = Servo::holding(JointVec::repeat(-0.9));
        let mut cmd = JointCommand::default();
        cmd.velocity[0] = 10.0;
        cmd.velocity[1] = 1.0;
        assert!(s.accept(&cmd));
        let r = s.begin_tick(0.004, &limits());
        assert_eq!(r.velocity, 1);
        // 20 rad/s² from rest: 0.04 rad/s after 2 ms.
        let q = s.q_ref;
        s.substep(0.002, &q, &limits());
        assert!((s.v_ref[0] - 0.04).abs() < 1e-12);
        run(&mut s, 50);
        assert!((s.v_ref[0] - PI).abs() < 1e-9, "{}", s.v_ref[0]);
        assert!((s.v_ref[1] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn reference_brakes_and_stops_at_position_limits() {
        let mut s = Servo::holding(JointVec::zeros());
        let cmd = JointCommand {
            velocity: JointVec::repeat(PI),
            ..JointCommand::default()
        };
        s.accept(&cmd);
        let mut peak = f64::MIN;
        for _ in 0..200 {
            run(&mut s, 1);
            peak = peak.max(s.q_ref[0]);
        }
        assert!(peak <= 1.0, "{peak}");
        assert!((s.q_ref[0] - 1.0).abs() < 1e-3, "{}", s.q_ref[0]);
        assert!(s.v_ref[0].abs() < 0.05);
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
    fn servo_reaches_the_clamped_target_without_overshoot() {
        let mut s = Servo::holding(JointVec::zeros());
        let mut target = JointVec::repeat(0.5);
        target[0] = 5.0; // beyond the limit: clamped to 1
        let cmd = JointCommand {
            mode: CommandMode::ServoJoint,
            position: target,
            ..JointCommand::default()
        };
        s.accept(&cmd);
        let r = s.begin_tick(0.004, &limits());
        assert_eq!(r.position, 1);
        let mut peak: f64 = 0.0;
        let mut vpeak: f64 = 0.0;
        for _ in 0..300 {
            run(&mut s, 1);
            peak = peak.max(s.q_ref[1]);
            vpeak = vpeak.max(s.v_ref[1].abs());
        }
        assert!(peak <= 0.5 + 1e-3, "{peak}");
        assert!(vpeak <= PI + 1e-9);
        assert!((s.q_ref[1] - 0.5).abs() < 1e-6);
        assert!((s.q_ref[0] - 1.0).abs() < 1e-6);
    }
}
