//! Two xArm followers behind [`BimanualFollower`].

use super::{XarmArm, XarmEndpoint, XarmError, XarmOptions};
use unibidex_core::{Bimanual, FollowerState, JointCommand};
use unibidex_hal::{BimanualFollower, DeviceError};

/// A left and a right xArm.
#[derive(Debug)]
pub struct XarmPair {
    /// The two arm connections.
    pub arms: Bimanual<XarmArm>,
    /// The origin of the input sample the next command is produced from (0: none).
    origin: unibidex_core::Nanos,
}

impl XarmPair {
    /// Connects both arms (start-up sequence on each) with the same options.
    pub fn connect(
        left: impl Into<XarmEndpoint>,
        right: impl Into<XarmEndpoint>,
        opts: &XarmOptions,
    ) -> Result<XarmPair, XarmError> {
        let left = XarmArm::connect("left", left.into(), opts)?;
        let right = XarmArm::connect("right", right.into(), opts)?;
        Ok(XarmPair {
            arms: Bimanual::new(left, right),
            origin: unibidex_core::Nanos(0),
        })
    }

    /// Waits up to `timeout` for both arms to report.
    pub fn wait_online(&self, timeout: std::time::Duration) -> bool {
        self.arms.left.wait_online(timeout) && self.arms.right.wait_online(timeout)
    }

    /// A handle on both arms' command-out latency (the command handed over to its bytes on
    /// the socket) and follower latency (those bytes to the report that reflects the command),
    /// to read after the pair went into a session.
    pub fn command_out(&self) -> super::CommandOutStats {
        super::CommandOutStats {
            arms: [
                self.arms.left.shared().clone(),
                self.arms.right.shared().clone(),
            ],
        }
    }

    /// Clears faults and e-stops on both arms (explicit operator action).
    pub fn clear_faults(&self) {
        self.arms.left.clear_fault();
        self.arms.right.clear_fault();
    }
}

impl BimanualFollower for XarmPair {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        self.arms.left.read(&mut out.left);
        self.arms.right.read(&mut out.right);
        for (arm, st) in [(&self.arms.left, &out.left), (&self.arms.right, &out.right)] {
            if arm.faulted() {
                let (e, w) = arm.codes();
                let code = if e != 0 { e } else { w };
                return Err(DeviceError::Fault {
                    code: u32::from(code),
                    what: if e != 0 {
                        crate::codec::codes::error_meaning(e)
                    } else if w != 0 {
                        crate::codec::codes::warn_meaning(w)
                    } else {
                        "emergency stop"
                    },
                });
            }
            if !st.online {
                return Err(DeviceError::Disconnected("xArm not reporting"));
            }
        }
        Ok(())
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        // One clock read for both arms: the start of their command-out latency.
        let handed = unibidex_core::monotonic_now();
        let origin = std::mem::take(&mut self.origin);
        self.arms.left.command_from(&cmd.left, handed, origin);
        self.arms.right.command_from(&cmd.right, handed, origin);
        if self.arms.left.faulted() || self.arms.right.faulted() {
            return Err(DeviceError::Rejected("xArm faulted: clear the fault first"));
        }
        Ok(())
    }

    /// Glass to wire is measured at the socket write (both arms in one distribution).
    fn wire_origin(&mut self, origin: Option<unibidex_core::Nanos>) -> bool {
        self.origin = origin.unwrap_or_default();
        true
    }

    fn hold(&mut self) {
        self.arms.left.hold();
        self.arms.right.hold();
    }

    fn estop(&mut self) {
        self.arms.left.estop();
        self.arms.right.estop();
    }

    fn output_stages(&self) -> Option<std::sync::Arc<dyn unibidex_hal::OutputStages>> {
        Some(std::sync::Arc::new(self.command_out()))
    }
}
