//! Velocity-dependent dynamics: inverse dynamics (RNEA), the generalised momentum `p = M(q) q̇`,
//! `C(q, q̇)ᵀ q̇` and the Coriolis matrix `C(q, q̇)`.
//!
//! Everything is computed with spatial vectors about the base origin in base axes. Body `i` moves
//! with `Vᵢ = Σ_{k≤i} Sₖ q̇ₖ`, where `Sₖ` is joint `k`'s motion axis; `Ṡₖ = Vₖ ×ₘ Sₖ`. The
//! Coriolis matrix is `C = Σᵢ Jᵢᵀ (Iᵢ J̇ᵢ + Vᵢ ×* Iᵢ Jᵢ)`, the factorisation with `Ṁ − 2C`
//! skew-symmetric (so `Ṁ = C + Cᵀ`), which is what a momentum observer needs.

use nalgebra::{SMatrix, SVector};

use crate::data::Data;
use crate::inertia::parallel_axis;
use crate::kinematics::joint_pass;
use crate::model::Model;
use crate::spatial::{BodyInertia, Force, Motion};

/// Joint frames, then each body's spatial inertia, each joint's motion axis `Sᵢ`, each body's
/// velocity `Vᵢ` and `Ṡᵢ`, all in `data`.
fn velocity_pass<const N: usize>(
    model: &Model,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
) {
    joint_pass(model, data, q);
    let mut vel = Motion::ZERO;
    for i in 0..N {
        let j = &model.chain[i];
        let frame = &data.joint_frames[i];
        let p = frame.translation.vector;
        let z = data.axes[i];
        let r = frame.rotation.to_rotation_matrix();
        let r = r.matrix();
        let c = p + frame.rotation * j.com;
        data.body_inertia[i] = BodyInertia {
            m: j.mass,
            h: c * j.mass,
            io: r * j.inertia * r.transpose() + parallel_axis(j.mass, &c),
        };
        let s = if j.prismatic {
            Motion {
                w: nalgebra::Vector3::zeros(),
                v: z,
            }
        } else {
            Motion {
                w: z,
                v: p.cross(&z),
            }
        };
        vel = vel.add(&s.scale(v[i]));
        data.subspace[i] = s;
        data.velocity[i] = vel;
        data.subspace_dot[i] = vel.cross_motion(&s);
    }
}

/// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)` by the recursive Newton–Euler algorithm,
/// in [`Data::tau`]. Also refreshes [`Data::joint_frames`] and [`Data::tip`].
pub fn rnea<'d, const N: usize>(
    model: &Model,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    a: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    velocity_pass(model, data, q, v);
    // The base accelerates upwards at −g: gravity acts on every body through the kinematics.
    let mut acc = Motion {
        w: nalgebra::Vector3::zeros(),
        v: -model.gravity,
    };
    for i in 0..N {
        let s = data.subspace[i];
        acc = acc
            .add(&s.scale(a[i]))
            .add(&data.subspace_dot[i].scale(v[i]));
        let inertia = &data.body_inertia[i];
        let vel = data.velocity[i];
        data.force[i] = inertia
            .apply(&acc)
            .add(&vel.cross_force(&inertia.apply(&vel)));
    }
    let mut total = Force::ZERO;
    for i in (0..N).rev() {
        total = total.add(&data.force[i]);
        data.tau[i] = data.subspace[i].dot(&total);
    }
    &data.tau
}

/// The generalised momentum `p = M(q) q̇` in [`Data::momentum`] and `C(q, q̇)ᵀ q̇` in
/// [`Data::coriolis_t_v`], the two model terms of a momentum observer, in O(N).
///
/// With `Hᵢ` the spatial momentum of bodies `i..`, `pᵢ = Sᵢ · Hᵢ` and `(Cᵀq̇)ᵢ = Ṡᵢ · Hᵢ` (the
/// `Vᵢ ×* ` part of `C` drops out of `Cᵀq̇` because `Vᵢ · (Vᵢ ×* h) = 0`). Also refreshes
/// [`Data::joint_frames`] and [`Data::tip`].
pub fn momentum_terms<const N: usize>(
    model: &Model,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
) {
    velocity_pass(model, data, q, v);
    let mut total = Force::ZERO;
    for i in (0..N).rev() {
        total = total.add(&data.body_inertia[i].apply(&data.velocity[i]));
        data.momentum[i] = data.subspace[i].dot(&total);
        data.coriolis_t_v[i] = data.subspace_dot[i].dot(&total);
    }
}

