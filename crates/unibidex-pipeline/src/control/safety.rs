//! The safety layer of the control step, the same for every control law.
//!
//! A law proposes a joint velocity per arm; [`SafetyLayer::apply`] then, in this order:
//!
//! 1. per arm, clamps each joint's velocity change to the acceleration limit, then the velocity
//!    to the velocity limit, then to what still stops inside the joint's position limits (with the
//!    configured margin) when braking at the acceleration limit, never changing the velocity
//!    faster than that limit ([`SafetyLayer::limit_joints`]);
//! 2. per arm, scales the whole command so that the tool stays within the Cartesian speed limit,
//!    with the follower's own deviation from its last command predicted one tick ahead
//!    ([`SafetyLayer::limit_tool_speed`]);
//! 3. slows, then stops, motion that brings the two arms' link capsules closer than the slow-down
//!    distance ([`SafetyLayer::limit_inter_arm`]);
//! 4. runs the watchdog on what is about to be sent and on what was measured: a law's step beyond
//!    `max_ik_step_rad`, a measured joint jump, a command beyond the velocity limit or not finite
//!    holds both arms for `hold_s` ([`SafetyLayer::watchdog`]).
//!
//! An arm whose law failed this tick (no increment, e.g. a solver failure) is sent a zero
//! velocity without steps 1 and 2, and counts as an infinite step for the watchdog.

use super::dls::Jacobian;
use super::inter_arm::{self, ArmCapsules, DistanceTracker};
use super::{ArmKinematics, TripReason};
use crate::config::{SafetyConfig, WatchdogConfig};
use nalgebra::Vector3;
use unibidex_core::{Arm, ArmLimits, Bimanual, JointVec};

/// One arm's limits in the form the safety layer compares against, fixed when it is built (they
/// depend on the configuration only).
#[derive(Debug, Clone, Copy)]
struct JointBounds {
    /// Velocity limit, rad/s (the arm's, times the configured scale).
    vmax: [f64; 7],
    /// Largest velocity change per tick, rad/s.
    dv_max: [f64; 7],
    /// Twice the acceleration limit, rad/s² (for the braking distance).
    two_a: [f64; 7],
    /// Position limits with the margin, rad.
    lo: [f64; 7],
    hi: [f64; 7],
    /// Velocity beyond which the watchdog trips on a command, rad/s.
    trip_v: [f64; 7],
}

impl JointBounds {
    fn new(lim: &ArmLimits, s: &SafetyConfig, w: &WatchdogConfig, dt: f64) -> Self {
        let a = |i: usize| s.acceleration_limit.min(lim.acceleration[i]);
        Self {
            vmax: std::array::from_fn(|i| lim.velocity[i] * s.velocity_scale),
            dv_max: std::array::from_fn(|i| a(i) * dt),
            two_a: std::array::from_fn(|i| 2.0 * a(i)),
            lo: std::array::from_fn(|i| lim.lower[i] + s.joint_margin_rad),
            hi: std::array::from_fn(|i| lim.upper[i] - s.joint_margin_rad),
            trip_v: std::array::from_fn(|i| {
                lim.velocity[i] * s.velocity_scale * w.command_tolerance
            }),
        }
    }
}

/// What the safety layer remembers of one arm.
#[derive(Debug, Clone, Copy, Default)]
struct ArmMemory {
    /// The velocity last sent (zero after a hold).
    v_prev: JointVec,
    /// The measured joints of the last tick.
    q_prev: Option<JointVec>,
    /// The measured joint velocities of the last tick.
    dq_meas_prev: JointVec,
}

/// Limits hit by one arm's command this tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LimitHits {
    /// Joints clamped at a position limit (or its braking bound).
    pub position: u32,
    /// Joints clamped at a velocity limit, plus one when the tool-speed limit scaled the command.
    pub velocity: u32,
    /// Joints clamped at an acceleration limit.
    pub acceleration: u32,
}

/// The watchdog's state after a tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WatchdogStatus {
    /// The watchdog holds the arms.
    pub holding: bool,
    /// The watchdog tripped this tick.
    pub tripped: bool,
    /// The hold ended this tick: the retargeting must re-anchor.
    pub resume: bool,
    /// Why the watchdog last tripped.
    pub last_trip: Option<TripReason>,
    /// Trips so far.
    pub trips: u32,
}

