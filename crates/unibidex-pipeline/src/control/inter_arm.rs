//! Inter-arm distance on a capsule model of the links, and the slow/stop rule.
//!
//! Each arm is a chain of capsules (segments between successive joint-frame origins, plus the
//! hand to the tip, with one radius). The closest pair of capsules of the two arms gives the
//! distance `d` and a normal; the rate `ḋ` follows from the joint velocities. Below `slow`, motion
//! that brings the arms closer (`ḋ < 0`) is scaled by `(d − stop)/(slow − stop)`, reaching zero
//! at `stop`: the arms slow down and stop, never pass through; motion that separates them is free.
//!
//! Both chains live in one common frame. Distances and rates do not depend on which: the
//! pipeline uses the left arm's base frame, so only the right arm's points are transformed.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// Number of capsule segments per arm (upper arm, elbow offset, forearm, wrist, hand).
pub const SEGMENTS: usize = 5;

/// Indices into [`ArmCapsules::points`] of each segment's end points: J2→J3 (upper arm), J3→J4,
/// J4→J5 (forearm), J5→J7 (wrist), J7→tip (hand).
pub const SEGMENT_POINTS: [(usize, usize); SEGMENTS] = [(1, 2), (2, 3), (3, 4), (4, 6), (6, 7)];

/// For each segment, the number of joints upstream of it (which joints move it).
pub const UPSTREAM: [usize; SEGMENTS] = [2, 3, 4, 6, 7];

/// One arm's capsule chain in the common frame, plus what is needed for point velocities.
#[derive(Debug, Clone, Copy)]
pub struct ArmCapsules {
    /// Joint origins 1..7, then the tip point (common frame).
    pub points: [Point3<f64>; 8],
    /// Joint axes in the arm's own base frame (rotated on demand, see [`ArmCapsules::axis`]).
    axis_local: [Vector3<f64>; 7],
    /// Rotation from the arm's base frame into the common frame.
    rot: Matrix3<f64>,
}

impl ArmCapsules {
    /// Builds the chain from joint origins and axes (joints 1..7) and the tip point, all already
    /// in the common frame.
    pub fn new(origin: [Point3<f64>; 7], axis: [Vector3<f64>; 7], tip: Point3<f64>) -> Self {
        let mut points = [tip; 8];
        points[..7].copy_from_slice(&origin);
        Self {
            points,
            axis_local: axis,
            rot: Matrix3::identity(),
        }
    }

    /// End points of segment `s`.
    #[inline]
    pub fn seg(&self, s: usize) -> (Point3<f64>, Point3<f64>) {
        let (a, b) = SEGMENT_POINTS[s];
        (self.points[a], self.points[b])
    }

    /// Axis of joint `i` (0-based) in the common frame.
    #[inline]
    pub fn axis(&self, i: usize) -> Vector3<f64> {
        self.rot * self.axis_local[i]
    }

    /// Refills the chain in place from one arm's kinematics in its base frame, when that frame
    /// is the common one: `frames` and `axes` are the joint frames and axes, `tip` the tool.
    pub fn set(
        &mut self,
        frames: &[Isometry3<f64>; 7],
        axes: &[Vector3<f64>; 7],
        tip: &Isometry3<f64>,
    ) {
        for (p, f) in self.points.iter_mut().zip(frames) {
            *p = Point3::from(f.translation.vector);
        }
        self.points[7] = Point3::from(tip.translation.vector);
        self.axis_local = *axes;
        self.rot = Matrix3::identity();
    }

    /// Refills the chain in place from one arm's kinematics in its base frame, placed in the
    /// common frame by `placement`.
    pub fn update(
        &mut self,
        placement: &Isometry3<f64>,
        frames: &[Isometry3<f64>; 7],
        axes: &[Vector3<f64>; 7],
        tip: &Isometry3<f64>,
    ) {
        self.set(frames, axes, tip);
        // One rotation matrix for the 8 points (cheaper than 8 quaternion rotations).
        self.rot = placement.rotation.to_rotation_matrix().into_inner();
        let t = placement.translation.vector;
        for p in &mut self.points {
            *p = Point3::from(self.rot * p.coords + t);
        }
    }

