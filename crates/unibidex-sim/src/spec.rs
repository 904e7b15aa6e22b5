//! The xArm-7 as the simulator builds it: joint placements, limits and link inertials, plus the
//! small amount of rigid-body math the simulated controller needs every tick (link frames and the
//! gravity torque), all fixed-size and allocation-free.
//!
//! The numbers are UFACTORY's `xarm7_default_kinematics.yaml` / `xarm7_type7_HT_BR2.yaml`
//! (xarm_ros2, humble), with the literal `1.5708` rpy values, i.e. the same numbers the project's
//! built-in model (`unibidex_model::Model::xarm7`) is built from. The crate's tests check that
//! these frames and torques agree with the model crate.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{DOF, JointVec};

/// The rpy value UFACTORY's kinematics file uses for a quarter turn (the literal 1.5708, which
/// is not exactly π/2; matching it keeps the model bit-compatible with Pinocchio/MuJoCo loading
/// the same URDF).
#[allow(clippy::approx_constant)]
pub const QUARTER: f64 = 1.5708;

/// Standard gravity used by the simulator, m/s² (pointing along −z of the world).
pub const GRAVITY: f64 = 9.81;

/// One revolute joint and the link it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSpec {
    /// Joint origin in the parent link frame: translation (m).
    pub xyz: [f64; 3],
    /// Joint origin in the parent link frame: roll, pitch, yaw (rad), URDF convention.
    pub rpy: [f64; 3],
    /// Lower position limit, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// Effort limit, N·m.
    pub effort: f64,
    /// Mass of the child link, kg.
    pub mass: f64,
    /// Centre of mass of the child link, in the child link frame, m.
    pub com: [f64; 3],
    /// Inertia of the child link about its COM, axes of the child link frame:
    /// `[ixx, ixy, ixz, iyy, iyz, izz]`, kg·m².
    pub inertia: [f64; 6],
}

impl JointSpec {
    /// The joint origin (parent link frame → child link frame at q = 0).
    pub fn origin(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy;
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }

    /// The child link's inertia tensor about its COM.
    pub fn inertia_matrix(&self) -> Matrix3<f64> {
        let [xx, xy, xz, yy, yz, zz] = self.inertia;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }
}

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// The seven joints of the xArm-7 (joint i moves link i).
pub const XARM7: [JointSpec; DOF] = [
    JointSpec {
        xyz: [0.0, 0.0, 0.267],
        rpy: [0.0, 0.0, 0.0],
        lower: -TWO_PI,
        upper: TWO_PI,
        effort: 50.0,
        mass: 2.382,
        com: [-0.0002, 0.02905, -0.01233],
        inertia: [
            0.0056905,
            -1.579e-05,
            5.125e-06,
            0.0049566,
            -0.000873378,
            0.003316654,
        ],
    },
    JointSpec {
        xyz: [0.0, 0.0, 0.0],
        rpy: [-QUARTER, 0.0, 0.0],
        lower: -2.059,
        upper: 2.0944,
        effort: 50.0,
        mass: 1.869,
        com: [0.00022, -0.12856, 0.01735],
        inertia: [
            0.0095989,
            1.541e-06,
            5.56e-06,
            0.00382472,
            -0.00317156,
            0.007565669,
        ],
    },
    JointSpec {
        xyz: [0.0, -0.293, 0.0],
        rpy: [QUARTER, 0.0, 0.0],
        lower: -TWO_PI,
        upper: TWO_PI,
        effort: 30.0,
        mass: 1.6383,
        com: [0.0466, -0.02463, -0.00768],
        inertia: [
            0.00310955,
            0.00030837,
            -0.00058453,
            0.00264483,
            0.000338893,
            0.0026624,
        ],
    },
    JointSpec {
        xyz: [0.0525, 0.0, 0.0],
        rpy: [QUARTER, 0.0, 0.0],
        lower: -0.19198,
        upper: 3.927,
        effort: 30.0,
        mass: 1.7269,
        com: [0.07047, -0.11575, 0.012],
        inertia: [
            0.005889,
            0.00137112,
            0.00088143,
            0.00359703,
            -0.001762155,
            0.00543244,
        ],
    },
    JointSpec {
        xyz: [0.0775, -0.3425, 0.0],
        rpy: [QUARTER, 0.0, 0.0],
        lower: -TWO_PI,
        upper: TWO_PI,
        effort: 30.0,
        mass: 1.3203,
        com: [-0.00032, 0.01604, -0.026],
        inertia: [
            0.00534665,
            1.5117e-05,
            -3.69e-07,
            0.0049779,
            -0.00022132,
            0.0013624,
        ],
    },
    JointSpec {
        xyz: [0.0, 0.0, 0.0],
        rpy: [QUARTER, 0.0, 0.0],
        lower: -1.69297,
        upper: std::f64::consts::PI,
        effort: 20.0,
        mass: 1.325,
        com: [0.06469, 0.03278, 0.02141],
        inertia: [
            0.0014745, -0.000488, 0.0002953, 0.0019037, 0.00014749, 0.0023652,
        ],
    },
    JointSpec {
        xyz: [0.076, 0.097, 0.0],
        rpy: [-QUARTER, 0.0, 0.0],
        lower: -TWO_PI,
        upper: TWO_PI,
        effort: 20.0,
        mass: 0.17,
        com: [0.0, -0.00677, -0.01098],
        inertia: [9.3e-05, 0.0, 0.0, 5.87e-05, -3.6e-06, 0.000132],
    },
];