/// What [`SafetyLayer::apply`] decided this tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct SafetyOutput {
    /// Limits hit per arm.
    pub hits: Bimanual<LimitHits>,
    /// Capsule distance between the arms, m.
    pub inter_arm_distance: f64,
    /// The watchdog.
    pub watchdog: WatchdogStatus,
}

/// What the safety layer needs to know of one arm's control law this tick.
#[derive(Debug, Clone, Copy)]
pub struct LawStep {
    /// The law's largest joint increment this tick, rad (infinite when the law failed).
    pub step: f64,
    /// `false` when the law failed this tick: the zero velocity is sent without the joint and
    /// tool-speed limits.
    pub valid: bool,
}

/// The safety layer: limits, inter-arm distance and watchdog, with their state.
#[derive(Debug, Clone)]
pub struct SafetyLayer {
    s: SafetyConfig,
    w: WatchdogConfig,
    dt: f64,
    inv_dt: f64,
    bounds: Bimanual<JointBounds>,
    arms: Bimanual<ArmMemory>,
    distance: DistanceTracker,
    time: f64,
    hold_until: f64,
    status: WatchdogStatus,
}

impl SafetyLayer {
    /// A safety layer for arms with the given limits, run every `dt` seconds.
    pub fn new(
        safety: &SafetyConfig,
        watchdog: &WatchdogConfig,
        dt: f64,
        limits: Bimanual<ArmLimits>,
    ) -> Self {
        Self {
            s: safety.clone(),
            w: watchdog.clone(),
            dt,
            inv_dt: 1.0 / dt,
            bounds: limits.map(|l| JointBounds::new(&l, safety, watchdog, dt)),
            arms: Bimanual::default(),
            distance: DistanceTracker::default(),
            time: 0.0,
            hold_until: 0.0,
            status: WatchdogStatus::default(),
        }
    }

    /// Forgets the per-arm history (after a follower dropped out). The watchdog's hold, trips and
    /// clock are kept.
    pub fn reset(&mut self) {
        self.arms = Bimanual::default();
        self.distance.reset();
    }

    /// Watchdog trips so far.
    pub fn watchdog_trips(&self) -> u32 {
        self.status.trips
    }

    /// Why the watchdog last tripped.
    pub fn last_trip(&self) -> Option<TripReason> {
        self.status.last_trip
    }

    /// One tick: limits the laws' velocities `v` in place (see the module documentation) and
    /// returns what was decided. Call [`SafetyLayer::commit`] with what is then sent.
    pub fn apply(
        &mut self,
        kin: &Bimanual<ArmKinematics<'_>>,
        v: &mut Bimanual<JointVec>,
        steps: &Bimanual<LawStep>,
    ) -> SafetyOutput {
        self.time += self.dt;
        let mut out = SafetyOutput::default();
        let mut step_max: f64 = 0.0;
        for arm in Arm::BOTH {
            let p = &steps[arm];
            if p.valid {
                let k = &kin[arm];
                let mut h = self.limit_joints(arm, &mut v[arm], &k.q);
                if self.limit_tool_speed(arm, &mut v[arm], k.jacobian, &k.dq) {
                    h.velocity += 1;
                }
                out.hits[arm] = h;
            }
            step_max = step_max.max(p.step);
        }
        out.inter_arm_distance = self.limit_inter_arm(kin.left.capsules, kin.right.capsules, v);
        out.watchdog = self.watchdog(step_max, kin, v);
        out
    }

    /// Records what was sent this tick (`holding`: a hold, velocity zero) and the measured joints
    /// the tick started from.
    pub fn commit(&mut self, arm: Arm, q: &JointVec, sent: &JointVec, holding: bool) {
        let m = &mut self.arms[arm];
        m.q_prev = Some(*q);
        m.v_prev = if holding { JointVec::zeros() } else { *sent };
    }

