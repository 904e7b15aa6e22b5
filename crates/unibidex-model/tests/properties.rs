//! Property tests against independent numerical references: finite differences of forward
//! kinematics (Jacobian), of the potential energy (gravity) and a kinetic-energy sum over links
//! with finite-difference link Jacobians (mass matrix).

use nalgebra::{DMatrix, Isometry3, SMatrix, SVector, Vector3};
use proptest::prelude::*;
use unibidex_model::{
    Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian, forward_kinematics, gravity_torque,
    mass_matrix, se3,
};

const TILT6: &str = include_str!("../../../assets/urdf/tilt6.urdf");

fn models7() -> Vec<Model> {
    vec![
        Model::xarm7(&Xarm7Options::default()),
        Model::xarm7(&Xarm7Options {
            tip: Xarm7Tip::Tcp,
            gripper_payload: true,
        }),
    ]
}

fn tilt6() -> Model {
    Model::from_urdf_str(TILT6, None).expect("tilt6 loads")
}

fn fk_tip<const N: usize>(model: &Model, q: &SVector<f64, N>) -> Isometry3<f64> {
    let mut d = Data::<N>::new(model).expect("dof");
    forward_kinematics(model, &mut d, q);
    d.tip
}

/// Central differences of FK: linear rows from positions, angular rows from log(R₊ R₋ᵀ).
fn fd_jacobian<const N: usize>(model: &Model, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
    let h = 1e-6;
    let mut j = SMatrix::<f64, 6, N>::zeros();
    for i in 0..N {
        let mut qp = *q;
        let mut qm = *q;
        qp[i] += h;
        qm[i] -= h;
        let tp = fk_tip(model, &qp);
        let tm = fk_tip(model, &qm);
        let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let w = se3::so3_log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = w[r];
        }
    }
    j
}

/// Potential energy from the link frames and each link's own inertial (not the folded bodies).
fn potential<const N: usize>(model: &Model, q: &SVector<f64, N>) -> f64 {
    let mut d = Data::<N>::new(model).expect("dof");
    forward_kinematics(model, &mut d, q);
    let g = model.gravity();
    model
        .frames()
        .iter()
        .enumerate()
        .filter_map(|(k, f)| f.inertial.map(|i| (k, i)))
        .map(|(k, i)| {
            let c = d.link_frame(k).transform_point(&i.com.into());
            -i.mass * g.dot(&c.coords)
        })
        .sum()
}

fn fd_gravity<const N: usize>(model: &Model, q: &SVector<f64, N>) -> SVector<f64, N> {
    let h = 1e-6;
    SVector::from_fn(|i, _| {
        let mut qp = *q;
        let mut qm = *q;
        qp[i] += h;
        qm[i] -= h;
        (potential(model, &qp) - potential(model, &qm)) / (2.0 * h)
    })
}

/// M = Σ_links m Jcᵀ Jc + Jωᵀ (R I Rᵀ) Jω, with each link's COM Jacobian by finite differences.
fn kinetic_mass_matrix<const N: usize>(model: &Model, q: &SVector<f64, N>) -> DMatrix<f64> {
    let h = 1e-6;
    let mut m = DMatrix::<f64>::zeros(N, N);
    let mut d = Data::<N>::new(model).expect("dof");
    let mut dp = Data::<N>::new(model).expect("dof");
    let mut dm = Data::<N>::new(model).expect("dof");
    forward_kinematics(model, &mut d, q);
    for (k, f) in model.frames().iter().enumerate() {
        let Some(inertial) = f.inertial else { continue };
        let mut jv = DMatrix::<f64>::zeros(3, N);
        let mut jw = DMatrix::<f64>::zeros(3, N);
        for i in 0..N {
            let mut qp = *q;
            let mut qm = *q;
            qp[i] += h;
            qm[i] -= h;
            forward_kinematics(model, &mut dp, &qp);
            forward_kinematics(model, &mut dm, &qm);
            let (tp, tm) = (dp.link_frame(k), dm.link_frame(k));
            let cp = tp.transform_point(&inertial.com.into());
            let cm = tm.transform_point(&inertial.com.into());
            let v = (cp - cm) / (2.0 * h);
            let w = se3::so3_log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
            for r in 0..3 {
                jv[(r, i)] = v[r];
                jw[(r, i)] = w[r];
            }
        }
        let r = d.link_frame(k).rotation.to_rotation_matrix().into_inner();
        let iw = r * inertial.inertia * r.transpose();
        let iw = DMatrix::from_fn(3, 3, |a, b| iw[(a, b)]);
        m += jv.transpose() * &jv * inertial.mass + jw.transpose() * iw * &jw;
    }
    m
}

