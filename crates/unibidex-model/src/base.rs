//! Placement of an arm's base in a common world frame (a bimanual cell).

use nalgebra::{Isometry3, Point3, Vector3, Vector6};

/// Where an arm's base frame sits in the cell's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmBase {
    /// Pose of the arm base in the world frame.
    pub world_from_base: Isometry3<f64>,
}

impl Default for ArmBase {
    fn default() -> Self {
        Self {
            world_from_base: Isometry3::identity(),
        }
    }
}

impl ArmBase {
    /// An arm base at `world_from_base`.
    pub fn new(world_from_base: Isometry3<f64>) -> Self {
        Self { world_from_base }
    }

    /// A pose in base coordinates, expressed in the world frame.
    pub fn to_world(&self, base_pose: &Isometry3<f64>) -> Isometry3<f64> {
        self.world_from_base * base_pose
    }

    /// A world pose, expressed in base coordinates.
    pub fn from_world(&self, world_pose: &Isometry3<f64>) -> Isometry3<f64> {
        self.world_from_base.inv_mul(world_pose)
    }

    /// A point in base coordinates, in world coordinates.
    pub fn point_to_world(&self, p: &Point3<f64>) -> Point3<f64> {
        self.world_from_base.transform_point(p)
    }

    /// A world point, in base coordinates.
    pub fn point_from_world(&self, p: &Point3<f64>) -> Point3<f64> {
        self.world_from_base.inverse_transform_point(p)
    }

    /// A free vector (direction, velocity, force) in base axes, in world axes.
    pub fn vector_to_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_base.rotation * v
    }

    /// A free vector in world axes, in base axes.
    pub fn vector_from_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_base.rotation.inverse_transform_vector(v)
    }

    /// A `[v; ω]` twist or `[f; τ]` wrench whose parts are free vectors (both parts rotated only,
    /// the reference point is unchanged), from base axes to world axes.
    pub fn twist_to_world(&self, t: &Vector6<f64>) -> Vector6<f64> {
        let r = &self.world_from_base.rotation;
        let v = r * Vector3::new(t[0], t[1], t[2]);
        let w = r * Vector3::new(t[3], t[4], t[5]);
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    /// The inverse of [`ArmBase::twist_to_world`].
    pub fn twist_from_world(&self, t: &Vector6<f64>) -> Vector6<f64> {
        let r = &self.world_from_base.rotation;
        let v = r.inverse_transform_vector(&Vector3::new(t[0], t[1], t[2]));
        let w = r.inverse_transform_vector(&Vector3::new(t[3], t[4], t[5]));
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn round_trips() {
        let base = ArmBase::new(Isometry3::from_parts(
            Translation3::new(0.1, -0.35, 0.8),
            UnitQuaternion::from_euler_angles(0.2, -0.1, 1.3),
        ));
        let pose = Isometry3::from_parts(
            Translation3::new(0.4, 0.0, 0.2),
            UnitQuaternion::from_euler_angles(3.1, 0.0, 0.5),
        );
        let back = base.from_world(&base.to_world(&pose));
        assert!((back.to_homogeneous() - pose.to_homogeneous()).amax() < 1e-15);
        let p = Point3::new(0.3, 0.2, -0.1);
        assert!((base.point_from_world(&base.point_to_world(&p)) - p).norm() < 1e-15);
        // A point in the base frame at the base origin is the base position in the world.
        let o = base.point_to_world(&Point3::origin());
        assert!((o.coords - Vector3::new(0.1, -0.35, 0.8)).norm() < 1e-15);
        let t = Vector6::new(1.0, 2.0, 3.0, -1.0, 0.5, 0.25);
        assert!((base.twist_from_world(&base.twist_to_world(&t)) - t).amax() < 1e-15);
        let v = Vector3::new(0.0, 0.0, 1.0);
        assert!((base.vector_from_world(&base.vector_to_world(&v)) - v).norm() < 1e-15);
    }
}
