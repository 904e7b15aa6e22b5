//! Forward kinematics and the geometric Jacobian.

use nalgebra::{Isometry3, SVector, Translation3, UnitQuaternion, Vector3};

use crate::data::Data;
use crate::model::Model;

/// Joint frames, tip and joint axes only (no other link frames).
///
/// `q` entries that are not finite propagate as NaN; nothing panics.
#[inline]
pub(crate) fn joint_pass<const N: usize>(model: &Model, data: &mut Data<N>, q: &SVector<f64, N>) {
    // The half-angle sines and cosines first: they depend on q only, so computing them apart
    // keeps them off the frame-to-frame dependency chain below.
    let half: [(f64, f64); N] = std::array::from_fn(|i| crate::trig::sin_cos(0.5 * q[i]));
    let mut rot = UnitQuaternion::identity();
    let mut pos = Vector3::zeros();
    for (i, j) in model.chain.iter().enumerate().take(N) {
        if !j.trans_zero {
            pos += rot * j.trans;
        }
        if j.rot_about_x {
            // (w, x, y, z) · (c, s, 0, 0).
            let (r, f) = (rot.quaternion(), j.rot.quaternion());
            let (c, s) = (f.w, f.i);
            rot = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                r.w * c - r.i * s,
                r.w * s + r.i * c,
                r.j * c + r.k * s,
                r.k * c - r.j * s,
            ));
        } else {
            rot *= j.rot;
        }
        if j.z_axis {
            // Axis = local z: the world axis is the third rotation column, and the joint
            // rotation (cos, 0, 0, sin) multiplies in with half the products.
            let r = rot.quaternion();
            let (w, x, y, z) = (r.w, r.i, r.j, r.k);
            let axis = Vector3::new(
                2.0 * (x * z + w * y),
                2.0 * (y * z - w * x),
                1.0 - 2.0 * (x * x + y * y),
            );
            if j.prismatic {
                pos += axis * q[i];
            } else {
                let (s, c) = half[i];
                rot = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                    w * c - z * s,
                    x * c + y * s,
                    y * c - x * s,
                    z * c + w * s,
                ));
            }
            data.axes[i] = axis;
            data.joint_frames[i] = Isometry3::from_parts(Translation3::from(pos), rot);
            continue;
        }
        let axis = rot * j.axis;
        if j.prismatic {
            pos += axis * q[i];
        } else {
            let (s, c) = half[i];
            let a = j.axis * s;
            rot *= UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, a.x, a.y, a.z));
        }
        data.axes[i] = axis;
        data.joint_frames[i] = Isometry3::from_parts(Translation3::from(pos), rot);
    }
    let tip = &model.frames[model.tip_frame];
    data.tip = match tip.parent_joint {
        Some(j) if tip.movable.is_some() => data.joint_frames[j],
        Some(j) => data.joint_frames[j] * tip.offset,
        None => tip.offset,
    };
}

/// Forward kinematics: fills [`Data::joint_frames`], every link frame and [`Data::tip`].
pub fn forward_kinematics<const N: usize>(model: &Model, data: &mut Data<N>, q: &SVector<f64, N>) {
    joint_pass(model, data, q);
    for (frame, pose) in model.frames.iter().zip(data.link_frames.iter_mut()) {
        *pose = match frame.parent_joint {
            // Child links of movable joints coincide with the joint frame: skip the product.
            Some(j) if frame.movable.is_some() => data.joint_frames[j],
            Some(j) => data.joint_frames[j] * frame.offset,
            None => frame.offset,
        };
    }
}

/// Forward kinematics, then the tip's geometric Jacobian in [`Data::jacobian`].
pub fn fk_and_jacobian<const N: usize>(model: &Model, data: &mut Data<N>, q: &SVector<f64, N>) {
    forward_kinematics(model, data, q);
    jacobian_from_frames(model, data);
}

/// The control path's kinematics: joint frames, joint axes, the tip and its Jacobian, without the
/// other link frames ([`Data::link_frames`] keep their previous values). Same results as
/// [`fk_and_jacobian`] for everything it fills.
pub fn joint_kinematics_and_jacobian<const N: usize>(
    model: &Model,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) {
    joint_pass(model, data, q);
    jacobian_from_frames(model, data);
}

/// Jacobian of the tip from the joint frames already in `data`.
#[inline]
fn jacobian_from_frames<const N: usize>(model: &Model, data: &mut Data<N>) {
    let p_tip = data.tip.translation.vector;
    let tip_joint = model.frames[model.tip_frame].parent_joint;
    for i in 0..N {
        let z = data.axes[i];
        let moves_tip = tip_joint.is_some_and(|t| i <= t);
        let (lin, ang) = if !moves_tip {
            (Vector3::zeros(), Vector3::zeros())
        } else if model.chain[i].prismatic {
            (z, Vector3::zeros())
        } else {
            (
                z.cross(&(p_tip - data.joint_frames[i].translation.vector)),
                z,
            )
        };
        let mut col = data.jacobian.column_mut(i);
        col[0] = lin.x;
        col[1] = lin.y;
        col[2] = lin.z;
        col[3] = ang.x;
        col[4] = ang.y;
        col[5] = ang.z;
    }
}
