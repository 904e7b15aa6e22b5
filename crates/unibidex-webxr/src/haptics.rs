//! Vibration on the VR controllers: the haptic cue's intensity (the pipeline's contact curve,
//! zero in free motion) as pulses, renewed while a cue lasts and rate-limited to one pulse per
//! hand every [`MIN_INTERVAL`] (a stop goes out at once).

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
/// The shortest time between two pulses to one hand (at most 20 a second): a changing cue sends
/// its newest intensity when the interval has passed. Stops are not held back.
pub const MIN_INTERVAL: Duration = Duration::from_millis(50);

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
    last_sent: [Option<Instant>; 2],
}

impl VrHaptics {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        Self {
            shared,
            playing: [None; 2],
            last_sent: [None; 2],
        }
    }

    /// Sends one pulse now (intensity 0..1, duration ms); returns the request id.
    pub fn pulse(&mut self, arm: Arm, intensity: f32, ms: u32) -> u64 {
        let now = Instant::now();
        self.playing[arm.index()] = (intensity > 0.0).then(|| Playing {
            intensity: f64::from(intensity),
            until: now + Duration::from_millis(u64::from(ms)),
        });
        self.last_sent[arm.index()] = Some(now);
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
            let allowed = self.last_sent[arm.index()]
                .is_none_or(|t| now.saturating_duration_since(t) >= MIN_INTERVAL);
            if due && allowed {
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
    fn a_cue_changing_every_tick_is_rate_limited() {
        let shared = Arc::new(Shared::new(1));
        let mut h = VrHaptics::new(shared.clone());
        let mut cue = Bimanual::<HapticCue>::default();
        cue.left.vibration_s = 0.008;
        let t0 = Instant::now();
        let mut k = 0u32;
        // 0.5 s of a cue that changes by more than CHANGE every 4 ms tick.
        while t0.elapsed() < Duration::from_millis(500) {
            cue.left.vibration = if k.is_multiple_of(2) { 0.3 } else { 0.9 };
            h.render(&cue);
            k += 1;
            std::thread::sleep(Duration::from_millis(4));
        }
        let sent = shared.haptics.left.id.load(Ordering::Acquire);
        // At most one pulse per 50 ms (11 in 0.5 s, the first at once).
        assert!(
            (5..=11).contains(&sent),
            "{sent} pulses in 0.5 s over {k} ticks"
        );
        // A stop is not held back.
        cue.left.vibration = 0.0;
        h.render(&cue);
        assert_eq!(shared.haptics.left.id.load(Ordering::Acquire), sent + 1);
        assert_eq!(
            shared.haptics.left.intensity.load(Ordering::Relaxed),
            0f32.to_bits()
        );
    }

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
        // Within the rate limit: held back.
        assert_eq!(shared.haptics.right.id.load(Ordering::Acquire), 1);
        std::thread::sleep(MIN_INTERVAL);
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
