//! Rigid objects the evaluation places in the cell: items (dynamic) and fixtures (fixed).

use serde::{Deserialize, Serialize};
use unibidex_core::Pose;

/// A primitive shape, in the object's own frame (centred at its origin).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// A box with the given half extents along x, y, z, m.
    Box {
        /// Half extents, m.
        half_extents: [f64; 3],
    },
    /// A cylinder whose axis is the object's z axis.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half of the height along z, m.
        half_height: f64,
    },
    /// A sphere.
    Ball {
        /// Radius, m.
        radius: f64,
    },
}

impl Shape {
    /// `true` when every dimension is finite and positive.
    pub fn is_valid(&self) -> bool {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        match *self {
            Shape::Box { half_extents } => half_extents.iter().all(|&v| ok(v)),
            Shape::Cylinder {
                radius,
                half_height,
            } => ok(radius) && ok(half_height),
            Shape::Ball { radius } => ok(radius),
        }
    }

    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Box { half_extents: h } => 8.0 * h[0] * h[1] * h[2],
            Shape::Cylinder {
                radius,
                half_height,
            } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
            Shape::Ball { radius } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
        }
    }
}

/// One shape of an object, placed in the object's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// The shape.
    pub shape: Shape,
    /// Where the shape sits in the object's frame.
    pub pose: Pose,
}

/// What to add to the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectSpec {
    /// A name for reports (not required to be unique).
    pub name: String,
    /// The object's shapes (one or more; a shelf or a bag is several boxes of one fixed object).
    pub parts: Vec<Part>,
    /// Initial pose in the world.
    pub pose: Pose,
    /// Total mass, kg (ignored for fixed objects); spread over the parts by volume.
    pub mass: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// `true` for fixtures that never move by themselves (shelves, racks, bag walls).
    pub fixed: bool,
}

impl ObjectSpec {
    /// A dynamic single-shape item.
    pub fn item(name: &str, shape: Shape, pose: Pose, mass: f64, friction: f64) -> Self {
        Self {
            name: name.to_owned(),
            parts: vec![Part {
                shape,
                pose: Pose::identity(),
            }],
            pose,
            mass,
            friction,
            fixed: false,
        }
    }

    /// A fixed fixture made of several parts.
    pub fn fixture(name: &str, parts: Vec<Part>, pose: Pose, friction: f64) -> Self {
        Self {
            name: name.to_owned(),
            parts,
            pose,
            mass: 0.0,
            friction,
            fixed: true,
        }
    }

    /// A dynamic single box.
    pub fn cuboid(name: &str, half_extents: [f64; 3], pose: Pose, mass: f64) -> Self {
        Self::item(name, Shape::Box { half_extents }, pose, mass, 0.8)
    }
}

/// A handle to an object of one [`crate::SimCell`] (its index in insertion order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ObjectHandle(pub u32);

/// What the cell knows about one object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectInfo {
    /// The spec it was created from.
    pub spec: ObjectSpec,
}
