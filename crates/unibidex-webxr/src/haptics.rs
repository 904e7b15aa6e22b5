//! Vibration on the VR controllers.

use crate::slot::Shared;
use std::sync::Arc;
use std::time::{Duration, Instant};
use unibidex_core::{Arm, Bimanual, HapticCue};
use unibidex_hal::HapticOutput;

/// Intensities below this are silence.
const MIN_INTENSITY: f64 = 0.02;
/// A change of intensity larger than this sends a new pulse at once.
const CHANGE: f64 = 0.05;
/// A pulse is renewed this long before it runs out, so a steady cue vibrates continuously.
const RENEW: Duration = Duration::from_millis(30);
/// Shortest pulse sent for a cue, ms (a steady cue is renewed every ~70 ms).
const MIN_PULSE_MS: u32 = 100;

#[derive(Debug, Clone, Copy)]
struct Playing {
    intensity: f64,
    until: Instant,
}

/// Sends [`HapticCue::vibration`] to the paired page's controllers. `render` is lock-free and
/// allocation-free: it only writes atomics when a new pulse is due (the page plays it with
/// `gamepad.hapticActuators[0].pulse`, or `vibrationActuator.playEffect`).
#[derive(Debug)]
pub struct VrHaptics {
    shared: Arc<Shared>,
    playing: [Option<Playing>; 2],
}

impl VrHaptics {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        Self {
            shared,
            playing: [None; 2],
        }
    }

    /// Sends one pulse now (intensity 0..1, duration ms); returns the request id.
    pub fn pulse(&mut self, arm: Arm, intensity: f32, ms: u32) -> u64 {
        self.playing[arm.index()] = (intensity > 0.0).then(|| Playing {
            intensity: f64::from(intensity),
            until: Instant::now() + Duration::from_millis(u64::from(ms)),
        });
        self.shared.buzz(arm, intensity, ms)
    }
}

impl HapticOutput for VrHaptics {
    fn render(&mut self, cue: &Bimanual<HapticCue>) {
        let now = Instant::now();
        for arm in Arm::BOTH {
            let c = cue.get(arm);
            let v = if c.vibration.is_finite() {
                c.vibration.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let p = self.playing[arm.index()];
            if v < MIN_INTENSITY {
                if p.is_some_and(|p| p.until > now) {
                    self.pulse(arm, 0.0, 1);
                }
                self.playing[arm.index()] = None;
                continue;
            }
            let due = match p {
                None => true,
                Some(p) => (p.intensity - v).abs() > CHANGE || p.until <= now + RENEW,
            };
            if due {
                let s = if c.vibration_s.is_finite() {
                    c.vibration_s
                } else {
                    0.0
                };
                let ms = ((s * 1000.0) as u32).clamp(MIN_PULSE_MS, 10_000);
                self.pulse(arm, v as f32, ms);
            }
        }
    }

    fn silence(&mut self) {
        for arm in Arm::BOTH {
            if self.playing[arm.index()].is_some() {
                self.pulse(arm, 0.0, 1);
            }
            self.playing[arm.index()] = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::Ordering;

    #[test]
    fn steady_cue_is_not_resent_every_tick() {
        let shared = Arc::new(Shared::new(1));
        let mut h = VrHaptics::new(shared.clone());
        let mut cue = Bimanual::<HapticCue>::default();
        cue.right.vibration = 0.5;
        cue.right.vibration_s = 0.5;
        for _ in 0..50 {
            h.render(&cue);
        }
        let id = shared.haptics.right.id.load(Ordering::Acquire);
        assert_eq!(id, 1, "one pulse for a steady cue");
        assert_eq!(shared.haptics.left.id.load(Ordering::Acquire), 0);
        cue.right.vibration = 0.9;
        h.render(&cue);
        assert_eq!(shared.haptics.right.id.load(Ordering::Acquire), 2);
        h.silence();
        assert_eq!(shared.haptics.right.id.load(Ordering::Acquire), 3);
        assert_eq!(
            shared.haptics.right.intensity.load(Ordering::Relaxed),
            0f32.to_bits()
        );
    }
}