    /// Velocity of point `p` (common frame) attached to segment `s` for joint velocities `v`.
    pub fn point_velocity(&self, s: usize, p: &Point3<f64>, v: &[f64; 7]) -> Vector3<f64> {
        let mut out = Vector3::zeros();
        for (i, vj) in v.iter().enumerate().take(UPSTREAM[s]) {
            out += self.axis(i).cross(&(p - self.points[i])) * *vj;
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

/// The closest capsule pair between the arms: every pair of segments, checked (the reference
/// that [`DistanceTracker`] reproduces incrementally).
pub fn closest(l: &ArmCapsules, r: &ArmCapsules, radius: f64) -> Closest {
    let mut best = Closest {
        distance: f64::INFINITY,
        seg_l: 0,
        seg_r: 0,
        p_l: l.points[1],
        p_r: r.points[1],
    };
    for i in 0..SEGMENTS {
        for j in 0..SEGMENTS {
            let ((p1, q1), (p2, q2)) = (l.seg(i), r.seg(j));
            let (a, b) = closest_points(&p1, &q1, &p2, &q2);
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

/// Ticks between full recomputations of every segment pair in [`DistanceTracker`].
pub const FULL_REFRESH_TICKS: u32 = 250;

/// The closest capsule pair, tracked from tick to tick with the same result as [`closest`]
/// (the exact minimum over all 25 pairs) at a fraction of the cost.
///
/// Motion coherence: if segment `i` moved at most `m_i` since the distance `d_ij` of pair `(i, j)`
/// was computed (both end points moved at most `m_i`, so every point between them did), the pair's
/// distance now is at least `d_ij − m_i − m_j`. The tracker keeps, per segment, the running sum
/// `S_i` of its per-tick end-point motion (an upper bound of its displacement over any interval)
/// and, per pair, `b_ij = d_ij + S_i + S_j` at the time `d_ij` was computed; the current bound
/// is `b_ij − S_i − S_j`. Each tick it recomputes last tick's closest pair, then only the pairs
/// whose bound falls below the best distance found. Every [`FULL_REFRESH_TICKS`] ticks, or after
/// [`DistanceTracker::reset`], all pairs are recomputed and the sums start again from zero.
#[derive(Debug, Clone, Copy)]
pub struct DistanceTracker {
    prev_l: [Point3<f64>; 8],
    prev_r: [Point3<f64>; 8],
    sum_l: [f64; SEGMENTS],
    sum_r: [f64; SEGMENTS],
    bound: [[f64; SEGMENTS]; SEGMENTS],
    best: (usize, usize),
    since_full: u32,
    primed: bool,
}

impl Default for DistanceTracker {
    fn default() -> Self {
        Self {
            prev_l: [Point3::origin(); 8],
            prev_r: [Point3::origin(); 8],
            sum_l: [0.0; SEGMENTS],
            sum_r: [0.0; SEGMENTS],
            bound: [[0.0; SEGMENTS]; SEGMENTS],
            best: (SEGMENTS - 1, SEGMENTS - 1),
            since_full: 0,
            primed: false,
        }
    }
}

/// Adds to `sum[s]` how far segment `s` moved from `was` to `now`: the larger of its two end
/// points' displacements (each point is shared by neighbouring segments and measured once).
fn add_motion(sum: &mut [f64; SEGMENTS], now: &[Point3<f64>; 8], was: &[Point3<f64>; 8]) {
    let m = |k: usize| (now[k] - was[k]).norm_squared();
    let (m1, m2, m3, m4, m6, m7) = (m(1), m(2), m(3), m(4), m(6), m(7));
    sum[0] += m1.max(m2).sqrt();
    sum[1] += m2.max(m3).sqrt();
    sum[2] += m3.max(m4).sqrt();
    sum[3] += m4.max(m6).sqrt();
    sum[4] += m6.max(m7).sqrt();
}

impl DistanceTracker {
    /// Forgets the history: the next [`DistanceTracker::closest`] checks every pair.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// The closest capsule pair of the arms now (same result as [`closest`]).
    pub fn closest(&mut self, l: &ArmCapsules, r: &ArmCapsules, radius: f64) -> Closest {
        let pair = |i: usize, j: usize| {
            let ((p1, q1), (p2, q2)) = (l.seg(i), r.seg(j));
            let (a, b) = closest_points(&p1, &q1, &p2, &q2);
            ((a - b).norm(), a, b)
        };
        let full = !self.primed || self.since_full >= FULL_REFRESH_TICKS;
        if full {
            self.sum_l = [0.0; SEGMENTS];
            self.sum_r = [0.0; SEGMENTS];
            self.since_full = 0;
        } else {
            add_motion(&mut self.sum_l, &l.points, &self.prev_l);
            add_motion(&mut self.sum_r, &r.points, &self.prev_r);
            self.since_full += 1;
        }
        self.prev_l = l.points;
        self.prev_r = r.points;
        self.primed = true;
        let (hi, hj) = self.best;
        let (mut best, mut p_l, mut p_r) = pair(hi, hj);
        let (mut seg_l, mut seg_r) = (hi, hj);
        self.bound[hi][hj] = best + self.sum_l[hi] + self.sum_r[hj];
        for i in 0..SEGMENTS {
            for j in 0..SEGMENTS {
                if (i, j) == (hi, hj)
                    || (!full && self.bound[i][j] - self.sum_l[i] - self.sum_r[j] >= best)
                {
                    continue;
                }
                let (d, a, b) = pair(i, j);
                self.bound[i][j] = d + self.sum_l[i] + self.sum_r[j];
                if d < best {
                    (best, p_l, p_r, seg_l, seg_r) = (d, a, b, i, j);
                }
            }
        }
        self.best = (seg_l, seg_r);
        Closest {
            distance: best - 2.0 * radius,
            seg_l,
            seg_r,
            p_l,
            p_r,
        }
    }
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
    fn the_tracker_matches_brute_force_along_random_motions() {
        let mut rnd = crate::test_rng(11);
        let mut ol: [Point3<f64>; 7] =
            std::array::from_fn(|i| Point3::new(0.05 * i as f64, 0.3, 0.3));
        let mut or: [Point3<f64>; 7] =
            std::array::from_fn(|i| Point3::new(0.05 * i as f64, -0.3, 0.3));
        let (mut tl, mut tr) = (Point3::new(0.4, 0.2, 0.2), Point3::new(0.4, -0.2, 0.2));
        let mut tracker = DistanceTracker::default();
        for tick in 0..3000 {
            // Random walks with occasional large jumps (and one reset).
            let step = if tick % 97 == 0 { 0.2 } else { 0.004 };
            for p in ol.iter_mut().chain(or.iter_mut()).chain([&mut tl, &mut tr]) {
                *p += Vector3::new(rnd(), rnd(), rnd()) * step;
            }
            if tick == 1500 {
                tracker.reset();
            }
            let l = ArmCapsules::new(ol, [Vector3::z(); 7], tl);
            let r = ArmCapsules::new(or, [Vector3::z(); 7], tr);
            let got = tracker.closest(&l, &r, 0.05);
            let want = closest(&l, &r, 0.05);
            assert!(
                (got.distance - want.distance).abs() < 1e-12,
                "tick {tick}: {} vs {}",
                got.distance,
                want.distance
            );
        }
    }

    #[test]
    fn closest_is_the_minimum_over_all_segment_pairs() {
        let mut rnd = crate::test_rng(7);
        for _ in 0..200 {
            let mut pts = || std::array::from_fn(|_| Point3::new(rnd(), rnd(), rnd()));
            let (ol, or): ([Point3<f64>; 7], [Point3<f64>; 7]) = (pts(), pts());
            let l = ArmCapsules::new(ol, [Vector3::z(); 7], Point3::new(rnd(), rnd(), rnd()));
            let r = ArmCapsules::new(or, [Vector3::z(); 7], Point3::new(rnd(), rnd(), rnd()));
            let fast = closest(&l, &r, 0.05).distance;
            let mut brute = f64::INFINITY;
            for a in (0..SEGMENTS).map(|k| l.seg(k)) {
                for b in (0..SEGMENTS).map(|k| r.seg(k)) {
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