    /// Acceleration, velocity and position limits of one arm, in place, from the measured joints
    /// `q`. Non-finite proposals are treated as zero.
    pub fn limit_joints(&self, arm: Arm, v: &mut JointVec, q: &JointVec) -> LimitHits {
        let b = &self.bounds[arm];
        let st = &self.arms[arm];
        let mut vel_hits = 0;
        let mut acc_hits = 0;
        let mut pos_hits = 0;
        // Every value here is finite (non-finite ones are zeroed first), so plain comparisons
        // replace `f64::min`/`max` and their NaN handling.
        let clamp = |v: f64, lo: f64, hi: f64| {
            if v < lo {
                lo
            } else if v > hi {
                hi
            } else {
                v
            }
        };
        for i in 0..7 {
            let vmax = b.vmax[i];
            let v0 = if v[i].is_finite() { v[i] } else { 0.0 };
            // Acceleration, then velocity.
            let vp = st.v_prev[i];
            let va = clamp(v0, vp - b.dv_max[i], vp + b.dv_max[i]);
            acc_hits += u32::from(va != v0);
            let vv = clamp(va, -vmax, vmax);
            vel_hits += u32::from(vv != va);
            // Position, with room to brake at the acceleration limit: the largest velocity toward
            // each limit that still stops inside it, braking by a·dt a tick (a velocity held for
            // a tick at a time: v, v − a·dt, … covers v²/2a + v·dt/2), is
            // min(room / dt, sqrt(h² + 2 a room) − h) with h = a·dt/2, never asked to exceed
            // vmax backwards. The square root is only taken when the braking bound is the one
            // that binds (rarely).
            let room_hi = b.hi[i] - q[i];
            let room_lo = q[i] - b.lo[i];
            let mut v_hi = room_hi * self.inv_dt;
            let mut v_lo = -room_lo * self.inv_dt;
            let h = 0.5 * b.dv_max[i];
            if vv > 0.0 {
                let r2 = b.two_a[i] * if room_hi > 0.0 { room_hi } else { 0.0 };
                if vv * (vv + 2.0 * h) > r2 {
                    let vb = (h * h + r2).sqrt() - h;
                    if v_hi > vb {
                        v_hi = vb;
                    }
                }
            } else if vv < 0.0 {
                let r2 = b.two_a[i] * if room_lo > 0.0 { room_lo } else { 0.0 };
                if vv * (vv - 2.0 * h) > r2 {
                    let vb = (h * h + r2).sqrt() - h;
                    if v_lo < -vb {
                        v_lo = -vb;
                    }
                }
            }
            let v_hi = if v_hi < -vmax { -vmax } else { v_hi };
            let v_lo = if v_lo > vmax { vmax } else { v_lo };
            let vpos = if vv > v_hi {
                v_hi
            } else if vv < v_lo {
                v_lo
            } else {
                vv
            };
            pos_hits += u32::from(vpos != vv);
            // The position bound never speeds a joint up or reverses it faster than the
            // acceleration limit allows (slowing toward a stop is always allowed, as in the
            // last-line limiter): a joint found past its margin (pushed there, or measured there)
            // is brought back at the limit instead of reversed in one tick, which no follower can
            // do and the limiter would refuse, holding the arm.
            let dv = b.dv_max[i];
            let (lo, hi) = if vp >= 0.0 {
                (if vp - dv < 0.0 { vp - dv } else { 0.0 }, vp + dv)
            } else {
                (vp - dv, if vp + dv > 0.0 { vp + dv } else { 0.0 })
            };
            v[i] = clamp(vpos, lo, hi);
        }
        LimitHits {
            position: pos_hits,
            velocity: vel_hits,
            acceleration: acc_hits,
        }
    }

