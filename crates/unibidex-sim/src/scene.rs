//! The cell as the simulated cameras see it: a [`SceneModel`] with one mesh per collider, and
//! the per-tick [`SceneState`] that poses them.
//!
//! [`SimCell::scene_model`] tessellates every collider's shape (cuboids, capsules, balls and
//! convex polyhedra, through parry's `to_trimesh`) in the collider's own frame and colours it
//! by what it is ([`Tag`]): the table wood, arm links light grey, the gripper body dark grey,
//! the finger pads near-black, each object a colour of its own (a colour word in its name —
//! `red_cube` — or else a fixed palette by object index). It adds a few static meshes the
//! physics does not have: a floor 0.75 m below the table top, table legs and a pedestal under
//! each arm base.
//!
//! Body `i` of the model is the `i`-th collider of the cell in creation order (table, left arm,
//! right arm, then objects as added), so build the model after the scene's objects are added;
//! objects added later are posed in the state but not drawn. [`unibidex_hal::BimanualFollower::scene_state`]
//! fills the poses from the cached collider order without allocating.

use crate::SimCell;
use crate::tags::{Tag, TagKind};
use rapier3d::math::Pose as RPose;
use rapier3d::prelude::{ColliderHandle, SharedShape};
use unibidex_camera::render::{Mesh, SceneModel};
use unibidex_core::{Arm, DOF, MAX_SCENE_BODIES, ScenePose, SceneState};

/// Table top colour.
pub const TABLE_COLOR: [u8; 3] = [178, 142, 102];
/// Arm link colour.
pub const LINK_COLOR: [u8; 3] = [208, 210, 214];
/// Gripper body colour.
pub const GRIPPER_COLOR: [u8; 3] = [72, 74, 80];
/// Finger pad colour.
pub const FINGER_COLOR: [u8; 3] = [38, 40, 46];
/// Floor colour.
pub const FLOOR_COLOR: [u8; 3] = [112, 116, 122];
/// Table legs and arm pedestals.
pub const STAND_COLOR: [u8; 3] = [88, 90, 96];
/// Background (walls, sky) colour.
pub const BACKGROUND: [u8; 3] = [186, 198, 212];
/// How far below the table top the floor is, m.
pub const FLOOR_BELOW_TABLE: f64 = 0.75;

/// Object colours by index, when the name has no colour word.
const PALETTE: [[u8; 3]; 10] = [
    [214, 62, 52],
    [58, 140, 214],
    [64, 172, 84],
    [236, 190, 48],
    [150, 82, 196],
    [236, 128, 40],
    [40, 184, 184],
    [220, 96, 160],
    [140, 100, 64],
    [120, 200, 60],
];

/// Colour words an object's name may contain.
const NAMED: [(&str, [u8; 3]); 13] = [
    ("red", [206, 44, 40]),
    ("green", [52, 160, 72]),
    ("blue", [44, 96, 210]),
    ("yellow", [238, 200, 40]),
    ("orange", [240, 132, 32]),
    ("purple", [136, 72, 190]),
    ("pink", [232, 120, 170]),
    ("cyan", [40, 190, 200]),
    ("white", [236, 236, 232]),
    ("black", [34, 34, 36]),
    ("brown", [128, 86, 52]),
    ("grey", [128, 128, 128]),
    ("gray", [128, 128, 128]),
];

/// The colour of object `index` called `name`.
pub fn object_color(index: u32, name: &str) -> [u8; 3] {
    let lower = name.to_ascii_lowercase();
    NAMED
        .iter()
        .find(|(w, _)| lower.contains(w))
        .map(|(_, c)| *c)
        .unwrap_or(PALETTE[index as usize % PALETTE.len()])
}

/// Tessellation of capsules and balls: segments around, and along a hemisphere.
const ROUND_THETA: u32 = 20;
const ROUND_PHI: u32 = 10;

fn vec3(v: rapier3d::math::Vector) -> [f32; 3] {
    [v.x, v.y, v.z]
}

/// Triangles of a shape in its own frame (`None` for shapes without a tessellation here).
fn shape_mesh(shape: &SharedShape, color: [u8; 3]) -> Option<Mesh> {
    let (pts, tris) = if let Some(c) = shape.as_cuboid() {
        c.to_trimesh()
    } else if let Some(c) = shape.as_capsule() {
        c.to_trimesh(ROUND_THETA, ROUND_PHI)
    } else if let Some(b) = shape.as_ball() {
        b.to_trimesh(ROUND_THETA, ROUND_PHI)
    } else if let Some(p) = shape.as_convex_polyhedron() {
        p.to_trimesh()
    } else if let Some(c) = shape.as_compound() {
        let mut out: Option<Mesh> = None;
        for (pose, part) in c.shapes() {
            let Some(mut m) = shape_mesh(part, color) else {
                continue;
            };
            for p in &mut m.positions {
                *p = vec3(pose.transform_point(rapier3d::math::Vector::from_array(*p)));
            }
            match &mut out {
                Some(o) => o.append(&m),
                None => out = Some(m),
            }
        }
        if let Some(o) = &mut out {
            // A compound of convex parts is not convex: keep the parts' own winding.
            o.closed = true;
        }
        return out;
    } else {
        return None;
    };
    let mut m = Mesh {
        positions: pts.into_iter().map(vec3).collect(),
        triangles: tris,
        color,
        closed: true,
    };
    m.orient_convex();
    Some(m)
}

fn scene_pose(p: &RPose) -> ScenePose {
    let t = p.translation;
    let q = p.rotation;
    ScenePose {
        t: [t.x, t.y, t.z],
        q: [q.x, q.y, q.z, q.w],
    }
}

