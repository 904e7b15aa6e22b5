//! The built-in UFACTORY xArm-7 model.
//!
//! Joint chain, limits and inertial parameters of the `xarm_ros2` humble branch (default
//! kinematics, `xarm7_type7_HT_BR2` inertials), with the literal `1.5708` rotations of the
//! description files so that the same numbers loaded by other tools agree bit for bit.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Vector3};

use crate::error::Location;
use crate::inertia::Inertia;
use crate::model::{JointKind, Model, RawJoint, RawKind, RawLink, build};

/// Tool frame used as the tip of the built-in xArm-7.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Xarm7Tip {
    /// `link7`, the centre of the tool flange (z out of the flange).
    #[default]
    Flange,
    /// `tcp`, the xArm Gripper's tool centre point: 0.172 m along the flange z axis.
    Tcp,
}

impl Xarm7Tip {
    /// Frame name of this tip.
    pub fn frame_name(self) -> &'static str {
        match self {
            Xarm7Tip::Flange => "link7",
            Xarm7Tip::Tcp => "tcp",
        }
    }
}

/// Options of the built-in xArm-7 model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Xarm7Options {
    /// Tip frame; default the flange.
    pub tip: Xarm7Tip,
    /// Adds the xArm Gripper as a payload on the flange.
    pub gripper_payload: bool,
}

/// Literal rotation of the description files (π/2 − 3.67e-6), deliberately not `FRAC_PI_2`.
#[allow(clippy::approx_constant)]
const HALF_PI_LITERAL: f64 = 1.5708;

/// Mass of the xArm Gripper base link, kg.
pub const GRIPPER_BASE_MASS: f64 = 0.54156;
/// Mass assumed for the gripper's six finger links together (6 × 0.025 kg), kg.
pub const GRIPPER_FINGERS_MASS: f64 = 0.15;
/// Centre of mass of the gripper in the flange frame, m (the fingers are lumped at it).
pub const GRIPPER_COM: [f64; 3] = [-0.00065489, -0.0018497, 0.048028];
/// Distance of the gripper's tool centre point from the flange along z, m.
pub const TCP_OFFSET_Z: f64 = 0.172;

struct JointRow {
    xyz: [f64; 3],
    roll: f64,
    lower: f64,
    upper: f64,
    effort: f64,
}

const JOINTS: [JointRow; 7] = [
    JointRow {
        xyz: [0.0, 0.0, 0.267],
        roll: 0.0,
        lower: -2.0 * PI,
        upper: 2.0 * PI,
        effort: 50.0,
    },
    JointRow {
        xyz: [0.0, 0.0, 0.0],
        roll: -HALF_PI_LITERAL,
        lower: -2.059,
        upper: 2.0944,
        effort: 50.0,
    },
    JointRow {
        xyz: [0.0, -0.293, 0.0],
        roll: HALF_PI_LITERAL,
        lower: -2.0 * PI,
        upper: 2.0 * PI,
        effort: 30.0,
    },
    JointRow {
        xyz: [0.0525, 0.0, 0.0],
        roll: HALF_PI_LITERAL,
        lower: -0.19198,
        upper: 3.927,
        effort: 30.0,
    },
    JointRow {
        xyz: [0.0775, -0.3425, 0.0],
        roll: HALF_PI_LITERAL,
        lower: -2.0 * PI,
        upper: 2.0 * PI,
        effort: 30.0,
    },
    JointRow {
        xyz: [0.0, 0.0, 0.0],
        roll: HALF_PI_LITERAL,
        lower: -1.69297,
        upper: PI,
        effort: 20.0,
    },
    JointRow {
        xyz: [0.076, 0.097, 0.0],
        roll: -HALF_PI_LITERAL,
        lower: -2.0 * PI,
        upper: 2.0 * PI,
        effort: 20.0,
    },
];

/// Joint velocity limit of every joint, rad/s (the description's literal 3.14).
#[allow(clippy::approx_constant)]
const VELOCITY: f64 = 3.14;

/// (mass, com, [ixx, ixy, ixz, iyy, iyz, izz]) for link_base, link1..link7.
const LINKS: [(f64, [f64; 3], [f64; 6]); 8] = [
    (
        0.88556,
        [-0.021131, -0.0016302, 0.056488],
        [
            0.0030595,
            0.00012259,
            -0.00062705,
            0.0037783,
            0.00027023,
            0.0020125,
        ],
    ),
    (
        2.382,
        [-0.0002, 0.02905, -0.01233],
        [
            0.0056905,
            -1.579e-05,
            5.125e-06,
            0.0049566,
            -0.000873378,
            0.003316654,
        ],
    ),
    (
        1.869,
        [0.00022, -0.12856, 0.01735],
        [
            0.0095989,
            1.541e-06,
            5.56e-06,
            0.00382472,
            -0.00317156,
            0.007565669,
        ],
    ),
    (
        1.6383,
        [0.0466, -0.02463, -0.00768],
        [
            0.00310955,
            0.00030837,
            -0.00058453,
            0.00264483,
            0.000338893,
            0.0026624,
        ],
    ),
    (
        1.7269,
        [0.07047, -0.11575, 0.012],
        [
            0.005889,
            0.00137112,
            0.00088143,
            0.00359703,
            -0.001762155,
            0.00543244,
        ],
    ),
    (
        1.3203,
        [-0.00032, 0.01604, -0.026],
        [
            0.00534665,
            1.5117e-05,
            -3.69e-07,
            0.0049779,
            -0.00022132,
            0.0013624,
        ],
    ),
    (
        1.325,
        [0.06469, 0.03278, 0.02141],
        [
            0.0014745, -0.000488, 0.0002953, 0.0019037, 0.00014749, 0.0023652,
        ],
    ),
    (
        0.17,
        [0.0, -0.00677, -0.01098],
        [9.3e-05, 0.0, 0.0, 5.87e-05, -3.6e-06, 0.000132],
    ),
];

