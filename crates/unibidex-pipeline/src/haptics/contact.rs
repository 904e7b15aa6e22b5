//! Contact detection on the external-torque estimate, with hysteresis.
//!
//! The arm is in contact when the largest joint of the estimate (before the deadband and the
//! low-pass) reaches `on_nm`, and stays in contact until every joint is back below `off_nm`
//! (`off_nm < on_nm`): a force near the threshold does not chatter. The defaults, 1.0 N·m on and
//! 0.5 N·m off, sit above what the estimator reports in free motion at the tool-speed limit (up
//! to about 0.35 N·m on joint 1 in the simulated cell) and below what a push of a few newtons at
//! the tool gives on the shoulder and elbow (a 10 N push at the flange is 4.3 N·m on the largest
//! joint in the test pose of `crates/unibidex-eval/tests/haptics.rs`). The detection latency
//! is the observer's: a step of external torque `F` crosses `on_nm` after
//! `−ln(1 − on_nm / F) / K_O`, plus one tick (with the default 30/s and that 4.3 N·m step,
//! 12.9 ms; measured 12 ms).

/// A contact change reported by [`ContactDetector::update`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactEdge {
    /// Contact began this tick.
    Began,
    /// Contact ended this tick.
    Ended,
}

/// The contact state of one arm. Allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactDetector {
    on_nm: f64,
    off_nm: f64,
    in_contact: bool,
}

impl ContactDetector {
    /// A detector that turns on at `on_nm` and off below `off_nm`, N·m (`off_nm ≤ on_nm`; the
    /// configuration checks it). A non-positive `on_nm` turns detection off.
    pub fn new(on_nm: f64, off_nm: f64) -> Self {
        Self {
            on_nm,
            off_nm: off_nm.min(on_nm),
            in_contact: false,
        }
    }

    /// Whether the arm is in contact.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// Forgets the state (not in contact).
    pub fn reset(&mut self) {
        self.in_contact = false;
    }

    /// One tick with the largest joint magnitude of the estimate, N·m. A non-finite value keeps
    /// the state.
    pub fn update(&mut self, peak_nm: f64) -> Option<ContactEdge> {
        if !peak_nm.is_finite() || self.on_nm <= 0.0 {
            return None;
        }
        if !self.in_contact && peak_nm >= self.on_nm {
            self.in_contact = true;
            Some(ContactEdge::Began)
        } else if self.in_contact && peak_nm < self.off_nm {
            self.in_contact = false;
            Some(ContactEdge::Ended)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turns_on_at_the_threshold_and_off_below_the_lower_one() {
        let mut d = ContactDetector::new(1.0, 0.5);
        assert_eq!(d.update(0.9), None);
        assert_eq!(d.update(1.0), Some(ContactEdge::Began));
        assert!(d.in_contact());
        // Between the thresholds: no chatter.
        for v in [0.6, 0.99, 0.51, 0.7] {
            assert_eq!(d.update(v), None);
            assert!(d.in_contact());
        }
        assert_eq!(d.update(f64::NAN), None);
        assert!(d.in_contact());
        assert_eq!(d.update(0.49), Some(ContactEdge::Ended));
        assert_eq!(d.update(0.8), None);
        assert!(!d.in_contact());
        let mut off = ContactDetector::new(0.0, 0.0);
        assert_eq!(off.update(100.0), None);
    }
}
