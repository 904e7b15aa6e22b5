//! The VR input device seen by the control loop.

use crate::clock;
use crate::slot::Shared;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use unibidex_core::{Arm, Buttons, Modality, Nanos, Sample};
use unibidex_hal::{DecodeCounts, InputDevice, Poll, SampleTiming};

/// Poses and buttons from the paired WebXR page. `poll` is lock-free and allocation-free: it
/// reads an `arc-swap` latest-value slot and a few atomics.
///
/// The sample's poses are grip poses in the WebXR `local-floor` frame (y up, metres, origin on
/// the floor); its stamp is on [`crate::clock::now`]'s clock. A controller that is lost, or a page
/// that stops sending for longer than the dropout timeout, gives `tracked = false` and
/// `engaged = false` with the last valid pose.
#[derive(Debug)]
pub struct VrInput {
    shared: Arc<Shared>,
    last_generation: u64,
    /// The newest fresh sample: its XR frame time on the server clock, its receipt.
    timing: Option<SampleTiming>,
}

impl VrInput {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        Self {
            shared,
            last_generation: 0,
            timing: None,
        }
    }

    /// `true` while a paired page is connected.
    pub fn connected(&self) -> bool {
        self.shared.connected.load(Ordering::Acquire)
    }
}

fn drop_out(s: &mut Sample) {
    for arm in Arm::BOTH {
        let a = s.arms.get_mut(arm);
        a.tracked = false;
        a.engaged = false;
    }
}

impl InputDevice for VrInput {
    fn modality(&self) -> Modality {
        Modality::Vr
    }

    /// Writes the newest sample. Returns `Disconnected` (output unchanged) while no page is
    /// connected; on `Stale` the output keeps the last sample with its button edges cleared.
    fn poll(&mut self, _now: Nanos, out: &mut Sample) -> Poll {
        if !self.shared.connected.load(Ordering::Acquire) {
            return Poll::Disconnected;
        }
        let latest = self.shared.latest.load();
        let fresh = latest.generation != self.last_generation;
        if fresh {
            self.last_generation = latest.generation;
            *out = latest.sample;
            self.timing = Some(SampleTiming {
                origin: latest.sample.stamp.min(latest.received),
                arrival: latest.received,
            });
        }
        let buttons = self.shared.take_buttons();
        out.buttons = Buttons {
            record_toggle: buttons.record_toggle,
            discard: buttons.discard,
            estop: buttons.estop || (fresh && latest.sample.buttons.estop),
        };
        // A stalled server thread must not leave stale poses engaged.
        if clock::now().saturating_sub(latest.received).0 > self.shared.stale_ns.saturating_mul(2) {
            drop_out(out);
        }
        if fresh || buttons != Buttons::default() {
            Poll::Fresh
        } else {
            Poll::Stale
        }
    }

    /// The XR frame time (through the page clock's offset; the receipt itself until the first
    /// clock probe came back) and the server's receipt.
    fn sample_timing(&self) -> Option<SampleTiming> {
        self.timing
    }

    fn fresh_pending(&self) -> bool {
        self.shared.connected.load(Ordering::Acquire)
            && self.shared.latest.load().generation != self.last_generation
    }

    /// Operator messages that did not decode or were too large (`parse_errors`), and pose
    /// frames out of sequence order (`bad_timestamps`), since the server started.
    fn decode_counts(&self) -> DecodeCounts {
        DecodeCounts {
            parse_errors: self.shared.parse_errors.load(Ordering::Relaxed),
            bad_timestamps: self.shared.out_of_order.load(Ordering::Relaxed),
        }
    }

    /// Half the best round trip of the clock probes (`None` before the first came back).
    fn clock_offset_uncertainty(&self) -> Option<Nanos> {
        match self.shared.clock_uncertainty_ns.load(Ordering::Relaxed) {
            0 => None,
            n => Some(Nanos(n)),
        }
    }
}
