//! Spatial (6-D) motion and force vectors about the base origin, in base axes.
//!
//! Motion vectors are `(ω, v)` with `v` the velocity of the body point at the base origin; force
//! vectors are `(n, f)` with `n` the moment about the base origin. Their pairing is
//! `ω·n + v·f` (power).

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector `(ω, v)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Motion {
    pub w: Vector3<f64>,
    pub v: Vector3<f64>,
}

/// A spatial force vector `(n, f)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Force {
    pub n: Vector3<f64>,
    pub f: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion {
        w: Vector3::new(0.0, 0.0, 0.0),
        v: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `self · s` for a scalar.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            w: self.w * s,
            v: self.v * s,
        }
    }

    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }

    /// Motion cross product `self ×ₘ m`.
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }

    /// Force cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }

    /// The power pairing `self · f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
}

impl Force {
    pub const ZERO: Force = Force {
        n: Vector3::new(0.0, 0.0, 0.0),
        f: Vector3::new(0.0, 0.0, 0.0),
    };

    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }
}

/// A rigid body's spatial inertia about the base origin, in base axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BodyInertia {
    /// Mass.
    pub m: f64,
    /// First moment `m c` (centre of mass `c` in the base frame).
    pub h: Vector3<f64>,
    /// Rotational inertia about the base origin.
    pub io: Matrix3<f64>,
}

impl BodyInertia {
    pub const ZERO: BodyInertia = BodyInertia {
        m: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        io: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The momentum `I V` of the body moving with `V`: `(io ω + h × v, m v − h × ω)`.
    #[inline]
    pub fn apply(&self, m: &Motion) -> Force {
        Force {
            n: self.io * m.w + self.h.cross(&m.v),
            f: m.v * self.m - self.h.cross(&m.w),
        }
    }
}
