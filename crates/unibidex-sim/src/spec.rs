//! The arm as the simulator builds it, taken from the project's robot model
//! (`unibidex_model::Model::xarm7`): joint placements, limits and the inertia each joint moves.

use crate::error::SimError;
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{DOF, JointVec};
use unibidex_model::Model;

/// Standard gravity used by the simulator, m/s² (pointing along −z of the world).
pub const GRAVITY: f64 = 9.81;

/// Inertial parameters of one link in its own (joint) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkInertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the COM, link-frame axes, kg·m².
    pub inertia: Matrix3<f64>,
}

/// Fixed-size kinematic/dynamic description of one simulated arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSpec {
    /// Joint placements (parent link frame → child link frame at q = 0).
    pub origins: [Isometry3<f64>; DOF],
    /// Inertia moved by each joint (fixed payloads folded into the last link).
    pub links: [LinkInertia; DOF],
    /// Lower position limits, rad.
    pub lower: JointVec,
    /// Upper position limits, rad.
    pub upper: JointVec,
    /// Effort limits, N·m.
    pub effort: JointVec,
}

impl ArmSpec {
    /// Takes the chain of a 7-joint revolute model whose joints all turn about their local z
    /// axis (URDF convention, as the xArm-7).
    pub fn from_model(model: &Model) -> Result<Self, SimError> {
        let joints = model.joints();
        let bodies = model.bodies();
        if joints.len() != DOF || bodies.len() != DOF {
            return Err(SimError::InvalidConfig(format!(
                "the simulated arm needs a {DOF}-joint model, got {}",
                joints.len()
            )));
        }
        let mut spec = Self {
            origins: [Isometry3::identity(); DOF],
            links: [LinkInertia {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia: Matrix3::zeros(),
            }; DOF],
            lower: JointVec::zeros(),
            upper: JointVec::zeros(),
            effort: JointVec::zeros(),
        };
        for i in 0..DOF {
            let j = &joints[i];
            if !j.kind.is_rotational() || (j.axis - Vector3::z()).norm() > 1e-9 {
                return Err(SimError::InvalidConfig(format!(
                    "joint {} must be revolute about local z",
                    j.name
                )));
            }
            spec.origins[i] = j.placement;
            spec.lower[i] = j.lower;
            spec.upper[i] = j.upper;
            spec.effort[i] = j.effort;
            let b = &bodies[i];
            spec.links[i] = LinkInertia {
                mass: b.mass,
                com: b.com,
                inertia: b.inertia,
            };
        }
        Ok(spec)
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
}