    /// The tool-speed limit of one arm, in place; returns whether it scaled the command.
    ///
    /// The whole command is scaled (direction kept) so that the tool itself stays within the
    /// Cartesian speed limit. A follower does not move exactly as commanded: one that lags its
    /// command catches up faster than commanded afterwards (on a fast replay the command held
    /// 1.00 m/s while the simulated tool moved at 1.16 m/s over 40 ms). So besides the command's
    /// own tool speed `|J v|`, the tool's next velocity is predicted as the command plus the
    /// follower's deviation from the last command, extrapolated one tick with its measured
    /// acceleration, `d = J (dq + (dq − dq_before) − v_prev)`, and the scale `s` is also kept
    /// where `|s J v + d| ≤ limit`. A follower that does what it is told has `d ≈ 0`, and then
    /// only the command's own speed counts. `dq` is this tick's measured joint velocity.
    pub fn limit_tool_speed(
        &mut self,
        arm: Arm,
        v: &mut JointVec,
        j: &Jacobian,
        dq: &JointVec,
    ) -> bool {
        let st = &mut self.arms[arm];
        let lim = self.s.max_tool_speed_m_s;
        let jp = j.fixed_rows::<3>(0);
        let u: Vector3<f64> = jp * *v;
        let tool_speed = u.norm();
        let dq_before = st.dq_meas_prev;
        st.dq_meas_prev = *dq;
        if tool_speed > 0.0 && tool_speed.is_finite() {
            let mut s = if tool_speed > lim {
                lim / tool_speed
            } else {
                1.0
            };
            let d: Vector3<f64> = jp * (dq * 2.0 - dq_before - st.v_prev);
            if d.iter().all(|x| x.is_finite()) && (u * s + d).norm() > lim {
                // The largest s' ≤ s with |s' u + d| ≤ lim: the positive root of
                // |u|² s'² + 2 (u·d) s' + |d|² − lim² = 0; when the follower alone is already
                // too fast (|d| ≥ lim), the s' that brings the tool nearest to rest.
                let a = tool_speed * tool_speed;
                let b = u.dot(&d);
                let c = d.norm_squared() - lim * lim;
                let s_pred = if c < 0.0 {
                    (-b + (b * b - a * c).sqrt()) / a
                } else {
                    -b / a
                };
                s = if s_pred < 0.0 {
                    0.0
                } else if s_pred < s {
                    s_pred
                } else {
                    s
                };
            }
            if s < 1.0 {
                *v *= s;
                return true;
            }
        }
        false
    }

    /// The inter-arm distance: below `inter_arm_slow_m`, motion that brings the arms closer is
    /// slowed, down to a stop at `inter_arm_stop_m` (both arms' velocities scaled alike).
    /// Returns the capsule distance, m.
    pub fn limit_inter_arm(
        &mut self,
        left: &ArmCapsules,
        right: &ArmCapsules,
        v: &mut Bimanual<JointVec>,
    ) -> f64 {
        let closest = self.distance.closest(left, right, self.s.link_radius_m);
        if closest.distance < self.s.inter_arm_slow_m {
            let vl: [f64; 7] = v.left.into();
            let vr: [f64; 7] = v.right.into();
            let rate = inter_arm::distance_rate(&closest, left, right, &vl, &vr);
            if rate < 0.0 {
                let k = inter_arm::approach_scale(
                    closest.distance,
                    self.s.inter_arm_slow_m,
                    self.s.inter_arm_stop_m,
                );
                v.left *= k;
                v.right *= k;
            }
        }
        closest.distance
    }

