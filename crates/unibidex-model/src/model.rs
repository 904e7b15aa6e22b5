//! The immutable robot model: a serial chain of movable joints, with fixed joints folded into the
//! joint placements and the link inertias.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Location, ModelError};
use crate::inertia::Inertia;

/// Kind of a movable joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with position limits.
    Revolute,
    /// Rotation about the axis, without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

impl JointKind {
    /// The URDF `type` attribute of this kind.
    pub fn urdf_name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }

    /// `true` for revolute and continuous joints.
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// One movable joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    /// Joint name (URDF `name`).
    pub name: String,
    /// Kind of motion.
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Lower position limit (rad or m); `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit (rad or m); `+inf` for continuous joints.
    pub upper: f64,
    /// Velocity limit (rad/s or m/s); `+inf` when not given.
    pub velocity: f64,
    /// Effort limit (N·m or N); `+inf` when not given.
    pub effort: f64,
    /// Name of the link the joint is attached to.
    pub parent_link: String,
    /// Name of the link the joint moves.
    pub child_link: String,
    /// Pose of this joint's frame (at q = 0) in the previous movable joint's frame (or the base).
    pub placement: Isometry3<f64>,
}

/// One link frame of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInfo {
    /// Link name.
    pub name: String,
    /// Movable joint whose frame this link is rigidly attached to (`None`: the base).
    pub parent_joint: Option<usize>,
    /// Pose of the link in that joint's frame (or in the base).
    pub offset: Isometry3<f64>,
    /// Index (in [`crate::Model::frames`]) of the parent link; `None` for the root.
    pub parent_link: Option<usize>,
    /// Name of the URDF joint from the parent link; `None` for the root.
    pub joint_name: Option<String>,
    /// Joint origin `xyz` relative to the parent link.
    pub origin_xyz: Vector3<f64>,
    /// Joint origin `rpy` relative to the parent link.
    pub origin_rpy: Vector3<f64>,
    /// Index of the movable joint connecting it to its parent link; `None` if fixed or root.
    pub movable: Option<usize>,
    /// The link's own inertial parameters in the link frame, if any.
    pub inertial: Option<Inertia>,
}

/// Per-joint constants of the hot path, precomputed at load time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ChainJoint {
    pub rot: UnitQuaternion<f64>,
    /// The fixed rotation is one about the parent's x axis (its quaternion has zero `j`, `k`):
    /// the common URDF `rpy="±π/2 0 0"`, composed with half the products.
    pub rot_about_x: bool,
    pub trans: Vector3<f64>,
    /// The fixed translation is zero (the joint sits at its parent's origin).
    pub trans_zero: bool,
    pub axis: Vector3<f64>,
    /// The axis is exactly local +z (the fast path).
    pub z_axis: bool,
    pub prismatic: bool,
    pub mass: f64,
    /// `mass · com` in the joint frame.
    pub first_moment: Vector3<f64>,
    /// Centre of mass in the joint frame.
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, joint-frame axes.
    pub inertia: Matrix3<f64>,
}

/// An immutable robot model.
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) joints: Vec<JointInfo>,
    pub(crate) frames: Vec<FrameInfo>,
    pub(crate) bodies: Vec<Inertia>,
    pub(crate) chain: Vec<ChainJoint>,
    pub(crate) tip_frame: usize,
    pub(crate) gravity: Vector3<f64>,
}

/// Standard gravity along −z of the base.
pub const DEFAULT_GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

impl Model {
    /// Robot name (URDF `<robot name>`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of movable joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The movable joints, base to tip.
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    /// Every link frame kept in the model, parents before children.
    pub fn frames(&self) -> &[FrameInfo] {
        &self.frames
    }

    /// Index of a frame by link name.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// Index of the tip frame in [`Model::frames`].
    pub fn tip_frame(&self) -> usize {
        self.tip_frame
    }

    /// The tip link's name.
    pub fn tip_name(&self) -> &str {
        self.frames
            .get(self.tip_frame)
            .map(|f| f.name.as_str())
            .unwrap_or("")
    }

    /// Composite inertia moved by each movable joint, in that joint's frame (fixed links folded in).
    pub fn bodies(&self) -> &[Inertia] {
        &self.bodies
    }

    /// Total mass of the moving links in kg.
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Gravity vector in the base frame (m/s²).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Sets the gravity vector in the base frame; the default is `(0, 0, −9.81)`.
    pub fn set_gravity(&mut self, g: Vector3<f64>) {
        self.gravity = g;
    }

    /// Returns the same model with another tip link (any frame of the model).
    pub fn with_tip(mut self, tip: &str) -> Result<Self, ModelError> {
        self.tip_frame = self
            .frame_index(tip)
            .ok_or_else(|| ModelError::UnknownTip(tip.to_string()))?;
        Ok(self)
    }

    /// The same model carrying a rigid payload (a tool, a held object) on the body of the last
    /// movable joint, e.g. the xArm-7's flange. `payload` is expressed in that joint's frame (for
    /// the xArm-7, the flange frame `link7`). The payload joins every dynamics algorithm (gravity,
    /// mass matrix, Coriolis terms) and is written to URDF as link `name`, fixed to that body.
    pub fn with_payload(mut self, name: &str, payload: &Inertia) -> Result<Self, ModelError> {
        let finite = payload.mass.is_finite()
            && payload.com.iter().all(|v| v.is_finite())
            && payload.inertia.iter().all(|v| v.is_finite());
        if !finite || payload.mass < 0.0 {
            return Err(ModelError::InvalidPayload(
                "mass, centre of mass and inertia must be finite, the mass not negative",
            ));
        }
        let last = self
            .joints
            .len()
            .checked_sub(1)
            .ok_or(ModelError::InvalidPayload("the model has no movable joint"))?;
        if self.frame_index(name).is_some() {
            return Err(ModelError::DuplicateName {
                kind: "link",
                name: name.to_string(),
                at: Location::default(),
            });
        }
        let parent = self
            .frames
            .iter()
            .position(|f| f.movable == Some(last))
            .ok_or(ModelError::InvalidPayload("the last joint has no link"))?;
        self.frames.push(FrameInfo {
            name: name.to_string(),
            parent_joint: Some(last),
            offset: Isometry3::identity(),
            parent_link: Some(parent),
            joint_name: Some(format!("{name}_fix")),
            origin_xyz: Vector3::zeros(),
            origin_rpy: Vector3::zeros(),
            movable: None,
            inertial: Some(*payload),
        });
        let body = self.bodies[last].combined(payload);
        self.bodies[last] = body;
        let c = &mut self.chain[last];
        c.mass = body.mass;
        c.first_moment = body.com * body.mass;
        c.com = body.com;
        c.inertia = body.inertia;
        Ok(self)
    }

    /// Checks that the inertias make the mass matrix well defined: every joint must move some mass
    /// or rotational inertia.
    pub fn check_dynamics(&self) -> Result<(), ModelError> {
        let mut acc = Inertia::zero();
        for (i, body) in self.bodies.iter().enumerate().rev() {
            // Composite of bodies i.. expressed loosely: only zero-ness matters here.
            acc = Inertia {
                mass: acc.mass + body.mass,
                com: Vector3::zeros(),
                inertia: acc.inertia + body.inertia,
            };
            let joint = &self.joints[i];
            let missing = match joint.kind {
                JointKind::Prismatic => acc.mass <= 0.0,
                _ => acc.is_zero(),
            };
            if missing {
                return Err(ModelError::MissingInertial {
                    link: joint.child_link.clone(),
                    joint: joint.name.clone(),
                    reason: "the mass matrix would be singular",
                });
            }
        }
        Ok(())
    }
}

/// A link as read from a description, before the chain is extracted.
#[derive(Debug, Clone)]
pub(crate) struct RawLink {
    pub name: String,
    pub inertial: Option<Inertia>,
    pub at: Location,
}

/// Kind of a joint as read from a description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RawKind {
    Fixed,
    Movable(JointKind),
}

/// A joint as read from a description.
#[derive(Debug, Clone)]
pub(crate) struct RawJoint {
    pub name: String,
    pub kind: RawKind,
    pub parent: String,
    pub child: String,
    pub xyz: Vector3<f64>,
    pub rpy: Vector3<f64>,
    /// Unit axis.
    pub axis: Vector3<f64>,
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub effort: f64,
    pub at: Location,
}

/// The pose given by URDF `xyz` and `rpy` (`Rz(yaw)·Ry(pitch)·Rx(roll)`).
pub(crate) fn origin_pose(xyz: &Vector3<f64>, rpy: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*xyz),
        UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
    )
}

/// Builds a model from a tree of links and joints: extracts the chain from the root to `tip`
/// (default: the deepest chain end), keeps the links fixed to it, and folds fixed joints away.
pub(crate) fn build(
    name: String,
    links: Vec<RawLink>,
    joints: Vec<RawJoint>,
    tip: Option<&str>,
) -> Result<Model, ModelError> {
    if links.is_empty() {
        return Err(ModelError::NoLinks);
    }
    let mut link_index: HashMap<&str, usize> = HashMap::with_capacity(links.len());
    for (i, l) in links.iter().enumerate() {
        if link_index.insert(l.name.as_str(), i).is_some() {
            return Err(ModelError::DuplicateName {
                kind: "link",
                name: l.name.clone(),
                at: l.at,
            });
        }
    }
    let mut joint_names: HashMap<&str, usize> = HashMap::with_capacity(joints.len());
    // parent_of[link] = joint index; children[link] = joint indices.
    let mut parent_of: Vec<Option<usize>> = vec![None; links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    let mut endpoints = Vec::with_capacity(joints.len());
    for (j, joint) in joints.iter().enumerate() {
        if joint_names.insert(joint.name.as_str(), j).is_some() {
            return Err(ModelError::DuplicateName {
                kind: "joint",
                name: joint.name.clone(),
                at: joint.at,
            });
        }
        let lookup = |link: &str| {
            link_index
                .get(link)
                .copied()
                .ok_or_else(|| ModelError::UnknownLink {
                    joint: joint.name.clone(),
                    link: link.to_string(),
                    at: joint.at,
                })
        };
        let p = lookup(&joint.parent)?;
        let c = lookup(&joint.child)?;
        if parent_of[c].is_some() || p == c {
            return Err(ModelError::Loop {
                link: joint.child.clone(),
                joint: joint.name.clone(),
                at: joint.at,
            });
        }
        parent_of[c] = Some(j);
        children[p].push(j);
        endpoints.push((p, c));
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|&l| parent_of[l].is_none())
        .collect();
    let root = match roots.as_slice() {
        [] => return Err(ModelError::NoRoot),
        [r] => *r,
        _ => {
            return Err(ModelError::SeveralRoots(
                roots.iter().map(|&r| links[r].name.clone()).collect(),
            ));
        }
    };
    // Depth-first walk from the root: movable depth of each link, and reachability.
    let mut depth: Vec<Option<usize>> = vec![None; links.len()];
    depth[root] = Some(0);
    let mut stack = vec![root];
    let mut order = Vec::with_capacity(links.len());
    while let Some(l) = stack.pop() {
        order.push(l);
        let d = depth[l].unwrap_or(0);
        for &j in children[l].iter().rev() {
            let c = endpoints[j].1;
            let step = usize::from(joints[j].kind != RawKind::Fixed);
            depth[c] = Some(d + step);
            stack.push(c);
        }
    }
    if let Some(l) = (0..links.len()).find(|&l| depth[l].is_none()) {
        let (joint, at) = parent_of[l]
            .map(|j| (joints[j].name.clone(), joints[j].at))
            .unwrap_or_default();
        return Err(ModelError::Loop {
            link: links[l].name.clone(),
            joint,
            at,
        });
    }
    let tip_link = match tip {
        Some(t) => *link_index
            .get(t)
            .ok_or_else(|| ModelError::UnknownTip(t.to_string()))?,
        None => {
            let leaves: Vec<usize> = order
                .iter()
                .copied()
                .filter(|&l| children[l].is_empty())
                .collect();
            let best = leaves.iter().filter_map(|&l| depth[l]).max().unwrap_or(0);
            let deepest: Vec<usize> = leaves
                .into_iter()
                .filter(|&l| depth[l] == Some(best))
                .collect();
            match deepest.as_slice() {
                [l] => *l,
                _ => {
                    return Err(ModelError::AmbiguousTip(
                        deepest.iter().map(|&l| links[l].name.clone()).collect(),
                    ));
                }
            }
        }
    };
    // Path from the root to the tip.
    let mut path = vec![tip_link];
    let mut cur = tip_link;
    while let Some(j) = parent_of[cur] {
        cur = endpoints[j].0;
        path.push(cur);
    }
    path.reverse();
    let on_path: Vec<bool> = {
        let mut v = vec![false; links.len()];
        for &l in &path {
            v[l] = true;
        }
        v
    };

    // Keep the path and, recursively, every link fixed to a kept link. Walk in depth-first order so
    // parents come first.
    let mut kept = vec![false; links.len()];
    let mut frames: Vec<FrameInfo> = Vec::new();
    let mut frame_of: Vec<Option<usize>> = vec![None; links.len()];
    let mut movable_joints: Vec<JointInfo> = Vec::new();
    let mut dropped: Vec<&str> = Vec::new();
    for &l in &order {
        let link = &links[l];
        let (parent_frame, joint) = match parent_of[l] {
            None => (None, None),
            Some(j) => {
                let p = endpoints[j].0;
                if !kept[p] {
                    continue;
                }
                let joint = &joints[j];
                let keep = on_path[l] || joint.kind == RawKind::Fixed;
                if !keep {
                    dropped.push(link.name.as_str());
                    continue;
                }
                (frame_of[p], Some(joint))
            }
        };
        kept[l] = true;
        let (parent_joint, offset, movable, xyz, rpy) = match (parent_frame, joint) {
            (Some(pf), Some(joint)) => {
                let parent: &FrameInfo = &frames[pf];
                let origin = origin_pose(&joint.xyz, &joint.rpy);
                let placed = parent.offset * origin;
                match joint.kind {
                    RawKind::Fixed => (parent.parent_joint, placed, None, joint.xyz, joint.rpy),
                    RawKind::Movable(kind) => {
                        let idx = movable_joints.len();
                        let (lower, upper) = match kind {
                            JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                            _ => (joint.lower, joint.upper),
                        };
                        movable_joints.push(JointInfo {
                            name: joint.name.clone(),
                            kind,
                            axis: joint.axis,
                            lower,
                            upper,
                            velocity: joint.velocity,
                            effort: joint.effort,
                            parent_link: joint.parent.clone(),
                            child_link: joint.child.clone(),
                            placement: placed,
                        });
                        (
                            Some(idx),
                            Isometry3::identity(),
                            Some(idx),
                            joint.xyz,
                            joint.rpy,
                        )
                    }
                }
            }
            _ => (
                None,
                Isometry3::identity(),
                None,
                Vector3::zeros(),
                Vector3::zeros(),
            ),
        };
        frame_of[l] = Some(frames.len());
        frames.push(FrameInfo {
            name: link.name.clone(),
            parent_joint,
            offset,
            parent_link: parent_frame,
            joint_name: joint.map(|j| j.name.clone()),
            origin_xyz: xyz,
            origin_rpy: rpy,
            movable,
            inertial: link.inertial,
        });
    }
    if !dropped.is_empty() {
        tracing::warn!(
            links = ?dropped,
            "links beyond the chain to the tip are attached by movable joints and are not modelled"
        );
    }
    let mut bodies = vec![Inertia::zero(); movable_joints.len()];
    for f in &frames {
        if let (Some(j), Some(inertial)) = (f.parent_joint, f.inertial.as_ref()) {
            bodies[j] = bodies[j].combined(&inertial.transformed(&f.offset));
        }
    }
    let chain = movable_joints
        .iter()
        .zip(&bodies)
        .map(|(j, b)| ChainJoint {
            rot: j.placement.rotation,
            rot_about_x: j.placement.rotation.j == 0.0 && j.placement.rotation.k == 0.0,
            trans: j.placement.translation.vector,
            trans_zero: j.placement.translation.vector == Vector3::zeros(),
            axis: j.axis,
            z_axis: j.axis == Vector3::z(),
            prismatic: j.kind == JointKind::Prismatic,
            mass: b.mass,
            first_moment: b.com * b.mass,
            com: b.com,
            inertia: b.inertia,
        })
        .collect();
    let tip_frame = frame_of[tip_link].unwrap_or(0);
    Ok(Model {
        name,
        joints: movable_joints,
        frames,
        bodies,
        chain,
        tip_frame,
        gravity: DEFAULT_GRAVITY,
    })
}
