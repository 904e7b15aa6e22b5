//! Overshoot after a large Cartesian error: how far the tool runs past its target while it
//! recovers.
//!
//! An *event* starts on an engaged tick where the tool is more than [`ONSET_M`] from its target
//! (a target jump: a VR tracking jump or dropout, a clutch re-grip, a fast submovement, or a tool
//! held back by a limit). The error's direction at that tick, `u`, is the direction of the
//! recovery. For the next [`WINDOW_S`] the overshoot is the tool's position past the target along
//! `u`, `(tool − target) · u` (the target as it is on each tick, so a target that keeps moving
//! away is not counted as overshoot); the event's overshoot is its largest value, at least 0. A
//! new event can only start once the error has come back below [`REARM_M`]. An event ends early
//! when the arm disengages (the clutch), when the trial ends, or when the target itself moves
//! back against `u` by more than [`REARM_M`] from where it was at the onset (a VR tracking jump
//! that snaps back: the tool is then past the target because the target returned, not because
//! the tool overshot; the return is a jump of its own and may start the next event).

use nalgebra::Vector3;

/// The error that starts an event, m.
pub const ONSET_M: f64 = 0.03;
/// The error below which a new event may start again, m.
pub const REARM_M: f64 = 0.01;
/// How long after the onset the overshoot is watched, s.
pub const WINDOW_S: f64 = 1.0;

#[derive(Debug, Clone, Copy)]
struct Event {
    u: Vector3<f64>,
    target0: Vector3<f64>,
    peak: f64,
    left_s: f64,
}

/// The event detector of one arm.
#[derive(Debug, Clone, Copy)]
pub struct OvershootDetector {
    armed: bool,
    active: Option<Event>,
}

impl Default for OvershootDetector {
    fn default() -> Self {
        Self {
            armed: true,
            active: None,
        }
    }
}

impl OvershootDetector {
    /// Feeds one control tick (tool and target in the same frame, m); returns an event's
    /// overshoot (m, ≥ 0) on the tick it ends.
    pub fn step(
        &mut self,
        engaged: bool,
        tool: &Vector3<f64>,
        target: &Vector3<f64>,
        dt: f64,
    ) -> Option<f64> {
        let e = target - tool;
        if !engaged || !e.iter().all(|x| x.is_finite()) {
            return self.finish();
        }
        let en = e.norm();
        if let Some(ev) = &mut self.active {
            if (target - ev.target0).dot(&ev.u) < -REARM_M {
                // The target came back: end this event, and let the return start the next.
                let o = self.finish();
                self.armed = true;
                self.start_if_large(&e, target);
                return o;
            }
            ev.peak = ev.peak.max(-e.dot(&ev.u));
            ev.left_s -= dt;
            if ev.left_s <= 0.0 {
                return self.finish();
            }
            return None;
        }
        if !self.start_if_large(&e, target) && !self.armed && en < REARM_M {
            self.armed = true;
        }
        None
    }

    /// Starts an event when armed and the error `e` is beyond the onset.
    fn start_if_large(&mut self, e: &Vector3<f64>, target: &Vector3<f64>) -> bool {
        let en = e.norm();
        if !self.armed || en <= ONSET_M {
            return false;
        }
        self.active = Some(Event {
            u: e / en,
            target0: *target,
            peak: 0.0,
            left_s: WINDOW_S,
        });
        self.armed = false;
        true
    }

    /// Ends the event in progress (at the end of a trial); its overshoot, if there was one.
    pub fn finish(&mut self) -> Option<f64> {
        self.active.take().map(|ev| ev.peak.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order tool chasing a target that jumps by `jump` at t = 0.1 s, with an
    /// underdamped second-order response when `zeta` < 1.
    fn run(jump: f64, zeta: f64) -> Vec<f64> {
        let dt = 0.002;
        let wn = 20.0;
        let (mut x, mut v) = (0.0f64, 0.0f64);
        let mut d = OvershootDetector::default();
        let mut out = vec![];
        for k in 0..1500 {
            let t = k as f64 * dt;
            let target = if t >= 0.1 { jump } else { 0.0 };
            let a = wn * wn * (target - x) - 2.0 * zeta * wn * v;
            v += a * dt;
            x += v * dt;
            let tool = Vector3::new(x, 0.0, 0.0);
            let tgt = Vector3::new(target, 0.0, 0.0);
            out.extend(d.step(true, &tool, &tgt, dt));
        }
        out.extend(d.finish());
        out
    }

    #[test]
    fn underdamped_recovery_overshoots_by_the_second_order_amount() {
        // Peak overshoot of a second-order step response: exp(−ζπ/√(1−ζ²)) × the step.
        let zeta: f64 = 0.3;
        let want = 0.1 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        let ev = run(0.1, zeta);
        assert_eq!(ev.len(), 1, "{ev:?}");
        assert!((ev[0] - want).abs() < 0.003, "{} vs {want}", ev[0]);
    }

    #[test]
    fn overdamped_recovery_and_small_errors() {
        let ev = run(0.1, 1.5);
        assert_eq!(ev.len(), 1);
        assert!(ev[0] < 1e-6, "{ev:?}");
        // An error below the onset is no event.
        assert!(run(0.02, 0.3).is_empty());
    }

    #[test]
    fn a_target_that_snaps_back_is_no_overshoot() {
        // The target jumps 5 cm for 0.1 s and returns; the tool, a first-order lag, never
        // passes either target.
        let dt = 0.002;
        let mut x = 0.0f64;
        let mut d = OvershootDetector::default();
        let mut ev = vec![];
        for k in 0..1000 {
            let t = k as f64 * dt;
            let target = if (0.1..0.2).contains(&t) { 0.05 } else { 0.0 };
            x += (target - x) * 10.0 * dt;
            let tool = Vector3::new(x, 0.0, 0.0);
            ev.extend(d.step(true, &tool, &Vector3::new(target, 0.0, 0.0), dt));
        }
        ev.extend(d.finish());
        assert!(!ev.is_empty());
        assert!(ev.iter().all(|&o| o < 1e-9), "{ev:?}");
    }

    #[test]
    fn disengaging_ends_the_event() {
        let mut d = OvershootDetector::default();
        let z = Vector3::zeros();
        let far = Vector3::new(0.05, 0.0, 0.0);
        assert_eq!(d.step(true, &z, &far, 0.002), None);
        assert_eq!(d.step(false, &z, &far, 0.002), Some(0.0));
        // Not re-armed until the error falls below REARM_M.
        assert_eq!(d.step(true, &z, &far, 0.002), None);
        assert!(d.finish().is_none());
    }
}
