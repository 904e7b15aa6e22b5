//! A bottle released tilted onto its rim: its tilt over time, for a few physics settings
//! (contact-model check). `cargo run --release -p unibidex-sim --example rim`

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Bimanual, JointCommand};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectSpec, PhysicsConfig, Shape, SimCell, SimConfig};

fn main() {
    let physics = [
        PhysicsConfig::default(),
        PhysicsConfig {
            static_contact_frequency: 200.0,
            ..PhysicsConfig::default()
        },
        PhysicsConfig {
            static_contact_frequency: 100.0,
            ..PhysicsConfig::default()
        },
        PhysicsConfig {
            solver_iterations: 2,
            ..PhysicsConfig::default()
        },
    ];
    for ph in physics {
        for (tilt, drop) in [(0.2f64, 0.01f64), (0.3, 0.005), (0.05, 0.0)] {
            let mut cell = SimCell::new(SimConfig {
                physics: ph,
                ..SimConfig::default()
            })
            .expect("cell");
            let (r, hh) = (0.022, 0.05);
            let z = hh * tilt.cos() + r * tilt.sin() + drop;
            let h = cell
                .add_object(ObjectSpec::item(
                    "bottle",
                    Shape::Cylinder {
                        radius: r,
                        half_height: hh,
                    },
                    Isometry3::from_parts(
                        Translation3::new(0.35, 0.45, z),
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt),
                    ),
                    0.2,
                    0.9,
                ))
                .expect("bottle");
            let mut line = format!(
                "f {:3.0}/{:3.0} it {} tilt {:4.1}° drop {:2.0} mm:",
                ph.contact_frequency,
                ph.static_contact_frequency,
                ph.solver_iterations,
                tilt.to_degrees(),
                drop * 1e3
            );
            let mut max = 0.0f64;
            for k in 0..1250 {
                let _ = cell.command(&Bimanual::splat(JointCommand::hold()));
                cell.advance(0.004);
                if let Some(p) = cell.object_pose(h) {
                    let t = (p.rotation * Vector3::z()).z.clamp(-1.0, 1.0).acos();
                    max = max.max(t);
                    if (k + 1) % 125 == 0 {
                        line += &format!(" {:4.1}/{:4.1}°", max.to_degrees(), t.to_degrees());
                        max = 0.0;
                    }
                }
            }
            println!("{line}");
        }
    }
}
