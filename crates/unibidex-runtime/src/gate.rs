//! The leader start gate: leader arms engage only near the followers' pose.
//!
//! [`GatedLeader`] wraps any leader-arm input (the GELLO arms, an emulated bus, a simulated
//! operator) so that every front end gets the same start safety: an arm does not engage while
//! its leader and follower differ by more than a threshold, and once within it the leader
//! joints ramp in from the follower's over a second ([`EngageGate`]).

use unibidex_core::{Arm, Bimanual, FollowerState, JointVec, Modality, Nanos, Sample};
use unibidex_dynamixel::engage::EngageGate;
use unibidex_hal::{DecodeCounts, InputDevice, Poll, SampleTiming};

/// Start safety for leader arms: an arm does not engage while its leader and follower differ by
/// more than a threshold, and ramps in once within it (the leader joints are blended from the
/// follower's over the ramp).
pub struct GatedLeader<I> {
    inner: I,
    gates: Bimanual<EngageGate>,
    follower: Bimanual<JointVec>,
    seen_follower: bool,
    last_report: Nanos,
}

impl<I: InputDevice> GatedLeader<I> {
    /// Gates `inner` (a leader-arm input) with the given threshold (rad) and a 1 s ramp.
    pub fn new(inner: I, threshold_rad: f64) -> Self {
        Self {
            inner,
            gates: Bimanual::splat(EngageGate::new(threshold_rad, 1.0)),
            follower: Bimanual::default(),
            seen_follower: false,
            last_report: Nanos::ZERO,
        }
    }
}

impl<I: InputDevice> InputDevice for GatedLeader<I> {
    fn modality(&self) -> Modality {
        Modality::Lf
    }

    fn decode_counts(&self) -> DecodeCounts {
        self.inner.decode_counts()
    }

    fn sample_timing(&self) -> Option<SampleTiming> {
        self.inner.sample_timing()
    }

    fn fresh_pending(&self) -> bool {
        self.inner.fresh_pending()
    }

    fn clock_offset_uncertainty(&self) -> Option<Nanos> {
        self.inner.clock_offset_uncertainty()
    }

    fn observe(&mut self, now: Nanos, state: &Bimanual<FollowerState>) {
        self.follower = state.map(|s| s.q);
        self.seen_follower = true;
        self.inner.observe(now, state);
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let p = self.inner.poll(now, out);
        let report = now.saturating_sub(self.last_report).as_secs_f64() > 1.0;
        for arm in Arm::BOTH {
            let a = &mut out.arms[arm];
            let (Some(lq), true) = (a.joints, self.seen_follower) else {
                a.engaged = false;
                continue;
            };
            let g = self.gates[arm].update(now, &lq, &self.follower[arm]);
            if !a.engaged || !a.tracked {
                self.gates[arm].reset();
            }
            if !g.engaged {
                a.engaged = false;
                if report {
                    tracing::warn!(
                        arm = arm.name(),
                        joint = g.worst_joint + 1,
                        diff_deg = g.max_diff_rad.to_degrees(),
                        "leader and follower differ: bring the leader to the follower's pose to engage"
                    );
                }
            } else if g.blend < 1.0 {
                let f = self.follower[arm];
                a.joints = Some(f + (lq - f) * g.blend);
            }
        }
        if report {
            self.last_report = now;
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leader joints at `q` on both arms, engaged and tracked, fresh every poll.
    struct Leader(JointVec);

    impl InputDevice for Leader {
        fn modality(&self) -> Modality {
            Modality::Lf
        }

        fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
            out.stamp = now;
            for arm in Arm::BOTH {
                let a = &mut out.arms[arm];
                a.joints = Some(self.0);
                a.engaged = true;
                a.tracked = true;
            }
            Poll::Fresh
        }
    }

    fn followers_at(q: JointVec) -> Bimanual<FollowerState> {
        let mut s = Bimanual::<FollowerState>::default();
        for arm in Arm::BOTH {
            s[arm].q = q;
            s[arm].online = true;
        }
        s
    }

    fn ms(t: u64) -> Nanos {
        Nanos(t * 1_000_000)
    }

    #[test]
    fn nothing_engages_before_the_followers_are_seen() {
        let mut g = GatedLeader::new(Leader(JointVec::zeros()), 0.2);
        let mut s = Sample::default();
        g.poll(ms(0), &mut s);
        assert!(!s.arms.left.engaged && !s.arms.right.engaged);
    }

    #[test]
    fn a_leader_far_from_its_follower_does_not_engage() {
        let mut g = GatedLeader::new(Leader(JointVec::from_element(0.5)), 0.2);
        let mut s = Sample::default();
        for t in 0..50 {
            g.observe(ms(t * 4), &followers_at(JointVec::zeros()));
            g.poll(ms(t * 4), &mut s);
            assert!(!s.arms.left.engaged && !s.arms.right.engaged);
        }
    }

    #[test]
    fn a_leader_near_its_follower_ramps_in_from_the_follower_pose() {
        let lead = JointVec::from_element(0.1);
        let mut g = GatedLeader::new(Leader(lead), 0.2);
        let mut s = Sample::default();
        let follower = followers_at(JointVec::zeros());
        let mut last = 0.0;
        for t in 0..=300 {
            g.observe(ms(t * 4), &follower);
            g.poll(ms(t * 4), &mut s);
            assert!(s.arms.left.engaged);
            let j = s.arms.left.joints.expect("joints")[0];
            // Blended from the follower's 0 towards the leader's 0.1, never past it.
            assert!(
                (last - 1e-12..=0.1 + 1e-12).contains(&j),
                "{j} after {last}"
            );
            last = j;
        }
        // After the 1 s ramp the leader's joints pass through unchanged.
        assert_eq!(s.arms.left.joints, Some(lead));
    }
}
