//! Do resting items stay put? Drops each item of the scenes slightly tilted onto the table and
//! reports its tilt over time (development aid for the contact model).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Bimanual, JointCommand};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectSpec, Shape, SimCell, SimConfig};

fn main() {
    let tilts = [0.0f64, 0.05, 0.1, 0.2];
    let drops = [0.002f64, 0.01, 0.02];
    let shapes = [
        (
            "bottle",
            Shape::Cylinder {
                radius: 0.022,
                half_height: 0.05,
            },
            0.2,
            0.05,
        ),
        (
            "box",
            Shape::Box {
                half_extents: [0.025, 0.02, 0.045],
            },
            0.15,
            0.045,
        ),
        (
            "towel",
            Shape::Box {
                half_extents: [0.05, 0.03, 0.015],
            },
            0.12,
            0.015,
        ),
    ];
    for (name, shape, mass, hz) in shapes {
        for &tilt in &tilts {
            for &drop in &drops {
                let mut cell = SimCell::new(SimConfig::default()).expect("cell");
                let pose = Isometry3::from_parts(
                    Translation3::new(0.35, 0.45, hz + drop + tilt * 0.03),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt),
                );
                let h = cell
                    .add_object(ObjectSpec::item(name, shape, pose, mass, 0.9))
                    .expect("item");
                let mut line = format!(
                    "{name:7} tilt0 {:4.1}° drop {:2.0} mm:",
                    tilt.to_degrees(),
                    drop * 1e3
                );
                for k in 0..1250 {
                    let _ = cell.command(&Bimanual::splat(JointCommand::hold()));
                    cell.advance(0.004);
                    if (k + 1) % 125 == 0
                        && let Some(p) = cell.object_pose(h)
                    {
                        let up = p.rotation * Vector3::z();
                        line += &format!(
                            " {:4.1}°/{:+.1}mm",
                            up.z.clamp(-1.0, 1.0).acos().to_degrees(),
                            (p.translation.x - 0.35) * 1e3
                        );
                    }
                }
                println!("{line}");
            }
        }
    }
}