/// World pose of a collider: its parent body's pose times its offset on the body (up to date
/// after a teleport too), or its own pose without a parent.
fn collider_pose(cell: &SimCell, h: ColliderHandle) -> Option<RPose> {
    let c = cell.world.colliders.get(h)?;
    match (c.parent(), c.position_wrt_parent()) {
        (Some(b), Some(local)) => cell
            .world
            .bodies
            .get(b)
            .map(|rb| *rb.position() * *local)
            .or(Some(*c.position())),
        _ => Some(*c.position()),
    }
}

impl SimCell {
    /// The scene model the simulated cameras render: a mesh per collider (in the order
    /// [`unibidex_hal::BimanualFollower::scene_state`] poses them, at most
    /// [`MAX_SCENE_BODIES`]) plus the floor, table legs and arm pedestals.
    pub fn scene_model(&self) -> SceneModel {
        let mut model = SceneModel {
            background: BACKGROUND,
            ..SceneModel::default()
        };
        for (i, &h) in self.scene_order.iter().enumerate() {
            if i >= MAX_SCENE_BODIES {
                tracing::warn!(
                    colliders = self.scene_order.len(),
                    "scene model: colliders past {MAX_SCENE_BODIES} are not drawn"
                );
                break;
            }
            let Some(c) = self.world.colliders.get(h) else {
                model.bodies.push(Mesh::cuboid([0.0; 3], [0; 3]));
                model.labels.push("missing".into());
                continue;
            };
            let tag = Tag::decode(c.user_data);
            let side = |a: u8| if a == 0 { "left" } else { "right" };
            let (label, color) = match tag {
                Some(t) => match t.kind {
                    TagKind::Table => ("table".to_string(), TABLE_COLOR),
                    TagKind::ArmLink if t.index as usize > DOF => {
                        (format!("{} gripper", side(t.arm)), GRIPPER_COLOR)
                    }
                    TagKind::ArmLink => (format!("{} link {}", side(t.arm), t.index), LINK_COLOR),
                    TagKind::Finger => {
                        (format!("{} finger {}", side(t.arm), t.index), FINGER_COLOR)
                    }
                    TagKind::Object => {
                        let name = self
                            .objects()
                            .nth(t.index as usize)
                            .map(|(_, o)| o.spec.name.as_str())
                            .unwrap_or("");
                        (
                            format!("object {} {name}", t.index),
                            object_color(t.index, name),
                        )
                    }
                },
                None => ("untagged".to_string(), LINK_COLOR),
            };
            let mesh = shape_mesh(c.shared_shape(), color).unwrap_or_else(|| {
                tracing::warn!(body = %label, shape = ?c.shape().shape_type(), "scene model: shape not drawn");
                Mesh {
                    positions: Vec::new(),
                    triangles: Vec::new(),
                    color,
                    closed: true,
                }
            });
            model.bodies.push(mesh);
            model.labels.push(label);
        }
        model.statics = self.static_meshes();
        tracing::debug!(
            bodies = model.bodies.len(),
            triangles = model.triangle_count(),
            "scene model built"
        );
        model
    }

    /// Floor, table legs and arm pedestals, in the world frame.
    fn static_meshes(&self) -> Vec<Mesh> {
        let t = &self.cfg.table;
        let top = t.height as f32;
        let floor = (t.height - FLOOR_BELOW_TABLE) as f32;
        let mut out = vec![Mesh::rectangle(
            [-6.0, 6.0],
            [-6.0, 6.0],
            floor,
            FLOOR_COLOR,
        )];
        let bx = |lo: [f32; 3], hi: [f32; 3]| {
            let mut m = Mesh::cuboid(
                [
                    0.5 * (hi[0] - lo[0]),
                    0.5 * (hi[1] - lo[1]),
                    0.5 * (hi[2] - lo[2]),
                ],
                STAND_COLOR,
            );
            for p in &mut m.positions {
                for k in 0..3 {
                    p[k] += 0.5 * (lo[k] + hi[k]);
                }
            }
            m
        };
        if t.enabled {
            let (x0, x1, y0, y1) = (t.x[0] as f32, t.x[1] as f32, t.y[0] as f32, t.y[1] as f32);
            let leg = 0.025;
            let under = top - 0.05;
            for (x, y) in [
                (x0 + leg, y0 + leg),
                (x0 + leg, y1 - leg),
                (x1 - leg, y0 + leg),
                (x1 - leg, y1 - leg),
            ] {
                out.push(bx([x - leg, y - leg, floor], [x + leg, y + leg, under]));
            }
        }
        for arm in Arm::BOTH {
            let p = self.cfg.mounts.get(arm).position.map(|v| v as f32);
            if p[2] > floor + 0.01 {
                let half = 0.09;
                out.push(bx(
                    [p[0] - half, p[1] - half, floor],
                    [p[0] + half, p[1] + half, p[2]],
                ));
            }
        }
        out
    }
}

/// Fills `out` with the collider world poses in scene-model order, the flange poses, the cell's
/// time and tick count. Allocation-free.
pub(crate) fn fill_scene_state(cell: &SimCell, out: &mut SceneState) {
    let mut n = 0usize;
    for (slot, &h) in out.poses.iter_mut().zip(&cell.scene_order) {
        *slot = collider_pose(cell, h)
            .map(|p| scene_pose(&p))
            .unwrap_or(ScenePose::IDENTITY);
        n += 1;
    }
    out.len = n as u16;
    for arm in Arm::BOTH {
        let h = cell.arms[arm].links[DOF - 1];
        out.flanges[arm] = cell
            .world
            .bodies
            .get(h)
            .map(|rb| scene_pose(rb.position()))
            .unwrap_or(ScenePose::IDENTITY);
    }
    out.stamp = cell.now();
    out.tick = cell.counters().ticks;
}
