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

use super::cartesian::Blendable;
use super::feedback::{CODE_DISCARD, CODE_SUCCESS, Tag};
use super::gpio::Action;
#[cfg(test)]
use super::sim_arm::MODE_POSITION;
use super::sim_arm::{STATE_PAUSED, SimArm, is_position_mode};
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
            if k < 1.0 {
                v *= k;
                a *= k;
            }
            if ka < 1.0 {
                a *= ka;
            }
        }
        Self {
            waypoints,
            profile: Profile::with_start(d.max(0.0), v, a, v0),
            blend: None,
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
    /// The last item queued is a joint move with a blending radius.
    joint_radius_tail: bool,
    /// Items queued so far.
    pushed: u64,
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
        self.joint_radius_tail = false;
        self.pushed = self.pushed.wrapping_add(1);
        true
    }

    /// Items queued so far (a count that tells whether a request queued one).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Marks the last item queued as a joint move with a blending radius.
    pub fn mark_joint_radius(&mut self) {
        self.joint_radius_tail = self.busy();
    }

    /// `true` while the last move queued is a joint move with a blending radius that has not
    /// ended: the move that follows it would be blended into it.
    pub fn joint_blend_pending(&self) -> bool {
        self.joint_radius_tail && self.busy()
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
        self.joint_radius_tail = false;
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
}
