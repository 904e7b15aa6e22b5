//! The pose state of a simulated scene at one instant, as the control thread hands it to the
//! simulated cameras: a fixed-size `Copy` value, so handing it over never allocates.
//!
//! A scene's geometry (meshes, colours) is described once, when the cameras start; per frame only
//! the world pose of each body travels, in the same order as the geometry's bodies.

use crate::{Bimanual, Nanos, Pose};

/// Most bodies a [`SceneState`] carries (arm links, grippers, table, items, fixture parts).
pub const MAX_SCENE_BODIES: usize = 128;

/// A rigid pose in single precision: translation (m) and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ScenePose {
    /// Translation, m.
    pub t: [f32; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub q: [f32; 4],
}

impl ScenePose {
    /// The identity pose.
    pub const IDENTITY: ScenePose = ScenePose {
        t: [0.0; 3],
        q: [0.0, 0.0, 0.0, 1.0],
    };

    /// The pose of a double-precision [`Pose`].
    pub fn from_pose(p: &Pose) -> Self {
        let t = &p.translation.vector;
        let q = p.rotation.quaternion();
        Self {
            t: [t.x as f32, t.y as f32, t.z as f32],
            q: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        }
    }

    /// Back to a double-precision [`Pose`] (the quaternion renormalised).
    pub fn to_pose(&self) -> Pose {
        let q = nalgebra::Quaternion::new(
            f64::from(self.q[3]),
            f64::from(self.q[0]),
            f64::from(self.q[1]),
            f64::from(self.q[2]),
        );
        Pose::from_parts(
            nalgebra::Translation3::new(
                f64::from(self.t[0]),
                f64::from(self.t[1]),
                f64::from(self.t[2]),
            ),
            nalgebra::UnitQuaternion::from_quaternion(q),
        )
    }
}

/// The world poses of a scene's bodies at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneState {
    /// The control-loop instant this state is of.
    pub stamp: Nanos,
    /// The control tick this state is of.
    pub tick: u64,
    /// Number of valid entries in `poses`.
    pub len: u16,
    /// World pose of each body, in the order of the scene's geometry.
    pub poses: [ScenePose; MAX_SCENE_BODIES],
    /// World pose of each arm's flange (where wrist cameras are mounted).
    pub flanges: Bimanual<ScenePose>,
}

impl Default for SceneState {
    fn default() -> Self {
        Self {
            stamp: Nanos(0),
            tick: 0,
            len: 0,
            poses: [ScenePose::IDENTITY; MAX_SCENE_BODIES],
            flanges: Bimanual::new(ScenePose::IDENTITY, ScenePose::IDENTITY),
        }
    }
}

impl SceneState {
    /// The valid body poses.
    pub fn bodies(&self) -> &[ScenePose] {
        &self.poses[..usize::from(self.len).min(MAX_SCENE_BODIES)]
    }
}
