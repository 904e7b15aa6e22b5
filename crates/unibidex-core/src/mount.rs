//! Where the two arms stand: the one description of the cell's layout that the control
//! pipeline (its arm bases), the simulated cell (its arm mounts) and the evaluation share, so
//! that a change of the layout cannot reach one of them and miss another.

use crate::{Bimanual, Pose};

/// One arm's base in the world: a position and a yaw about world z (the arm's x axis along
/// world +x at yaw 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMount {
    /// Base position in the world, m.
    pub position: [f64; 3],
    /// Base yaw about world z, rad.
    pub yaw_rad: f64,
}

impl ArmMount {
    /// The base's world pose.
    pub fn pose(&self) -> Pose {
        let [x, y, z] = self.position;
        Pose::from_parts(
            nalgebra::Translation3::new(x, y, z),
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), self.yaw_rad),
        )
    }
}

/// The default cell: the arms side by side 0.6 m apart (y = ±0.30 m), both facing +x (the
/// table).
pub const DEFAULT_MOUNTS: Bimanual<ArmMount> = Bimanual::new(
    ArmMount {
        position: [0.0, 0.30, 0.0],
        yaw_rad: 0.0,
    },
    ArmMount {
        position: [0.0, -0.30, 0.0],
        yaw_rad: 0.0,
    },
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mount_pose_is_its_position_and_yaw() {
        let m = ArmMount {
            position: [0.1, -0.2, 0.3],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let p = m.pose();
        let x = p * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((x.coords - nalgebra::Vector3::new(0.1, 0.8, 0.3)).norm() < 1e-12);
        assert_eq!(
            DEFAULT_MOUNTS.left.position[1],
            -DEFAULT_MOUNTS.right.position[1]
        );
    }
}
