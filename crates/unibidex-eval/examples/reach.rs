//! Prints whether tool-down poses are reachable (development aid).

use nalgebra::{Translation3, Vector3};
use unibidex_core::{JointVec, Pose};
use unibidex_eval::ik::solve_with_posture;
use unibidex_eval::operator::tool_down;
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, forward_kinematics};

fn main() {
    let m = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    });
    let mut d = Data::<7>::new(&m).expect("data");
    let home = JointVec::from(unibidex_sim::DEFAULT_HOME);
    forward_kinematics(&m, &mut d, &home);
    println!(
        "home tcp (base) {:?} rot {:?}",
        d.tip.translation.vector.transpose(),
        d.tip.rotation.euler_angles()
    );
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    for c in args.chunks(4) {
        if c.len() < 4 {
            break;
        }
        // World point of the left arm (base at y = 0.3).
        let target = Pose::from_parts(Translation3::new(c[0], c[1] - 0.3, c[2]), tool_down(c[3]));
        let mut q = home;
        for _ in 0..20 {
            q = solve_with_posture(&m, &mut d, &target, &q, &home, 0.0);
        }
        forward_kinematics(&m, &mut d, &q);
        let e: Vector3<f64> = target.translation.vector - d.tip.translation.vector;
        println!("{:?}: err {:.4} q {:?}", c, e.norm(), q.transpose());
    }
}
