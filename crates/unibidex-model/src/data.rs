//! Per-arm scratch and results that the algorithms fill in place.

use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Vector3};

use crate::error::ModelError;
use crate::model::Model;
use crate::spatial::{BodyInertia, Force, Motion};

/// Results and scratch of the algorithms for a model with `N` movable joints.
///
/// Everything is allocated in [`Data::new`]; the algorithms only write into it.
#[derive(Debug, Clone)]
pub struct Data<const N: usize> {
    /// Base pose of each movable joint frame, after its own motion.
    pub joint_frames: [Isometry3<f64>; N],
    /// Base pose of the tip frame.
    pub tip: Isometry3<f64>,
    /// Geometric Jacobian of the tip: base axes, linear rows first, velocity of the tip origin.
    pub jacobian: SMatrix<f64, 6, N>,
    /// Gravity torque g(q) (N·m or N).
    pub gravity: SVector<f64, N>,
    /// Joint-space mass matrix M(q).
    pub mass: SMatrix<f64, N, N>,
    /// Inverse-dynamics torque `M(q) q̈ + C(q, q̇) q̇ + g(q)` (see [`crate::rnea`]).
    pub tau: SVector<f64, N>,
    /// Coriolis matrix `C(q, q̇)`, with `Ṁ = C + Cᵀ` (see [`crate::coriolis_matrix`]).
    pub coriolis: SMatrix<f64, N, N>,
    /// Generalised momentum `M(q) q̇` (see [`crate::momentum_terms`]).
    pub momentum: SVector<f64, N>,
    /// `C(q, q̇)ᵀ q̇` (see [`crate::momentum_terms`]).
    pub coriolis_t_v: SVector<f64, N>,
    /// Base pose of every link frame, in the order of [`Model::frames`].
    pub(crate) link_frames: Vec<Isometry3<f64>>,
    /// Joint axes in base axes.
    pub(crate) axes: [Vector3<f64>; N],
    /// Composite mass of bodies `i..`.
    pub(crate) sub_mass: [f64; N],
    /// Composite first moment `Σ m c` (base frame) of bodies `i..`.
    pub(crate) sub_moment: [Vector3<f64>; N],
    /// Composite rotational inertia about the base origin of bodies `i..`.
    pub(crate) sub_inertia: [Matrix3<f64>; N],
    /// Spatial inertia of each body about the base origin.
    pub(crate) body_inertia: [BodyInertia; N],
    /// Motion axis `Sᵢ` of each joint.
    pub(crate) subspace: [Motion; N],
    /// `Ṡᵢ = Vᵢ ×ₘ Sᵢ`.
    pub(crate) subspace_dot: [Motion; N],
    /// Spatial velocity `Vᵢ` of each body.
    pub(crate) velocity: [Motion; N],
    /// Net spatial force on each body (RNEA).
    pub(crate) force: [Force; N],
}

impl<const N: usize> Data<N> {
    /// Allocates data for `model`; fails with [`ModelError::DofMismatch`] if `model.dof() != N`.
    pub fn new(model: &Model) -> Result<Self, ModelError> {
        if model.dof() != N {
            return Err(ModelError::DofMismatch {
                model: model.dof(),
                data: N,
            });
        }
        Ok(Self {
            joint_frames: [Isometry3::identity(); N],
            tip: Isometry3::identity(),
            jacobian: SMatrix::zeros(),
            gravity: SVector::zeros(),
            mass: SMatrix::zeros(),
            link_frames: vec![Isometry3::identity(); model.frames().len()],
            axes: [Vector3::zeros(); N],
            sub_mass: [0.0; N],
            sub_moment: [Vector3::zeros(); N],
            sub_inertia: [Matrix3::zeros(); N],
            tau: SVector::zeros(),
            coriolis: SMatrix::zeros(),
            momentum: SVector::zeros(),
            coriolis_t_v: SVector::zeros(),
            body_inertia: [BodyInertia::ZERO; N],
            subspace: [Motion::ZERO; N],
            subspace_dot: [Motion::ZERO; N],
            velocity: [Motion::ZERO; N],
            force: [Force::ZERO; N],
        })
    }

    /// Base pose of link frame `index` (see [`Model::frames`]) as of the last
    /// [`crate::forward_kinematics`]. An index past the end gives the identity.
    pub fn link_frame(&self, index: usize) -> &Isometry3<f64> {
        const IDENTITY: Isometry3<f64> = Isometry3 {
            rotation: nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                1.0, 0.0, 0.0, 0.0,
            )),
            translation: nalgebra::Translation3::new(0.0, 0.0, 0.0),
        };
        self.link_frames.get(index).unwrap_or(&IDENTITY)
    }

    /// Base poses of all link frames, in the order of [`Model::frames`].
    pub fn link_frames(&self) -> &[Isometry3<f64>] {
        &self.link_frames
    }

    /// Joint axes in base axes, as of the last forward kinematics.
    pub fn joint_axes(&self) -> &[Vector3<f64>; N] {
        &self.axes
    }
}
