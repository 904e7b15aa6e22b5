//! Scalars that carry one arm's value or two arms' values side by side.
//!
//! The two arms of a bimanual cell share one model, so their kinematics are the same sequence of
//! operations on different numbers. Written once over [`Real`], the algorithms run on `f64` for
//! one arm and on [`X2`] for two: a pair of `f64` in one two-wide vector register (SSE2 on every
//! x86-64, NEON on AArch64, plain pairs elsewhere), so each operation serves both arms. The
//! operations and their order are the same in both, so each arm gets the same bits either way.

use std::ops::{Add, Mul, Sub};
use wide::f64x2;

/// The arithmetic the lane-generic algorithms use. Constants are written on the right of their
/// operation, which changes no result (IEEE addition and multiplication are commutative).
pub(crate) trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
{
    /// Number of lanes.
    const LANES: usize;
    /// The same value in every lane.
    fn splat(v: f64) -> Self;
    /// Lane `m` is `f(m)`.
    fn gather(f: impl Fn(usize) -> f64) -> Self;
    /// Lane `m` (`m < LANES`).
    fn lane(self, m: usize) -> f64;
}

impl Real for f64 {
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn gather(f: impl Fn(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
}

/// Two lanes in one vector register.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct X2(f64x2);

impl Real for X2 {
    const LANES: usize = 2;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Self(f64x2::splat(v))
    }
    #[inline(always)]
    fn gather(f: impl Fn(usize) -> f64) -> Self {
        Self(f64x2::new([f(0), f(1)]))
    }
    #[inline(always)]
    fn lane(self, m: usize) -> f64 {
        self.0.to_array()[m]
    }
}

macro_rules! x2_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for X2 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(self.0 $op o.0)
            }
        }
        impl $tr<f64> for X2 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                Self(self.0 $op f64x2::splat(o))
            }
        }
    };
}
x2_op!(Add, add, +);
x2_op!(Sub, sub, -);
x2_op!(Mul, mul, *);

/// A 3-vector per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Vec3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> Vec3<T> {
    /// The zero vector in every lane.
    #[inline(always)]
    pub fn zero() -> Self {
        Self::splat(&nalgebra::Vector3::zeros())
    }

    /// The same vector in every lane.
    #[inline(always)]
    pub fn splat(v: &nalgebra::Vector3<f64>) -> Self {
        Self {
            x: T::splat(v.x),
            y: T::splat(v.y),
            z: T::splat(v.z),
        }
    }

    /// Lane `m` is `f(m)`.
    #[inline(always)]
    pub fn gather(f: impl Fn(usize) -> nalgebra::Vector3<f64>) -> Self {
        Self {
            x: T::gather(|m| f(m).x),
            y: T::gather(|m| f(m).y),
            z: T::gather(|m| f(m).z),
        }
    }

    /// Lane `m` as a vector.
    #[inline(always)]
    pub fn lane(&self, m: usize) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(self.x.lane(m), self.y.lane(m), self.z.lane(m))
    }

    /// `self × o`.
    #[inline(always)]
    pub fn cross(&self, o: &Self) -> Self {
        Self {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }

    /// `self + o`.
    #[inline(always)]
    pub fn add(&self, o: &Self) -> Self {
        Self {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }

    /// `self − o`.
    #[inline(always)]
    pub fn sub(&self, o: &Self) -> Self {
        Self {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }

    /// `self · s` lane by lane.
    #[inline(always)]
    pub fn scale(&self, s: T) -> Self {
        Self {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}

/// A unit quaternion `(w, x, y, z)` per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Quat<T> {
    pub w: T,
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> Quat<T> {
    /// The identity in every lane.
    #[inline(always)]
    pub fn identity() -> Self {
        Self {
            w: T::splat(1.0),
            x: T::splat(0.0),
            y: T::splat(0.0),
            z: T::splat(0.0),
        }
    }

    /// Lane `m` as a unit quaternion (already normalised: products of unit quaternions).
    #[inline(always)]
    pub fn lane(&self, m: usize) -> nalgebra::UnitQuaternion<f64> {
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            self.w.lane(m),
            self.x.lane(m),
            self.y.lane(m),
            self.z.lane(m),
        ))
    }

    /// `self · r` lane by lane (nalgebra's product, term for term).
    #[inline(always)]
    pub fn mul(&self, r: &Self) -> Self {
        let (a, b, c, d) = (r.w, r.x, r.y, r.z);
        Self {
            w: self.w * a - self.x * b - self.y * c - self.z * d,
            x: self.w * b + self.x * a + self.y * d - self.z * c,
            y: self.w * c - self.x * d + self.y * a + self.z * b,
            z: self.w * d + self.x * c - self.y * b + self.z * a,
        }
    }

    /// `self · r` with the same `r` in every lane.
    #[inline(always)]
    pub fn mul_const(&self, r: &nalgebra::UnitQuaternion<f64>) -> Self {
        self.mul(&Self {
            w: T::splat(r.w),
            x: T::splat(r.i),
            y: T::splat(r.j),
            z: T::splat(r.k),
        })
    }

    /// `self · (c, s, 0, 0)`: a fixed rotation about the local x axis.
    #[inline(always)]
    pub fn mul_x(&self, c: f64, s: f64) -> Self {
        Self {
            w: self.w * c - self.x * s,
            x: self.w * s + self.x * c,
            y: self.y * c + self.z * s,
            z: self.z * c - self.y * s,
        }
    }

    /// `self · (c, 0, 0, s)` lane by lane: a rotation about the local z axis.
    #[inline(always)]
    pub fn mul_z(&self, c: T, s: T) -> Self {
        Self {
            w: self.w * c - self.z * s,
            x: self.x * c + self.y * s,
            y: self.y * c - self.x * s,
            z: self.z * c + self.w * s,
        }
    }

    /// `self · (c, s a)` lane by lane, `a` a unit axis the same in every lane.
    #[inline(always)]
    pub fn mul_axis_angle(&self, a: &nalgebra::Vector3<f64>, c: T, s: T) -> Self {
        self.mul(&Self {
            w: c,
            x: s * a.x,
            y: s * a.y,
            z: s * a.z,
        })
    }

    /// The rotated local z axis (third column of the rotation matrix).
    #[inline(always)]
    pub fn z_axis(&self) -> Vec3<T> {
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        Vec3 {
            x: (x * z + w * y) * 2.0,
            y: (y * z - w * x) * 2.0,
            z: T::splat(1.0) - (x * x + y * y) * 2.0,
        }
    }

    /// `self` applied to `v` (the same vector in every lane): with `t = 2 u × v`,
    /// `w t + u × t + v`, summed in that order (as nalgebra does, so results agree bit for bit).
    #[inline(always)]
    pub fn rotate_const(&self, v: &nalgebra::Vector3<f64>) -> Vec3<T> {
        let u = Vec3 {
            x: self.x,
            y: self.y,
            z: self.z,
        };
        let vv = Vec3::splat(v);
        let t = u.cross(&vv).scale(T::splat(2.0));
        t.scale(self.w).add(&u.cross(&t)).add(&vv)
    }
}
