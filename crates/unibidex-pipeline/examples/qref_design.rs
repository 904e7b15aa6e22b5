//! Designs a Q_ref set by solving IK for canonical bimanual tool poses (used to write the shipped
//! `config/qref-xarm7-bimanual.toml`).
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{JointVec, Pose};
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian};
use unibidex_pipeline::control::{dls, pose_error};

fn rot(z: Vector3<f64>, x: Vector3<f64>) -> UnitQuaternion<f64> {
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn ik(model: &Model, d: &mut Data<7>, target: &Pose, seed: JointVec) -> Option<(JointVec, f64)> {
    let mut q = seed;
    let lo = JointVec::from_fn(|i, _| model.joints()[i].lower + 0.2);
    let hi = JointVec::from_fn(|i, _| model.joints()[i].upper - 0.2);
    for _ in 0..400 {
        fk_and_jacobian(model, d, &q);
        let e = pose_error(&d.tip, target);
        if e.norm() < 1e-7 {
            break;
        }
        let j = d.jacobian;
        let f = dls::Factor::new(&(j * j.transpose()), 1e-4)?;
        let dq = dls::solve_eq1(&j, &e, &JointVec::zeros(), 0.0, &f);
        q += dq * 0.5;
        q = q.zip_zip_map(&lo, &hi, |v, l, h| v.clamp(l, h));
    }
    fk_and_jacobian(model, d, &q);
    let e = pose_error(&d.tip, target);
    if e.norm() > 1e-5 {
        return None;
    }
    let j = d.jacobian;
    Some((q, dls::manipulability(&(j * j.transpose()))))
}

/// (name, left world position, left rotation, right world position, right rotation)
type Design = (
    &'static str,
    [f64; 3],
    UnitQuaternion<f64>,
    [f64; 3],
    UnitQuaternion<f64>,
);

fn main() {
    let model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    });
    let mut d = Data::<7>::new(&model).unwrap();
    let down = rot(-Vector3::z(), Vector3::x());
    let fwd = rot(Vector3::x(), -Vector3::z());
    let fwd_rolled = rot(Vector3::x(), Vector3::y());
    let inward = |s: f64| rot(Vector3::new(0.0, -s, 0.0), -Vector3::z());
    // (name, left world position, left rotation, right world position, right rotation)
    let poses: Vec<Design> = vec![
        ("ready", [0.38, 0.30, 0.20], down, [0.38, -0.30, 0.20], down),
        (
            "reach-into-bag",
            [0.48, 0.12, 0.08],
            down,
            [0.48, -0.12, 0.08],
            down,
        ),
        (
            "table-far",
            [0.62, 0.30, 0.06],
            down,
            [0.62, -0.30, 0.06],
            down,
        ),
        (
            "shelf-middle",
            [0.60, 0.25, 0.35],
            fwd,
            [0.60, -0.25, 0.35],
            fwd,
        ),
        (
            "shelf-top-edge",
            [0.58, 0.22, 0.60],
            fwd,
            [0.58, -0.22, 0.60],
            fwd,
        ),
        (
            "handover",
            [0.45, 0.09, 0.30],
            inward(1.0),
            [0.45, -0.09, 0.30],
            inward(-1.0),
        ),
        (
            "fold-together",
            [0.42, 0.09, 0.06],
            down,
            [0.42, -0.09, 0.06],
            down,
        ),
        (
            "rack-high",
            [0.50, 0.20, 0.55],
            fwd,
            [0.50, -0.20, 0.55],
            fwd,
        ),
        (
            "clamp-wrist",
            [0.55, 0.12, 0.42],
            fwd_rolled,
            [0.55, -0.12, 0.42],
            fwd_rolled,
        ),
        (
            "wide-low",
            [0.32, 0.52, 0.15],
            down,
            [0.32, -0.52, 0.15],
            down,
        ),
    ];
    let bases = [0.30, -0.30];
    let seeds: Vec<JointVec> = {
        let mut v = vec![];
        for &q2 in &[-0.3, 0.2, 0.6] {
            for &q4 in &[0.8, 1.3, 1.8] {
                for &q6 in &[0.5, 1.0, 1.5] {
                    for &q1 in &[-0.5, 0.0, 0.5] {
                        v.push(JointVec::from([q1, q2, 0.0, q4, 0.0, q6, 0.0]));
                    }
                }
            }
        }
        v
    };
    for (name, pl, rl, pr, rr) in poses {
        let mut line = format!("[[pair]]\nname = \"{name}\"\n");
        for (side, p, r, by) in [("left", pl, rl, bases[0]), ("right", pr, rr, bases[1])] {
            let target = Pose::from_parts(Translation3::new(p[0], p[1] - by, p[2]), r);
            let mut best: Option<(JointVec, f64)> = None;
            for s in &seeds {
                if let Some((q, m)) = ik(&model, &mut d, &target, *s) {
                    // Prefer well-conditioned solutions with the redundant joints near the middle.
                    let score = m - 0.01 * (q[0].abs() + q[2].abs() + q[4].abs() + q[6].abs());
                    if best.is_none_or(|b| score > b.1) {
                        best = Some((q, score));
                    }
                }
            }
            match best {
                Some((q, m)) => {
                    let v: Vec<String> = q.iter().map(|x| format!("{x:.4}")).collect();
                    line += &format!("{side} = [{}]  # score {m:.4}\n", v.join(", "));
                }
                None => line += &format!("# {side}: no IK solution\n"),
            }
        }
        println!("{line}");
    }
}