fn q7() -> impl Strategy<Value = SVector<f64, 7>> {
    proptest::array::uniform7(-3.0f64..3.0).prop_map(SVector::from)
}

fn q6() -> impl Strategy<Value = SVector<f64, 6>> {
    proptest::array::uniform6(-2.0f64..2.0).prop_map(|mut a| {
        a[2] *= 0.1; // the prismatic joint, in metres
        SVector::from(a)
    })
}

fn check_jacobian<const N: usize>(model: &Model, q: &SVector<f64, N>) -> Result<(), TestCaseError> {
    let mut d = Data::<N>::new(model).expect("dof");
    fk_and_jacobian(model, &mut d, q);
    let fd = fd_jacobian(model, q);
    let err = (d.jacobian - fd).amax();
    prop_assert!(
        err < 1e-7,
        "Jacobian vs finite differences: {err:e}\n{}\n{fd}",
        d.jacobian
    );
    Ok(())
}

fn check_gravity<const N: usize>(model: &Model, q: &SVector<f64, N>) -> Result<(), TestCaseError> {
    let mut d = Data::<N>::new(model).expect("dof");
    let g = *gravity_torque(model, &mut d, q);
    let fd = fd_gravity(model, q);
    let err = (g - fd).amax();
    prop_assert!(err < 1e-6, "gravity vs dV/dq: {err:e}\n{g}\n{fd}");
    Ok(())
}

fn check_mass<const N: usize>(model: &Model, q: &SVector<f64, N>) -> Result<(), TestCaseError> {
    let mut d = Data::<N>::new(model).expect("dof");
    let m = *mass_matrix(model, &mut d, q);
    prop_assert!((m - m.transpose()).amax() == 0.0, "not symmetric");
    let md = DMatrix::from_fn(N, N, |a, b| m[(a, b)]);
    prop_assert!(
        md.clone().cholesky().is_some(),
        "not positive definite:\n{m}"
    );
    let eig = md.clone().symmetric_eigen().eigenvalues.min();
    prop_assert!(eig > 0.0, "min eigenvalue {eig}");
    let reference = kinetic_mass_matrix(model, q);
    let err = (md - reference).amax();
    prop_assert!(err < 1e-7, "CRBA vs kinetic energy: {err:e}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn jacobian_is_the_derivative_of_fk_xarm7(q in q7()) {
        for m in models7() { check_jacobian(&m, &q)?; }
    }

    #[test]
    fn jacobian_is_the_derivative_of_fk_tilt6(q in q6()) {
        check_jacobian(&tilt6(), &q)?;
    }

    #[test]
    fn gravity_is_the_gradient_of_potential_xarm7(q in q7()) {
        for m in models7() { check_gravity(&m, &q)?; }
    }

    #[test]
    fn gravity_is_the_gradient_of_potential_tilt6(q in q6()) {
        let mut m = tilt6();
        check_gravity(&m, &q)?;
        // Any gravity direction, e.g. an arm mounted on a wall.
        m.set_gravity(Vector3::new(3.0, -9.0, 1.5));
        check_gravity(&m, &q)?;
    }

    #[test]
    fn mass_matrix_is_spd_and_matches_kinetic_energy_xarm7(q in q7()) {
        for m in models7() { check_mass(&m, &q)?; }
    }

    #[test]
    fn mass_matrix_is_spd_and_matches_kinetic_energy_tilt6(q in q6()) {
        check_mass(&tilt6(), &q)?;
    }

    #[test]
    fn link_frames_chain_through_the_joint_frames(q in q7()) {
        let model = Model::xarm7(&Xarm7Options::default());
        let mut d = Data::<7>::new(&model).expect("dof");
        forward_kinematics(&model, &mut d, &q);
        for (j, joint) in model.joints().iter().enumerate() {
            let k = model.frame_index(&joint.child_link).expect("child link frame");
            let diff = d.link_frame(k).to_homogeneous() - d.joint_frames[j].to_homogeneous();
            prop_assert!(diff.amax() < 1e-15);
        }
        let tip = model.tip_frame();
        prop_assert!((d.link_frame(tip).to_homogeneous() - d.tip.to_homogeneous()).amax() < 1e-15);
    }
}

