//! Rigid-body inertial parameters and how they combine.

use nalgebra::{Isometry3, Matrix3, Vector3};

/// Inertial parameters of a rigid body, expressed in some reference frame `F`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass in kg.
    pub mass: f64,
    /// Centre of mass in `F`, in metres.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the axes of `F`, in kg·m².
    pub inertia: Matrix3<f64>,
}

impl Inertia {
    /// A massless body.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// `true` when both the mass and the rotational inertia are exactly zero.
    pub fn is_zero(&self) -> bool {
        self.mass == 0.0 && self.inertia.iter().all(|v| *v == 0.0)
    }

    /// The same body expressed in frame `G`, given `g_from_f`.
    pub fn transformed(&self, g_from_f: &Isometry3<f64>) -> Self {
        let r = g_from_f.rotation.to_rotation_matrix();
        let r = r.matrix();
        Self {
            mass: self.mass,
            com: g_from_f
                .transform_point(&nalgebra::Point3::from(self.com))
                .coords,
            inertia: symmetrised(&(r * self.inertia * r.transpose())),
        }
    }

    /// The union of two rigid bodies expressed in the same frame.
    pub fn combined(&self, other: &Inertia) -> Self {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Self {
                mass,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let inertia = self.inertia
            + parallel_axis(self.mass, &(self.com - com))
            + other.inertia
            + parallel_axis(other.mass, &(other.com - com));
        Self { mass, com, inertia }
    }
}

/// `m (|d|² E − d dᵀ)`: inertia of a point mass `m` at offset `d`.
pub(crate) fn parallel_axis(m: f64, d: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m
}

/// `(A + Aᵀ) / 2`.
pub(crate) fn symmetrised(a: &Matrix3<f64>) -> Matrix3<f64> {
    (a + a.transpose()) * 0.5
}
