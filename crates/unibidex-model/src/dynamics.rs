//! Joint-space dynamics: gravity torque (RNEA with q̇ = q̈ = 0) and the mass matrix (CRBA).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::data::Data;
use crate::inertia::parallel_axis;
use crate::kinematics::joint_pass;
use crate::model::Model;

/// Gravity torque `g(q)`, the torques that hold the arm still against [`Model::gravity`].
///
/// This is the recursive Newton–Euler algorithm with q̇ = q̈ = 0: the forward pass reduces to the
/// joint frames, and the backward pass accumulates each subtree's mass and first moment, whose
/// gravity wrench is projected on each joint axis. Also refreshes [`Data::joint_frames`] and
/// [`Data::tip`] (not the other link frames).
pub fn gravity_torque<'d, const N: usize>(
    model: &Model,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    joint_pass(model, data, q);
    let g = model.gravity;
    let mut mass = 0.0;
    let mut moment = Vector3::zeros();
    for i in (0..N).rev() {
        let j = &model.chain[i];
        let frame = &data.joint_frames[i];
        let p = frame.translation.vector;
        mass += j.mass;
        moment += p * j.mass + frame.rotation * j.first_moment;
        let z = data.axes[i];
        data.gravity[i] = if j.prismatic {
            -z.dot(&g) * mass
        } else {
            -z.dot(&(moment - p * mass).cross(&g))
        };
    }
    &data.gravity
}

/// Joint-space mass matrix `M(q)` by the composite-rigid-body algorithm.
///
/// Composite inertias are accumulated tip to base about the base origin, in base axes; each
/// column is the composite's spatial momentum for a unit motion of the joint, projected on the
/// joint axes before it. Also refreshes [`Data::joint_frames`] and [`Data::tip`].
pub fn mass_matrix<'d, const N: usize>(
    model: &Model,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
) -> &'d SMatrix<f64, N, N> {
    joint_pass(model, data, q);
    let mut mass = 0.0;
    let mut moment = Vector3::zeros();
    let mut inertia = Matrix3::zeros();
    for i in (0..N).rev() {
        let j = &model.chain[i];
        let frame = &data.joint_frames[i];
        let r = frame.rotation.to_rotation_matrix();
        let r = r.matrix();
        let c = frame.translation.vector + frame.rotation * j.com;
        mass += j.mass;
        moment += c * j.mass;
        inertia += r * j.inertia * r.transpose() + parallel_axis(j.mass, &c);
        data.sub_mass[i] = mass;
        data.sub_moment[i] = moment;
        data.sub_inertia[i] = inertia;
    }
    for i in 0..N {
        let m = data.sub_mass[i];
        let h = data.sub_moment[i];
        let io = data.sub_inertia[i];
        let z = data.axes[i];
        let (f, n) = if model.chain[i].prismatic {
            (z * m, h.cross(&z))
        } else {
            let v = data.joint_frames[i].translation.vector.cross(&z);
            (v * m + z.cross(&h), io * z + h.cross(&v))
        };
        for k in 0..=i {
            let zk = data.axes[k];
            let value = if model.chain[k].prismatic {
                zk.dot(&f)
            } else {
                let pk = data.joint_frames[k].translation.vector;
                zk.dot(&(n - pk.cross(&f)))
            };
            data.mass[(k, i)] = value;
            data.mass[(i, k)] = value;
        }
    }
    &data.mass
}
