//! Cost of the pipeline's parts for one arm (or both, where the part is bimanual).

use nalgebra::{Point3, Vector3};
use unibidex_core::{JointVec, Modality, Nanos, Sample};
use unibidex_model::{
    Data, Model, Xarm7Options, fk_and_jacobian, joint_kinematics_and_jacobian,
    joint_kinematics_and_jacobian_pair,
};
use unibidex_pipeline::control::{dls, inter_arm};
use unibidex_pipeline::preprocess::Preprocessor;

fn main() {
    divan::main();
}

fn q() -> JointVec {
    JointVec::from([0.1, -0.2, 0.3, 0.8, -0.1, 1.0, 0.2])
}

/// FK of every frame plus the tip Jacobian, one arm.
#[divan::bench]
fn fk_jacobian(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    let q = q();
    b.bench_local(|| {
        fk_and_jacobian(&m, &mut d, divan::black_box(&q));
        divan::black_box(d.jacobian[(0, 0)])
    });
}

/// The control path's kinematics (joint frames, tip, Jacobian; no other link frames), one arm.
#[divan::bench]
fn joint_kinematics(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    let q = q();
    b.bench_local(|| {
        joint_kinematics_and_jacobian(&m, &mut d, divan::black_box(&q));
        divan::black_box(d.jacobian[(0, 0)])
    });
}

/// The same for both arms in one pass (two lanes of every vector instruction).
#[divan::bench]
fn joint_kinematics_pair(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let (mut l, mut r) = (Data::<7>::new(&m).unwrap(), Data::<7>::new(&m).unwrap());
    let (ql, qr) = (q(), q() * 0.5);
    b.bench_local(|| {
        joint_kinematics_and_jacobian_pair(
            &m,
            [&mut l, &mut r],
            [divan::black_box(&ql), divan::black_box(&qr)],
        );
        divan::black_box(r.jacobian[(0, 0)])
    });
}

/// Eq. (1) with the joint term (two 6×6 factorisations) plus the null-space step, one arm.
#[divan::bench]
fn eq1_and_nullspace(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    fk_and_jacobian(&m, &mut d, &q());
    let j = d.jacobian;
    let e = nalgebra::Vector6::new(0.001, 0.002, -0.001, 0.01, 0.0, 0.002);
    let dqc = JointVec::repeat(0.001);
    b.bench_local(|| {
        let j = divan::black_box(&j);
        let jjt = dls::gram(j);
        let w = dls::manipulability(&jjt);
        let f = dls::Factor::new(&jjt, 4e-4).unwrap();
        let f2 = dls::Factor::new(&jjt, 0.1004).unwrap();
        let dq = dls::solve_eq1(j, &e, &dqc, 0.1, &f2);
        divan::black_box(dq + dls::nullspace_apply(j, &f, &dqc) * w)
    });
}

/// The closest capsule pair of the two arms.
#[divan::bench]
fn inter_arm_distance(b: divan::Bencher) {
    let pts = |y: f64| {
        inter_arm::ArmCapsules::new(
            std::array::from_fn(|i| Point3::new(0.05 * i as f64, y, 0.267 + 0.02 * i as f64)),
            [Vector3::z(); 7],
            Point3::new(0.4, y, 0.2),
        )
    };
    let (l, r) = (pts(0.3), pts(-0.3));
    b.bench_local(|| divan::black_box(inter_arm::closest(divan::black_box(&l), &r, 0.05)));
}

/// The closest capsule pair tracked across ticks while the arms move 1 mm per tick.
#[divan::bench]
fn inter_arm_tracker(b: divan::Bencher) {
    let pts = |y: f64, k: f64| {
        inter_arm::ArmCapsules::new(
            std::array::from_fn(|i| Point3::new(0.05 * i as f64 + k, y, 0.267 + 0.02 * i as f64)),
            [Vector3::z(); 7],
            Point3::new(0.4 + k, y, 0.2),
        )
    };
    let mut tracker = inter_arm::DistanceTracker::default();
    let mut k = 0u32;
    b.bench_local(|| {
        k += 1;
        let x = 0.001 * f64::from(k % 200);
        let (l, r) = (pts(0.3, x), pts(-0.3, -x));
        divan::black_box(tracker.closest(divan::black_box(&l), &r, 0.05))
    });
}

/// Input preprocessing of both arms (validation, spikes, One-Euro, virtual base frame).
#[divan::bench]
fn preprocess(b: divan::Bencher) {
    let mut p = Preprocessor::new(&Default::default(), Modality::Vr);
    let mut s = Sample::default();
    s.arms.left.tracked = true;
    s.arms.right.tracked = true;
    s.arms.left.engaged = true;
    s.arms.right.engaged = true;
    let mut k = 0u64;
    b.bench_local(|| {
        k += 1;
        s.stamp = Nanos(k * 4_000_000);
        s.seq = k;
        s.arms.left.pose.translation.x = (k as f64 * 1e-3).sin() * 0.01;
        divan::black_box(
            p.step(s.stamp, &s, true, 0.004)
                .arms
                .left
                .pose
                .translation
                .x,
        )
    });
}

/// JJᵀ alone (the lower triangle the factorisation reads), one arm.
#[divan::bench]
fn jjt_only(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    fk_and_jacobian(&m, &mut d, &q());
    let j = d.jacobian;
    b.bench_local(|| {
        let j = divan::black_box(&j);
        divan::black_box(dls::gram_lower(j))
    });
}

/// One 6×6 factorisation and solve.
#[divan::bench]
fn factor_and_solve(b: divan::Bencher) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    fk_and_jacobian(&m, &mut d, &q());
    let j = d.jacobian;
    let jjt = j * j.transpose();
    let e = nalgebra::Vector6::new(0.001, 0.002, -0.001, 0.01, 0.0, 0.002);
    b.bench_local(|| {
        let f = dls::Factor::new(divan::black_box(&jjt), 4e-4).unwrap();
        divan::black_box(f.solve(&e))
    });
}

/// `K` factorisations of one arm's JJᵀ with the given dampings, in one interleaved pass.
fn factor_lanes<const K: usize>(b: divan::Bencher, lambda: [f64; K]) {
    let m = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&m).unwrap();
    fk_and_jacobian(&m, &mut d, &q());
    let jjt = dls::gram(&d.jacobian);
    b.bench_local(|| {
        let f = dls::Factors::factor(divan::black_box(&jjt), lambda);
        divan::black_box((f.is_spd(0), f.sqrt_det_of(K - 1)))
    });
}

/// Two 6×6 factorisations in one interleaved pass (one arm's task and exact factors).
#[divan::bench]
fn factor_two_lanes(b: divan::Bencher) {
    factor_lanes(b, [0.0, 4e-4]);
}

/// Four 6×6 factorisations in one interleaved pass (as both arms' task and exact factors would
/// be; the lanes share one Gram matrix here).
#[divan::bench]
fn factor_four_lanes(b: divan::Bencher) {
    factor_lanes(b, [0.0, 4e-4, 1e-3, 0.1]);
}
