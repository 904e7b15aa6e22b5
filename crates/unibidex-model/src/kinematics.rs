//! Forward kinematics and the geometric Jacobian.

use nalgebra::{Isometry3, SVector, Translation3};

use crate::data::Data;
use crate::lanes::{Quat, Real, Vec3, X2};
use crate::model::Model;
use crate::trig::sin_cos_lanes;

/// Joint frames, tip and joint axes only (no other link frames).
///
/// `q` entries that are not finite propagate as NaN; nothing panics.
#[inline]
pub(crate) fn joint_pass<const N: usize>(model: &Model, data: &mut Data<N>, q: &SVector<f64, N>) {
    joint_pass_lanes::<N, f64>(model, &mut [data], &[q]);
}

/// [`joint_pass`] for `T::LANES` configurations of one model side by side (see
/// [`crate::lanes`]; `data` and `q` have one entry per lane): the same operations in the same
/// order, so every lane gets the bits a single pass would.
#[inline(always)]
fn joint_pass_lanes<const N: usize, T: Real>(
    model: &Model,
    data: &mut [&mut Data<N>],
    q: &[&SVector<f64, N>],
) {
    debug_assert!(data.len() == T::LANES && q.len() == T::LANES);
    let joint = |i: usize| T::gather(|m| q[m][i]);
    // The half-angle sines and cosines first: they depend on q only, so computing them apart
    // keeps them off the frame-to-frame dependency chain below.
    let mut half = [(T::splat(0.0), T::splat(1.0)); N];
    for (i, h) in half.iter_mut().enumerate() {
        *h = sin_cos_lanes(joint(i) * 0.5);
    }
    let mut rot = Quat::<T>::identity();
    let mut pos = Vec3::<T>::zero();
    for (i, j) in model.chain.iter().enumerate().take(N) {
        if !j.trans_zero {
            pos = pos.add(&rot.rotate_const(&j.trans));
        }
        rot = if j.rot_about_x {
            let f = j.rot.quaternion();
            rot.mul_x(f.w, f.i)
        } else {
            rot.mul_const(&j.rot)
        };
        // The joint's own rotation leaves its axis where it is: take the axis first. For the
        // local z axis it is the third rotation column, and the joint rotation (cos, 0, 0, sin)
        // multiplies in with half the products.
        let axis = if j.z_axis {
            rot.z_axis()
        } else {
            rot.rotate_const(&j.axis)
        };
        if j.prismatic {
            pos = pos.add(&axis.scale(joint(i)));
        } else {
            let (s, c) = half[i];
            rot = if j.z_axis {
                rot.mul_z(c, s)
            } else {
                rot.mul_axis_angle(&j.axis, c, s)
            };
        }
        for (m, d) in data.iter_mut().enumerate() {
            d.axes[i] = axis.lane(m);
            d.joint_frames[i] = Isometry3::from_parts(Translation3::from(pos.lane(m)), rot.lane(m));
        }
    }
    let tip = &model.frames[model.tip_frame];
    for d in data.iter_mut() {
        d.tip = match tip.parent_joint {
            Some(j) if tip.movable.is_some() => d.joint_frames[j],
            Some(j) => d.joint_frames[j] * tip.offset,
            None => tip.offset,
        };
    }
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
    joint_pass_lanes::<N, f64>(model, &mut [&mut *data], &[q]);
    jacobian_lanes::<N, f64>(model, &mut [data]);
}

/// [`joint_kinematics_and_jacobian`] for two arms of one model at once (a bimanual cell):
/// `data[m]` gets the results for `q[m]`, bit for bit what one call per arm gives. The arms run
/// side by side in the two lanes of vector instructions (SSE2 on x86-64, NEON on AArch64), so
/// the pair costs much less than two calls.
pub fn joint_kinematics_and_jacobian_pair<const N: usize>(
    model: &Model,
    [a, b]: [&mut Data<N>; 2],
    q: [&SVector<f64, N>; 2],
) {
    let mut data = [a, b];
    joint_pass_lanes::<N, X2>(model, &mut data, &q);
    jacobian_lanes::<N, X2>(model, &mut data);
}

/// Jacobian of the tip from the joint frames already in `data`.
#[inline]
fn jacobian_from_frames<const N: usize>(model: &Model, data: &mut Data<N>) {
    jacobian_lanes::<N, f64>(model, &mut [data]);
}

/// [`jacobian_from_frames`] for `T::LANES` arms side by side (one `data` entry per lane).
#[inline(always)]
fn jacobian_lanes<const N: usize, T: Real>(model: &Model, data: &mut [&mut Data<N>]) {
    debug_assert_eq!(data.len(), T::LANES);
    let p_tip = Vec3::<T>::gather(|m| data[m].tip.translation.vector);
    let tip_joint = model.frames[model.tip_frame].parent_joint;
    for i in 0..N {
        let z = Vec3::<T>::gather(|m| data[m].axes[i]);
        let moves_tip = tip_joint.is_some_and(|t| i <= t);
        let (lin, ang) = if !moves_tip {
            (Vec3::zero(), Vec3::zero())
        } else if model.chain[i].prismatic {
            (z, Vec3::zero())
        } else {
            let o = Vec3::<T>::gather(|m| data[m].joint_frames[i].translation.vector);
            (z.cross(&p_tip.sub(&o)), z)
        };
        for (m, d) in data.iter_mut().enumerate() {
            let mut col = d.jacobian.column_mut(i);
            col[0] = lin.x.lane(m);
            col[1] = lin.y.lane(m);
            col[2] = lin.z.lane(m);
            col[3] = ang.x.lane(m);
            col[4] = ang.y.lane(m);
            col[5] = ang.z.lane(m);
        }
    }
}
