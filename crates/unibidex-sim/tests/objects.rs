//! The world API the evaluation builds its scenes on: objects, fixtures, poses, contacts.

mod common;

use common::*;
use nalgebra::{Isometry3, Vector3};
use unibidex_core::{Arm, Bimanual, CommandMode, JointCommand};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectHandle, ObjectSpec, Part, Shape, SimCell, SimConfig, SimError};

#[test]
fn items_fall_onto_the_table_and_rest_there() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let can = cell
        .add_object(ObjectSpec::item(
            "can",
            Shape::Cylinder {
                radius: 0.03,
                half_height: 0.06,
            },
            Isometry3::translation(0.5, 0.0, 0.15),
            0.3,
            0.8,
        ))
        .expect("can");
    let ball = cell
        .add_object(ObjectSpec::item(
            "ball",
            Shape::Ball { radius: 0.025 },
            Isometry3::translation(0.6, 0.1, 0.1),
            0.05,
            0.8,
        ))
        .expect("ball");
    hold_for(&mut cell, 1.5);
    let p = cell.object_pose(can).expect("pose");
    // Upright (its axis is z) and standing on the table top at z = 0.
    assert!(
        (p.translation.z - 0.06).abs() < 3e-3,
        "can z {}",
        p.translation.z
    );
    assert!((p.rotation * Vector3::z()).z > 0.999);
    let b = cell.object_pose(ball).expect("pose");
    assert!(
        (b.translation.z - 0.025).abs() < 3e-3,
        "ball z {}",
        b.translation.z
    );
    assert!(cell.object_velocity(can).expect("vel").norm() < 1e-2);
    let names: Vec<&str> = cell.objects().map(|(_, o)| o.spec.name.as_str()).collect();
    assert_eq!(names, ["can", "ball"]);
}

#[test]
fn fixtures_hold_items_and_can_be_moved() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    // A shelf board on two posts, 0.3 m above the table.
    let board = Part {
        shape: Shape::Box {
            half_extents: [0.1, 0.2, 0.01],
        },
        pose: Isometry3::translation(0.0, 0.0, 0.3),
    };
    let post = |y: f64| Part {
        shape: Shape::Box {
            half_extents: [0.01, 0.01, 0.15],
        },
        pose: Isometry3::translation(0.0, y, 0.15),
    };
    let shelf = cell
        .add_object(ObjectSpec::fixture(
            "shelf",
            vec![board, post(-0.19), post(0.19)],
            Isometry3::translation(0.7, 0.0, 0.0),
            0.8,
        ))
        .expect("shelf");
    let cube = cell
        .add_object(ObjectSpec::cuboid(
            "cube",
            [0.02; 3],
            Isometry3::translation(0.7, 0.0, 0.36),
            0.1,
        ))
        .expect("cube");
    hold_for(&mut cell, 1.0);
    let z = cell.object_pose(cube).expect("pose").translation.z;
    assert!((z - 0.33).abs() < 3e-3, "cube rests on the board: z {z}");
    // Teleporting an object puts it there at rest.
    let target = Isometry3::translation(0.4, -0.2, 0.0205);
    cell.set_object_pose(cube, &target).expect("set");
    let now = cell.object_pose(cube).expect("pose");
    assert!((now.translation.vector - target.translation.vector).norm() < 1e-6); // f32 physics
    hold_for(&mut cell, 0.5);
    let p = cell.object_pose(cube).expect("pose").translation.vector;
    assert!((p - target.translation.vector).norm() < 3e-3);
    assert!(cell.object_pose(shelf).is_some());
}

#[test]
fn bad_objects_and_handles_are_rejected() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let bad = [
        ObjectSpec::cuboid("neg", [-0.1, 0.1, 0.1], Isometry3::identity(), 0.1),
        ObjectSpec::cuboid("nan", [0.1, f64::NAN, 0.1], Isometry3::identity(), 0.1),
        ObjectSpec::cuboid("massless", [0.1; 3], Isometry3::identity(), 0.0),
        ObjectSpec::cuboid(
            "far",
            [0.1; 3],
            Isometry3::translation(f64::INFINITY, 0.0, 0.0),
            1.0,
        ),
        ObjectSpec {
            parts: vec![],
            ..ObjectSpec::cuboid("empty", [0.1; 3], Isometry3::identity(), 0.1)
        },
    ];
    for spec in bad {
        assert!(
            matches!(cell.add_object(spec), Err(SimError::InvalidObject { .. })),
            "accepted a bad object"
        );
    }
    assert_eq!(cell.objects().count(), 0);
    assert_eq!(cell.object_pose(ObjectHandle(3)), None);
    assert!(matches!(
        cell.set_object_pose(ObjectHandle(3), &Isometry3::identity()),
        Err(SimError::UnknownObject(_))
    ));
    let q = nalgebra::SVector::<f64, 7>::repeat(f64::NAN);
    assert!(matches!(
        cell.reset_joints(Arm::Left, &q),
        Err(SimError::InvalidJoints(_))
    ));
}

