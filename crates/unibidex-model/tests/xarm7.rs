//! The built-in xArm-7 against the numbers of its fact sheet.

use nalgebra::{Matrix3, SVector, Vector3};
use unibidex_model::{
    Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian, forward_kinematics, gravity_torque,
    mass_matrix,
};

#[test]
fn zero_pose_flange() {
    let model = Model::xarm7(&Xarm7Options::default());
    assert_eq!(model.dof(), 7);
    assert_eq!(model.tip_name(), "link7");
    let mut data = Data::<7>::new(&model).unwrap();
    fk_and_jacobian(&model, &mut data, &SVector::zeros());
    let p = data.tip.translation.vector;
    // 1.5708 is π/2 + 3.67e-6: the flange sits within a few µm of the nominal (0.206, 0, 0.1205).
    assert!((p - Vector3::new(0.206, 0.0, 0.1205)).amax() < 5e-6, "{p}");
    let r = data.tip.rotation.to_rotation_matrix();
    let expected = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    assert!((r.matrix() - expected).amax() < 2e-5, "{r}");
}

#[test]
fn zero_pose_tcp() {
    let model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: false,
    });
    assert_eq!(model.tip_name(), "tcp");
    let mut data = Data::<7>::new(&model).unwrap();
    forward_kinematics(&model, &mut data, &SVector::zeros());
    let p = data.tip.translation.vector;
    assert!(
        (p - Vector3::new(0.206, 0.0, 0.1205 - 0.172)).amax() < 5e-6,
        "{p}"
    );
}

#[test]
fn zero_pose_gravity() {
    let model = Model::xarm7(&Xarm7Options::default());
    assert!((model.moving_mass() - 10.431).abs() < 1e-3);
    let mut data = Data::<7>::new(&model).unwrap();
    let g = *gravity_torque(&model, &mut data, &SVector::zeros());
    let expected = [0.0, -7.390, 0.0, 4.298, -7.1e-6, -0.968, 0.0];
    for (i, e) in expected.iter().enumerate() {
        assert!(
            (g[i] - e).abs() < 1e-3,
            "joint {}: {} vs {}",
            i + 1,
            g[i],
            e
        );
    }
}

#[test]
fn gripper_payload_adds_mass() {
    let plain = Model::xarm7(&Xarm7Options::default());
    let gripper = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    assert!((gripper.moving_mass() - plain.moving_mass() - 0.69156).abs() < 1e-12);
    let mut data = Data::<7>::new(&gripper).unwrap();
    let q = SVector::<f64, 7>::from([0.0, 0.3, 0.0, 0.5, 0.0, 0.2, 0.0]);
    let g1 = *gravity_torque(&gripper, &mut data, &q);
    let g0 = *gravity_torque(&plain, &mut data, &q);
    assert!((g1[1] - g0[1]).abs() > 0.5);
    let m = mass_matrix(&gripper, &mut data, &q);
    assert!((m - m.transpose()).amax() == 0.0);
}

#[test]
fn wrong_dof_is_an_error() {
    let model = Model::xarm7(&Xarm7Options::default());
    assert!(Data::<6>::new(&model).is_err());
}
