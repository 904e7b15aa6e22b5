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

/// Shape of a path from its start pose.
enum Shape {
    Line {
        to: Isometry3<f64>,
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
        Shape::Line { to } => {
            let p = start.translation.vector.lerp(&to.translation.vector, s);
            let r = start
                .rotation
                .try_slerp(&to.rotation, s, 1e-9)
                .unwrap_or(to.rotation);
            Isometry3::from_parts(Translation3::from(p), r)
        }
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
    let start = kin.fk(start_q);
    let n0 = ((lin_mm / SAMPLE_MM).max(rot_rad / SAMPLE_RAD).ceil() as usize).clamp(1, MAX_SAMPLES);
    // Near a singularity a joint may have to turn fast for a small step of the tool: sample
    // finer before calling it a jump (a real branch change stays a jump however fine).
    let mut n = n0;
    let waypoints = loop {
        match solve_samples(kin, cfg, start_q, &start, shape, n) {
            Ok(w) => break w,
            Err(e) if n >= MAX_SAMPLES || n >= n0 * 16 => return Err(e),
            Err(_) => n = (n * 4).min(MAX_SAMPLES),
        }
    };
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
}