    /// The watchdog, on what is about to be sent (`v`, and the laws' largest step `step_max`)
    /// and on what was measured (`kin`'s joints against the last tick's).
    pub fn watchdog(
        &mut self,
        step_max: f64,
        kin: &Bimanual<ArmKinematics<'_>>,
        v: &Bimanual<JointVec>,
    ) -> WatchdogStatus {
        let st = &mut self.status;
        st.tripped = false;
        st.resume = false;
        if self.w.enabled {
            let mut reason = (step_max > self.w.max_ik_step_rad).then_some(TripReason::IkStep);
            for arm in Arm::BOTH {
                if let Some(qp) = self.arms[arm].q_prev
                    && (kin[arm].q - qp).amax() > self.w.max_measured_jump_rad
                {
                    reason = Some(TripReason::MeasuredJump);
                }
                let trip_v = &self.bounds[arm].trip_v;
                if v[arm].iter().zip(trip_v).any(|(x, t)| x.abs() > *t) {
                    reason = Some(TripReason::Command);
                }
                if !v[arm].iter().all(|x| x.is_finite()) {
                    reason = Some(TripReason::NonFinite);
                }
            }
            let trip = reason.is_some();
            if trip {
                st.last_trip = reason;
            }
            let holding = self.time < self.hold_until;
            if trip && !holding {
                st.trips += 1;
                st.tripped = true;
                self.hold_until = self.time + self.w.hold_s;
                tracing::warn!(
                    trips = st.trips,
                    reason = reason.map_or("", TripReason::describe),
                    "watchdog tripped: holding both arms"
                );
            }
            let was = st.holding;
            st.holding = self.time < self.hold_until;
            if was && !st.holding {
                st.resume = true;
            }
        }
        *st
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use unibidex_core::Pose;

    const DT: f64 = 0.004;

    fn limits() -> ArmLimits {
        ArmLimits {
            lower: JointVec::repeat(-2.0),
            upper: JointVec::repeat(2.0),
            velocity: JointVec::repeat(3.0),
            acceleration: JointVec::repeat(50.0),
            effort: JointVec::repeat(50.0),
        }
    }

    fn layer(w: WatchdogConfig) -> SafetyLayer {
        SafetyLayer::new(&SafetyConfig::default(), &w, DT, Bimanual::splat(limits()))
    }

    /// A straight arm along z at `y`, leaning `lean` m in y per 0.1 m of height; every joint axis x.
    fn capsules(y: f64, lean: f64) -> ArmCapsules {
        let p = |i: usize| Point3::new(0.0, y + lean * i as f64, 0.1 * i as f64);
        ArmCapsules::new(std::array::from_fn(p), [Vector3::x(); 7], p(7))
    }

    struct Cell {
        tool: Pose,
        jacobian: Jacobian,
        capsules: Bimanual<ArmCapsules>,
    }

    impl Cell {
        fn new(gap_m: f64) -> Self {
            // Left tip at y = 0.21; the right arm's links `gap_m` beyond it (capsule surfaces).
            let r = SafetyConfig::default().link_radius_m;
            Self {
                tool: Pose::identity(),
                jacobian: Jacobian::zeros(),
                capsules: Bimanual::new(capsules(0.0, 0.03), capsules(0.21 + 2.0 * r + gap_m, 0.0)),
            }
        }

        fn kin(&self, q: Bimanual<JointVec>) -> Bimanual<ArmKinematics<'_>> {
            Bimanual::from_fn(|arm| ArmKinematics {
                q: q[arm],
                dq: JointVec::zeros(),
                tool: &self.tool,
                jacobian: &self.jacobian,
                capsules: &self.capsules[arm],
            })
        }
    }

    const VALID: LawStep = LawStep {
        step: 0.0,
        valid: true,
    };

    #[test]
    fn acceleration_then_velocity_limits() {
        let mut s = layer(WatchdogConfig::default());
        let a = SafetyConfig::default().acceleration_limit.min(50.0);
        let q = JointVec::zeros();
        let mut v_sent = JointVec::zeros();
        let mut saw_velocity_hits = false;
        for tick in 0..2000 {
            let mut v = JointVec::repeat(100.0);
            let h = s.limit_joints(Arm::Left, &mut v, &q);
            for i in 0..7 {
                assert!(
                    (v[i] - v_sent[i]).abs() <= a * DT * (1.0 + 1e-12),
                    "tick {tick}"
                );
                assert!(v[i].abs() <= 3.0);
            }
            assert_eq!(h.position, 0);
            saw_velocity_hits |= h.velocity == 7;
            if tick == 0 {
                assert_eq!(h.acceleration, 7);
                assert!((v[0] - a * DT).abs() < 1e-12);
            }
            s.commit(Arm::Left, &q, &v, false);
            v_sent = v;
        }
        assert!(saw_velocity_hits);
        assert_eq!(v_sent, JointVec::repeat(3.0));
        // A non-finite request counts as zero, and a hold restarts from standing still.
        let mut v = JointVec::repeat(f64::NAN);
        s.limit_joints(Arm::Left, &mut v, &q);
        assert!((v[0] - (3.0 - a * DT)).abs() < 1e-12);
        s.commit(Arm::Left, &q, &v, true);
        let mut v = JointVec::repeat(1.0);
        s.limit_joints(Arm::Left, &mut v, &q);
        assert!((v[0] - a * DT).abs() < 1e-12);
    }

