//! The control laws: each turns one arm's target (or leader joints) into a joint increment `Δq`
//! for this tick. Nothing here limits anything; [`super::safety`] does that, alike for every law.
//!
//! - **unibidex**: Eq. (1) (Cartesian tracking + joint matching + damping, see [`super::dls`]),
//!   then the null-space pull toward the nearest `Q_ref` pair.
//! - **naive-vr**: damped least squares to the target only.
//! - **naive-lf**: 1:1 copy of the (lightly smoothed) leader joints; no IK.
//!
//! A disengaged arm (or one whose input dropped out) is pulled back to where it was when it
//! stopped following, under every law.

use super::dls::{self, Factor, Factors, Jacobian, Q};
use super::qref::QRefSet;
use super::{ArmKinematics, ArmOutput, ArmState, clip_norm, pose_error};
use crate::config::{ControlConfig, ControllerKind, JointMatching};
use crate::preprocess::PreprocessedArm;
use nalgebra::Vector6;
use unibidex_core::{Arm, JointVec, Pose};

/// One law's result for one arm and tick.
#[derive(Debug, Clone, Copy)]
pub struct Increment {
    /// The joint increment, rad per tick; `None` when the law failed this tick (its least-squares
    /// system was not positive definite).
    pub dq: Option<Q>,
    /// The law's details: IK residual, tracking errors and manipulability (the limit counts are
    /// left at zero for the safety layer).
    pub out: ArmOutput,
    /// The largest joint increment of the least-squares step, rad (0 for naive-lf and holds,
    /// infinite when the law failed), for the watchdog.
    pub step: f64,
}

/// Everything a law reads besides the arm's own state and kinematics.
#[derive(Debug, Clone, Copy)]
pub struct LawContext<'a> {
    /// Which law.
    pub kind: ControllerKind,
    /// Its gains and settings.
    pub c: &'a ControlConfig,
    /// Tick length, s.
    pub dt: f64,
    /// `1 / dt`, 1/s.
    pub inv_dt: f64,
    /// The reference pairs.
    pub qref: &'a QRefSet,
    /// Index of this tick's nearest reference pair (unibidex only).
    pub qref_index: Option<usize>,
}