#[test]
fn pushing_a_link_into_a_fixture_counts_as_an_environment_contact() {
    let mut cfg = SimConfig::default();
    cfg.noise.tau = 0.0;
    let mut cell = SimCell::new(cfg).expect("cell");
    // A wall right next to the left arm's forearm.
    cell.add_object(ObjectSpec::fixture(
        "wall",
        vec![Part {
            shape: Shape::Box {
                half_extents: [0.3, 0.01, 0.3],
            },
            pose: Isometry3::identity(),
        }],
        Isometry3::translation(0.3, 0.52, 0.3),
        0.5,
    ))
    .expect("wall");
    let mut touched = false;
    for k in 0..300 {
        let mut cmd = Bimanual::splat(JointCommand::hold());
        let mut q = cell.joint_reference(Arm::Left);
        q[0] = (k as f64 * 0.004 * 1.5).min(1.2);
        cmd.left = JointCommand {
            mode: CommandMode::ServoJoint,
            position: q,
            ..JointCommand::default()
        };
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        if cell.contacts().environment_pairs.left > 0 {
            touched = true;
            break;
        }
    }
    assert!(touched);
    assert_eq!(cell.contacts().environment_pairs.right, 0);
}

/// A bottle (r 22 mm, 0.10 m tall, 0.2 kg, the evaluation's drink bottle) released tilted onto
/// its rim from `drop` m; returns its tilt from upright (rad) every 0.1 s over `secs`.
fn rim_drop_tilts(tilt: f64, drop: f64, secs: f64) -> Vec<f64> {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let (r, hh) = (0.022, 0.05);
    // Lowest rim point `drop` above the table.
    let z = hh * tilt.cos() + r * tilt.sin() + drop;
    let pose = Isometry3::from_parts(
        nalgebra::Translation3::new(0.35, 0.45, z),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt),
    );
    let h = cell
        .add_object(ObjectSpec::item(
            "bottle",
            Shape::Cylinder {
                radius: r,
                half_height: hh,
            },
            pose,
            0.2,
            0.9,
        ))
        .expect("bottle");
    let mut tilts = Vec::new();
    let hold = Bimanual::splat(JointCommand::hold());
    for k in 0..(secs / 0.004).round() as usize {
        cell.command(&hold).expect("hold");
        cell.advance(0.004);
        if (k + 1) % 25 == 0 {
            let p = cell.object_pose(h).expect("pose");
            tilts.push((p.rotation * Vector3::z()).z.clamp(-1.0, 1.0).acos());
        }
    }
    tilts
}

#[test]
fn a_bottle_dropped_on_its_rim_settles_upright() {
    // Released 11.5° tilted with its lowest rim point 1 cm above the table (a bottle set down
    // slightly askew): it rocks back onto its base and the rocking dies out. (With rapier's
    // analytic cylinder the rocking grew until the bottle fell over.)
    for (tilt, drop) in [(0.2, 0.01), (0.2, 0.02), (0.1, 0.01), (0.3, 0.005)] {
        let t = rim_drop_tilts(tilt, drop, 5.0);
        let early = t[5..20].iter().cloned().fold(0.0, f64::max);
        let late = t[30..].iter().cloned().fold(0.0, f64::max);
        assert!(
            late < 0.02,
            "tilt {tilt} drop {drop}: still {late:.3} rad off upright after 3 s ({t:.3?})"
        );
        assert!(
            late <= early + 1e-3,
            "tilt {tilt} drop {drop}: rocking grew from {early:.3} to {late:.3} rad"
        );
    }
}

#[test]
fn a_resting_bottle_gains_no_energy() {
    // Standing on its base, nudged 3° off upright: its tilt never exceeds the nudge.
    let t = rim_drop_tilts(0.05, 0.0, 4.0);
    let max = t.iter().cloned().fold(0.0, f64::max);
    assert!(max < 0.05 + 1e-3, "tilt grew to {max:.3} rad ({t:.3?})");
    assert!(t[t.len() - 1] < 0.01, "final tilt {:.3}", t[t.len() - 1]);
}
