//! Inter-arm distance on a capsule model of the links, and the slow/stop rule.
//!
//! Each arm is a chain of capsules (segments between successive joint-frame origins, plus the
//! hand to the tip, with one radius). The closest pair of capsules of the two arms gives the
//! distance `d` and a normal; the rate `ḋ` follows from the joint velocities. Below `slow`, motion
//! that brings the arms closer (`ḋ < 0`) is scaled by `(d − stop)/(slow − stop)`, reaching zero
//! at `stop`: the arms slow down and stop, never pass through; motion that separates them is free.

use nalgebra::{Point3, Vector3};

/// Number of capsule segments per arm (upper arm, elbow offset, forearm, wrist, hand).
pub const SEGMENTS: usize = 5;

/// One arm's capsule chain in world coordinates, plus what is needed for point velocities.
#[derive(Debug, Clone, Copy)]
pub struct ArmCapsules {
    /// Segment end points.
    pub seg: [(Point3<f64>, Point3<f64>); SEGMENTS],
    /// For each segment, the number of joints upstream of it (which joints move it).
    pub upstream: [usize; SEGMENTS],
    /// World joint axes.
    pub axis: [Vector3<f64>; 7],
    /// World joint origins.
    pub origin: [Point3<f64>; 7],
}

impl ArmCapsules {
    /// Builds the chain from world joint origins/axes (joints 1..7) and the world tip point.
    /// Segments: J2→J3 (upper arm), J3→J4, J4→J5 (forearm), J5→J7 (wrist), J7→tip (hand).
    pub fn new(origin: [Point3<f64>; 7], axis: [Vector3<f64>; 7], tip: Point3<f64>) -> Self {
        Self {
            seg: [
                (origin[1], origin[2]),
                (origin[2], origin[3]),
                (origin[3], origin[4]),
                (origin[4], origin[6]),
                (origin[6], tip),
            ],
            upstream: [2, 3, 4, 6, 7],
            axis,
            origin,
        }
    }

    /// Velocity of world point `p` attached to segment `s` for joint velocities `v`.
    pub fn point_velocity(&self, s: usize, p: &Point3<f64>, v: &[f64; 7]) -> Vector3<f64> {
        let mut out = Vector3::zeros();
        for ((axis, origin), vj) in self
            .axis
            .iter()
            .zip(&self.origin)
            .zip(v)
            .take(self.upstream[s])
        {
            out += axis.cross(&(p - origin)) * *vj;
        }
        out
    }
}

/// Closest points between segments `p1q1` and `p2q2` (Ericson, Real-Time Collision Detection 5.1.9).
pub fn closest_points(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> (Point3<f64>, Point3<f64>) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let eps = 1e-12;
    let (s, t);
    if a <= eps && e <= eps {
        return (*p1, *p2);
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > eps {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p1 + d1 * s, p2 + d2 * t)
}

/// The closest capsule pair of two arms.
#[derive(Debug, Clone, Copy)]
pub struct Closest {
    /// Surface distance (segment distance minus both radii), m; negative when overlapping.
    pub distance: f64,
    /// Segment index on the left arm.
    pub seg_l: usize,
    /// Segment index on the right arm.
    pub seg_r: usize,
    /// Closest point on the left arm's segment.
    pub p_l: Point3<f64>,
    /// Closest point on the right arm's segment.
    pub p_r: Point3<f64>,
}

/// The closest capsule pair between the arms.
pub fn closest(l: &ArmCapsules, r: &ArmCapsules, radius: f64) -> Closest {
    let mut best = Closest {
        distance: f64::INFINITY,
        seg_l: 0,
        seg_r: 0,
        p_l: l.seg[0].0,
        p_r: r.seg[0].0,
    };
    for i in 0..SEGMENTS {
        for j in 0..SEGMENTS {
            let (a, b) = closest_points(&l.seg[i].0, &l.seg[i].1, &r.seg[j].0, &r.seg[j].1);
            let d = (a - b).norm() - 2.0 * radius;
            if d < best.distance {
                best = Closest {
                    distance: d,
                    seg_l: i,
                    seg_r: j,
                    p_l: a,
                    p_r: b,
                };
            }
        }
    }
    best
}

/// The rate of change of the closest distance for joint velocities `v_l`, `v_r`.
pub fn distance_rate(
    c: &Closest,
    l: &ArmCapsules,
    r: &ArmCapsules,
    v_l: &[f64; 7],
    v_r: &[f64; 7],
) -> f64 {
    let n = c.p_l - c.p_r;
    let len = n.norm();
    if len < 1e-9 {
        return 0.0;
    }
    let n = n / len;
    let vl = l.point_velocity(c.seg_l, &c.p_l, v_l);
    let vr = r.point_velocity(c.seg_r, &c.p_r, v_r);
    n.dot(&(vl - vr))
}

/// The speed scale for approaching motion at distance `d` (1 above `slow`, 0 at or below `stop`).
pub fn approach_scale(d: f64, slow: f64, stop: f64) -> f64 {
    ((d - stop) / (slow - stop)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_points_of_crossing_and_parallel_segments() {
        let (a, b) = closest_points(
            &Point3::new(-1.0, 0.0, 0.0),
            &Point3::new(1.0, 0.0, 0.0),
            &Point3::new(0.0, -1.0, 1.0),
            &Point3::new(0.0, 1.0, 1.0),
        );
        assert!((a - Point3::origin()).norm() < 1e-12);
        assert!((b - Point3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        let (a, b) = closest_points(
            &Point3::new(0.0, 0.0, 0.0),
            &Point3::new(1.0, 0.0, 0.0),
            &Point3::new(2.0, 1.0, 0.0),
            &Point3::new(3.0, 1.0, 0.0),
        );
        assert!(((a - b).norm() - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn closest_is_the_minimum_over_all_segment_pairs() {
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for _ in 0..200 {
            let mut pts = || std::array::from_fn(|_| Point3::new(rnd(), rnd(), rnd()));
            let (ol, or): ([Point3<f64>; 7], [Point3<f64>; 7]) = (pts(), pts());
            let l = ArmCapsules::new(ol, [Vector3::z(); 7], Point3::new(rnd(), rnd(), rnd()));
            let r = ArmCapsules::new(or, [Vector3::z(); 7], Point3::new(rnd(), rnd(), rnd()));
            let fast = closest(&l, &r, 0.05).distance;
            let mut brute = f64::INFINITY;
            for a in &l.seg {
                for b in &r.seg {
                    let (p, q) = closest_points(&a.0, &a.1, &b.0, &b.1);
                    brute = brute.min((p - q).norm() - 0.1);
                }
            }
            assert!((fast - brute).abs() < 1e-12, "{fast} vs {brute}");
        }
    }

    #[test]
    fn scale_ramps_from_slow_to_stop() {
        assert_eq!(approach_scale(0.2, 0.1, 0.02), 1.0);
        assert_eq!(approach_scale(0.02, 0.1, 0.02), 0.0);
        assert_eq!(approach_scale(-0.1, 0.1, 0.02), 0.0);
        assert!((approach_scale(0.06, 0.1, 0.02) - 0.5).abs() < 1e-12);
    }
}