/// One arm's joint increment under the law `cx.kind`.
pub(super) fn increment(
    cx: &LawContext<'_>,
    arm: Arm,
    st: &mut ArmState,
    k: &ArmKinematics<'_>,
    input: &PreprocessedArm,
    target: &Pose,
) -> Increment {
    let LawContext {
        kind,
        c,
        dt,
        inv_dt,
        qref,
        qref_index,
    } = *cx;
    let mut o = ArmOutput::default();
    let j = k.jacobian;
    let wr = c.rotation_weight;
    // The rotation-weighted Jacobian W J, W = diag(1, 1, 1, wr, wr, wr), and its Gram matrix
    // W J Jᵀ W, whose determinant is wr⁶ det(JJᵀ): that gives the (unweighted) manipulability.
    // (Built in one pass over J, not as a copy scaled afterwards.)
    let w6 = [1.0, 1.0, 1.0, wr, wr, wr];
    let jw = Jacobian::from_fn(|r, col| j[(r, col)] * w6[r]);
    // The lower triangle is all the factorisations read.
    let jwjt = dls::gram_lower(&jw);
    let manipulability_of = |sqrt_det: f64| sqrt_det / (wr * wr * wr);
    let mut manipulability = None;
    let e_full = pose_error(k.tool, target);
    o.error_m = e_full.fixed_rows::<3>(0).norm();
    o.error_rad = e_full.fixed_rows::<3>(3).norm();
    let following = input.engaged && !input.dropout;
    if following {
        st.hold_q = None;
        // Target velocity, low-passed (zero on the first tick after an anchor).
        let raw = match st.prev_target {
            Some(p) => pose_error(&p, target) * inv_dt,
            None => Vector6::zeros(),
        };
        let a = dt / (c.feedforward_smoothing_s + dt);
        st.ff += (raw - st.ff) * a;
        st.prev_target = Some(*target);
    } else {
        st.prev_target = None;
        st.ff = Vector6::zeros();
        if st.hold_q.is_none() {
            st.hold_q = Some(k.q);
        }
    }
    let mut ik_step = 0.0;
    // Every law yields the joint increment for this tick, Δq (rad per tick).
    let kp_dt = c.kp * dt;
    let dq: Q = match (kind, st.hold_q) {
        (_, Some(hq)) => (hq - k.q) * kp_dt,
        (ControllerKind::NaiveLf, None) => match input.joints {
            Some(lj) => {
                let a = dt / (c.naive_lf_smoothing_s + dt);
                let s = st.lf_smoothed.get_or_insert(k.q);
                let prev = *s;
                *s += (lj - *s) * a;
                // P on the joint error plus the smoothed leader's own increment.
                (*s - k.q) * kp_dt + (*s - prev)
            }
            None => JointVec::zeros(),
        },
        (kind, None) => {
            // Weighted, clipped Cartesian error.
            let ep = clip_norm(e_full.fixed_rows::<3>(0).into(), c.max_position_error_m);
            let er = clip_norm(e_full.fixed_rows::<3>(3).into(), c.max_rotation_error_rad);
            // The Cartesian increment wanted this tick: P on the pose error plus the target's
            // own motion (feed-forward).
            let mut e = Vector6::new(ep.x, ep.y, ep.z, er.x * wr, er.y * wr, er.z * wr) * kp_dt;
            if c.feedforward {
                let ff = st.ff * dt;
                e += Vector6::new(ff[0], ff[1], ff[2], ff[3] * wr, ff[4] * wr, ff[5] * wr);
            }
            let unibidex = kind == ControllerKind::Unibidex;
            let (w_q, dq_c) = match (unibidex, input.joints) {
                (true, Some(lj)) => (
                    c.joint_matching_weight,
                    match c.joint_matching {
                        JointMatching::Increment => input.joint_increment,
                        JointMatching::Absolute => lj - k.q,
                    },
                ),
                _ => (0.0, JointVec::zeros()),
            };
            // Two factorisations in one interleaved pass: J Jᵀ itself (its determinant is the
            // manipulability, and it gives the exact projector N = I − J⁺J of the null-space
            // pull) and J Jᵀ + (μ² + w_q) I, the task step of Eq. (1).
            let mu2 = (c.damping * c.damping).max(1e-9);
            let mut fs = Factors::factor(&jwjt, [0.0, mu2 + w_q]);
            let exact = fs.is_spd(dls::PROJECTOR);
            let w = if exact {
                manipulability_of(fs.sqrt_det_of(dls::PROJECTOR))
            } else {
                0.0
            };
            manipulability = Some(w);
            // Near a singularity the task step's damping rises: factorise it again.
            if w < c.manipulability_threshold && c.manipulability_threshold > 0.0 {
                let r = 1.0 - w / c.manipulability_threshold;
                let lambda = mu2 + c.singular_damping * r * r;
                fs = Factors::factor(&jwjt, [0.0, lambda + w_q]);
            }
            if !fs.is_spd(dls::TASK) {
                o.manipulability = w;
                return Increment {
                    dq: None,
                    out: o,
                    step: f64::INFINITY,
                };
            }
            // The pull moves only in the null space of J: with the exact pseudo-inverse the
            // tool does not move (J N = 0). At a singularity (J Jᵀ not invertible) there is
            // no well-defined projector this tick, and no pull.
            let pull = match (unibidex, qref_index, exact) {
                (true, Some(kidx), true) => {
                    let (ql, qr) = qref.pair(kidx);
                    let q_star = if arm == Arm::Left { ql } else { qr };
                    Some((q_star - k.q) * c.nullspace_gain)
                }
                _ => None,
            };
            let (dq, residual) = dls::eq1_with_pull(&jw, &e, &dq_c, w_q, &fs, pull.as_ref());
            o.ik_residual = residual;
            ik_step = dq.amax();
            dq
        }
    };
    o.manipulability = manipulability.unwrap_or_else(|| {
        Factor::new(&jwjt, 0.0).map_or(0.0, |f| manipulability_of(f.sqrt_det()))
    });
    Increment {
        dq: Some(dq),
        out: o,
        step: ik_step,
    }
}
