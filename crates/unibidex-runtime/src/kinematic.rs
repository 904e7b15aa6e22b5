//! A kinematic follower: ideal joint-velocity integration with the arm's speed and position limits,
//! and model gravity as the measured torque. For tests, benchmarks and `--follower kinematic`.

use unibidex_core::{Arm, Bimanual, CommandMode, FollowerState, JointCommand, JointVec, Nanos};
use unibidex_hal::{BimanualFollower, DeviceError};
use unibidex_model::{Data, Model, gravity_torque};

/// Two ideal kinematic arms.
pub struct KinematicCell {
    model: Model,
    data: Data<7>,
    state: Bimanual<FollowerState>,
    cmd: Bimanual<JointCommand>,
    time: f64,
}

impl KinematicCell {
    /// Two arms of `model` starting at `q0`.
    pub fn new(model: Model, q0: Bimanual<JointVec>) -> Result<Self, unibidex_model::ModelError> {
        let data = Data::<7>::new(&model)?;
        let mut s = Self {
            model,
            data,
            state: Bimanual::default(),
            cmd: Bimanual::splat(JointCommand::hold()),
            time: 0.0,
        };
        for arm in Arm::BOTH {
            s.state[arm].q = q0[arm];
            s.state[arm].online = true;
        }
        s.update_torques();
        Ok(s)
    }

    fn update_torques(&mut self) {
        for arm in Arm::BOTH {
            let g = *gravity_torque(&self.model, &mut self.data, &self.state[arm].q);
            self.state[arm].tau = g;
            self.state[arm].stamp = Nanos::from_secs_f64(self.time);
        }
    }
}

impl BimanualFollower for KinematicCell {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        *out = self.state;
        Ok(())
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        self.cmd = *cmd;
        Ok(())
    }

    fn advance(&mut self, dt: f64) {
        let joints = self.model.joints();
        for arm in Arm::BOTH {
            let c = self.cmd[arm];
            let s = &mut self.state[arm];
            let v = match c.mode {
                CommandMode::JointVelocity => c.velocity,
                CommandMode::ServoJoint => (c.position - s.q) / dt,
                CommandMode::Hold => JointVec::zeros(),
            };
            for i in 0..7 {
                let vmax = joints[i].velocity;
                let vi = if v[i].is_finite() {
                    v[i].clamp(-vmax, vmax)
                } else {
                    0.0
                };
                let q = (s.q[i] + vi * dt).clamp(joints[i].lower, joints[i].upper);
                s.dq[i] = (q - s.q[i]) / dt;
                s.q[i] = q;
            }
            s.gripper = c.gripper.clamp(0.0, 1.0);
        }
        self.time += dt;
        self.update_torques();
    }

    fn hold(&mut self) {
        self.cmd = Bimanual::splat(JointCommand::hold());
    }
}
