//! Robot model of unibidex: URDF loading, forward kinematics, Jacobians, gravity, inverse dynamics
//! (RNEA), mass matrix (CRBA), Coriolis terms and generalised momentum, SE(3).
//!
//! The layout follows Pinocchio: an immutable [`Model`] (built from URDF or the built-in
//! [`Model::xarm7`]) and a per-arm [`Data`] that holds every result and scratch buffer, allocated
//! once in [`Data::new`]. The algorithms are free functions that fill a `Data` in place and
//! allocate nothing:
//!
//! ```
//! use unibidex_model::{Data, Model, Xarm7Options, fk_and_jacobian, gravity_torque};
//! let model = Model::xarm7(&Xarm7Options::default());
//! let mut data = Data::<7>::new(&model).unwrap();
//! let q = nalgebra::SVector::<f64, 7>::zeros();
//! fk_and_jacobian(&model, &mut data, &q);
//! assert!((data.tip.translation.vector - nalgebra::Vector3::new(0.206, 0.0, 0.1205)).norm() < 1e-4);
//! let g = gravity_torque(&model, &mut data, &q);
//! assert!((g[1] + 7.390).abs() < 1e-3);
//! ```

mod base;
mod data;
mod dynamics;
mod error;
mod inertia;
mod kinematics;
mod lanes;
mod model;
mod rnea;
pub mod se3;
mod spatial;
pub mod trig;
mod urdf;
mod xarm7;

use std::path::Path;

pub use base::ArmBase;
pub use data::Data;
pub use dynamics::{gravity_torque, mass_matrix};
pub use error::{Location, ModelError};
pub use inertia::Inertia;
pub use kinematics::{
    fk_and_jacobian, forward_kinematics, joint_kinematics_and_jacobian,
    joint_kinematics_and_jacobian_pair,
};
pub use model::{DEFAULT_GRAVITY, FrameInfo, JointInfo, JointKind, Model};
pub use rnea::{coriolis_matrix, momentum_terms, rnea};
pub use xarm7::{
    GRIPPER_BASE_MASS, GRIPPER_COM, GRIPPER_FINGERS_MASS, TCP_OFFSET_Z, Xarm7Options, Xarm7Tip,
    xarm7_tool_pose,
};

impl Model {
    /// Loads a serial chain from URDF text; `tip` defaults to the end of the deepest chain.
    pub fn from_urdf_str(xml: &str, tip: Option<&str>) -> Result<Model, ModelError> {
        urdf::parse(xml, tip)
    }

    /// Loads a serial chain from a URDF file; `tip` defaults to the end of the deepest chain.
    pub fn from_urdf_file(path: &Path, tip: Option<&str>) -> Result<Model, ModelError> {
        let xml = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_urdf_str(&xml, tip)
    }

    /// The model as URDF text: every kept link with its own inertial, every joint.
    pub fn to_urdf(&self) -> String {
        urdf::write(self)
    }
}
