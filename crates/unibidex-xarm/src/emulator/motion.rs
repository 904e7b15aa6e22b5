//! Position control in mode 0: the controller's queue of moves. Joint moves (`set_servo_angle`,
//! `move_gohome`) are synchronised trapezoidal profiles in joint space; Cartesian moves
//! (`set_position`, tool moves, circles) are joint paths solved beforehand by
//! [`super::cartesian`], run along their length with a trapezoidal profile; a pause
//! (`set_pause_time`) holds the arm for its time.
//!
//! Every joint starts and stops together: the joint that travels farthest runs the trapezoid
//! with the commanded speed and acceleration (capped at the arm's joint limits), the others are
//! scaled to arrive at the same time. The queue holds up to [`QUEUE_CAPACITY`] moves; its length
//! is the `cmdnum` the controller reports. A stop (`set_state(4)`), an error or a mode change
//! empties it; a pause (`set_state(3)`) freezes the move in progress until `set_state(0)`.
//!
//! ## Joint-space blending (MoveArcJoint)
//!
//! A joint move with a blending radius R > 0 (`set_servo_angle(..., radius=R)`, registers 24
//! and 83) followed by another joint move (registers 23, 24, 25 and 83) queued before it ends
//! — while it waits at the back of the queue, or while it runs with nothing behind it — has its
//! corner rounded ([`blend_joint`]): the two joint-space segments are joined by a quadratic
//! Bézier curve in joint space with the corner as its control point, tangent to both segments,
//! and the arm runs through it without stopping. The joined moves become one joint path
//! ([`PathMove`]) whose waypoints are joint angles, measured by the travel of the joint that
//! moves farthest (as a joint move's speed is that joint's speed), run at the lower of the two
//! moves' speeds and accelerations with one trapezoidal profile, entered at the speed the arm
//! has, and slowed where a joint would exceed its speed or acceleration limit. The moves keep
//! their tasks (the later ones join the path's, as a linear blend's do) and leave the `cmdnum`
//! where it was. A chain of joint moves with a radius blends every corner; the last move, or one
//! with radius 0 (or register 23), stops at its target. One profile runs the whole joined path:
//! where a blend's curvature needs a lower speed to keep the joint accelerations within their
//! limits, the whole path runs at that speed, so a chain of tight blends can take longer than the
//! same moves stopping at each corner (slowing only through the blend is not emulated).
//!
//! Emulator policy for the radius, which the controller gives in mm: the blend leaves the first
//! segment where the TCP (by forward kinematics, with the TCP offset) is R mm in a straight line
//! from its position at the corner, and joins the second segment where it is R mm from it; the
//! blend takes at most half of each segment (two blends never overlap, and where the TCP never
//! gets R mm from the corner within half a segment, as in a wrist-only move, the half is taken),
//! and on the first segment no more than what is left ahead of the arm (both ends shrinking in
//! proportion). A blend shorter than [`MIN_JOINT_BLEND_RAD`] on either side, a corner sharper
//! than [`MAX_JOINT_BLEND_TURN`] (the next move almost reverses the last), or a path that the
//! arm, running where it is, could not slow down for before the blend begins, is not made: the
//! arm stops at the corner and the next move is queued behind it.

use super::cartesian::Blendable;
use super::feedback::{CODE_DISCARD, CODE_SUCCESS, Tag};
use super::gpio::Action;
use super::kinematics::Kinematics;
#[cfg(test)]
use super::sim_arm::MODE_POSITION;
use super::sim_arm::{STATE_PAUSED, SimArm, SimArmConfig, is_position_mode};
use std::collections::VecDeque;
use std::sync::Arc;

/// Moves the controller queues before it refuses more (warning 11, command cache full). An
/// emulator policy: twice the SDK's default `max_cmdnum` (512), which the SDK waits below by
/// the cmdnum of the last report, so that a client keeping to it is never refused.
pub const QUEUE_CAPACITY: usize = 1024;

/// One queued joint move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMove {
    /// Targets, rad; a non-finite entry keeps that joint where the move starts.
    pub target: [f64; 7],
    /// Joint speed of the farthest-travelling joint, rad/s (> 0).
    pub speed: f64,
    /// Joint acceleration, rad/s² (> 0).
    pub acc: f64,
}

/// A trapezoidal (or triangular) profile of path length `d` from 0 to `d`, from a start speed
/// `v0` (0 from rest) to rest: it accelerates (or slows) at `a` to its top speed, cruises and
/// slows to rest at `a`. A start speed too high to stop within `d` at `a` slows down at once,
/// at the deceleration that stops it at `d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Profile {
    d: f64,
    v0: f64,
    /// Top speed.
    v: f64,
    /// Signed acceleration of the first phase (from `v0` to `v`), and its time.
    a1: f64,
    t1: f64,
    /// Cruise time at `v`.
    tc: f64,
    /// Deceleration to rest, and its time.
    a3: f64,
    t3: f64,
    /// Total time.
    t: f64,
}

impl Profile {
    /// The profile over `d` from rest with top speed `v` and acceleration `a` (both > 0).
    pub(crate) fn new(d: f64, v: f64, a: f64) -> Self {
        Self::with_start(d, v, a, 0.0)
    }

    /// The profile over `d` from speed `v0` with top speed `v` and acceleration `a` (> 0).
    pub(crate) fn with_start(d: f64, v: f64, a: f64, v0: f64) -> Self {
        let v0 = if v0.is_finite() { v0.max(0.0) } else { 0.0 };
        let zero = Self {
            d: 0.0,
            v0: 0.0,
            v,
            a1: 0.0,
            t1: 0.0,
            tc: 0.0,
            a3: a,
            t3: 0.0,
            t: 0.0,
        };
        if !(d > 0.0 && v > 0.0 && a > 0.0) {
            return zero;
        }
        let stop_only = |v0: f64| {
            // Too fast to stop at `a`: slow down from the start, reaching rest at `d`.
            let a3 = v0 * v0 / (2.0 * d);
            let t3 = v0 / a3;
            Self {
                d,
                v0,
                v: v0,
                a1: 0.0,
                t1: 0.0,
                tc: 0.0,
                a3,
                t3,
                t: t3,
            }
        };
        if v0 * v0 >= 2.0 * a * d {
            return stop_only(v0);
        }
        let (vp, a1) = if v0 > v {
            // Slow to v (v²/2a < v0²/2a ≤ d: there is room).
            (v, -a)
        } else if (2.0 * v * v - v0 * v0) / (2.0 * a) <= d {
            (v, a)
        } else {
            // Triangular: never reaches the commanded speed.
            ((a * d + 0.5 * v0 * v0).sqrt(), a)
        };
        let t1 = (vp - v0).abs() / a;
        let d1 = (vp * vp - v0 * v0).abs() / (2.0 * a);
        let d3 = vp * vp / (2.0 * a);
        let tc = ((d - d1 - d3) / vp).max(0.0);
        let t3 = vp / a;
        Self {
            d,
            v0,
            v: vp,
            a1,
            t1,
            tc,
            a3: a,
            t3,
            t: t1 + tc + t3,
        }
    }

    /// Total time, s.
    pub(crate) fn duration(&self) -> f64 {
        self.t
    }

    /// Path position at time `t` (0 … `d`).
    fn at(&self, t: f64) -> f64 {
        if t <= 0.0 || self.t <= 0.0 {
            return 0.0;
        }
        if t >= self.t {
            return self.d;
        }
        if t < self.t1 {
            self.v0 * t + 0.5 * self.a1 * t * t
        } else if t <= self.t1 + self.tc {
            self.v0 * self.t1 + 0.5 * self.a1 * self.t1 * self.t1 + self.v * (t - self.t1)
        } else {
            let r = self.t - t;
            self.d - 0.5 * self.a3 * r * r
        }
    }

