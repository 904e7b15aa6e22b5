//! Point-to-point joint moves of mode 0 (`set_servo_angle`, `move_gohome`) for bringing an arm
//! to a start posture: the controller plans the move, the client waits for it to end and stops
//! the arm when asked to.

use super::{XarmClient, XarmError};
use crate::codec::Command;
use crate::codec::codes::{MODE_POSITION, STATE_MOVING, STATE_PAUSED, STATE_SLEEPING};
use std::time::{Duration, Instant};

/// Where a point-to-point move goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// All joints to zero (`move_gohome`).
    Home,
    /// These joint angles, rad.
    Joints([f32; 7]),
}

/// How a point-to-point move ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MoveEnd {
    /// The controller finished the move; the joint angles it reports.
    Reached([f32; 7]),
    /// `stop` asked to stop: the arm was stopped (`set_state(4)`) where it was.
    Stopped([f32; 7]),
}

/// Poll period while waiting for the move to end.
const POLL: Duration = Duration::from_millis(20);

/// Enables the motors, selects mode 0, sends the move at `speed` (rad/s, of the farthest
/// joint) and `acc` (rad/s²), and waits until the controller reports it done (state 2 after
/// no command left), at most `timeout`. `stop` is polled while waiting: when it
/// returns `true` the arm is stopped with `set_state(4)`.
///
/// Fails on a controller error (a target past a joint limit raises error 23) or warning, a
/// refused request, or the timeout (after which the arm is stopped too).
pub fn move_joints(
    c: &mut XarmClient,
    target: Target,
    speed: f32,
    acc: f32,
    timeout: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<MoveEnd, XarmError> {
    if !(speed.is_finite() && speed > 0.0 && acc.is_finite() && acc > 0.0) {
        return Err(XarmError::BadOption(
            "speed and acceleration must be positive",
        ));
    }
    let (err, _) = c.err_warn()?;
    if err != 0 {
        return Err(XarmError::ControllerError { code: err });
    }
    c.send(&Command::MotionEnable {
        servo_id: 8,
        enable: true,
    })?;
    c.send(&Command::SetMode {
        mode: MODE_POSITION,
        detection: Some(0),
    })?;
    c.send(&Command::SetState(0))?;
    let cmd = match target {
        Target::Home => Command::MoveHome {
            speed,
            acc,
            mvtime: 0.0,
        },
        Target::Joints(q) => Command::MoveJoint {
            q,
            speed,
            acc,
            mvtime: 0.0,
        },
    };
    let status = c.send(&cmd)?;
    if status.has_error() {
        let (err, _) = c.err_warn()?;
        return Err(XarmError::ControllerError { code: err });
    }
    let start = Instant::now();
    loop {
        if stop() {
            c.emergency_stop(20)?;
            return Ok(MoveEnd::Stopped(c.joint_angles()?));
        }
        let state = c.state()?;
        let (err, _) = c.err_warn()?;
        if err != 0 {
            return Err(XarmError::ControllerError { code: err });
        }
        if state == STATE_SLEEPING {
            let r = c.request(&Command::GetCmdnum)?;
            let cmdnum = crate::codec::command::ParamReader::new(r.data).u16_be()?;
            if cmdnum == 0 {
                return Ok(MoveEnd::Reached(c.joint_angles()?));
            }
        } else if !matches!(state, STATE_MOVING | STATE_PAUSED) {
            return Err(XarmError::NotReady("the arm stopped before the move ended"));
        }
        if start.elapsed() > timeout {
            c.emergency_stop(20)?;
            return Err(XarmError::Timeout {
                reg: cmd.reg(),
                after: timeout,
            });
        }
        std::thread::sleep(POLL);
    }
}
