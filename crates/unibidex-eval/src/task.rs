//! The five subtasks of the kitchen-tidying routine: their scenes (fixtures and items in the
//! simulated cell), the operator's plan per hand, and the goal regions success is judged on.
//!
//! World frame of the cell: z up, table top at z = 0, the arms' bases at (0, ±0.30, 0) facing +x.
//! Every subtask starts from its own staged scene (the state the previous subtask leaves when it
//! succeeds), with the items' start poses jittered per trial; in the suite the arms start where
//! the previous subtask left them.

use crate::operator::Step;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use serde::Serialize;
use unibidex_core::{Arm, Bimanual, Pose};
use unibidex_sim::{ObjectSpec, Part, Shape};

/// The subtasks, in the routine's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Subtask {
    /// Reach down into a bag, pick two items, place them on the table.
    ItemUnpacking,
    /// Place items into slots of a stepped shelf, the top slot near the workspace edge.
    ShelfOrganization,
    /// Fold the towel: both arms bring its two halves together (rigid proxy, see [`scene`]).
    TowelFolding,
    /// Lift the folded towel high onto the rack.
    TowelPlacement,
    /// Attach the clamp on the rack bar, turned a quarter turn (wrist rotation, tight tolerance).
    ClampAttachment,
}

impl Subtask {
    /// All subtasks in order.
    pub const ALL: [Subtask; 5] = [
        Subtask::ItemUnpacking,
        Subtask::ShelfOrganization,
        Subtask::TowelFolding,
        Subtask::TowelPlacement,
        Subtask::ClampAttachment,
    ];

    /// The name used in reports and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Subtask::ItemUnpacking => "item-unpacking",
            Subtask::ShelfOrganization => "shelf-organization",
            Subtask::TowelFolding => "towel-folding",
            Subtask::TowelPlacement => "towel-placement",
            Subtask::ClampAttachment => "clamp-attachment",
        }
    }

    /// The column title of Table I.
    pub fn title(self) -> &'static str {
        match self {
            Subtask::ItemUnpacking => "Item Unpacking",
            Subtask::ShelfOrganization => "Shelf Organization",
            Subtask::TowelFolding => "Towel Folding",
            Subtask::TowelPlacement => "Towel Placement",
            Subtask::ClampAttachment => "Clamp Attachment",
        }
    }

    /// Time limit of the subtask, simulated s.
    pub fn time_limit_s(self) -> f64 {
        match self {
            Subtask::ItemUnpacking | Subtask::ShelfOrganization | Subtask::TowelFolding => 25.0,
            Subtask::TowelPlacement | Subtask::ClampAttachment => 20.0,
        }
    }
}

/// Where an item must end up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Index of the item in [`Scene::items`].
    pub item: usize,
    /// Goal centre of the item, world, m.
    pub pos: Vector3<f64>,
    /// Horizontal tolerance, m.
    pub tol_xy: f64,
    /// Vertical tolerance, m.
    pub tol_z: f64,
    /// Required yaw and its tolerance (modulo a half turn), rad.
    pub yaw: Option<(f64, f64)>,
}

/// A staged subtask: what is in the cell, what the operator plans, and what counts as done.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Fixed fixtures (bag walls, shelf, rack).
    pub fixtures: Vec<ObjectSpec>,
    /// Movable items.
    pub items: Vec<ObjectSpec>,
    /// The operator's plan per hand.
    pub plans: Bimanual<Vec<Step>>,
    /// The goal regions.
    pub goals: Vec<Goal>,
}

