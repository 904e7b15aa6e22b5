//! The control-path algorithms allocate nothing: a counting global allocator checks it.

use nalgebra::SVector;
use unibidex_model::{
    Data, Model, Xarm7Options, Xarm7Tip, coriolis_matrix, fk_and_jacobian, forward_kinematics,
    gravity_torque, mass_matrix, momentum_terms, rnea, se3,
};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn algorithms_do_not_allocate() {
    let model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    });
    let mut data = Data::<7>::new(&model).unwrap();
    let mut q = SVector::<f64, 7>::from([0.1, -0.5, 0.3, 1.2, -0.7, 0.4, 2.0]);
    let before = unibidex_testalloc::total();
    let mut acc = 0.0;
    for k in 0..1000 {
        q[k % 7] += 0.01;
        forward_kinematics(&model, &mut data, &q);
        fk_and_jacobian(&model, &mut data, &q);
        acc += gravity_torque(&model, &mut data, &q)[1];
        acc += mass_matrix(&model, &mut data, &q)[(0, 0)];
        acc += se3::log(&se3::exp(&se3::log(&data.tip)))[0];
        let v = q * 0.5;
        acc += rnea(&model, &mut data, &q, &v, &q)[2];
        acc += coriolis_matrix(&model, &mut data, &q, &v)[(1, 2)];
        momentum_terms(&model, &mut data, &q, &v);
        acc += data.momentum[0] + data.coriolis_t_v[3];
    }
    let after = unibidex_testalloc::total();
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "allocations on the control path");
}
