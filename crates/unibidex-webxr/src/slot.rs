//! State shared between the server's tasks and the control loop, without locks on the control
//! path: an `arc-swap` latest-value slot for the sample, atomics for sticky button edges, the
//! haptic requests and the recording flag.

use arc_swap::ArcSwap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32, AtomicU64, Ordering};
use unibidex_core::{Arm, Bimanual, Buttons, Nanos, Sample};

/// The newest sample of the paired page.
#[derive(Debug, Clone, Copy, Default)]
pub struct Latest {
    /// The sample (device frame = WebXR `local-floor`).
    pub sample: Sample,
    /// When the server received it ([`crate::clock::now`]).
    pub received: Nanos,
    /// Increments with every published sample.
    pub generation: u64,
}

/// One controller's pending vibration request.
#[derive(Debug, Default)]
pub struct HapticSlot {
    /// Id of the newest request (0 = none yet).
    pub id: AtomicU64,
    /// Intensity 0..1 as `f32` bits.
    pub intensity: AtomicU32,
    /// Duration, ms.
    pub ms: AtomicU32,
    /// Id of the newest request the page acknowledged.
    pub acked: AtomicU64,
    /// Whether that acknowledged request found a haptic actuator.
    pub acked_ok: AtomicBool,
}

const REC: u8 = 1;
const DISCARD: u8 = 2;
const ESTOP: u8 = 4;

/// Everything the tasks and the device handles share.
#[derive(Debug)]
pub struct Shared {
    /// Latest sample.
    pub latest: ArcSwap<Latest>,
    /// A page is paired and connected.
    pub connected: AtomicBool,
    /// Button edges not yet seen by the control loop.
    pending: AtomicU8,
    /// Haptic requests per controller.
    pub haptics: Bimanual<HapticSlot>,
    /// Source of haptic request ids.
    next_buzz: AtomicU64,
    /// Source of sample generations.
    next_generation: AtomicU64,
    /// An episode is being recorded (shown in the headset).
    pub recording: AtomicBool,
    /// Dropout timeout, ns.
    pub stale_ns: u64,
    /// Half the best round trip of the clock probes, ns: the uncertainty of the page clock's
    /// offset, hence of the samples' origin (0 before the first probe came back).
    pub clock_uncertainty_ns: AtomicU64,
    /// Operator messages that did not decode or were over the size limit (as the link
    /// statistics count them: `dropped.malformed` + `dropped.oversized`).
    pub parse_errors: AtomicU64,
    /// Pose frames dropped for a sequence number not newer than the last one.
    pub out_of_order: AtomicU64,
}

impl Shared {
    /// Fresh shared state.
    pub fn new(stale_ns: u64) -> Self {
        Self {
            latest: ArcSwap::from_pointee(Latest::default()),
            connected: AtomicBool::new(false),
            pending: AtomicU8::new(0),
            haptics: Bimanual::default(),
            next_buzz: AtomicU64::new(1),
            next_generation: AtomicU64::new(1),
            recording: AtomicBool::new(false),
            stale_ns,
            clock_uncertainty_ns: AtomicU64::new(0),
            parse_errors: AtomicU64::new(0),
            out_of_order: AtomicU64::new(0),
        }
    }

    /// Publishes a new sample and accumulates its button edges (server side; allocates one `Arc`).
    pub fn publish(&self, sample: Sample, received: Nanos) {
        let b = sample.buttons;
        let bits =
            (b.record_toggle as u8 * REC) | (b.discard as u8 * DISCARD) | (b.estop as u8 * ESTOP);
        if bits != 0 {
            self.pending.fetch_or(bits, Ordering::AcqRel);
        }
        let generation = self.next_generation.fetch_add(1, Ordering::AcqRel);
        self.latest.store(Arc::new(Latest {
            sample,
            received,
            generation,
        }));
    }

    /// Takes the button edges accumulated since the last call (control side; lock-free).
    pub fn take_buttons(&self) -> Buttons {
        let bits = self.pending.swap(0, Ordering::AcqRel);
        Buttons {
            record_toggle: bits & REC != 0,
            discard: bits & DISCARD != 0,
            estop: bits & ESTOP != 0,
        }
    }

    /// Requests a vibration on one controller; returns the request id. Lock-free.
    pub fn buzz(&self, arm: Arm, intensity: f32, ms: u32) -> u64 {
        let id = self.next_buzz.fetch_add(1, Ordering::Relaxed);
        let slot = self.haptics.get(arm);
        let i = if intensity.is_finite() {
            intensity.clamp(0.0, 1.0)
        } else {
            0.0
        };
        slot.intensity.store(i.to_bits(), Ordering::Relaxed);
        slot.ms.store(ms.min(10_000), Ordering::Relaxed);
        slot.id.store(id, Ordering::Release);
        id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_are_sticky_until_taken() {
        let s = Shared::new(1);
        let mut a = Sample::default();
        a.buttons.record_toggle = true;
        s.publish(a, Nanos(1));
        s.publish(Sample::default(), Nanos(2));
        assert_eq!(s.latest.load().generation, 2);
        let b = s.take_buttons();
        assert!(b.record_toggle && !b.estop);
        assert!(!s.take_buttons().record_toggle);
    }

    #[test]
    fn buzz_clamps() {
        let s = Shared::new(1);
        let id = s.buzz(Arm::Left, 7.0, 50);
        assert_eq!(s.haptics.left.id.load(Ordering::Acquire), id);
        assert_eq!(
            f32::from_bits(s.haptics.left.intensity.load(Ordering::Relaxed)),
            1.0
        );
        s.buzz(Arm::Left, f32::NAN, 50);
        assert_eq!(
            f32::from_bits(s.haptics.left.intensity.load(Ordering::Relaxed)),
            0.0
        );
    }
}