/// Fixed-size kinematic/dynamic description of one simulated arm (the seven joints plus what the
/// gripper adds to link 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSpec {
    /// Joint origins (parent → child at q = 0).
    pub origins: [Isometry3<f64>; DOF],
    /// Link masses, kg (link 7 includes the gripper payload).
    pub masses: [f64; DOF],
    /// Link COMs in their link frames, m (link 7 includes the gripper payload).
    pub coms: [Vector3<f64>; DOF],
    /// Lower position limits, rad.
    pub lower: JointVec,
    /// Upper position limits, rad.
    pub upper: JointVec,
    /// Effort limits, N·m.
    pub effort: JointVec,
}

impl ArmSpec {
    /// The bare xArm-7 (no payload on link 7).
    pub fn xarm7() -> Self {
        Self {
            origins: XARM7.map(|j| j.origin()),
            masses: XARM7.map(|j| j.mass),
            coms: XARM7.map(|j| Vector3::from(j.com)),
            lower: JointVec::from_fn(|i, _| XARM7[i].lower),
            upper: JointVec::from_fn(|i, _| XARM7[i].upper),
            effort: JointVec::from_fn(|i, _| XARM7[i].effort),
        }
    }

    /// The same arm with a rigid payload of `mass` kg at `com` (link-7 frame) added to link 7.
    pub fn with_payload(mut self, mass: f64, com: Vector3<f64>) -> Self {
        let m7 = self.masses[6];
        let total = m7 + mass;
        if total > 0.0 && mass > 0.0 {
            self.coms[6] = (self.coms[6] * m7 + com * mass) / total;
            self.masses[6] = total;
        }
        self
    }

    /// Link frames in the arm base frame at `q` (`out[i]` is link i+1).
    pub fn link_frames(&self, q: &JointVec, out: &mut [Isometry3<f64>; DOF]) {
        let mut t = Isometry3::identity();
        for i in 0..DOF {
            let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
            t = t * self.origins[i] * Isometry3::from_parts(Translation3::identity(), rz);
            out[i] = t;
        }
    }

    /// The flange (link 7) pose in the arm base frame.
    pub fn flange(&self, q: &JointVec) -> Isometry3<f64> {
        let mut frames = [Isometry3::identity(); DOF];
        self.link_frames(q, &mut frames);
        frames[DOF - 1]
    }

    /// The joint torque needed to hold the arm still against gravity at `q` (base z up, gravity
    /// −z in the base frame rotated by `base_rotation`).
    pub fn gravity_torque(&self, q: &JointVec, gravity_in_base: &Vector3<f64>) -> JointVec {
        let mut frames = [Isometry3::identity(); DOF];
        self.link_frames(q, &mut frames);
        let mut tau = JointVec::zeros();
        // Walk from the tip: accumulate the mass and first moment of everything beyond joint i.
        let mut mass = 0.0;
        let mut moment = Vector3::zeros(); // Σ m_k c_k (base frame)
        for i in (0..DOF).rev() {
            let c = frames[i] * nalgebra::Point3::from(self.coms[i]);
            mass += self.masses[i];
            moment += c.coords * self.masses[i];
            let p = frames[i].translation.vector;
            let axis = frames[i].rotation * Vector3::z();
            // Gravity force on the subtree acts at its COM: torque about joint i is
            // (c − p) × (m g); holding it takes the opposite.
            let lever = moment - p * mass;
            tau[i] = -axis.dot(&lever.cross(gravity_in_base));
        }
        tau
    }

    /// Joint torques `Jᵀ [f; (p − p_j) × f]` of a point force `f` applied at point `p`, both in the
    /// base frame.
    pub fn point_force_torque(
        &self,
        q: &JointVec,
        point: &Vector3<f64>,
        force: &Vector3<f64>,
    ) -> JointVec {
        let mut frames = [Isometry3::identity(); DOF];
        self.link_frames(q, &mut frames);
        JointVec::from_fn(|i, _| {
            let p = frames[i].translation.vector;
            let axis = frames[i].rotation * Vector3::z();
            axis.dot(&(point - p).cross(force))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_pose_flange_matches_fact_sheet() {
        let spec = ArmSpec::xarm7();
        let f = spec.flange(&JointVec::zeros());
        let p = f.translation.vector;
        assert!((p - Vector3::new(0.206, 0.0, 0.1205)).norm() < 1e-4, "{p}");
        let r = f.rotation.to_rotation_matrix();
        let want = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        assert!((r.matrix() - want).norm() < 1e-3);
    }

    #[test]
    fn zero_pose_gravity_matches_fact_sheet() {
        let spec = ArmSpec::xarm7();
        let g = spec.gravity_torque(&JointVec::zeros(), &Vector3::new(0.0, 0.0, -GRAVITY));
        let want = [0.0, -7.390, 0.0, 4.298, -7.1e-6, -0.968, 0.0];
        for i in 0..DOF {
            assert!(
                (g[i] - want[i]).abs() < 2e-3,
                "joint {i}: {} vs {}",
                g[i],
                want[i]
            );
        }
    }
}
