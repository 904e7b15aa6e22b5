//! Conversions between the project's nalgebra `f64` types and rapier's glam `f32` math.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRot, Vector as RVec};

/// nalgebra vector → rapier vector.
pub fn vec_to_rp(v: &Vector3<f64>) -> RVec {
    RVec::new(v.x as f32, v.y as f32, v.z as f32)
}

/// rapier vector → nalgebra vector.
pub fn vec_from_rp(v: RVec) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// nalgebra rotation → rapier rotation.
pub fn rot_to_rp(r: &UnitQuaternion<f64>) -> RRot {
    let q = r.quaternion();
    RRot::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

/// rapier rotation → nalgebra rotation.
pub fn rot_from_rp(r: RRot) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(
        r.w as f64, r.x as f64, r.y as f64, r.z as f64,
    ))
}

/// nalgebra isometry → rapier pose.
pub fn pose_to_rp(p: &Isometry3<f64>) -> RPose {
    RPose::from_parts(vec_to_rp(&p.translation.vector), rot_to_rp(&p.rotation))
}

/// rapier pose → nalgebra isometry.
pub fn pose_from_rp(p: &RPose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(vec_from_rp(p.translation)),
        rot_from_rp(p.rotation),
    )
}
