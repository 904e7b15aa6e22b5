//! Cartesian moves of mode 0: a straight line of the tool centre point with the orientation
//! interpolated by slerp (`set_position`, tool-frame and relative moves), and circular arcs
//! (`move_circle`), solved into joint paths by the IK of [`super::kinematics`] before they are
//! queued.
//!
//! The path is sampled every [`SAMPLE_MM`] (or [`SAMPLE_RAD`] of rotation), each sample solved
//! from the previous one; a sample without a solution, or a jump between two samples (a
//! singularity on the way), makes the move fail with the controller's kinematic error (21) before
//! the arm moves. The length is run with a trapezoidal profile at the commanded speed (mm/s) and
//! acceleration (mm/s²); a pure rotation runs at [`ROT_SPEED`]. Where a joint would exceed its
//! speed limit the whole path slows down.

use super::kinematics::Kinematics;
use super::motion::{PathMove, Profile};
use super::sim_arm::SimArmConfig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Path sampling step along the line, mm.
pub const SAMPLE_MM: f64 = 2.0;
/// Path sampling step of the orientation, rad.
pub const SAMPLE_RAD: f64 = 0.02;
/// Most samples of one path.
pub const MAX_SAMPLES: usize = 4000;
/// Emulator policy: the largest joint step between two path samples before the path counts as
/// passing a singularity, rad. Leaving a wrist singularity (the home pose has J5 and J7 in line)
/// can take a step of several tenths of a radian in the first sample, which the path then runs
/// at the joint speed limit: the tool leaves the line by at most one sample there.
pub const MAX_SAMPLE_JUMP: f64 = 1.0;
/// Emulator policy: rotation speed of the tool in a pure reorientation, rad/s.
pub const ROT_SPEED: f64 = 1.0;
/// Emulator policy: rotation acceleration of the tool in a pure reorientation, rad/s².
pub const ROT_ACC: f64 = 10.0;

/// Why a Cartesian move cannot be run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    /// A point of the path has no IK solution within the joint limits.
    #[error("a point of the path is out of reach")]
    Unreachable,
    /// The path crosses a singularity (the joints would jump).
    #[error("the path passes a singularity")]
    Singular,
}

/// Points of a blend's arc-length table.
const BLEND_TABLE: usize = 256;
/// Emulator policy: the shortest blend worth making, mm (a shorter one stops at the corner).
pub const MIN_BLEND_MM: f64 = 0.5;
/// Emulator policy: corners sharper than this (the next line almost reverses the last) are not
/// blended: the arm stops there, rad.
pub const MAX_BLEND_TURN: f64 = 175.0 * std::f64::consts::PI / 180.0;

/// One piece of a chain of blended lines.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    /// A straight line, orientation by slerp.
    Line {
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        /// Length, mm.
        len: f64,
    },
    /// A parabolic blend (a quadratic Bézier curve from `p1` to `p2` with `c`, the corner, as
    /// its control point): tangent to both lines where it meets them, within the blending
    /// radius of the corner and never through it.
    Blend {
        p1: Vector3<f64>,
        c: Vector3<f64>,
        p2: Vector3<f64>,
        r1: UnitQuaternion<f64>,
        r2: UnitQuaternion<f64>,
        /// Arc length, mm, at the curve parameter k / `BLEND_TABLE`.
        table: Vec<f64>,
    },
}

impl Piece {
    fn len(&self) -> f64 {
        match self {
            Piece::Line { len, .. } => *len,
            Piece::Blend { table, .. } => table.last().copied().unwrap_or(0.0),
        }
    }