/// The Coriolis matrix `C(q, q̇)` (with `Ṁ = C + Cᵀ`) in [`Data::coriolis`], in O(N²). Also
/// refreshes [`Data::joint_frames`] and [`Data::tip`].
pub fn coriolis_matrix<'d, const N: usize>(
    model: &Model,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
) -> &'d SMatrix<f64, N, N> {
    velocity_pass(model, data, q, v);
    for l in 0..N {
        let s = data.subspace[l];
        let sd = data.subspace_dot[l];
        // Σ_{i ≥ max(k, l)} (Iᵢ Ṡₗ + Vᵢ ×* Iᵢ Sₗ), accumulated from the tip.
        let mut sum = Force::ZERO;
        for i in (0..N).rev() {
            if i >= l {
                let inertia = &data.body_inertia[i];
                let w = inertia
                    .apply(&sd)
                    .add(&data.velocity[i].cross_force(&inertia.apply(&s)));
                sum = sum.add(&w);
            }
            data.coriolis[(i, l)] = data.subspace[i].dot(&sum);
        }
    }
    &data.coriolis
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{gravity_torque, mass_matrix};
    use crate::xarm7::Xarm7Options;

    type V7 = SVector<f64, 7>;

    fn state(seed: f64) -> (V7, V7, V7) {
        let f = |k: f64| V7::from_fn(|i, _| ((i as f64 + 1.0) * k + seed).sin());
        (f(0.7) * 1.5, f(1.3) * 2.0, f(2.1) * 5.0)
    }

    #[test]
    fn rnea_is_m_qdd_plus_c_qd_plus_g() {
        let model = Model::xarm7(&Xarm7Options {
            gripper_payload: true,
            ..Default::default()
        });
        let mut d = Data::<7>::new(&model).unwrap();
        for k in 0..20 {
            let (q, v, a) = state(k as f64);
            let tau = *rnea(&model, &mut d, &q, &v, &a);
            let g = *gravity_torque(&model, &mut d, &q);
            let m = *mass_matrix(&model, &mut d, &q);
            let c = *coriolis_matrix(&model, &mut d, &q, &v);
            let expected = m * a + c * v + g;
            assert!((tau - expected).amax() < 1e-10, "{tau} vs {expected}");
            // Without velocity and acceleration, RNEA is the gravity torque.
            let zero = V7::zeros();
            let tg = *rnea(&model, &mut d, &q, &zero, &zero);
            assert!((tg - g).amax() < 1e-12);
            momentum_terms(&model, &mut d, &q, &v);
            assert!((d.momentum - m * v).amax() < 1e-12);
            assert!((d.coriolis_t_v - c.transpose() * v).amax() < 1e-10);
        }
    }

    #[test]
    fn a_payload_equal_to_the_gripper_gives_the_gripper_model() {
        use crate::inertia::Inertia;
        use crate::xarm7::{GRIPPER_BASE_MASS, GRIPPER_COM, GRIPPER_FINGERS_MASS};
        let bare = Model::xarm7(&Xarm7Options::default());
        let gripper = Model::xarm7(&Xarm7Options {
            gripper_payload: true,
            ..Default::default()
        });
        let payload = Inertia {
            mass: GRIPPER_BASE_MASS + GRIPPER_FINGERS_MASS,
            com: nalgebra::Vector3::from(GRIPPER_COM),
            inertia: nalgebra::Matrix3::zeros(),
        };
        let loaded = bare.clone().with_payload("tool", &payload).unwrap();
        assert!((loaded.moving_mass() - gripper.moving_mass()).abs() < 1e-12);
        let mut a = Data::<7>::new(&loaded).unwrap();
        let mut b = Data::<7>::new(&gripper).unwrap();
        for k in 0..10 {
            let (q, v, acc) = state(k as f64);
            let ta = *rnea(&loaded, &mut a, &q, &v, &acc);
            let tb = *rnea(&gripper, &mut b, &q, &v, &acc);
            assert!((ta - tb).amax() < 1e-10);
        }
        assert!(loaded.frame_index("tool").is_some());
        assert!(bare.clone().with_payload("link7", &payload).is_err());
        let bad = Inertia {
            mass: -1.0,
            ..payload
        };
        assert!(bare.clone().with_payload("tool", &bad).is_err());
        let nan = Inertia {
            mass: f64::NAN,
            ..payload
        };
        assert!(bare.with_payload("tool", &nan).is_err());
    }

    #[test]
    fn mass_matrix_derivative_is_c_plus_c_transpose() {
        let model = Model::xarm7(&Xarm7Options::default());
        let mut d = Data::<7>::new(&model).unwrap();
        let h = 1e-6;
        for k in 0..10 {
            let (q, v, _) = state(3.0 * k as f64);
            let mp = *mass_matrix(&model, &mut d, &(q + v * h));
            let mm = *mass_matrix(&model, &mut d, &(q - v * h));
            let mdot = (mp - mm) / (2.0 * h);
            let c = *coriolis_matrix(&model, &mut d, &q, &v);
            assert!((mdot - c - c.transpose()).amax() < 1e-6);
        }
    }
}