/// Symmetric inertia tensor from URDF's six numbers.
pub(crate) fn inertia_tensor(i: &[f64; 6]) -> Matrix3<f64> {
    let [ixx, ixy, ixz, iyy, iyz, izz] = *i;
    Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
}

fn link(name: &str, inertial: Option<Inertia>) -> RawLink {
    RawLink {
        name: name.to_string(),
        inertial,
        at: Location::default(),
    }
}

fn fixed(name: &str, parent: &str, child: &str, xyz: [f64; 3]) -> RawJoint {
    RawJoint {
        name: name.to_string(),
        kind: RawKind::Fixed,
        parent: parent.to_string(),
        child: child.to_string(),
        xyz: Vector3::from(xyz),
        rpy: Vector3::zeros(),
        axis: Vector3::z(),
        lower: 0.0,
        upper: 0.0,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
        at: Location::default(),
    }
}

impl Model {
    /// The built-in UFACTORY xArm-7 (links `link_base`, `link1`..`link7`, `link_eef`, `tcp`).
    pub fn xarm7(opts: &Xarm7Options) -> Model {
        let names = [
            "link_base",
            "link1",
            "link2",
            "link3",
            "link4",
            "link5",
            "link6",
            "link7",
        ];
        let mut links: Vec<RawLink> = names
            .iter()
            .zip(LINKS.iter())
            .map(|(n, (mass, com, i))| {
                link(
                    n,
                    Some(Inertia {
                        mass: *mass,
                        com: Vector3::from(*com),
                        inertia: inertia_tensor(i),
                    }),
                )
            })
            .collect();
        links.push(link("link_eef", None));
        links.push(link("tcp", None));
        let mut joints: Vec<RawJoint> = JOINTS
            .iter()
            .enumerate()
            .map(|(i, row)| RawJoint {
                name: format!("joint{}", i + 1),
                kind: RawKind::Movable(JointKind::Revolute),
                parent: names[i].to_string(),
                child: names[i + 1].to_string(),
                xyz: Vector3::from(row.xyz),
                rpy: Vector3::new(row.roll, 0.0, 0.0),
                axis: Vector3::z(),
                lower: row.lower,
                upper: row.upper,
                velocity: VELOCITY,
                effort: row.effort,
                at: Location::default(),
            })
            .collect();
        joints.push(fixed("joint_eef", "link7", "link_eef", [0.0; 3]));
        joints.push(fixed(
            "joint_tcp",
            "link_eef",
            "tcp",
            [0.0, 0.0, TCP_OFFSET_Z],
        ));
        if opts.gripper_payload {
            links.push(link(
                "xarm_gripper_payload",
                Some(Inertia {
                    mass: GRIPPER_BASE_MASS + GRIPPER_FINGERS_MASS,
                    com: Vector3::from(GRIPPER_COM),
                    inertia: Matrix3::zeros(),
                }),
            ));
            joints.push(fixed(
                "gripper_fix",
                "link_eef",
                "xarm_gripper_payload",
                [0.0; 3],
            ));
        }
        let name = if opts.gripper_payload {
            "xarm7_gripper"
        } else {
            "xarm7"
        };
        // The description above is a constant, valid tree; building it cannot fail.
        match build(name.to_string(), links, joints, Some(opts.tip.frame_name())) {
            Ok(m) => m,
            Err(e) => unreachable!("built-in xArm-7 description is invalid: {e}"),
        }
    }
}

/// The tool (`tcp`) pose of the built-in xArm-7 with default options at joint angles `q`, in the
/// arm's base frame: forward kinematics for tools and tests that hold no model of their own
/// (it builds one per call).
pub fn xarm7_tool_pose(q: &[f64; 7]) -> Result<nalgebra::Isometry3<f64>, crate::ModelError> {
    let model = Model::xarm7(&Xarm7Options::default());
    let mut data = crate::Data::<7>::new(&model)?;
    crate::forward_kinematics(
        &model,
        &mut data,
        &nalgebra::SVector::<f64, 7>::from_column_slice(q),
    );
    Ok(data.tip)
}