fn at(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn yawed(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn block(h: [f64; 3], pose: Pose) -> Part {
    Part {
        shape: Shape::Box { half_extents: h },
        pose,
    }
}

/// A pick-and-place by one hand: grasp the item whose centre is `from` (at grasp yaw
/// `grasp_yaw`), carry at `carry_z`, put its centre at `to` with yaw `place_yaw`.
#[derive(Debug, Clone, Copy)]
struct PickPlace {
    from: Vector3<f64>,
    grasp_yaw: f64,
    to: Vector3<f64>,
    place_yaw: f64,
    carry_z: f64,
    /// Height of the tool centre point above the item's centre while grasping, m (a person grasps
    /// as close to the centre of mass as the gripper allows; the fingertips are 5 mm past the
    /// TCP).
    grasp_dz: f64,
    /// Height of the item's top above its centre, m.
    half_h: f64,
    /// Tolerance the operator aims the final placement with, m.
    place_tol: f64,
    /// Sync numbers after the lift and before the release (both hands wait for each other).
    sync: Option<(u32, u32)>,
}

fn pick_place_steps(pp: &PickPlace) -> Vec<Step> {
    let mv_up = |p: Vector3<f64>, yaw: f64, tol: f64, up: f64| Step::Move {
        pos: p,
        yaw,
        tol_m: tol,
        tol_rad: 0.12,
        tol_up_m: up,
    };
    let mv = |p: Vector3<f64>, yaw: f64, tol: f64| mv_up(p, yaw, tol, 0.0);
    let up = |p: Vector3<f64>| Vector3::new(p.x, p.y, pp.carry_z);
    // A person comes down onto an item in two phases: a fast transport to just above it, then a
    // short, visually guided descent (the fingers straddling the item). Same when setting it down.
    let hover = |p: Vector3<f64>, dz: f64| Vector3::new(p.x, p.y, (p.z + dz).min(pp.carry_z));
    let grasp = pp.from + Vector3::new(0.0, 0.0, pp.grasp_dz);
    // Above the item: the fingertips (5 mm past the TCP) clear its top by the hover height.
    let over = pp.half_h - pp.grasp_dz + 0.005 + PRE_GRASP_M;
    // Set down with the item's bottom just above its goal (the item hangs as it was grasped).
    let place = pp.to + Vector3::new(0.0, 0.0, pp.grasp_dz + 0.007);
    let mut s = vec![mv(up(pp.from), pp.grasp_yaw, 0.02)];
    if pp.carry_z - grasp.z > over + 0.02 {
        s.push(mv(hover(grasp, over), pp.grasp_yaw, 0.01));
    }
    s.extend([
        mv_up(grasp, pp.grasp_yaw, 0.008, 0.006),
        Step::Grip(1.0),
        Step::Wait(0.3),
        mv(up(pp.from), pp.grasp_yaw, 0.025),
    ]);
    if let Some((a, _)) = pp.sync {
        s.push(Step::Sync(a));
    }
    s.push(mv(up(pp.to), pp.place_yaw, 0.02));
    if pp.carry_z - place.z > PRE_GRASP_M + 0.02 {
        s.push(mv(hover(place, PRE_GRASP_M), pp.place_yaw, 0.012));
    }
    s.push(mv_up(place, pp.place_yaw, pp.place_tol, 0.02));
    if let Some((_, b)) = pp.sync {
        s.push(Step::Sync(b));
    }
    s.push(Step::Grip(0.0));
    s.push(Step::Wait(0.2));
    s.push(mv(up(pp.to), pp.place_yaw, 0.03));
    s
}

/// Where the towel rack stands (world x, y), m.
const RACK_X: f64 = 0.48;
/// See [`RACK_X`].
const RACK_Y: f64 = 0.50;

/// How far above an item (its top, to the fingertips) or above its goal (its bottom) the operator
/// makes the final, slow descent from, m.
pub const PRE_GRASP_M: f64 = 0.04;

/// TCP height above a tall item's centre when grasping it, m: as deep as the gripper allows
/// (its palm, 57 mm above the TCP, stays 7–12 mm above the item's top), the pads' contact patch
/// reaching down to the centre of mass.
const GRASP_TALL_DZ: f64 = 0.0;
/// TCP height above a flat item's centre (fingertips at its centre, clear of the table), m.
const GRASP_FLAT_DZ: f64 = 0.005;

/// Builds the scene of a subtask for one trial (`rng` jitters the items' start poses).
pub fn scene(task: Subtask, rng: &mut impl Rng) -> Scene {
    let mut j = |s: f64| (rng.random::<f64>() * 2.0 - 1.0) * s;
    let v = Vector3::new;
    match task {
        Subtask::ItemUnpacking => {
            // A cloth bag: an open box, walls 0.12 m high, the items standing at its bottom.
            let (bx, by) = (0.46, 0.0);
            let (ix, iy, h, t) = (0.13, 0.24, 0.12, 0.006);
            let bag = ObjectSpec::fixture(
                "bag",
                vec![
                    block([t, iy + t, h / 2.0], at(ix + t, 0.0, h / 2.0)),
                    block([t, iy + t, h / 2.0], at(-ix - t, 0.0, h / 2.0)),
                    block([ix, t, h / 2.0], at(0.0, iy + t, h / 2.0)),
                    block([ix, t, h / 2.0], at(0.0, -iy - t, h / 2.0)),
                ],
                at(bx, by, 0.0),
                0.6,
            );
            let a = v(bx + j(0.02), 0.12 + j(0.02), 0.045);
            let b = v(bx + j(0.02), -0.12 + j(0.02), 0.05);
            let items = vec![
                ObjectSpec::item(
                    "seasoning box",
                    Shape::Box {
                        half_extents: [0.025, 0.02, 0.045],
                    },
                    at(a.x, a.y, a.z),
                    0.15,
                    0.9,
                ),
                ObjectSpec::item(
                    "drink bottle",
                    Shape::Cylinder {
                        radius: 0.022,
                        half_height: 0.05,
                    },
                    at(b.x, b.y, b.z),
                    0.2,
                    0.9,
                ),
            ];
            let ga = v(0.34, 0.44, 0.045);
            let gb = v(0.34, -0.44, 0.05);
            let pa = PickPlace {
                from: a,
                grasp_yaw: 0.0,
                to: ga,
                place_yaw: 0.0,
                carry_z: 0.26,
                grasp_dz: GRASP_TALL_DZ,
                half_h: 0.045,
                place_tol: 0.015,
                sync: None,
            };
            let pb = PickPlace {
                from: b,
                to: gb,
                half_h: 0.05,
                ..pa
            };
            Scene {
                fixtures: vec![bag],
                items,
                plans: Bimanual::new(pick_place_steps(&pa), pick_place_steps(&pb)),
                goals: vec![
                    Goal {
                        item: 0,
                        pos: ga,
                        tol_xy: 0.05,
                        tol_z: 0.015,
                        yaw: None,
                    },
                    Goal {
                        item: 1,
                        pos: gb,
                        tol_xy: 0.05,
                        tol_z: 0.015,
                        yaw: None,
                    },
                ],
            }
        }
        Subtask::ShelfOrganization => {
            // A stepped shelf in front of the arms: the low level at 0.10 m, the top level at
            // 0.25 m at the far edge of the workspace.
            let low_top = 0.10;
            let high_top = 0.25;
            // The top board reaches 6 cm in front of its slot (a board 0.16 m deep): the slot is
            // at the edge of the arm's workspace, not at the edge of the board.
            let shelf = ObjectSpec::fixture(
                "shelf",
                vec![
                    block([0.06, 0.14, low_top / 2.0], at(0.56, -0.16, low_top / 2.0)),
                    block([0.08, 0.14, high_top / 2.0], at(0.64, 0.20, high_top / 2.0)),
                ],
                at(0.0, 0.0, 0.0),
                0.8,
            );
            let a = v(0.34 + j(0.02), 0.42 + j(0.02), 0.045);
            let b = v(0.34 + j(0.02), -0.42 + j(0.02), 0.05);
            let items = vec![
                ObjectSpec::item(
                    "seasoning box",
                    Shape::Box {
                        half_extents: [0.025, 0.02, 0.045],
                    },
                    at(a.x, a.y, a.z),
                    0.15,
                    0.9,
                ),
                ObjectSpec::item(
                    "drink bottle",
                    Shape::Cylinder {
                        radius: 0.022,
                        half_height: 0.05,
                    },
                    at(b.x, b.y, b.z),
                    0.2,
                    0.9,
                ),
            ];
            let ga = v(0.62, 0.22, high_top + 0.045);
            let gb = v(0.56, -0.20, low_top + 0.05);
            let pa = PickPlace {
                from: a,
                grasp_yaw: 0.0,
                to: ga,
                place_yaw: 0.0,
                // The item's bottom 3 cm above the top board (tool-down reach ends near 0.36 m).
                carry_z: 0.33,
                grasp_dz: GRASP_TALL_DZ,
                half_h: 0.045,
                place_tol: 0.012,
                sync: None,
            };
            let pb = PickPlace {
                from: b,
                to: gb,
                carry_z: 0.28,
                half_h: 0.05,
                ..pa
            };
            Scene {
                fixtures: vec![shelf],
                items,
                plans: Bimanual::new(pick_place_steps(&pa), pick_place_steps(&pb)),
                goals: vec![
                    Goal {
                        item: 0,
                        pos: ga,
                        tol_xy: 0.04,
                        tol_z: 0.015,
                        yaw: None,
                    },
                    Goal {
                        item: 1,
                        pos: gb,
                        tol_xy: 0.04,
                        tol_z: 0.015,
                        yaw: None,
                    },
                ],
            }
        }
        Subtask::TowelFolding => {
            // Rigid proxy of the towel: two stiff halves (0.04 × 0.14 × 0.03 m) side by side with
            // a gap; folding = both grippers grasp the halves' outer ends and bring the halves
            // together at the midline, so the arms work close to each other.
            let x = 0.44 + j(0.015);
            let ya = 0.14 + j(0.015);
            let yb = -0.14 + j(0.015);
            let half = [0.02, 0.07, 0.015];
            let items = vec![
                ObjectSpec::item(
                    "towel half L",
                    Shape::Box { half_extents: half },
                    at(x, ya, 0.015),
                    0.08,
                    0.9,
                ),
                ObjectSpec::item(
                    "towel half R",
                    Shape::Box { half_extents: half },
                    at(x, yb, 0.015),
                    0.08,
                    0.9,
                ),
            ];
            let q = std::f64::consts::FRAC_PI_2;
            // Grasp points 4 cm outward of each half's centre; goal: the halves touch at y = 0.
            let ga = v(0.44, 0.072, 0.015);
            let gb = v(0.44, -0.072, 0.015);
            let pa = PickPlace {
                from: v(x, ya + 0.04, 0.015),
                grasp_yaw: q,
                to: ga + v(0.0, 0.04, 0.0),
                place_yaw: q,
                carry_z: 0.08,
                grasp_dz: GRASP_FLAT_DZ,
                half_h: 0.015,
                place_tol: 0.008,
                sync: Some((1, 2)),
            };
            let pb = PickPlace {
                from: v(x, yb - 0.04, 0.015),
                to: gb - v(0.0, 0.04, 0.0),
                grasp_yaw: -q,
                place_yaw: -q,
                ..pa
            };
            Scene {
                fixtures: vec![],
                items,
                plans: Bimanual::new(pick_place_steps(&pa), pick_place_steps(&pb)),
                goals: vec![
                    Goal {
                        item: 0,
                        pos: ga,
                        tol_xy: 0.02,
                        tol_z: 0.01,
                        yaw: Some((0.0, 0.2)),
                    },
                    Goal {
                        item: 1,
                        pos: gb,
                        tol_xy: 0.02,
                        tol_z: 0.01,
                        yaw: Some((0.0, 0.2)),
                    },
                ],
            }
        }
        Subtask::TowelPlacement => {
            // The folded towel (one block) lies on the table in front of the left arm; it goes
            // high onto a towel rack standing beside the cell, out at the left (its top at
            // 0.31 m, 0.12 × 0.20 m, away from the path down to the towel).
            let rack_top = 0.31;
            let (rx, ry) = (RACK_X, RACK_Y);
            let rack = ObjectSpec::fixture(
                "rack",
                vec![block(
                    [0.06, 0.10, rack_top / 2.0],
                    at(0.0, 0.0, rack_top / 2.0),
                )],
                at(rx, ry, 0.0),
                0.8,
            );
            let a = v(0.38 + j(0.02), 0.20 + j(0.02), 0.015);
            let items = vec![ObjectSpec::item(
                "folded towel",
                Shape::Box {
                    half_extents: [0.05, 0.03, 0.015],
                },
                at(a.x, a.y, a.z),
                0.12,
                0.9,
            )];
            let g = v(rx, ry, rack_top + 0.015);
            let pa = PickPlace {
                from: a,
                grasp_yaw: 0.0,
                to: g,
                place_yaw: 0.0,
                carry_z: 0.40,
                grasp_dz: GRASP_FLAT_DZ,
                half_h: 0.015,
                place_tol: 0.012,
                sync: None,
            };
            Scene {
                fixtures: vec![rack],
                items,
                plans: Bimanual::new(pick_place_steps(&pa), vec![Step::Wait(0.5)]),
                goals: vec![Goal {
                    item: 0,
                    pos: g,
                    tol_xy: 0.04,
                    tol_z: 0.015,
                    yaw: None,
                }],
            }
        }
        Subtask::ClampAttachment => {
            // The clamp (0.10 × 0.03 × 0.03 m) lies along x on the table; it must sit across the
            // rack bar (along y) at the bar's marked spot: a quarter wrist turn, ±1.5 cm, ±0.2 rad.
            let bar_top = 0.24;
            let bar = ObjectSpec::fixture(
                "rack bar",
                vec![block(
                    [0.02, 0.12, bar_top / 2.0],
                    at(0.0, 0.0, bar_top / 2.0),
                )],
                at(0.56, -0.18, 0.0),
                0.8,
            );
            let a = v(0.38 + j(0.02), -0.34 + j(0.02), 0.015);
            let yaw0 = j(0.1);
            let items = vec![ObjectSpec::item(
                "clamp",
                Shape::Box {
                    half_extents: [0.05, 0.015, 0.015],
                },
                yawed(a.x, a.y, a.z, yaw0),
                0.08,
                0.9,
            )];
            let q = std::f64::consts::FRAC_PI_2;
            let g = v(0.56, -0.18, bar_top + 0.015);
            let pb = PickPlace {
                from: a,
                grasp_yaw: yaw0,
                to: g,
                place_yaw: q,
                carry_z: 0.34,
                grasp_dz: GRASP_FLAT_DZ,
                half_h: 0.015,
                place_tol: 0.006,
                sync: None,
            };
            Scene {
                fixtures: vec![bar],
                items,
                plans: Bimanual::new(vec![Step::Wait(0.5)], pick_place_steps(&pb)),
                goals: vec![Goal {
                    item: 0,
                    pos: g,
                    tol_xy: 0.015,
                    tol_z: 0.012,
                    yaw: Some((q, 0.2)),
                }],
            }
        }
    }
}

/// The arm a goal's item is handled by (for reports).
pub fn arm_of(task: Subtask, goal: usize) -> Arm {
    match (task, goal) {
        (Subtask::ClampAttachment, _) => Arm::Right,
        (_, 0) => Arm::Left,
        _ => Arm::Right,
    }
}
