//! The one-time description of what the page draws: a mesh per posed body (in the order of
//! [`unibidex_core::SceneState::poses`]), meshes fixed in the world, the arm bases and the
//! inter-arm distance thresholds. The page fetches it once (`/scene.json`); afterwards only poses
//! and state travel.

use serde::Serialize;
use unibidex_camera::render::{Mesh, SceneModel};
use unibidex_core::{Arm, Bimanual, Pose, ScenePose};

/// What a posed body is, for the page's colouring and highlighting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    /// The table top.
    Table,
    /// An arm link.
    Link,
    /// A gripper body.
    Gripper,
    /// A gripper finger.
    Finger,
    /// An item or a fixture part.
    Object,
    /// Anything else.
    Other,
}

/// One mesh: flat vertex positions (m, 3 per vertex) and triangle indices (3 per triangle).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshDesc {
    /// Vertex positions, m, `[x0, y0, z0, x1, …]`, in the body's frame (world for statics).
    pub positions: Vec<f32>,
    /// Triangle indices into the vertices.
    pub indices: Vec<u32>,
    /// Base colour, `RGB8`.
    pub color: [u8; 3],
}

/// One posed body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BodyDesc {
    /// What it is, as the cell names it (`left link 3`, `object 0 red_cube`).
    pub label: String,
    /// Its kind.
    pub kind: BodyKind,
    /// The arm it belongs to, if any.
    pub arm: Option<Arm>,
    /// Its geometry in its own frame.
    pub mesh: MeshDesc,
}

/// Everything the page draws that does not change during a session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneDesc {
    /// Posed bodies, in the order of the state's poses.
    pub bodies: Vec<BodyDesc>,
    /// Meshes fixed in the world frame (floor, table legs, pedestals).
    pub statics: Vec<MeshDesc>,
    /// Background colour, `RGB8`.
    pub background: [u8; 3],
    /// World pose of each arm's base: `[x, y, z, qx, qy, qz, qw]`.
    pub bases: Bimanual<[f32; 7]>,
    /// Below this inter-arm capsule distance motion toward each other is slowed, m.
    pub inter_arm_slow_m: f64,
    /// At this inter-arm capsule distance motion toward each other is stopped, m.
    pub inter_arm_stop_m: f64,
    /// A line about the session for the page's header (controller, modality, input).
    pub title: String,
    /// Radius of the link capsules the inter-arm distance uses, m (the page draws the capsule
    /// chain with it for followers without cell geometry).
    pub link_radius_m: f64,
    /// The session's Q_ref pairs, drawn as ghost arms when a pair is the nearest
    /// ([`crate::Snapshot::qref_index`]).
    pub qref: Vec<QrefGhost>,
}

/// One Q_ref pair as the page draws it: both arms' capsule chains at the pair's joints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QrefGhost {
    /// The pair's name in its Q_ref file.
    pub name: String,
    /// Per arm, world positions of joint origins 1–7 and of the tool, m (the base is
    /// [`SceneDesc::bases`]).
    pub chain: Bimanual<[[f32; 3]; 8]>,
}

/// Rounds to 0.1 mm, which keeps the JSON short without visible loss.
fn round(v: f32) -> f32 {
    if v.is_finite() {
        (v * 1e4).round() / 1e4
    } else {
        0.0
    }
}

impl MeshDesc {
    /// The description of a rendering mesh.
    pub fn from_mesh(m: &Mesh) -> Self {
        Self {
            positions: m.positions.iter().flatten().map(|&v| round(v)).collect(),
            indices: m.triangles.iter().flatten().copied().collect(),
            color: m.color,
        }
    }
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose.
pub fn pose7(p: &Pose) -> [f32; 7] {
    let s = ScenePose::from_pose(p);
    [s.t[0], s.t[1], s.t[2], s.q[0], s.q[1], s.q[2], s.q[3]]
}

/// The kind and arm a cell label names (`left link 3`, `right gripper`, `left finger 1`,
/// `table`, `object 2 name`).
pub fn classify(label: &str) -> (BodyKind, Option<Arm>) {
    let mut words = label.split_whitespace();
    let first = words.next().unwrap_or("");
    let arm = match first {
        "left" => Some(Arm::Left),
        "right" => Some(Arm::Right),
        _ => None,
    };
    let kind = match (arm, first, words.next()) {
        (Some(_), _, Some("link")) => BodyKind::Link,
        (Some(_), _, Some("gripper")) => BodyKind::Gripper,
        (Some(_), _, Some("finger")) => BodyKind::Finger,
        (None, "table", _) => BodyKind::Table,
        (None, "object", _) => BodyKind::Object,
        _ => BodyKind::Other,
    };
    (kind, arm)
}

impl SceneDesc {
    /// A description with no cell geometry (a follower without a scene model): the page then
    /// draws the targets, the tool frames and the state only.
    pub fn empty(bases: Bimanual<Pose>, slow_m: f64, stop_m: f64) -> Self {
        Self {
            bodies: Vec::new(),
            statics: Vec::new(),
            background: [186, 198, 212],
            bases: Bimanual::new(pose7(&bases.left), pose7(&bases.right)),
            inter_arm_slow_m: slow_m,
            inter_arm_stop_m: stop_m,
            title: String::new(),
            link_radius_m: 0.05,
            qref: Vec::new(),
        }
    }