#[test]
fn non_finite_q_does_not_panic() {
    let model = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&model).expect("dof");
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300] {
        let q = SVector::<f64, 7>::from_element(bad);
        fk_and_jacobian(&model, &mut d, &q);
        let _ = gravity_torque(&model, &mut d, &q);
        let _ = mass_matrix(&model, &mut d, &q);
    }
}

proptest! {
    /// The control path's lean pass fills the tip, joint frames and Jacobian exactly as the full
    /// forward kinematics does.
    #[test]
    fn lean_kinematics_equal_the_full_pass(q in q7()) {
        for model in models7() {
            let mut full = Data::<7>::new(&model).expect("dof");
            let mut lean = Data::<7>::new(&model).expect("dof");
            fk_and_jacobian(&model, &mut full, &q);
            unibidex_model::joint_kinematics_and_jacobian(&model, &mut lean, &q);
            prop_assert_eq!(full.tip, lean.tip);
            prop_assert_eq!(full.jacobian, lean.jacobian);
            prop_assert_eq!(full.joint_frames, lean.joint_frames);
            prop_assert_eq!(full.joint_axes(), lean.joint_axes());
        }
    }
}

proptest! {
    /// Two arms at once give, bit for bit, what one call per arm gives.
    #[test]
    fn both_arms_at_once_equal_one_at_a_time(a in q7(), b in q7(), c in q6(), d in q6()) {
        for model in models7() {
            let (mut one_a, mut one_b) = (Data::<7>::new(&model).expect("dof"), Data::<7>::new(&model).expect("dof"));
            let (mut two_a, mut two_b) = (one_a.clone(), one_b.clone());
            unibidex_model::joint_kinematics_and_jacobian(&model, &mut one_a, &a);
            unibidex_model::joint_kinematics_and_jacobian(&model, &mut one_b, &b);
            unibidex_model::joint_kinematics_and_jacobian_pair(&model, [&mut two_a, &mut two_b], [&a, &b]);
            for (one, two) in [(&one_a, &two_a), (&one_b, &two_b)] {
                prop_assert_eq!(one.tip, two.tip);
                prop_assert_eq!(one.jacobian, two.jacobian);
                prop_assert_eq!(one.joint_frames, two.joint_frames);
                prop_assert_eq!(one.joint_axes(), two.joint_axes());
            }
        }
        // A chain with tilted, non-z joint axes.
        let model = tilt6();
        let (mut one_c, mut one_d) = (Data::<6>::new(&model).expect("dof"), Data::<6>::new(&model).expect("dof"));
        let (mut two_c, mut two_d) = (one_c.clone(), one_d.clone());
        unibidex_model::joint_kinematics_and_jacobian(&model, &mut one_c, &c);
        unibidex_model::joint_kinematics_and_jacobian(&model, &mut one_d, &d);
        unibidex_model::joint_kinematics_and_jacobian_pair(&model, [&mut two_c, &mut two_d], [&c, &d]);
        prop_assert_eq!(one_c.jacobian, two_c.jacobian);
        prop_assert_eq!(one_d.joint_frames, two_d.joint_frames);
        prop_assert_eq!(one_d.tip, two_d.tip);
    }
}