    /// Path speed at time `t`.
    fn speed_at(&self, t: f64) -> f64 {
        if t < 0.0 || t >= self.t || self.t <= 0.0 {
            return 0.0;
        }
        if t < self.t1 {
            self.v0 + self.a1 * t
        } else if t <= self.t1 + self.tc {
            self.v
        } else {
            self.a3 * (self.t - t)
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Active {
    start: [f64; 7],
    target: [f64; 7],
    profile: Profile,
    elapsed: f64,
}

impl Active {
    fn start(arm: &SimArm, mv: &JointMove) -> Self {
        let cfg = *arm.config();
        let start = arm.snapshot().q;
        let mut target = start;
        for (t, &m) in target.iter_mut().zip(&mv.target) {
            if m.is_finite() {
                *t = m;
            }
        }
        let d = (0..7)
            .map(|i| (target[i] - start[i]).abs())
            .fold(0.0, f64::max);
        // The farthest joint runs at the commanded speed; no joint may exceed its own limits,
        // so the common profile is capped by the tightest joint.
        let mut v = mv.speed;
        let mut a = mv.acc;
        if d > 0.0 {
            for i in 0..7 {
                let share = (target[i] - start[i]).abs() / d;
                if share > 0.0 {
                    v = v.min(cfg.max_speed[i] / share);
                    a = a.min(cfg.max_acc[i] / share);
                }
            }
        }
        Self {
            start,
            target,
            profile: Profile::new(d, v, a),
            elapsed: 0.0,
        }
    }

    fn point(&self) -> [f64; 7] {
        let p = &self.profile;
        if p.d <= 0.0 {
            return self.target;
        }
        let s = p.at(self.elapsed) / p.d;
        let mut q = self.start;
        for (i, v) in q.iter_mut().enumerate() {
            *v += (self.target[i] - self.start[i]) * s;
        }
        q
    }

    fn done(&self) -> bool {
        self.elapsed >= self.profile.t
    }
}

/// A joint path solved beforehand (a Cartesian line or arc), run with a trapezoidal profile
/// along its length.
#[derive(Debug, Clone, PartialEq)]
pub struct PathMove {
    /// Joint waypoints at equal steps of the path parameter, the start first.
    waypoints: Vec<[f64; 7]>,
    /// Profile of the path parameter scaled to its length (mm, or rad for a pure rotation).
    profile: Profile,
    /// For a linear move with a blending radius: its geometry, for the move that may follow.
    blend: Option<Box<Blendable>>,
    /// For a joint path whose last move has a blending radius: its geometry, for the joint
    /// move that may follow.
    joint_blend: Option<Box<JointBlendable>>,
    /// Tasks of the moves blended into this path after its own (their requests' tags).
    joined: Vec<Tag>,
}

impl PathMove {
    /// A path through `waypoints` (at least one) of length `d`, run at speed `v` and
    /// acceleration `a` (per unit of `d`), slowed down where a joint would exceed `max_speed`
    /// or `max_acc`.
    ///
    /// With the path parameter s ∈ [0, 1], a joint's speed is |q′(s)|·ṡ and its acceleration
    /// q″(s)·ṡ² + q′(s)·s̈, where ṡ ≤ v/d and |s̈| ≤ a/d. The speed and acceleration of the
    /// profile are lowered until, at every waypoint, the speed is within `max_speed` and each
    /// of the two acceleration terms within half of `max_acc` (so their sum is within it).
    pub fn new(
        waypoints: Vec<[f64; 7]>,
        d: f64,
        v: f64,
        a: f64,
        max_speed: &[f64; 7],
        max_acc: &[f64; 7],
    ) -> Self {
        Self::with_start(waypoints, d, v, a, 0.0, max_speed, max_acc)
    }

    /// [`PathMove::new`] for a path entered at speed `v0` (per unit of `d`): the path a move
    /// in progress continues along when the next move is blended into it.
    pub fn with_start(
        waypoints: Vec<[f64; 7]>,
        d: f64,
        v: f64,
        a: f64,
        v0: f64,
        max_speed: &[f64; 7],
        max_acc: &[f64; 7],
    ) -> Self {
        let n = waypoints.len().saturating_sub(1);
        let (mut v, mut a) = (v, a);
        if n > 0 && d > 0.0 {
            let nf = n as f64;
            // Joint speed = |dq/ds| · ds/dt with ds/dt ≤ v / d.
            let mut k: f64 = 1.0;
            // The tangential term |dq/ds| · a / d ≤ max_acc / 2.
            let mut ka: f64 = 1.0;
            for w in waypoints.windows(2) {
                for i in 0..7 {
                    let dqds = (w[1][i] - w[0][i]).abs() * nf;
                    if dqds > 0.0 {
                        k = k.min(max_speed[i] * d / (dqds * v));
                        ka = ka.min(max_acc[i] * d / (2.0 * dqds * a));
                    }
                }
            }
            // The centripetal term |d²q/ds²| · (v / d)² ≤ max_acc / 2.
            for w in waypoints.windows(3) {
                for i in 0..7 {
                    let d2 = (w[2][i] - 2.0 * w[1][i] + w[0][i]).abs() * nf * nf;
                    if d2 > 0.0 {
                        k = k.min(d * (max_acc[i] / (2.0 * d2)).sqrt() / v);
                    }
                }
            }
            // Both caps scale the commanded acceleration: the lower one holds (their product
            // would slow a path whose speed and acceleration are both capped twice over).
            let a0 = a;
            if k < 1.0 {
                v *= k;
                a *= k;
            }
            if ka < 1.0 {
                a = a.min(a0 * ka);
            }
        }
        Self {
            waypoints,
            profile: Profile::with_start(d.max(0.0), v, a, v0),
            blend: None,
            joint_blend: None,
            joined: Vec::new(),
        }
    }

    /// The path with what a following move needs to blend into it.
    pub fn with_blend(mut self, blend: Option<Blendable>) -> Self {
        self.blend = blend.map(Box::new);
        self
    }

    /// What a following move needs to blend into this path (a linear move with a radius).
    pub fn blendable(&self) -> Option<&Blendable> {
        self.blend.as_deref()
    }

    /// The joint path with what a following joint move needs to blend into it.
    pub fn with_joint_blend(mut self, blend: Option<JointBlendable>) -> Self {
        self.joint_blend = blend.map(Box::new);
        self
    }

    /// What a following joint move needs to blend into this path (a joint path whose last move
    /// has a radius).
    pub fn joint_blendable(&self) -> Option<&JointBlendable> {
        self.joint_blend.as_deref()
    }

    /// The speed and acceleration the path runs at (per unit of its length), lowered where a
    /// joint would exceed its limits.
    pub fn top_speed_acc(&self) -> (f64, f64) {
        (self.profile.v, self.profile.a3)
    }

    /// Path speed (per unit of its length) `t` s after the path started.
    pub fn speed_at(&self, t: f64) -> f64 {
        self.profile.speed_at(t)
    }

    /// Distance along the path (its unit) `t` s after it started.
    pub fn distance_at(&self, t: f64) -> f64 {
        self.profile.at(t)
    }

    /// Joint angles `t` s after the path started.
    pub fn point_at(&self, t: f64) -> [f64; 7] {
        self.point(t)
    }

    /// The joint angles where the path ends.
    pub fn end(&self) -> Option<[f64; 7]> {
        self.waypoints.last().copied()
    }

    /// Time the path takes, s.
    pub fn duration(&self) -> f64 {
        self.profile.t
    }

    fn point(&self, t: f64) -> [f64; 7] {
        let n = self.waypoints.len().saturating_sub(1);
        let s = if self.profile.d > 0.0 {
            self.profile.at(t) / self.profile.d
        } else {
            1.0
        };
        if s >= 1.0 {
            // The end exactly, not by interpolation.
            return self.waypoints.last().copied().unwrap_or([f64::NAN; 7]);
        }
        let x = s.clamp(0.0, 1.0) * n as f64;
        let i = (x.floor() as usize).min(n.saturating_sub(1));
        let f = x - i as f64;
        let (Some(a), Some(b)) = (self.waypoints.get(i), self.waypoints.get((i + 1).min(n))) else {
            return [f64::NAN; 7];
        };
        let mut q = *a;
        for j in 0..7 {
            q[j] += (b[j] - a[j]) * f;
        }
        q
    }
}

/// Joint angles sampled at a fixed period (a recorded trajectory), played back in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    /// The samples, rad.
    pub q: Arc<Vec<[f64; 7]>>,
    /// Time between samples, s (> 0).
    pub dt: f64,
}

impl Samples {
    /// Time the samples take, s.
    pub fn duration(&self) -> f64 {
        self.q.len().saturating_sub(1) as f64 * self.dt
    }

    fn point(&self, t: f64) -> [f64; 7] {
        let n = self.q.len().saturating_sub(1);
        let x = if self.dt > 0.0 {
            (t / self.dt).clamp(0.0, n as f64)
        } else {
            n as f64
        };
        let i = (x.floor() as usize).min(n.saturating_sub(1));
        let f = x - i as f64;
        let (Some(a), Some(b)) = (self.q.get(i), self.q.get((i + 1).min(n))) else {
            return [f64::NAN; 7];
        };
        let mut q = *a;
        for j in 0..7 {
            q[j] += (b[j] - a[j]) * f.clamp(0.0, 1.0);
        }
        q
    }
}

/// Points of a joint blend's arc-length table.
const JOINT_BLEND_TABLE: usize = 256;
/// Emulator policy: the step between the waypoints of a blended joint path, rad (of the joint
/// that moves farthest); finer where a blend is short, so that its curvature is resolved.
pub const JOINT_SAMPLE_RAD: f64 = 0.002;
/// Most waypoints of one blended joint path.
pub const JOINT_MAX_SAMPLES: usize = 20_000;
/// Emulator policy: the shortest joint blend worth making, rad (along either segment, of the
/// joint that moves farthest); a shorter one stops at the corner.
pub const MIN_JOINT_BLEND_RAD: f64 = 1e-3;
/// Emulator policy: joint-space corners sharper than this (the next move almost reverses the
/// last) are not blended: the arm stops there, rad.
pub const MAX_JOINT_BLEND_TURN: f64 = 175.0 * std::f64::consts::PI / 180.0;
/// Steps of the search, along half a segment, for the point `radius` mm from the corner.
const CHORD_STEPS: usize = 64;

/// Travel of the joint that moves farthest from `a` to `b`, rad.
fn span(a: &[f64; 7], b: &[f64; 7]) -> f64 {
    (0..7).map(|i| (b[i] - a[i]).abs()).fold(0.0, f64::max)
}

fn lerp7(a: &[f64; 7], b: &[f64; 7], f: f64) -> [f64; 7] {
    let mut q = *a;
    for i in 0..7 {
        q[i] += (b[i] - a[i]) * f;
    }
    q
}

fn bezier7(p1: &[f64; 7], c: &[f64; 7], p2: &[f64; 7], u: f64) -> [f64; 7] {
    let w = 1.0 - u;
    let mut q = [0.0; 7];
    for i in 0..7 {
        q[i] = p1[i] * (w * w) + c[i] * (2.0 * w * u) + p2[i] * (u * u);
    }
    q
}

/// One piece of a chain of blended joint moves.
#[derive(Debug, Clone, PartialEq)]
enum JointPiece {
    /// A straight segment in joint space.
    Line {
        from: [f64; 7],
        to: [f64; 7],
        /// Travel of the joint that moves farthest, rad.
        len: f64,
    },
    /// A quadratic Bézier curve from `p1` to `p2` with the corner `c` as its control point:
    /// tangent to both segments where it meets them, never through the corner.
    Blend {
        p1: [f64; 7],
        c: [f64; 7],
        p2: [f64; 7],
        /// Arc length (of the joint that moves farthest), rad, at the curve parameter
        /// k / `JOINT_BLEND_TABLE`.
        table: Vec<f64>,
    },
}

impl JointPiece {
    fn len(&self) -> f64 {
        match self {
            JointPiece::Line { len, .. } => *len,
            JointPiece::Blend { table, .. } => table.last().copied().unwrap_or(0.0),
        }
    }

    /// The joint angles `s` rad along the piece.
    fn point_at(&self, s: f64) -> [f64; 7] {
        match self {
            JointPiece::Line { from, to, len } => {
                let f = if *len > 0.0 {
                    (s / len).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                lerp7(from, to, f)
            }
            JointPiece::Blend { p1, c, p2, table } => {
                // Invert the arc-length table.
                let i = table
                    .partition_point(|&l| l < s)
                    .clamp(1, JOINT_BLEND_TABLE);
                let (l0, l1) = (table[i - 1], table[i]);
                let f = if l1 > l0 {
                    ((s - l0) / (l1 - l0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                bezier7(p1, c, p2, (i as f64 - 1.0 + f) / JOINT_BLEND_TABLE as f64)
            }
        }
    }
}

/// Joint moves joined by blends, measured by the travel of the joint that moves farthest (rad):
/// along a segment, the distance a joint move's speed and acceleration apply to.
#[derive(Debug, Clone, PartialEq)]
pub struct JointChain {
    pieces: Vec<JointPiece>,
}

impl JointChain {
    /// Length, rad.
    pub fn len(&self) -> f64 {
        self.pieces.iter().map(JointPiece::len).sum()
    }

    /// `true` when the chain has no length.
    pub fn is_empty(&self) -> bool {
        self.len() <= 0.0
    }

    /// The joint angles `s` rad along the chain.
    pub fn point_at(&self, s: f64) -> [f64; 7] {
        let mut rest = s;
        for (k, p) in self.pieces.iter().enumerate() {
            let l = p.len();
            if rest <= l || k + 1 == self.pieces.len() {
                return p.point_at(rest.min(l));
            }
            rest -= l;
        }
        [f64::NAN; 7]
    }

    /// Where the chain ends.
    pub fn end(&self) -> Option<[f64; 7]> {
        match self.pieces.last()? {
            JointPiece::Line { to, .. } => Some(*to),
            JointPiece::Blend { p2, .. } => Some(*p2),
        }
    }

    /// `(start, end)` arc length of each blend, rad.
    fn blends(&self) -> Vec<(f64, f64)> {
        let mut s = 0.0;
        let mut out = Vec::new();
        for p in &self.pieces {
            let l = p.len();
            if matches!(p, JointPiece::Blend { .. }) {
                out.push((s, s + l));
            }
            s += l;
        }
        out
    }
}

/// What a joint move with a blending radius keeps for the joint move that may follow it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointBlendable {
    /// The path's geometry from where its waypoints start (`s0` rad along it); its last piece
    /// is the move's segment, ending at the corner.
    pub chain: JointChain,
    /// Arc length of the chain at the path's first waypoint, rad.
    pub s0: f64,
    /// Where the last segment starts as commanded (the corner before it, or where the move
    /// starts): the next blend takes at most half of that segment.
    pub segment_start: [f64; 7],
    /// Blending radius of the corner at the chain's end, mm (> 0).
    pub radius: f64,
    /// The move's commanded joint speed (rad/s) and acceleration (rad/s²).
    pub speed: f64,
    /// See `speed`.
    pub acc: f64,
}

impl JointBlendable {
    /// A joint move from `start` to `target` with a blending radius (mm); `None` when it does not
    /// move or the radius is not > 0.
    pub fn segment(
        start: &[f64; 7],
        target: &[f64; 7],
        radius: f64,
        speed: f64,
        acc: f64,
    ) -> Option<Self> {
        let len = span(start, target);
        if !(len > 0.0 && radius > 0.0) {
            return None;
        }
        Some(Self {
            chain: JointChain {
                pieces: vec![JointPiece::Line {
                    from: *start,
                    to: *target,
                    len,
                }],
            },
            s0: 0.0,
            segment_start: *start,
            radius,
            speed,
            acc,
        })
    }

    /// The corner at the chain's end: where the move with the radius ends.
    pub fn corner(&self) -> Option<[f64; 7]> {
        self.chain.end()
    }
}

/// The fraction of the segment from `corner` towards `far` (at most ½) where the TCP is
/// `radius` mm in a straight line from its position at the corner; ½ when it never gets that
/// far within half the segment.
fn chord_extent(kin: &mut Kinematics, corner: &[f64; 7], far: &[f64; 7], radius: f64) -> f64 {
    let pc = kin.fk(corner).translation.vector;
    let mut chord = |f: f64| (kin.fk(&lerp7(corner, far, f)).translation.vector - pc).norm() * 1e3;
    let mut lo = 0.0;
    for k in 1..=CHORD_STEPS {
        let hi = 0.5 * k as f64 / CHORD_STEPS as f64;
        if chord(hi) >= radius {
            let mut hi = hi;
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if chord(mid) >= radius {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return hi;
        }
        lo = hi;
    }
    0.5
}

/// Joins a joint move to `target` onto a joint path whose last segment ends at a corner with a
/// blending radius (see the module docs for how the radius sets the blend's extent): the path
/// leaves that segment before the corner along a quadratic Bézier curve in joint space, tangent
/// to both segments, and joins the new segment after it, without stopping. The result runs from
/// `s_now` rad along `prev`'s chain, where the arm is at `q_now` with path speed `v_now`
/// (rad/s, of the joint that moves farthest), to `target`, at the lower of the two moves'
/// speeds and accelerations, slowed where a joint would exceed `cfg`'s limits. Returns the path
/// and its chain; `None` when the corner cannot be blended (the move nearly reverses the last,
/// too little is left of the last segment, or the arm cannot slow down in time): the arm then
/// stops at the corner.
#[allow(clippy::too_many_arguments)]
pub fn blend_joint(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    prev: &JointBlendable,
    s_now: f64,
    q_now: &[f64; 7],
    v_now: f64,
    target: &[f64; 7],
    speed: f64,
    acc: f64,
) -> Option<(PathMove, JointChain)> {
    let Some(JointPiece::Line { from, to: c, len }) = prev.chain.pieces.last().cloned() else {
        return None;
    };
    let seg1 = span(&prev.segment_start, &c);
    let seg2 = span(&c, target);
    if !(len > 0.0 && seg1 > 0.0 && seg2 > 0.0) || target.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // The turn between the two segments' directions (Euclidean in joint space).
    let (mut dot, mut n1, mut n2) = (0.0, 0.0, 0.0);
    for i in 0..7 {
        let (a, b) = (c[i] - prev.segment_start[i], target[i] - c[i]);
        dot += a * b;
        n1 += a * a;
        n2 += b * b;
    }
    let turn = (dot / (n1 * n2).sqrt()).clamp(-1.0, 1.0).acos();
    if turn.is_nan() || turn > MAX_JOINT_BLEND_TURN {
        return None;
    }
    let total = prev.chain.len();
    // What is left of the last segment ahead of the arm.
    let avail = (total - s_now.max(total - len)).max(0.0);
    let mut e1 = chord_extent(kin, &c, &prev.segment_start, prev.radius) * seg1;
    let mut e2 = chord_extent(kin, &c, target, prev.radius) * seg2;
    e1 = e1.min(len);
    if e1 > avail {
        e2 *= avail / e1;
        e1 = avail;
    }
    if e1.is_nan() || e2.is_nan() || e1 < MIN_JOINT_BLEND_RAD || e2 < MIN_JOINT_BLEND_RAD {
        return None;
    }
    let p1 = lerp7(&c, &from, e1 / len);
    let p2 = lerp7(&c, target, e2 / seg2);
    let mut table = Vec::with_capacity(JOINT_BLEND_TABLE + 1);
    table.push(0.0);
    let mut last = p1;
    let mut arc = 0.0;
    for k in 1..=JOINT_BLEND_TABLE {
        let q = bezier7(&p1, &c, &p2, k as f64 / JOINT_BLEND_TABLE as f64);
        arc += span(&last, &q);
        table.push(arc);
        last = q;
    }
    let mut pieces = prev.chain.pieces.clone();
    pieces.pop();
    pieces.push(JointPiece::Line {
        from,
        to: p1,
        len: len - e1,
    });
    pieces.push(JointPiece::Blend { p1, c, p2, table });
    pieces.push(JointPiece::Line {
        from: p2,
        to: *target,
        len: seg2 - e2,
    });
    let chain = JointChain { pieces };
    let rest = chain.len() - s_now;
    if rest.is_nan() || rest <= 0.0 {
        return None;
    }
    // Waypoints fine enough to resolve the curvature of the shortest blend ahead, which the
    // joint acceleration limits are checked on.
    let step = chain
        .blends()
        .iter()
        .filter(|(_, end)| *end > s_now)
        .map(|(a, b)| (b - a) / 64.0)
        .fold(JOINT_SAMPLE_RAD, f64::min);
    let n = ((rest / step).ceil() as usize).clamp(1, JOINT_MAX_SAMPLES);
    let mut waypoints = Vec::with_capacity(n + 1);
    waypoints.push(*q_now);
    for k in 1..n {
        waypoints.push(chain.point_at(s_now + rest * k as f64 / n as f64));
    }
    waypoints.push(*target);
    let v = speed.min(prev.speed);
    let a = acc.min(prev.acc);
    let mv = PathMove::with_start(waypoints, rest, v, a, v_now, &cfg.max_speed, &cfg.max_acc);
    // Where the joined path must be slower than the arm now is, it has to have slowed before
    // the blend begins; otherwise it is too late to blend.
    let (vp, ap) = mv.top_speed_acc();
    if v_now > vp && (v_now * v_now - vp * vp) / (2.0 * ap) > avail - e1 {
        return None;
    }
    Some((mv, chain))
}

/// Where a joint move blends into the joint path before it (see [`Planner::joint_blend_point`]).
#[derive(Debug, Clone, PartialEq)]
pub struct JointBlendPoint {
    /// The path's geometry and radius.
    pub blend: JointBlendable,
    /// Distance along the path's chain where the arm is now (or where the path starts), rad.
    pub s_now: f64,
    /// Joint angles there, rad.
    pub q_now: [f64; 7],
    /// Path speed there, rad/s.
    pub v_now: f64,
}

/// Where a linear move blends into the path before it (see [`Planner::blend_point`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BlendPoint {
    /// The path's geometry and radius.
    pub blend: Blendable,
    /// Distance along the path's chain where the arm is now (or where the path starts), mm.
    pub s_now: f64,
    /// Joint angles there, rad.
    pub q_now: [f64; 7],
    /// Path speed there, mm/s.
    pub v_now: f64,
}

/// One entry of the motion queue.
#[derive(Debug, Clone, PartialEq)]
pub enum Queued {
    /// A joint move, planned when it starts.
    Joint(JointMove),
    /// A Cartesian path, solved when it was queued.
    Path(PathMove),
    /// `set_pause_time`: the arm holds still for this many seconds.
    Dwell(f64),
    /// `set_counter_reset` (`true`) or `set_counter_increase` (`false`), run in queue order.
    Counter(bool),
    /// An output change or a position trigger queued with the moves (`sync`), handed to the
    /// controller when it reaches the front (see [`Planner::take_actions`]).
    Action(Action),
    /// A recorded trajectory played back.
    Samples(Samples),
}

#[derive(Debug, Clone)]
enum Running {
    Joint(Active),
    Path { mv: PathMove, elapsed: f64 },
    Dwell { left: f64, q: [f64; 7] },
    Samples { s: Samples, elapsed: f64 },
}

/// The controller's mode-0 motion queue.
#[derive(Debug, Default)]
pub struct Planner {
    queue: VecDeque<(Queued, Option<Tag>)>,
    active: Option<Running>,
    active_tag: Option<Tag>,
    /// Joint angles where the queued moves end (`None` when the queue is empty).
    tail: Option<[f64; 7]>,
    /// The controller's counter (`set_counter_reset`, `set_counter_increase`), reported in the
    /// rich report.
    counter: u32,
    /// The tag the next queued item gets (the request being handled).
    pending_tag: Option<Tag>,
    /// Task events not yet sent: tag, feedback type bit, feedback code.
    events: Vec<(Tag, u8, u8)>,
    /// Actions that reached the front of the queue.
    actions: Vec<(Action, Option<Tag>)>,
    /// The last item queued, when it is a joint move with a blending radius.
    joint_radius: Option<JointRadius>,
}

/// A joint move with a blending radius, the last item queued.
#[derive(Debug, Clone, Copy)]
struct JointRadius {
    /// Where it starts.
    from: [f64; 7],
    /// Radius, mm (> 0).
    radius: f64,
    /// Its joint speed (rad/s) and acceleration (rad/s²).
    speed: f64,
    acc: f64,
}

impl Planner {
    /// Moves queued or running (the controller's `cmdnum`).
    pub fn cmdnum(&self) -> u16 {
        let n = self.queue.len() + usize::from(self.active.is_some());
        u16::try_from(n).unwrap_or(u16::MAX)
    }

    /// `true` while a move runs or waits.
    pub fn busy(&self) -> bool {
        self.active.is_some() || !self.queue.is_empty()
    }

    /// The joint angles the arm will have when every queued move is done (`current` when the
    /// queue is empty): where the next queued move starts.
    pub fn tail(&self, current: &[f64; 7]) -> [f64; 7] {
        if self.busy() {
            self.tail.unwrap_or(*current)
        } else {
            *current
        }
    }

    /// Queues a joint move; `false` when the queue is full.
    pub fn push(&mut self, mv: JointMove) -> bool {
        self.push_queued(Queued::Joint(mv), None)
    }

    /// Queues a joint move that starts at `start` (from [`Planner::tail`]) with a blending
    /// radius (mm; ≤ 0 or NaN: none), which the joint move that may follow blends into (see
    /// [`Planner::joint_blend_point`]); `false` when the queue is full.
    pub fn push_joint(&mut self, mv: JointMove, radius: f64, start: [f64; 7]) -> bool {
        if !self.push_queued(Queued::Joint(mv), Some(start)) {
            return false;
        }
        if radius > 0.0 && radius.is_finite() {
            self.joint_radius = Some(JointRadius {
                from: start,
                radius,
                speed: mv.speed,
                acc: mv.acc,
            });
        }
        true
    }

    /// The feedback tag of the request being handled: the next item queued carries it.
    pub fn set_request_tag(&mut self, tag: Option<Tag>) {
        self.pending_tag = tag;
    }

    /// Queues `item`, which starts at `start` (from [`Planner::tail`]); `false` when the queue
    /// is full.
    pub fn push_queued(&mut self, item: Queued, start: Option<[f64; 7]>) -> bool {
        if self.queue.len() + usize::from(self.active.is_some()) >= QUEUE_CAPACITY {
            return false;
        }
        let from = self.tail.or(start);
        self.tail = match &item {
            Queued::Joint(mv) => from.map(|mut q| {
                for (t, &m) in q.iter_mut().zip(&mv.target) {
                    if m.is_finite() {
                        *t = m;
                    }
                }
                q
            }),
            Queued::Path(p) => p.end().or(from),
            Queued::Samples(s) => s.q.last().copied().or(from),
            Queued::Dwell(_) | Queued::Counter(_) | Queued::Action(_) => from,
        };
        self.queue.push_back((item, self.pending_tag.take()));
        self.joint_radius = None;
        true
    }

    /// `true` while the last move queued is a joint move with a blending radius (or a joint
    /// path whose last move has one) that has not ended: a joint move that follows it is
    /// blended into it.
    pub fn joint_blend_pending(&self) -> bool {
        self.joint_blend_point().is_some()
    }

    /// The counter's value.
    pub fn counter(&self) -> u32 {
        self.counter
    }

    /// Drops every move; their tasks end as discarded.
    pub fn clear(&mut self) {
        if let Some(t) = self.active_tag.take() {
            self.events.push((t, t.finish_bit(), CODE_DISCARD));
        }
        if let Some(Running::Path { mv, .. }) = &self.active {
            for t in &mv.joined {
                self.events.push((*t, t.finish_bit(), CODE_DISCARD));
            }
        }
        for (item, tag) in self.queue.drain(..) {
            let joined = match &item {
                Queued::Path(mv) => mv.joined.as_slice(),
                _ => &[],
            };
            for t in tag.iter().chain(joined) {
                self.events.push((*t, t.finish_bit(), CODE_DISCARD));
            }
        }
        self.active = None;
        self.tail = None;
        self.joint_radius = None;
    }

    /// Task events since the last call: tag, feedback type bit, feedback code.
    pub fn take_events(&mut self) -> Vec<(Tag, u8, u8)> {
        std::mem::take(&mut self.events)
    }

    /// Actions that reached the front of the queue since the last call.
    pub fn take_actions(&mut self) -> Vec<(Action, Option<Tag>)> {
        std::mem::take(&mut self.actions)
    }

    fn started(&mut self, tag: Option<Tag>) {
        if let Some(t) = tag {
            self.events.push((t, t.start_bit(), CODE_SUCCESS));
        }
    }

    fn finished(&mut self, tag: Option<Tag>) {
        if let Some(t) = tag {
            self.events.push((t, t.finish_bit(), CODE_SUCCESS));
        }
    }

    /// Advances the move in progress by `dt` and hands the arm its next path point. Call once
    /// per physics step, before [`SimArm::step`].
    pub fn drive(&mut self, arm: &mut SimArm, dt: f64) {
        if !self.busy() {
            self.tail = None;
            return;
        }
        let s = arm.snapshot();
        if !is_position_mode(s.mode) {
            self.clear();
            return;
        }
        if s.state == STATE_PAUSED && s.error_code == 0 {
            return;
        }
        if !arm.ready() {
            // Stopped, disabled or in error: the controller drops its queue.
            self.clear();
            return;
        }
        // Counter and output commands run when they reach the front of the queue.
        while self.active.is_none()
            && matches!(
                self.queue.front(),
                Some((Queued::Counter(_) | Queued::Action(_), _))
            )
        {
            let Some((item, tag)) = self.queue.pop_front() else {
                break;
            };
            self.started(tag);
            match item {
                Queued::Counter(reset) => {
                    self.counter = if reset {
                        0
                    } else {
                        self.counter.wrapping_add(1)
                    };
                    self.finished(tag);
                }
                Queued::Action(a) => self.actions.push((a, tag)),
                _ => {}
            }
        }
        if self.active.is_none() {
            let Some((item, tag)) = self.queue.pop_front() else {
                return;
            };
            self.active = match item {
                Queued::Joint(mv) => Some(Running::Joint(Active::start(arm, &mv))),
                Queued::Path(mv) => {
                    for t in mv.joined.clone() {
                        self.started(Some(t));
                    }
                    Some(Running::Path { mv, elapsed: 0.0 })
                }
                Queued::Dwell(t) => Some(Running::Dwell {
                    left: t,
                    q: arm.snapshot().q,
                }),
                Queued::Samples(s) => Some(Running::Samples { s, elapsed: 0.0 }),
                Queued::Counter(_) | Queued::Action(_) => None,
            };
            if self.active.is_none() {
                return;
            }
            self.active_tag = tag;
            self.started(tag);
        }
        let Some(active) = self.active.as_mut() else {
            return;
        };
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        let (point, finished) = match active {
            Running::Joint(a) => {
                a.elapsed += dt;
                (a.point(), a.done())
            }
            Running::Path { mv, elapsed } => {
                *elapsed += dt;
                (mv.point(*elapsed), *elapsed >= mv.profile.t)
            }
            Running::Dwell { left, q } => {
                *left -= dt;
                (*q, *left <= 0.0)
            }
            Running::Samples { s, elapsed } => {
                *elapsed += dt;
                (s.point(*elapsed), *elapsed >= s.duration())
            }
        };
        let _ = arm.track_planned(point);
        if finished {
            let joined = match self.active.take() {
                Some(Running::Path { mv, .. }) => mv.joined,
                _ => Vec::new(),
            };
            let tag = self.active_tag.take();
            self.finished(tag);
            for t in joined {
                self.finished(Some(t));
            }
        }
    }

    /// Where the next linear move may blend in: the last move queued, or the one in progress
    /// when nothing waits behind it, if it is a linear move with a blending radius that has
    /// not yet ended.
    pub fn blend_point(&self) -> Option<BlendPoint> {
        let (mv, elapsed) = match (self.queue.back(), &self.active) {
            (Some((Queued::Path(mv), _)), _) => (mv, 0.0),
            (Some(_), _) => return None,
            (None, Some(Running::Path { mv, elapsed })) => (mv, *elapsed),
            (None, _) => return None,
        };
        let blend = mv.blendable()?;
        if elapsed >= mv.duration() && mv.duration() > 0.0 {
            return None;
        }
        Some(BlendPoint {
            blend: blend.clone(),
            s_now: blend.s0 + mv.distance_at(elapsed),
            q_now: mv.point_at(elapsed),
            v_now: mv.speed_at(elapsed),
        })
    }

    /// Replaces the path of [`Planner::blend_point`] (queued or in progress) by `mv`, the same
    /// path from where the arm is now with the next move blended in; the request being handled
    /// joins its task. `false` when there is no such path.
    pub fn replace_blended(&mut self, mut mv: PathMove) -> bool {
        let tag = self.pending_tag.take();
        let running = self.queue.is_empty();
        let old = match (self.queue.back_mut(), self.active.as_mut()) {
            (Some((Queued::Path(old), _)), _) => old,
            (None, Some(Running::Path { mv: old, elapsed })) => {
                *elapsed = 0.0;
                old
            }
            _ => {
                self.pending_tag = tag;
                return false;
            }
        };
        mv.joined = std::mem::take(&mut old.joined);
        mv.joined.extend(tag);
        self.tail = mv.end().or(self.tail);
        *old = mv;
        if running {
            self.started(tag);
        }
        true
    }

    /// Where the next joint move may blend in: the last move queued, or the one in progress
    /// when nothing waits behind it, if it is a joint move with a blending radius (or a joint
    /// path whose last move has one) that has not yet ended.
    pub fn joint_blend_point(&self) -> Option<JointBlendPoint> {
        let from_path = |mv: &PathMove, elapsed: f64| {
            let blend = mv.joint_blendable()?;
            if elapsed >= mv.duration() && mv.duration() > 0.0 {
                return None;
            }
            Some(JointBlendPoint {
                blend: blend.clone(),
                s_now: blend.s0 + mv.distance_at(elapsed),
                q_now: mv.point_at(elapsed),
                v_now: mv.speed_at(elapsed),
            })
        };
        match (self.queue.back(), &self.active) {
            (Some((Queued::Path(mv), _)), _) => from_path(mv, 0.0),
            (Some((Queued::Joint(mv), _)), _) => {
                let jr = self.joint_radius?;
                let mut target = jr.from;
                for (t, &m) in target.iter_mut().zip(&mv.target) {
                    if m.is_finite() {
                        *t = m;
                    }
                }
                Some(JointBlendPoint {
                    blend: JointBlendable::segment(&jr.from, &target, jr.radius, jr.speed, jr.acc)?,
                    s_now: 0.0,
                    q_now: jr.from,
                    v_now: 0.0,
                })
            }
            (Some(_), _) => None,
            (None, Some(Running::Path { mv, elapsed })) => from_path(mv, *elapsed),
            (None, Some(Running::Joint(a))) => {
                let jr = self.joint_radius?;
                if a.done() {
                    return None;
                }
                Some(JointBlendPoint {
                    blend: JointBlendable::segment(
                        &a.start, &a.target, jr.radius, jr.speed, jr.acc,
                    )?,
                    s_now: a.profile.at(a.elapsed),
                    q_now: a.point(),
                    v_now: a.profile.speed_at(a.elapsed),
                })
            }
            (None, _) => None,
        }
    }

    /// Replaces the move of [`Planner::joint_blend_point`] (queued or in progress) by `mv`, the
    /// joint path from where the arm is now with the next joint move blended in; the request
    /// being handled joins its task. `false` when there is no such move.
    pub fn replace_joint_blended(&mut self, mut mv: PathMove) -> bool {
        let tag = self.pending_tag.take();
        let running = self.queue.is_empty();
        let pending = self.joint_radius.is_some();
        let end = mv.end();
        let replaced = match (self.queue.back_mut(), self.active.as_mut()) {
            (Some((Queued::Path(old), _)), _) if old.joint_blend.is_some() => {
                mv.joined = std::mem::take(&mut old.joined);
                mv.joined.extend(tag);
                *old = mv;
                true
            }
            (Some((item @ Queued::Joint(_), _)), _) if pending => {
                mv.joined.extend(tag);
                *item = Queued::Path(mv);
                true
            }
            (None, Some(Running::Path { mv: old, elapsed })) if old.joint_blend.is_some() => {
                *elapsed = 0.0;
                mv.joined = std::mem::take(&mut old.joined);
                mv.joined.extend(tag);
                *old = mv;
                true
            }
            (None, Some(active @ Running::Joint(_))) if pending => {
                mv.joined.extend(tag);
                *active = Running::Path { mv, elapsed: 0.0 };
                true
            }
            _ => false,
        };
        if !replaced {
            self.pending_tag = tag;
            return false;
        }
        self.tail = end.or(self.tail);
        self.joint_radius = None;
        if running {
            self.started(tag);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest joint acceleration along a path, by second differences every 5 ms.
    fn peak_acc(mv: &PathMove) -> f64 {
        let dt = 0.005;
        let steps = (mv.duration() / dt).ceil() as usize;
        let mut peak: f64 = 0.0;
        for k in 1..steps {
            let t = k as f64 * dt;
            let (a, b, c) = (mv.point(t - dt), mv.point(t), mv.point(t + dt));
            for i in 0..7 {
                peak = peak.max(((a[i] - 2.0 * b[i] + c[i]) / (dt * dt)).abs());
            }
        }
        peak
    }

    #[test]
    fn a_cartesian_path_keeps_the_joint_accelerations_within_the_limits() {
        // Two joints along a small circle in joint space (as near a singularity): at 1 m/s
        // over 100 mm the joints would need about 200 rad/s².
        let n = 400;
        let waypoints: Vec<[f64; 7]> = (0..=n)
            .map(|k| {
                let th = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                let mut q = [0.0; 7];
                q[0] = 0.05 * th.cos();
                q[1] = 0.05 * th.sin();
                q
            })
            .collect();
        let fast = [1e6; 7];
        let free = PathMove::new(waypoints.clone(), 100.0, 1000.0, 50000.0, &fast, &fast);
        assert!(peak_acc(&free) > 100.0, "{}", peak_acc(&free));
        let limited = PathMove::new(waypoints, 100.0, 1000.0, 50000.0, &fast, &[20.0; 7]);
        assert!(peak_acc(&limited) <= 20.0 * 1.05, "{}", peak_acc(&limited));
        assert!(limited.duration() > free.duration());
    }
    use crate::emulator::sim_arm::{NoGravity, STATE_MOVING, STATE_SLEEPING, SimArmConfig};

    fn arm_in_mode0() -> SimArm {
        let mut a = SimArm::new(SimArmConfig::default(), Box::new(NoGravity));
        a.motion_enable(8, true);
        a.set_mode(MODE_POSITION);
        a.set_state(0);
        assert!(a.ready());
        a
    }

    fn run(p: &mut Planner, a: &mut SimArm, seconds: f64) -> f64 {
        let dt = 0.002;
        let mut t = 0.0;
        while t < seconds {
            p.drive(a, dt);
            a.step(dt);
            t += dt;
        }
        t
    }

    #[test]
    fn profile_is_trapezoidal_or_triangular() {
        let p = Profile::new(1.0, 0.5, 1.0);
        assert!((p.t1 - 0.5).abs() < 1e-12);
        assert!((p.t - 2.5).abs() < 1e-12);
        assert!((p.at(p.t) - 1.0).abs() < 1e-12);
        assert!((p.at(1.25) - 0.5).abs() < 1e-12);
        let tri = Profile::new(0.01, 1.0, 1.0);
        assert!((tri.t - 0.2).abs() < 1e-12);
        assert!(tri.v < 1.0);
    }

    #[test]
    fn joint_move_reaches_the_target_in_the_profile_time() {
        let mut a = arm_in_mode0();
        let mut p = Planner::default();
        let q0 = a.snapshot().q;
        let mut target = q0;
        target[0] += 0.5;
        target[3] += 0.25;
        assert!(p.push(JointMove {
            target,
            speed: 0.5,
            acc: 2.0
        }));
        // d = 0.5 rad at 0.5 rad/s, 2 rad/s²: 0.25 s ramps, 1.25 s in all.
        run(&mut p, &mut a, 0.6);
        let s = a.snapshot();
        assert_eq!(s.state, STATE_MOVING);
        assert!((s.dq[0] - 0.5).abs() < 1e-6, "{:?}", s.dq);
        // Joints are synchronised: J4 runs at half the speed of J1.
        assert!((s.dq[3] - 0.25).abs() < 1e-6);
        run(&mut p, &mut a, 0.7);
        assert!(!p.busy());
        run(&mut p, &mut a, 0.01);
        let s = a.snapshot();
        assert_eq!(s.state, STATE_SLEEPING);
        for (q, t) in s.q.iter().zip(&target) {
            assert!((q - t).abs() < 1e-9, "{:?}", s.q);
        }
    }

    #[test]
    fn speed_is_capped_at_the_joint_limit_and_stop_clears_the_queue() {
        let mut a = arm_in_mode0();
        let mut p = Planner::default();
        let mut target = a.snapshot().q;
        target[0] += 3.0;
        p.push(JointMove {
            target,
            speed: 100.0,
            acc: 1000.0,
        });
        p.push(JointMove {
            target: [f64::INFINITY; 7],
            speed: 1.0,
            acc: 1.0,
        });
        assert_eq!(p.cmdnum(), 2);
        run(&mut p, &mut a, 0.5);
        let s = a.snapshot();
        assert!(s.dq[0] <= a.config().max_speed[0] + 1e-9);
        a.set_state(4);
        run(&mut p, &mut a, 0.01);
        assert_eq!(p.cmdnum(), 0);
    }

    #[test]
    fn pause_freezes_the_move_and_resume_finishes_it() {
        let mut a = arm_in_mode0();
        let mut p = Planner::default();
        let mut target = a.snapshot().q;
        target[2] -= 0.4;
        p.push(JointMove {
            target,
            speed: 1.0,
            acc: 5.0,
        });
        run(&mut p, &mut a, 0.2);
        a.set_state(3);
        run(&mut p, &mut a, 0.3);
        assert!(p.busy());
        let paused = a.snapshot().q[2];
        run(&mut p, &mut a, 0.2);
        assert_eq!(a.snapshot().q[2], paused);
        a.set_state(0);
        run(&mut p, &mut a, 1.0);
        assert!(!p.busy());
        assert!((a.snapshot().q[2] - target[2]).abs() < 1e-9);
    }

    /// Two joint moves with a radius: the corner of an L in joint space (J1 then J2), and the
    /// planner with the second blended into the first, queued behind nothing.
    fn blended_l(a: &SimArm, radius: f64, speed: f64, acc: f64) -> (Planner, [f64; 7], [f64; 7]) {
        let mut p = Planner::default();
        let q0 = a.snapshot().q;
        let mut c = q0;
        c[0] += 0.8;
        let mut e = c;
        e[1] += 0.6;
        assert!(p.push_joint(
            JointMove {
                target: c,
                speed,
                acc
            },
            radius,
            q0
        ));
        let bp = p
            .joint_blend_point()
            .expect("a joint move with a radius waits");
        assert_eq!((bp.s_now, bp.v_now, bp.q_now), (0.0, 0.0, q0));
        let mut k = Kinematics::new();
        let (mv, chain) = blend_joint(
            &mut k,
            a.config(),
            &bp.blend,
            bp.s_now,
            &bp.q_now,
            bp.v_now,
            &e,
            speed,
            acc,
        )
        .expect("blended");
        assert!(
            chain.len() < 0.8 + 0.6 && chain.len() > 1.2,
            "{}",
            chain.len()
        );
        assert!(p.replace_joint_blended(mv));
        (p, c, e)
    }

    /// Max-norm distance from `q` to the segment `a`–`b` in joint space.
    fn off_segment(q: &[f64; 7], a: &[f64; 7], b: &[f64; 7]) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..7 {
            num += (q[i] - a[i]) * (b[i] - a[i]);
            den += (b[i] - a[i]) * (b[i] - a[i]);
        }
        let f = (num / den).clamp(0.0, 1.0);
        span(q, &lerp7(a, b, f))
    }

    #[test]
    fn a_blended_joint_corner_is_rounded_without_stopping_and_ends_at_the_target() {
        let mut a = arm_in_mode0();
        let q0 = a.snapshot().q;
        let (speed, acc) = (0.3, 5.0);
        let (mut p, c, e) = blended_l(&a, 20.0, speed, acc);
        // One path in the queue for the two moves.
        assert_eq!(p.cmdnum(), 1);
        assert!(p.tail(&q0) == e);
        let Some((Queued::Path(mv), _)) = p.queue.back() else {
            panic!("a path");
        };
        // The path's speed: the commanded one, or lower where the blend's curvature would
        // exceed a joint's acceleration limit.
        let vp = mv.top_speed_acc().0;
        assert!(vp > 0.1 && vp <= speed + 1e-12, "{vp}");
        let mut k = Kinematics::new();
        let pc = k.fk(&c).translation.vector;
        let (e1, e2) = (
            chord_extent(&mut k, &c, &q0, 20.0) * 0.8,
            chord_extent(&mut k, &c, &e, 20.0) * 0.6,
        );
        assert!(e1 > 0.01 && e1 < 0.4 && e2 > 0.01 && e2 < 0.3, "{e1} {e2}");
        let cfg = *a.config();
        let dt = 0.002;
        let (mut t, mut last) = (0.0, q0);
        let mut history = vec![q0];
        let (mut nearest, mut corner_speed, mut left_at) = (f64::INFINITY, 0.0, None);
        while p.busy() && t < 10.0 {
            p.drive(&mut a, dt);
            a.step(dt);
            t += dt;
            let q = a.snapshot().q;
            history.push(q);
            for i in 0..7 {
                let v = (q[i] - last[i]) / dt;
                assert!(v.abs() <= cfg.max_speed[i] * 1.01, "joint {i}: {v} rad/s");
            }
            let off = off_segment(&q, &q0, &c).min(off_segment(&q, &c, &e));
            let d = span(&q, &c);
            if off > 1e-6 {
                // Off the two segments only between where the blend leaves and joins them.
                assert!(d <= e1.max(e2) + 1e-9, "{q:?} at {t}");
                if left_at.is_none() {
                    // It leaves the first segment where the TCP is 20 mm from the corner.
                    let mm = (k.fk(&last).translation.vector - pc).norm() * 1e3;
                    assert!((mm - 20.0).abs() < 2.0, "{mm} mm");
                    left_at = Some(t);
                }
            }
            if d < nearest {
                nearest = d;
                corner_speed = span(&q, &last) / dt;
            }
            last = q;
        }
        // Joint accelerations within the limits, by second differences every 10 ms.
        let h = 5;
        for w in history.windows(2 * h + 1) {
            for (i, &amax) in cfg.max_acc.iter().enumerate() {
                let acc = (w[0][i] - 2.0 * w[h][i] + w[2 * h][i]) / (h as f64 * dt).powi(2);
                assert!(acc.abs() <= amax * 1.05, "joint {i}: {acc} rad/s²");
            }
        }
        assert!(left_at.is_some(), "the path never left the segments");
        // Near the corner, never through it, and at speed there.
        assert!(
            nearest > 0.1 * e1.min(e2) && nearest < e1.max(e2),
            "{nearest}"
        );
        assert!(
            corner_speed > 0.9 * vp,
            "{corner_speed} rad/s at the corner"
        );
        // The target exactly.
        run(&mut p, &mut a, 0.05);
        let s = a.snapshot();
        assert_eq!(s.state, STATE_SLEEPING);
        for (q, t) in s.q.iter().zip(&e) {
            assert!((q - t).abs() < 1e-12, "{:?}", s.q);
        }
        // Faster than two moves that stop at the corner.
        let apart = Profile::new(0.8, vp, acc).duration() + Profile::new(0.6, vp, acc).duration();
        assert!(t < apart, "{t} s, {apart} s with a stop");
    }

    #[test]
    fn a_blended_joint_path_keeps_the_joint_limits() {
        // Commanded far beyond the arm's limits: the path slows where a joint would exceed them.
        let mut a = arm_in_mode0();
        let (mut p, _, e) = blended_l(&a, 5.0, 100.0, 1000.0);
        let Some((Queued::Path(mv), _)) = p.queue.back() else {
            panic!("a path");
        };
        let cfg = *a.config();
        assert!(peak_acc(mv) <= cfg.max_acc[0] * 1.05, "{}", peak_acc(mv));
        // The path's last point is the target itself.
        assert_eq!(mv.point_at(mv.duration()), e);
        assert_eq!(mv.point_at(mv.duration() + 1.0), e);
        let dt = 0.002;
        let mut last = a.snapshot().q;
        let mut t = 0.0;
        while p.busy() && t < 60.0 {
            p.drive(&mut a, dt);
            a.step(dt);
            t += dt;
            let q = a.snapshot().q;
            for i in 0..7 {
                let w = (q[i] - last[i]).abs() / dt;
                assert!(w <= cfg.max_speed[i] * 1.01, "joint {i}: {w} rad/s at {t}");
            }
            last = q;
        }
        run(&mut p, &mut a, 0.05);
        let off = span(&a.snapshot().q, &e);
        assert!(off < 1e-9, "{off} rad from the target after {t} s");
    }

    #[test]
    fn a_joint_move_joined_while_the_first_runs_keeps_the_speed() {
        let mut a = arm_in_mode0();
        let mut p = Planner::default();
        let q0 = a.snapshot().q;
        let mut c = q0;
        c[0] += 0.8;
        let mut e = c;
        e[1] -= 0.6;
        e[2] += 0.3;
        assert!(p.push_joint(
            JointMove {
                target: c,
                speed: 1.0,
                acc: 5.0
            },
            20.0,
            q0
        ));
        // 0.4 s in: cruising at 1 rad/s.
        run(&mut p, &mut a, 0.4);
        let bp = p.joint_blend_point().expect("running, nothing behind it");
        assert!((bp.v_now - 1.0).abs() < 1e-9, "{}", bp.v_now);
        let mut k = Kinematics::new();
        let (mv, _) = blend_joint(
            &mut k,
            a.config(),
            &bp.blend,
            bp.s_now,
            &bp.q_now,
            bp.v_now,
            &e,
            1.0,
            5.0,
        )
        .expect("blended");
        assert!((mv.speed_at(0.0) - 1.0).abs() < 1e-9);
        assert_eq!(mv.point_at(0.0), bp.q_now);
        // The speed the blend allows (lower where its curvature would exceed a joint's
        // acceleration limit): the arm slows to it before the blend begins.
        let vp = mv.top_speed_acc().0;
        assert!(vp > 0.1 && vp <= 1.0 + 1e-12, "{vp}");
        assert!(p.replace_joint_blended(mv));
        assert_eq!(p.cmdnum(), 1);
        let dt = 0.002;
        let mut last = a.snapshot().q;
        let mut slowest = f64::INFINITY;
        let mut t = 0.0;
        while p.busy() && t < 30.0 {
            p.drive(&mut a, dt);
            a.step(dt);
            t += dt;
            let q = a.snapshot().q;
            if span(&q, &c) < 0.15 {
                slowest = slowest.min(span(&q, &last) / dt);
            }
            last = q;
        }
        // At that speed through the corner.
        assert!(slowest > 0.9 * vp, "{slowest} rad/s, {vp}");
        run(&mut p, &mut a, 0.05);
        assert!(span(&a.snapshot().q, &e) < 1e-12);
        // Too close to the corner at full speed: too late to blend, the arm stops there.
        let mut p = Planner::default();
        let mut a = arm_in_mode0();
        assert!(p.push_joint(
            JointMove {
                target: c,
                speed: 1.0,
                acc: 5.0
            },
            20.0,
            q0
        ));
        run(&mut p, &mut a, 0.95);
        let bp = p.joint_blend_point().expect("still running");
        assert!(0.8 - bp.s_now < 0.01, "{}", bp.s_now);
        let late = blend_joint(
            &mut k,
            a.config(),
            &bp.blend,
            bp.s_now,
            &bp.q_now,
            bp.v_now,
            &e,
            1.0,
            5.0,
        );
        assert!(late.is_none());
    }

    #[test]
    fn a_chain_of_joint_moves_with_a_radius_blends_every_corner_and_a_stop_empties_it() {
        let mut a = arm_in_mode0();
        let mut p = Planner::default();
        let mut k = Kinematics::new();
        let q0 = a.snapshot().q;
        // UFACTORY's 2005-move_arc_joint example: three poses twice, 50°/s, 500°/s², 20 mm.
        let deg = [
            [0.0, 14.0, -25.0, 13.0, 12.6, 0.0, 0.0],
            [-14.0, 40.0, -73.0, 20.0, 33.4, -13.8, 0.0],
            [21.9, 50.0, -80.0, 30.0, 36.0, 29.0, 0.0],
        ];
        let poses: Vec<[f64; 7]> = (0..6).map(|n| deg[n % 3].map(f64::to_radians)).collect();
        for (n, &target) in poses.iter().enumerate() {
            let mv = JointMove {
                target,
                speed: 0.87,
                acc: 8.7,
            };
            let radius = if n + 1 == poses.len() { 0.0 } else { 20.0 };
            if let Some(bp) = p.joint_blend_point() {
                let (path, chain) = blend_joint(
                    &mut k,
                    a.config(),
                    &bp.blend,
                    bp.s_now,
                    &bp.q_now,
                    bp.v_now,
                    &target,
                    0.87,
                    8.7,
                )
                .expect("blended");
                let corner = bp.blend.corner().expect("a corner");
                let next = (radius > 0.0).then_some(JointBlendable {
                    chain,
                    s0: bp.s_now,
                    segment_start: corner,
                    radius,
                    speed: 0.87,
                    acc: 8.7,
                });
                assert!(p.replace_joint_blended(path.with_joint_blend(next)));
            } else {
                assert!(p.push_joint(mv, radius, p.tail(&q0)));
            }
        }
        assert_eq!(p.cmdnum(), 1);
        // The last move has no radius: nothing blends into it.
        assert!(p.joint_blend_point().is_none());
        let Some((Queued::Path(mv), _)) = p.queue.back() else {
            panic!("a path");
        };
        let vp = mv.top_speed_acc().0;
        assert!(vp > 0.05, "{vp}");
        let dt = 0.002;
        let mut last = a.snapshot().q;
        let mut t = 0.0;
        let mut slowest = f64::INFINITY;
        while p.busy() && t < 60.0 {
            p.drive(&mut a, dt);
            a.step(dt);
            t += dt;
            let q = a.snapshot().q;
            // Between the start and the end ramps: at the path's speed through every corner.
            if span(&q, &q0) > 0.15 && span(&q, &poses[5]) > 0.15 {
                slowest = slowest.min(span(&q, &last) / dt);
            }
            last = q;
        }
        assert!(slowest > 0.9 * vp, "{slowest} rad/s, {vp}");
        run(&mut p, &mut a, 0.05);
        assert!(span(&a.snapshot().q, &poses[5]) < 1e-12);

        // Again, stopped halfway: the queue empties.
        let mut a = arm_in_mode0();
        let (mut p, _, _) = blended_l(&a, 20.0, 1.0, 5.0);
        run(&mut p, &mut a, 0.5);
        assert!(p.busy());
        a.set_state(4);
        run(&mut p, &mut a, 0.01);
        assert_eq!(p.cmdnum(), 0);
        assert!(p.joint_blend_point().is_none());
    }

    #[test]
    fn a_reversing_joint_move_is_not_blended() {
        let a = arm_in_mode0();
        let mut p = Planner::default();
        let q0 = a.snapshot().q;
        let mut c = q0;
        c[0] += 0.5;
        assert!(p.push_joint(
            JointMove {
                target: c,
                speed: 1.0,
                acc: 5.0
            },
            20.0,
            q0
        ));
        let bp = p.joint_blend_point().expect("waits");
        let mut k = Kinematics::new();
        let back = blend_joint(&mut k, a.config(), &bp.blend, 0.0, &q0, 0.0, &q0, 1.0, 5.0);
        assert!(back.is_none());
        // Without a radius, nothing waits to be blended.
        let mut p = Planner::default();
        assert!(p.push_joint(
            JointMove {
                target: c,
                speed: 1.0,
                acc: 5.0
            },
            0.0,
            q0
        ));
        assert!(p.joint_blend_point().is_none());
    }
}
