//! Reachability of the subtasks' tool poses (development aid): for every waypoint of every hand's
//! plan, the operator's own IK from the start pose with its posture bias (what the simulated
//! person holds the leader in), and the best of many restarts (what the arm can do at all), with
//! the residual and the flange manipulability `sqrt(det(JJᵀ))` the pipeline reports.
//!
//! `cargo run --release -p unibidex-eval --example workspace [SUBTASK-INDEX]`

use nalgebra::{Matrix6, Translation3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unibidex_core::{Arm, Bimanual, JointVec, Pose};
use unibidex_eval::ik::solve_with_posture;
use unibidex_eval::operator::{OperatorParams, Step, tool_down};
use unibidex_eval::task::{Subtask, scene};
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian, forward_kinematics};

fn manip(flange: &Model, d: &mut Data<7>, q: &JointVec) -> f64 {
    fk_and_jacobian(flange, d, q);
    let j = d.jacobian;
    let jjt: Matrix6<f64> = j * j.transpose();
    jjt.determinant().max(0.0).sqrt()
}

fn err(tcp: &Model, d: &mut Data<7>, q: &JointVec, target: &Pose) -> (f64, f64) {
    forward_kinematics(tcp, d, q);
    let ep = (target.translation.vector - d.tip.translation.vector).norm();
    let er = (target.rotation * d.tip.rotation.inverse()).angle();
    (ep, er)
}

fn main() {
    let which: Option<usize> = std::env::args().nth(1).and_then(|s| s.parse().ok());
    let tcp = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    });
    let flange = Model::xarm7(&Xarm7Options::default());
    let mut d = Data::<7>::new(&tcp).expect("data");
    let home = JointVec::from(unibidex_sim::DEFAULT_HOME);
    let p = OperatorParams::default();
    let off = JointVec::from(p.lf_posture_offset);
    let mirror = JointVec::from_fn(|i, _| if i % 2 == 0 { -off[i] } else { off[i] });
    let posture = Bimanual::new(home + off, home + mirror);
    let bases = Bimanual::new(0.30, -0.30);
    let joints = tcp.joints().to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (k, task) in Subtask::ALL.iter().enumerate() {
        if which.is_some_and(|w| w != k) {
            continue;
        }
        let mut srng = ChaCha8Rng::seed_from_u64(0);
        let sc = scene(*task, &mut srng);
        for arm in Arm::BOTH {
            let mut q_op = home;
            for step in &sc.plans[arm] {
                let Step::Move { pos, yaw, .. } = *step else {
                    continue;
                };
                let target = Pose::from_parts(
                    Translation3::new(pos.x, pos.y - bases[arm], pos.z),
                    tool_down(yaw),
                );
                // The operator's IK, continued from the previous waypoint (like the person).
                for _ in 0..10 {
                    q_op = solve_with_posture(
                        &tcp,
                        &mut d,
                        &target,
                        &q_op,
                        &posture[arm],
                        p.lf_posture_gain,
                    );
                }
                let (ep, er) = err(&tcp, &mut d, &q_op, &target);
                let m_op = manip(&flange, &mut d, &q_op);
                // The best of random restarts, no posture bias.
                let mut best = (f64::INFINITY, 0.0, home);
                for _ in 0..200 {
                    let seed = JointVec::from_fn(|i, _| {
                        let j = &joints[i];
                        let (lo, hi) = (j.lower.max(-3.0), j.upper.min(3.0));
                        lo + (hi - lo) * rng.random::<f64>()
                    });
                    let mut q = seed;
                    for _ in 0..5 {
                        q = solve_with_posture(&tcp, &mut d, &target, &q, &q.clone(), 0.0);
                    }
                    let (e, r) = err(&tcp, &mut d, &q, &target);
                    let m = manip(&flange, &mut d, &q);
                    let score = e + 0.1 * r;
                    if score < 2e-3 && m > best.1 || score < best.0 - 1e-3 && best.0 > 2e-3 {
                        best = (score, m, q);
                    }
                }
                println!(
                    "{:<18} {:?} tcp world ({:.3},{:.3},{:.3}) yaw {:+.2}: operator err {:.1} mm {:.3} rad manip {:.4} q {:.2?} | best err {:.1} mm manip {:.4}",
                    task.name(),
                    arm,
                    pos.x,
                    pos.y,
                    pos.z,
                    yaw,
                    ep * 1e3,
                    er,
                    m_op,
                    q_op.as_slice(),
                    best.0 * 1e3,
                    best.1,
                );
            }
        }
    }
}