    #[test]
    fn braking_keeps_every_joint_inside_its_margin() {
        let cfg = SafetyConfig::default();
        let mut s = layer(WatchdogConfig::default());
        let hi = 2.0 - cfg.joint_margin_rad;
        let mut q = JointVec::repeat(1.0);
        let mut pos_hits = 0;
        for _ in 0..3000 {
            let mut v = JointVec::repeat(3.0);
            pos_hits += s.limit_joints(Arm::Left, &mut v, &q).position;
            s.commit(Arm::Left, &q, &v, false);
            q += v * DT;
            assert!(q.iter().all(|x| *x <= hi + 1e-12), "{q:?}");
        }
        assert!(pos_hits > 0);
        assert!(
            (q[0] - hi).abs() < 1e-6,
            "the joint stops at the margin: {q:?}"
        );
    }

    #[test]
    fn a_joint_past_its_margin_comes_back_within_the_acceleration_limit() {
        let cfg = SafetyConfig::default();
        let a = cfg.acceleration_limit.min(50.0);
        let mut s = layer(WatchdogConfig::default());
        let hi = 2.0 - cfg.joint_margin_rad;
        // Moving up at 0.3 rad/s, already 0.01 rad past the margin (pushed there).
        let mut q = JointVec::repeat(hi + 0.01);
        let mut v_prev = JointVec::repeat(0.3);
        s.commit(Arm::Left, &q, &v_prev, false);
        let mut peak = q[0];
        for _ in 0..500 {
            let mut v = JointVec::repeat(1.0);
            s.limit_joints(Arm::Left, &mut v, &q);
            for i in 0..7 {
                // Slowing toward a stop is free; any other change is within a·dt.
                let slowing = v[i] * v_prev[i] >= 0.0 && v[i].abs() <= v_prev[i].abs();
                assert!(
                    slowing || (v[i] - v_prev[i]).abs() <= a * DT * (1.0 + 1e-9),
                    "a velocity step from {} to {} rad/s in one tick",
                    v_prev[i],
                    v[i]
                );
            }
            s.commit(Arm::Left, &q, &v, false);
            v_prev = v;
            q += v * DT;
            peak = peak.max(q[0]);
        }
        assert!(peak < 2.0, "the hard limit is never reached: {peak}");
        assert!((q[0] - hi).abs() < 1e-3, "back at the margin: {q:?}");
    }