    /// The pose `s` mm from the piece's start.
    fn pose_at(&self, s: f64) -> Isometry3<f64> {
        match self {
            Piece::Line { from, to, len } => {
                let f = if *len > 0.0 {
                    (s / len).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                lerp_pose(from, to, f)
            }
            Piece::Blend {
                p1,
                c,
                p2,
                r1,
                r2,
                table,
            } => {
                // Invert the arc-length table.
                let i = table.partition_point(|&l| l < s).clamp(1, BLEND_TABLE);
                let (l0, l1) = (table[i - 1], table[i]);
                let f = if l1 > l0 {
                    ((s - l0) / (l1 - l0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let u = (i as f64 - 1.0 + f) / BLEND_TABLE as f64;
                let p = bezier(p1, c, p2, u);
                let r = r1.try_slerp(r2, u, 1e-9).unwrap_or(*r2);
                Isometry3::from_parts(Translation3::from(p), r)
            }
        }
    }
}

fn bezier(p1: &Vector3<f64>, c: &Vector3<f64>, p2: &Vector3<f64>, u: f64) -> Vector3<f64> {
    let w = 1.0 - u;
    p1 * (w * w) + c * (2.0 * w * u) + p2 * (u * u)
}

fn lerp_pose(from: &Isometry3<f64>, to: &Isometry3<f64>, f: f64) -> Isometry3<f64> {
    let p = from.translation.vector.lerp(&to.translation.vector, f);
    let r = from
        .rotation
        .try_slerp(&to.rotation, f, 1e-9)
        .unwrap_or(to.rotation);
    Isometry3::from_parts(Translation3::from(p), r)
}

/// Lines joined by blends, measured by the length of the TCP's path (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pieces: Vec<Piece>,
}

impl Chain {
    /// Length, mm.
    pub fn len(&self) -> f64 {
        self.pieces.iter().map(Piece::len).sum()
    }

    /// `true` when the chain has no length.
    pub fn is_empty(&self) -> bool {
        self.len() <= 0.0
    }

    /// The pose `s` mm along the chain.
    pub fn pose_at(&self, s: f64) -> Isometry3<f64> {
        let mut rest = s;
        for (k, p) in self.pieces.iter().enumerate() {
            let l = p.len();
            if rest <= l || k + 1 == self.pieces.len() {
                return p.pose_at(rest.min(l));
            }
            rest -= l;
        }
        Isometry3::identity()
    }
}

/// What a linear move with a blending radius keeps for the move that may follow it.
#[derive(Debug, Clone, PartialEq)]
pub struct Blendable {
    /// The path's geometry from where its joint waypoints start (`s0` mm along it).
    pub chain: Chain,
    /// Arc length of the chain at the path's first waypoint, mm.
    pub s0: f64,
    /// Blending radius of the corner at the chain's end, mm (> 0).
    pub radius: f64,
    /// The move's commanded speed (mm/s) and acceleration (mm/s²).
    pub speed: f64,
    /// See `speed`.
    pub acc: f64,
}

/// Shape of a path from its start pose.
enum Shape {
    Line {
        to: Isometry3<f64>,
    },
    /// `len` mm of a chain from `s0` mm.
    Chain {
        chain: Chain,
        s0: f64,
        len: f64,
    },
    Arc {
        center: Vector3<f64>,
        /// Unit vectors of the circle's plane: `u` towards the start, `v` along the motion.
        u: Vector3<f64>,
        v: Vector3<f64>,
        radius: f64,
        sweep: f64,
        /// Orientation at the end.
        rot_end: UnitQuaternion<f64>,
    },
}

fn pose_at(start: &Isometry3<f64>, shape: &Shape, s: f64) -> Isometry3<f64> {
    match shape {
        Shape::Line { to } => lerp_pose(start, to, s),
        Shape::Chain { chain, s0, len } => chain.pose_at(s0 + s * len),
        Shape::Arc {
            center,
            u,
            v,
            radius,
            sweep,
            rot_end,
        } => {
            let a = sweep * s;
            let p = center + (u * a.cos() + v * a.sin()) * *radius;
            let r = start
                .rotation
                .try_slerp(rot_end, s, 1e-9)
                .unwrap_or(*rot_end);
            Isometry3::from_parts(Translation3::from(p), r)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn plan(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    start_q: &[f64; 7],
    shape: &Shape,
    lin_mm: f64,
    rot_rad: f64,
    speed: f64,
    acc: f64,
) -> Result<PathMove, PathError> {
    let waypoints = solve(kin, cfg, start_q, shape, lin_mm, rot_rad, SAMPLE_MM)?;
    // Whichever of translation and rotation takes longer sets the pace.
    let lin = Profile::new(lin_mm, speed, acc);
    let rot = Profile::new(rot_rad, ROT_SPEED, ROT_ACC);
    let (d, v, a) = if lin.duration() >= rot.duration() {
        (lin_mm, speed, acc)
    } else {
        (rot_rad, ROT_SPEED, ROT_ACC)
    };
    Ok(PathMove::new(
        waypoints,
        d,
        v,
        a,
        &cfg.max_speed,
        &cfg.max_acc,
    ))
}

/// The joint waypoints of `shape` from `start_q`, at equal steps of its parameter (about
/// `step_mm` long, at most [`MAX_SAMPLES`]).
fn solve(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    start_q: &[f64; 7],
    shape: &Shape,
    lin_mm: f64,
    rot_rad: f64,
    step_mm: f64,
) -> Result<Vec<[f64; 7]>, PathError> {
    let start = kin.fk(start_q);
    let n0 = ((lin_mm / step_mm).max(rot_rad / SAMPLE_RAD).ceil() as usize).clamp(1, MAX_SAMPLES);
    // Near a singularity a joint may have to turn fast for a small step of the tool: sample
    // finer before calling it a jump (a real branch change stays a jump however fine).
    let mut n = n0;
    loop {
        match solve_samples(kin, cfg, start_q, &start, shape, n) {
            Ok(w) => return Ok(w),
            Err(e) if n >= MAX_SAMPLES || n >= n0 * 16 => return Err(e),
            Err(_) => n = (n * 4).min(MAX_SAMPLES),
        }
    }
}

fn solve_samples(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    start_q: &[f64; 7],
    start: &Isometry3<f64>,
    shape: &Shape,
    n: usize,
) -> Result<Vec<[f64; 7]>, PathError> {
    let mut waypoints = Vec::with_capacity(n + 1);
    waypoints.push(*start_q);
    let mut q = *start_q;
    for k in 1..=n {
        let target = pose_at(start, shape, k as f64 / n as f64);
        let sol = kin
            .ik(&target, &q, &cfg.lower, &cfg.upper, 100)
            .ok_or(PathError::Unreachable)?;
        if (0..7).any(|i| (sol[i] - q[i]).abs() > MAX_SAMPLE_JUMP) {
            return Err(PathError::Singular);
        }
        q = sol;
        waypoints.push(q);
    }
    Ok(waypoints)
}

/// A straight line of the TCP from its pose at `start_q` to `to`, orientation by slerp.
pub fn line(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    start_q: &[f64; 7],
    to: &Isometry3<f64>,
    speed: f64,
    acc: f64,
) -> Result<PathMove, PathError> {
    // The target itself first: an unreachable target fails fast, with the robust solver.
    if kin.ik_robust(to, start_q, &cfg.lower, &cfg.upper).is_none() {
        return Err(PathError::Unreachable);
    }
    let start = kin.fk(start_q);
    let lin_mm = (to.translation.vector - start.translation.vector).norm() * 1000.0;
    let rot_rad = start.rotation.angle_to(&to.rotation);
    plan(
        kin,
        cfg,
        start_q,
        &Shape::Line { to: *to },
        lin_mm,
        rot_rad,
        speed,
        acc,
    )
}

/// What a line from the TCP's pose at `start_q` to `to` with a blending radius (mm, > 0) keeps
/// for the move that may follow it; `None` when the rotation, not the length, sets the line's
/// pace (such a line cannot be blended by length).
pub fn blendable_line(
    kin: &mut Kinematics,
    start_q: &[f64; 7],
    to: &Isometry3<f64>,
    speed: f64,
    acc: f64,
    radius: f64,
) -> Option<Blendable> {
    let start = kin.fk(start_q);
    let lin_mm = (to.translation.vector - start.translation.vector).norm() * 1000.0;
    let rot_rad = start.rotation.angle_to(&to.rotation);
    let lin = Profile::new(lin_mm, speed, acc);
    let rot = Profile::new(rot_rad, ROT_SPEED, ROT_ACC);
    if lin_mm <= 0.0 || lin.duration() < rot.duration() || radius.is_nan() || radius <= 0.0 {
        return None;
    }
    Some(Blendable {
        chain: Chain {
            pieces: vec![Piece::Line {
                from: start,
                to: *to,
                len: lin_mm,
            }],
        },
        s0: 0.0,
        radius,
        speed,
        acc,
    })
}

/// Joins a line to `to` onto a path that ends at a corner with a blending radius: the path
/// leaves its last line `r` mm before the corner (`r`: the radius, at most what is left of that
/// line ahead of `s_now` and half the new line) and joins the new line `r` mm after it along a
/// parabolic blend, without stopping. The result runs from `s_now` mm along `prev`'s chain,
/// where the arm is at `q_now` with path speed `v_now` (mm/s), to `to`, at the lower of the two
/// moves' speeds and accelerations (and never turning the tool faster than [`ROT_SPEED`] on
/// average), slowed where a joint would exceed its limits. Returns the path and its chain;
/// `Ok(None)` when the corner cannot be blended (the line is nearly reversed, or too little is
/// left of the last line): the arm then stops at the corner, as the controller does.
#[allow(clippy::too_many_arguments)]
pub fn blend(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    prev: &Blendable,
    s_now: f64,
    q_now: &[f64; 7],
    v_now: f64,
    to: &Isometry3<f64>,
    speed: f64,
    acc: f64,
) -> Result<Option<(PathMove, Chain)>, PathError> {
    let Some(Piece::Line {
        from,
        to: corner,
        len,
    }) = prev.chain.pieces.last().cloned()
    else {
        return Ok(None);
    };
    if kin.ik_robust(to, q_now, &cfg.lower, &cfg.upper).is_none() {
        return Err(PathError::Unreachable);
    }
    let total = prev.chain.len();
    let c = corner.translation.vector;
    let d2 = to.translation.vector - c;
    let len2 = d2.norm() * 1000.0;
    let d1 = c - from.translation.vector;
    if len <= 0.0 || len2 <= 0.0 || d1.norm() <= 0.0 {
        return Ok(None);
    }
    let turn = d1.normalize().dot(&d2.normalize()).clamp(-1.0, 1.0).acos();
    let avail = total - s_now.max(total - len);
    let r = prev.radius.min(avail).min(len2 / 2.0);
    if turn > MAX_BLEND_TURN || r.is_nan() || r < MIN_BLEND_MM {
        return Ok(None);
    }
    let cut = lerp_pose(&from, &corner, (len - r) / len);
    let join = lerp_pose(&corner, to, r / len2);
    let (p1, p2) = (cut.translation.vector, join.translation.vector);
    let mut table = Vec::with_capacity(BLEND_TABLE + 1);
    table.push(0.0);
    let mut last = p1;
    let mut arc = 0.0;
    for k in 1..=BLEND_TABLE {
        let p = bezier(&p1, &c, &p2, k as f64 / BLEND_TABLE as f64);
        arc += (p - last).norm() * 1000.0;
        table.push(arc);
        last = p;
    }
    let mut pieces = prev.chain.pieces.clone();
    pieces.pop();
    pieces.push(Piece::Line {
        from,
        to: cut,
        len: len - r,
    });
    pieces.push(Piece::Blend {
        p1,
        c,
        p2,
        r1: cut.rotation,
        r2: join.rotation,
        table,
    });
    pieces.push(Piece::Line {
        from: join,
        to: *to,
        len: len2 - r,
    });
    let chain = Chain { pieces };
    let rest = chain.len() - s_now;
    let rot_rad = chain.pose_at(s_now).rotation.angle_to(&corner.rotation)
        + corner.rotation.angle_to(&to.rotation);
    let shape = Shape::Chain {
        chain: chain.clone(),
        s0: s_now,
        len: rest,
    };
    // Samples fine enough to resolve the blend's curvature (a quarter of its radius), which
    // the joint acceleration limits are checked on.
    let waypoints = solve(
        kin,
        cfg,
        q_now,
        &shape,
        rest,
        rot_rad,
        SAMPLE_MM.min(r / 4.0),
    )?;
    let mut v = speed.min(prev.speed);
    if rot_rad > 0.0 {
        v = v.min(ROT_SPEED * rest / rot_rad);
    }
    let a = acc.min(prev.acc);
    let mv = PathMove::with_start(waypoints, rest, v, a, v_now, &cfg.max_speed, &cfg.max_acc);
    // Where the joined path must be slower than the arm now is, it has to have slowed before
    // the blend begins; otherwise it is too late to blend.
    let (vp, ap) = mv.top_speed_acc();
    if v_now > vp && (v_now * v_now - vp * vp) / (2.0 * ap) > avail - r {
        return Ok(None);
    }
    Ok(Some((mv, chain)))
}

/// `move_circle`: the circle through the TCP's position at `start_q`, `p1` and `p2`, run for
/// `percent` % of its circumference from the start towards `p1`; the orientation goes from the
/// start's to `p2`'s by slerp over the whole move. `None` when the three points do not define a
/// circle (the controller's error 32, three-point circle calculation).
#[allow(clippy::too_many_arguments)]
pub fn circle(
    kin: &mut Kinematics,
    cfg: &SimArmConfig,
    start_q: &[f64; 7],
    p1: &Isometry3<f64>,
    p2: &Isometry3<f64>,
    percent: f64,
    speed: f64,
    acc: f64,
) -> Option<Result<PathMove, PathError>> {
    let start = kin.fk(start_q);
    let a = start.translation.vector;
    let b = p1.translation.vector;
    let c = p2.translation.vector;
    // Circumcentre of the triangle a, b, c.
    let ab = b - a;
    let ac = c - a;
    let n = ab.cross(&ac);
    let n2 = n.norm_squared();
    if n2 < 1e-12 || !(percent.is_finite() && percent > 0.0) {
        return None;
    }
    let center =
        a + (ac.norm_squared() * n.cross(&ab) + ab.norm_squared() * ac.cross(&n)) / (2.0 * n2);
    let radius = (a - center).norm();
    let u = (a - center) / radius;
    let axis = n / n2.sqrt();
    let v = axis.cross(&u);
    let sweep = 2.0 * std::f64::consts::PI * percent / 100.0;
    let shape = Shape::Arc {
        center,
        u,
        v,
        radius,
        sweep,
        rot_end: p2.rotation,
    };
    let lin_mm = radius * sweep * 1000.0;
    let rot_rad = start.rotation.angle_to(&p2.rotation);
    Some(plan(kin, cfg, start_q, &shape, lin_mm, rot_rad, speed, acc))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::kinematics::{iso_of, pose_of};

    #[test]
    fn a_line_keeps_the_tcp_on_the_segment() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let q0 = cfg.initial_q;
        let start = k.fk(&q0);
        let mut p = pose_of(&start);
        p[0] += 80.0;
        p[2] -= 50.0;
        let to = iso_of(&p);
        let mv = line(&mut k, &cfg, &q0, &to, 100.0, 1000.0).expect("reachable");
        // 94.3 mm at 100 mm/s with 0.1 s ramps: about 1.04 s.
        assert!(
            (mv.duration() - (0.943 + 0.1)).abs() < 0.01,
            "{}",
            mv.duration()
        );
        let end = k.fk(&mv.end().expect("waypoints"));
        assert!((end.translation.vector - to.translation.vector).norm() < 1e-6);
        assert!(end.rotation.angle_to(&to.rotation) < 1e-5);
    }

    #[test]
    fn a_line_leaving_the_wrist_singularity_of_home_is_solved() {
        // At q = 0 the axes of J5 and J7 line up; a line that turns the tool by 0.93 rad
        // about x from there (the SDK's 1007 example, roll −180 given in rad).
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let to = iso_of(&[300.0, 0.0, 150.0, -180.0, 0.0, 0.0]);
        let mv = line(&mut k, &cfg, &[0.0; 7], &to, 100.0, 2000.0).expect("solved");
        let end = k.fk(&mv.end().expect("waypoints"));
        assert!((end.translation.vector - to.translation.vector).norm() < 1e-6);
    }

    #[test]
    fn out_of_reach_is_refused() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let to = iso_of(&[1200.0, 0.0, 200.0, std::f64::consts::PI, 0.0, 0.0]);
        assert_eq!(
            line(&mut k, &cfg, &cfg.initial_q, &to, 100.0, 1000.0),
            Err(PathError::Unreachable)
        );
    }

    /// Distance from `p` to the segment `a`–`b`, m.
    fn to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        let ab = b - a;
        let f = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        (p - (a + ab * f)).norm()
    }

    /// Start, corner and end of an L in the horizontal plane from the initial pose, and the
    /// two lines' targets.
    fn corner_case(k: &mut Kinematics, cfg: &SimArmConfig) -> (Isometry3<f64>, Isometry3<f64>) {
        let start = k.fk(&cfg.initial_q);
        let mut c = pose_of(&start);
        c[0] += 80.0;
        let mut e = c;
        e[1] += 80.0;
        (iso_of(&c), iso_of(&e))
    }

    #[test]
    fn a_blend_leaves_the_corner_within_the_radius_and_joins_the_next_line() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let q0 = cfg.initial_q;
        let a = k.fk(&q0).translation.vector;
        let (corner, end) = corner_case(&mut k, &cfg);
        let (c, e) = (corner.translation.vector, end.translation.vector);
        let radius = 20.0;
        let prev = blendable_line(&mut k, &q0, &corner, 100.0, 1000.0, radius).expect("by length");
        let (mv, chain) = blend(&mut k, &cfg, &prev, 0.0, &q0, 0.0, &end, 100.0, 1000.0)
            .expect("reachable")
            .expect("blended");
        // The parabola is shorter than the two legs it cuts: 160 − 40 + its length.
        assert!(
            chain.len() < 160.0 && chain.len() > 150.0,
            "{}",
            chain.len()
        );
        let dt = 0.002;
        let steps = (mv.duration() / dt).ceil() as usize;
        let mut nearest = f64::INFINITY;
        let mut last = mv.point_at(0.0);
        let mut last_p = k.fk(&last).translation.vector;
        for n in 1..=steps {
            let t = n as f64 * dt;
            let q = mv.point_at(t);
            let p = k.fk(&q).translation.vector;
            for i in 0..7 {
                assert!(
                    q[i] >= cfg.lower[i] && q[i] <= cfg.upper[i],
                    "joint {i} at {t}"
                );
                let w = (q[i] - last[i]).abs() / dt;
                assert!(w <= cfg.max_speed[i] * 1.01, "joint {i} at {w} rad/s");
            }
            let off_line = to_segment(&p, &a, &c).min(to_segment(&p, &c, &e));
            let d = (p - c).norm();
            // Off the two lines only within the radius of the corner.
            assert!(
                off_line < 1e-4 || d <= radius / 1000.0 + 1e-6,
                "{p:?} at {t}"
            );
            nearest = nearest.min(d);
            // Never faster than commanded; moving all the way between the ramps.
            let v = (p - last_p).norm() / dt * 1000.0;
            assert!(v <= 100.0 * 1.02, "{v} mm/s at {t}");
            if t > 0.15 && t < mv.duration() - 0.15 {
                assert!(v > 50.0, "{v} mm/s at {t}");
            }
            last = q;
            last_p = p;
        }
        // Past the corner at 20 mm · √2 / 4 ≈ 7 mm, never through it.
        assert!(nearest > 0.005 && nearest < 0.008, "{nearest}");
        let end_q = mv.end().expect("waypoints");
        assert!((k.fk(&end_q).translation.vector - e).norm() < 1e-6);
    }

    #[test]
    fn a_blend_joined_while_the_first_line_runs_keeps_the_speed() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let q0 = cfg.initial_q;
        let (corner, end) = corner_case(&mut k, &cfg);
        let first = line(&mut k, &cfg, &q0, &corner, 100.0, 1000.0).expect("reachable");
        let prev = blendable_line(&mut k, &q0, &corner, 100.0, 1000.0, 10.0).expect("by length");
        // 0.4 s in: cruising at 100 mm/s, 35 mm along.
        let t = 0.4;
        let (s, v, q) = (first.distance_at(t), first.speed_at(t), first.point_at(t));
        assert!((v - 100.0).abs() < 1e-9 && (s - 35.0).abs() < 1e-6);
        let (mv, _) = blend(&mut k, &cfg, &prev, s, &q, v, &end, 100.0, 1000.0)
            .expect("reachable")
            .expect("blended");
        assert!((mv.speed_at(0.0) - 100.0).abs() < 1e-9);
        assert_eq!(mv.point_at(0.0), q);
        // 35 mm to the blend, about 15 mm of blend and 70 mm on: 120 mm at 100 mm/s and the
        // 0.05 s the stop adds.
        assert!((mv.duration() - 1.26).abs() < 0.02, "{}", mv.duration());
        // 1.25 mm before the corner, slowing through 50 mm/s: a tight blend of 1.25 mm.
        let late = first.distance_at(0.85);
        let tight = blend(
            &mut k,
            &cfg,
            &prev,
            late,
            &first.point_at(0.85),
            first.speed_at(0.85),
            &end,
            100.0,
            1000.0,
        );
        assert!(matches!(tight, Ok(Some(_))));
        // The same point at 100 mm/s: the blend that tight needs a slower pass than the arm
        // can slow to before it; too late, the arm stops at the corner.
        let none = blend(
            &mut k,
            &cfg,
            &prev,
            late,
            &first.point_at(0.85),
            100.0,
            &end,
            100.0,
            1000.0,
        );
        assert!(matches!(none, Ok(None)));
        // Less than MIN_BLEND_MM before it: too late at any speed.
        let later = first.distance_at(0.87);
        assert!(80.0 - later < MIN_BLEND_MM, "{later}");
        let none = blend(
            &mut k,
            &cfg,
            &prev,
            later,
            &first.point_at(0.87),
            30.0,
            &end,
            100.0,
            1000.0,
        );
        assert!(matches!(none, Ok(None)));
    }

    #[test]
    fn a_reversing_line_is_not_blended() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let q0 = cfg.initial_q;
        let start = k.fk(&q0);
        let (corner, _) = corner_case(&mut k, &cfg);
        let prev = blendable_line(&mut k, &q0, &corner, 100.0, 1000.0, 20.0).expect("by length");
        let back = blend(&mut k, &cfg, &prev, 0.0, &q0, 0.0, &start, 100.0, 1000.0);
        assert!(matches!(back, Ok(None)));
    }
}