    /// The description of a cell's scene model (the one its simulated cameras render).
    pub fn from_model(model: &SceneModel, bases: Bimanual<Pose>, slow_m: f64, stop_m: f64) -> Self {
        let mut d = Self::empty(bases, slow_m, stop_m);
        d.background = model.background;
        d.bodies = model
            .bodies
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let label = model.labels.get(i).cloned().unwrap_or_default();
                let (kind, arm) = classify(&label);
                BodyDesc {
                    label,
                    kind,
                    arm,
                    mesh: MeshDesc::from_mesh(m),
                }
            })
            .collect();
        d.statics = model.statics.iter().map(MeshDesc::from_mesh).collect();
        d
    }

    /// Sets the capsule radius of the links, m.
    pub fn with_link_radius(mut self, r: f64) -> Self {
        self.link_radius_m = r;
        self
    }

    /// Adds the Q_ref pairs (name, both arms' joints in rad) as ghosts: their capsule chains by
    /// forward kinematics of `model` on the arms' world `bases`. Fails if the model has not 7
    /// joints.
    pub fn with_qref(
        mut self,
        model: &unibidex_model::Model,
        bases: &Bimanual<Pose>,
        pairs: &[(String, Bimanual<[f64; unibidex_core::DOF]>)],
    ) -> Result<Self, crate::ViewError> {
        let mut data = unibidex_model::Data::<{ unibidex_core::DOF }>::new(model)
            .map_err(|e| crate::ViewError::Config(format!("robot model: {e}")))?;
        self.qref = pairs
            .iter()
            .map(|(name, q)| QrefGhost {
                name: name.clone(),
                chain: Bimanual::from_fn(|arm| {
                    crate::kinematics::kinematics(model, &mut data, &q[arm]);
                    crate::kinematics::chain_points(&data, &bases[arm])
                }),
            })
            .collect();
        Ok(self)
    }

    /// Sets the header line.
    pub fn with_title(mut self, title: impl Into<String>) -> Self {
        self.title = title.into();
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_classify() {
        assert_eq!(classify("left link 3"), (BodyKind::Link, Some(Arm::Left)));
        assert_eq!(
            classify("right gripper"),
            (BodyKind::Gripper, Some(Arm::Right))
        );
        assert_eq!(
            classify("left finger 1"),
            (BodyKind::Finger, Some(Arm::Left))
        );
        assert_eq!(classify("table"), (BodyKind::Table, None));
        assert_eq!(classify("object 2 red_cube"), (BodyKind::Object, None));
        assert_eq!(classify(""), (BodyKind::Other, None));
    }

    #[test]
    fn mesh_is_flattened_and_rounded() {
        let m = Mesh::cuboid([0.123456, 0.5, 0.25], [1, 2, 3]);
        let d = MeshDesc::from_mesh(&m);
        assert_eq!(d.positions.len(), m.positions.len() * 3);
        assert_eq!(d.indices.len(), m.triangles.len() * 3);
        assert!(
            d.positions
                .iter()
                .all(|v| (v * 1e4 - (v * 1e4).round()).abs() < 1e-2)
        );
    }

    #[test]
    fn qref_ghosts_are_chains_on_the_bases() {
        let model = unibidex_model::Model::xarm7(&unibidex_model::Xarm7Options::default());
        let bases = Bimanual::new(
            Pose::translation(0.0, 0.3, 0.0),
            Pose::translation(0.0, -0.3, 0.0),
        );
        let pairs = vec![(
            "ready".to_string(),
            Bimanual::splat([0.0; unibidex_core::DOF]),
        )];
        let d = SceneDesc::empty(bases, 0.1, 0.02)
            .with_qref(&model, &bases, &pairs)
            .expect("ghosts");
        assert_eq!(d.qref.len(), 1);
        let g = &d.qref[0];
        assert_eq!(g.name, "ready");
        assert!(
            (g.chain.left[0][1] - 0.3).abs() < 1e-4,
            "joint 1 on the left base"
        );
        assert!(
            (g.chain.right[0][1] + 0.3).abs() < 1e-4,
            "joint 1 on the right base"
        );
        let json = serde_json::to_value(&d).expect("json");
        assert_eq!(
            json["qref"][0]["chain"]["left"].as_array().map(Vec::len),
            Some(8)
        );
    }
}