    #[test]
    fn tool_speed_is_scaled_to_the_limit_with_the_lag_predicted() {
        let lim = SafetyConfig::default().max_tool_speed_m_s;
        let mut s = layer(WatchdogConfig::default());
        let mut j = Jacobian::zeros();
        j[(0, 0)] = 1.0;
        j[(1, 1)] = 1.0;
        let mut v = JointVec::from([2.0 * lim, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(s.limit_tool_speed(Arm::Left, &mut v, &j, &JointVec::zeros()));
        assert!((v[0] - lim).abs() < 1e-12);
        let mut slow = JointVec::from([0.0, 0.5 * lim, 0.0, 0.0, 0.0, 0.0, 0.3]);
        let before = slow;
        assert!(!s.limit_tool_speed(Arm::Left, &mut slow, &j, &JointVec::zeros()));
        assert_eq!(slow, before);
        // A follower catching up (measured faster than commanded, and accelerating) is already
        // near the limit by itself: the command is scaled down so that the predicted tool speed
        // stays within it.
        let mut s = layer(WatchdogConfig::default());
        let dq = JointVec::from([0.4 * lim, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut v = JointVec::from([0.5 * lim, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(s.limit_tool_speed(Arm::Left, &mut v, &j, &dq));
        let d = 2.0 * dq[0];
        assert!(v[0] + d <= lim * (1.0 + 1e-12), "{v:?}");
        assert!(v[0] >= 0.0);
    }

    #[test]
    fn approaching_arms_slow_down_then_stop() {
        let cfg = SafetyConfig::default();
        let toward = Bimanual::new(JointVec::repeat(-1.0), JointVec::zeros());
        let away = Bimanual::new(JointVec::repeat(1.0), JointVec::zeros());
        for (gap, k) in [
            (0.5 * cfg.inter_arm_stop_m, 0.0),
            (0.5 * (cfg.inter_arm_stop_m + cfg.inter_arm_slow_m), 0.5),
            (2.0 * cfg.inter_arm_slow_m, 1.0),
        ] {
            let cell = Cell::new(gap);
            let (l, r) = (&cell.capsules.left, &cell.capsules.right);
            let mut s = layer(WatchdogConfig::default());
            let mut v = toward;
            let d = s.limit_inter_arm(l, r, &mut v);
            assert!((d - gap).abs() < 1e-9, "{d} vs {gap}");
            assert!((v.left[0] - (-k)).abs() < 1e-9, "gap {gap}: {v:?}");
            let mut v = away;
            s.limit_inter_arm(l, r, &mut v);
            assert_eq!(v.left, away.left, "moving apart is never slowed");
        }
    }

    #[test]
    fn the_watchdog_holds_both_arms_then_resumes_once() {
        let w = WatchdogConfig::default();
        let cell = Cell::new(1.0);
        let q = Bimanual::splat(JointVec::zeros());
        let kin = cell.kin(q);
        let mut s = layer(w.clone());
        let steps = Bimanual::splat(VALID);
        let mut v = Bimanual::new(JointVec::repeat(f64::NAN), JointVec::zeros());
        let out = s.apply(&kin, &mut v, &steps);
        // The joint limits zero the NaN; the law's step beyond the threshold trips instead.
        assert!(!out.watchdog.tripped);
        let big = Bimanual::new(
            VALID,
            LawStep {
                step: 2.0 * w.max_ik_step_rad,
                valid: true,
            },
        );
        let mut v = Bimanual::splat(JointVec::zeros());
        let out = s.apply(&kin, &mut v, &big);
        assert!(out.watchdog.tripped && out.watchdog.holding);
        assert_eq!(out.watchdog.last_trip, Some(TripReason::IkStep));
        assert_eq!(out.watchdog.trips, 1);
        let hold_ticks = (w.hold_s / DT).round() as usize;
        let mut resumed = 0;
        let mut held = 1;
        for _ in 0..2 * hold_ticks {
            let mut v = Bimanual::splat(JointVec::zeros());
            let out = s.apply(&kin, &mut v, &steps);
            held += usize::from(out.watchdog.holding);
            resumed += usize::from(out.watchdog.resume);
            assert!(!out.watchdog.tripped);
        }
        assert_eq!(resumed, 1);
        assert!(held.abs_diff(hold_ticks) <= 1, "{held} vs {hold_ticks}");
        assert_eq!(s.watchdog_trips(), 1);
        // A measured jump trips it; a failed law (infinite step) too.
        s.commit(Arm::Left, &q.left, &JointVec::zeros(), false);
        let jumped = cell.kin(Bimanual::new(
            JointVec::repeat(2.0 * w.max_measured_jump_rad),
            q.right,
        ));
        let out = s.apply(&jumped, &mut Bimanual::splat(JointVec::zeros()), &steps);
        assert_eq!(out.watchdog.last_trip, Some(TripReason::MeasuredJump));
        assert_eq!(out.watchdog.trips, 2);
        let mut off = layer(WatchdogConfig {
            enabled: false,
            ..w
        });
        let failed = Bimanual::splat(LawStep {
            step: f64::INFINITY,
            valid: false,
        });
        let out = off.apply(&kin, &mut Bimanual::splat(JointVec::zeros()), &failed);
        assert!(!out.watchdog.tripped && !out.watchdog.holding);
        assert_eq!(out.hits, Bimanual::default());
    }

    #[test]
    fn a_failed_law_is_sent_a_stop_without_the_limits() {
        let cell = Cell::new(1.0);
        let kin = cell.kin(Bimanual::splat(JointVec::zeros()));
        let mut s = layer(WatchdogConfig {
            enabled: false,
            ..WatchdogConfig::default()
        });
        // Moving at 1 rad/s, then the left law fails: its zero is sent as is, the right arm's
        // request is acceleration-limited.
        for arm in Arm::BOTH {
            s.commit(arm, &JointVec::zeros(), &JointVec::repeat(1.0), false);
        }
        let steps = Bimanual::new(
            LawStep {
                step: f64::INFINITY,
                valid: false,
            },
            VALID,
        );
        let mut v = Bimanual::splat(JointVec::zeros());
        let out = s.apply(&kin, &mut v, &steps);
        assert_eq!(v.left, JointVec::zeros());
        assert_eq!(out.hits.left, LimitHits::default());
        assert!(v.right[0] > 0.9 && out.hits.right.acceleration == 7);
    }
}
