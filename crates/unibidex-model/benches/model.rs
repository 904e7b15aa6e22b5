//! Benchmarks of the control-path algorithms for one 7-DoF xArm-7.
//!
//! Each iteration evaluates a different configuration from a fixed pseudo-random set, so that
//! nothing is constant-folded or cached.

use divan::{Bencher, black_box};
use nalgebra::SVector;
use unibidex_model::{
    Data, Model, Xarm7Options, fk_and_jacobian, forward_kinematics, gravity_torque, mass_matrix,
    se3,
};

fn main() {
    // Many samples, so that the median stays meaningful on a shared 2-core machine.
    divan::Divan::from_args().sample_count(1000).main();
}

fn configs() -> Vec<SVector<f64, 7>> {
    // Small deterministic LCG, values in [-2, 2].
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..256)
        .map(|_| {
            SVector::from_fn(|_, _| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
            })
        })
        .collect()
}

fn run(bencher: Bencher, f: impl Fn(&Model, &mut Data<7>, &SVector<f64, 7>) -> f64 + Sync) {
    let model = Model::xarm7(&Xarm7Options::default());
    let mut data = Data::<7>::new(&model).expect("7 dof");
    let qs = configs();
    let mut i = 0usize;
    bencher.bench_local(|| {
        i = (i + 1) & 255;
        f(black_box(&model), &mut data, black_box(&qs[i]))
    });
}

/// Forward kinematics of every link frame.
#[divan::bench]
fn forward_kinematics_7dof(bencher: Bencher) {
    run(bencher, |m, d, q| {
        forward_kinematics(m, d, q);
        d.tip.translation.x
    });
}

/// FK plus the 6×7 tip Jacobian.
#[divan::bench]
fn fk_and_jacobian_7dof(bencher: Bencher) {
    run(bencher, |m, d, q| {
        fk_and_jacobian(m, d, q);
        d.jacobian[(0, 0)]
    });
}

/// Gravity torque g(q) (includes its own FK).
#[divan::bench]
fn gravity_7dof(bencher: Bencher) {
    run(bencher, |m, d, q| gravity_torque(m, d, q)[1]);
}

/// Mass matrix M(q) (includes its own FK).
#[divan::bench]
fn mass_matrix_7dof(bencher: Bencher) {
    run(bencher, |m, d, q| mass_matrix(m, d, q)[(1, 1)]);
}

/// SE(3) log then exp of a pose.
#[divan::bench]
fn se3_log_exp(bencher: Bencher) {
    let model = Model::xarm7(&Xarm7Options::default());
    let mut data = Data::<7>::new(&model).expect("7 dof");
    let poses: Vec<_> = configs()
        .iter()
        .map(|q| {
            forward_kinematics(&model, &mut data, q);
            data.tip
        })
        .collect();
    let mut i = 0usize;
    bencher.bench_local(|| {
        i = (i + 1) & 255;
        se3::exp(&se3::log(black_box(&poses[i])))
    });
}

/// Seven `sin_cos` calls, the trigonometric floor of a 7-joint FK.
#[divan::bench]
fn seven_sin_cos(bencher: Bencher) {
    let qs = configs();
    let mut i = 0usize;
    bencher.bench_local(|| {
        i = (i + 1) & 255;
        let q = black_box(&qs[i]);
        let mut acc = 0.0;
        for k in 0..7 {
            let (s, c) = (0.5 * q[k]).sin_cos();
            acc += s * c;
        }
        acc
    });
}

/// The same seven angles through the crate's own `trig::sin_cos`.
#[divan::bench]
fn seven_fast_sin_cos(bencher: Bencher) {
    let qs = configs();
    let mut i = 0usize;
    bencher.bench_local(|| {
        i = (i + 1) & 255;
        let q = black_box(&qs[i]);
        let mut acc = 0.0;
        for k in 0..7 {
            let (s, c) = unibidex_model::trig::sin_cos(0.5 * q[k]);
            acc += s * c;
        }
        acc
    });
}
