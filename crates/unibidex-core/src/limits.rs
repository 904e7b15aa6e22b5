//! Joint limits of one arm.

use crate::JointVec;
use serde::{Deserialize, Serialize};

/// Joint limits of one follower arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmLimits {
    /// Lower position limit, rad.
    pub lower: JointVec,
    /// Upper position limit, rad.
    pub upper: JointVec,
    /// Maximum joint speed, rad/s.
    pub velocity: JointVec,
    /// Maximum joint acceleration, rad/s².
    pub acceleration: JointVec,
    /// Maximum joint effort, N·m.
    pub effort: JointVec,
}

impl ArmLimits {
    /// Clamps `q` into `[lower + margin, upper - margin]` in place; returns `true` if any joint was
    /// clamped.
    pub fn clamp_position(&self, q: &mut JointVec, margin: f64) -> bool {
        let mut hit = false;
        for i in 0..q.len() {
            let lo = self.lower[i] + margin;
            let hi = self.upper[i] - margin;
            if q[i] < lo {
                q[i] = lo;
                hit = true;
            } else if q[i] > hi {
                q[i] = hi;
                hit = true;
            }
        }
        hit
    }
}
