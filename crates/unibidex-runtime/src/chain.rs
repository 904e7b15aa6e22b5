//! Glass to wire: each input frame followed through the tick that first used it and the command
//! that tick produced to that command's bytes received by the follower, on one monotonic clock.
//!
//! Three records are joined after a run:
//! - the device side: when each frame (by its sequence number) originated ([`FrameLog`]);
//! - the control side: for each tick, when it started, the sample it used (sequence number,
//!   whether it was new, when it arrived) ([`TickLog`], a [`CycleObserver`]), and the command
//!   bytes it handed to each arm's driver ([`CommandTap`], a follower wrapper that sees the
//!   commands after the last-line limiter);
//! - the follower side: each command received, with its joint values as sent and its receive
//!   time ([`Receipt`]).
//!
//! A command is matched to a tick exactly: the driver sends the latest command and never
//! reorders them, so the receipts are walked in order against the ticks after the last match,
//! and a receipt counts only when exactly one tick in the window ahead produced those bytes (a
//! command replaced before it left has no receipt; two ticks with identical bytes are left out).
//! A frame's journey is the receipt of the first tick that used it; a frame whose first command
//! was replaced by the next before it left is counted apart, not folded into a later command.
//!
//! Everything the control thread touches ([`TickLog`], [`CommandTap`]) is allocated before the
//! session and records without locks or allocation; the join runs after it.

use crate::CycleObserver;
use crate::lateness::Lateness;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering};
use unibidex_core::{Bimanual, CycleRecord, FollowerState, JointCommand, Nanos};
use unibidex_hal::{BimanualFollower, DeviceError};

/// The bytes of one arm's command that identify it: the 7 joint values as the driver sends them
/// (f32 bits; the velocities in velocity mode, the positions otherwise).
pub type CommandKey = [u32; 7];

/// How many ticks ahead of the last match a receipt is looked for.
const MATCH_WINDOW: usize = 64;

/// The key of a command as the xArm driver puts it on the wire (f32 of each joint value).
pub fn command_key(cmd: &JointCommand) -> CommandKey {
    let v = match cmd.mode {
        unibidex_core::CommandMode::ServoJoint => &cmd.position,
        _ => &cmd.velocity,
    };
    std::array::from_fn(|i| (v[i] as f32).to_bits())
}

/// The key of 7 little-endian f32 joint values as they arrive on the wire (`None` if short).
pub fn wire_key(params: &[u8]) -> Option<CommandKey> {
    if params.len() < 28 {
        return None;
    }
    Some(std::array::from_fn(|i| {
        u32::from_le_bytes([
            params[4 * i],
            params[4 * i + 1],
            params[4 * i + 2],
            params[4 * i + 3],
        ])
    }))
}

/// When each frame originated, by sequence number (written by the device thread, lock-free).
#[derive(Debug, Clone)]
pub struct FrameLog {
    origin: Arc<[AtomicU64]>,
}

impl FrameLog {
    /// Room for frames `0..capacity`.
    pub fn new(capacity: usize) -> Self {
        Self {
            origin: (0..capacity).map(|_| AtomicU64::new(0)).collect(),
        }
    }

    /// Frame `seq` originated at `t` (ignored beyond the capacity).
    pub fn set(&self, seq: u64, t: Nanos) {
        if let Some(a) = usize::try_from(seq).ok().and_then(|i| self.origin.get(i)) {
            a.store(t.0, Ordering::Release);
        }
    }

    /// When frame `seq` originated (`None`: unknown).
    pub fn get(&self, seq: u64) -> Option<Nanos> {
        let a = usize::try_from(seq).ok().and_then(|i| self.origin.get(i))?;
        match a.load(Ordering::Acquire) {
            0 => None,
            t => Some(Nanos(t)),
        }
    }
}

/// One tick as the control loop saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickInfo {
    /// The tick's time (its start, after the wait).
    pub start: Nanos,
    /// The sequence number of the sample it used.
    pub seq: u64,
    /// Whether the sample was new at this tick.
    pub new_sample: bool,
    /// When the sample reached this process.
    pub arrival: Nanos,
    /// Where the input device says the sample began (its arrival less the session's device →
    /// server time: a leader arm's bus read start; the VR page's frame time through the clock
    /// offset).
    pub origin: Nanos,
}

/// The ticks of a session, as a [`CycleObserver`] (allocation-free up to its capacity; later
/// ticks are not kept).
#[derive(Debug, Clone)]
pub struct TickLog {
    ticks: Vec<TickInfo>,
    last: Option<u64>,
}

impl TickLog {
    /// Room for `capacity` ticks.
    pub fn new(capacity: usize) -> Self {
        Self {
            ticks: Vec::with_capacity(capacity),
            last: None,
        }
    }

    /// The ticks kept.
    pub fn ticks(&self) -> &[TickInfo] {
        &self.ticks
    }

    /// Forgets the ticks kept (keeps the room).
    pub fn clear(&mut self) {
        self.ticks.clear();
    }
}

impl CycleObserver for TickLog {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        if self.ticks.len() == self.ticks.capacity() {
            return;
        }
        let seq = rec.sample.seq;
        let new_sample = rec.input_fresh && self.last != Some(seq);
        if rec.input_fresh {
            self.last = Some(seq);
        }
        let arrival = Nanos(rec.stamp.0.saturating_sub(rec.stages.sample_age_ns));
        self.ticks.push(TickInfo {
            start: rec.stamp,
            seq,
            new_sample,
            arrival,
            origin: Nanos(arrival.0.saturating_sub(rec.stages.device_to_server_ns)),
        });
    }
}

/// The command bytes of each tick, per arm (lock-free, allocation-free up to its capacity).
#[derive(Debug, Clone)]
pub struct CommandKeys {
    words: Arc<[AtomicU32]>,
    len: Arc<AtomicUsize>,
}

impl CommandKeys {
    /// Room for `capacity` ticks.
    pub fn new(capacity: usize) -> Self {
        Self {
            words: (0..capacity * 14).map(|_| AtomicU32::new(0)).collect(),
            len: Arc::new(AtomicUsize::new(0)),
        }
    }

    fn push(&self, keys: &Bimanual<CommandKey>) {
        let n = self.len.load(Ordering::Relaxed);
        let Some(slot) = self.words.get(n * 14..n * 14 + 14) else {
            return;
        };
        for (w, v) in slot.iter().zip(keys.left.iter().chain(keys.right.iter())) {
            w.store(*v, Ordering::Relaxed);
        }
        self.len.store(n + 1, Ordering::Release);
    }

    /// The keys of every tick recorded, in order.
    pub fn keys(&self) -> Vec<Bimanual<CommandKey>> {
        let n = self.len.load(Ordering::Acquire);
        (0..n)
            .map(|t| {
                let w = |i: usize| self.words[t * 14 + i].load(Ordering::Relaxed);
                Bimanual::new(std::array::from_fn(w), std::array::from_fn(|i| w(7 + i)))
            })
            .collect()
    }

    /// Forgets the ticks recorded.
    pub fn clear(&self) {
        self.len.store(0, Ordering::Release);
    }
}

/// A follower wrapper that records the bytes of every command it passes on (one entry per
/// [`BimanualFollower::command`] call: one per tick).
pub struct CommandTap<F> {
    inner: F,
    keys: CommandKeys,
}

impl<F> CommandTap<F> {
    /// Wraps `inner`, recording into `keys`.
    pub fn new(inner: F, keys: CommandKeys) -> Self {
        Self { inner, keys }
    }
}

impl<F: BimanualFollower> BimanualFollower for CommandTap<F> {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        self.inner.read(out)
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        self.keys.push(&Bimanual::new(
            command_key(&cmd.left),
            command_key(&cmd.right),
        ));
        self.inner.command(cmd)
    }

    fn advance(&mut self, dt: f64) {
        self.inner.advance(dt);
    }

    fn hold(&mut self) {
        self.inner.hold();
    }

    fn estop(&mut self) {
        self.inner.estop();
    }

    fn output_stages(&self) -> Option<Arc<dyn unibidex_hal::OutputStages>> {
        self.inner.output_stages()
    }
}

/// One command received by a follower.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Receipt {
    /// Its joint values as received.
    pub key: CommandKey,
    /// When its bytes were read.
    pub received: Nanos,
}

/// The journeys of one run.
#[derive(Debug, Clone, Default)]
pub struct ChainLatency {
    /// A frame's origin to its first command's bytes received, ns (one value per frame and arm).
    pub glass_to_wire: Lateness,
    /// The frame's arrival in this process to the tick that first used it, ns.
    pub tick_wait: Lateness,
    /// `glass_to_wire` minus `tick_wait`, ns: what the code and the transports add.
    pub ours: Lateness,
    /// Of `ours`: the frame's origin to its arrival in this process, ns.
    pub to_server: Lateness,
    /// Of `ours`: the tick's start to its command's bytes received, ns.
    pub tick_to_wire: Lateness,
    /// The interval between consecutive commands received, minus the control period, as an
    /// absolute value, ns (command regularity).
    pub interval_jitter: Lateness,
    /// Journeys measured (frames × arms).
    pub matched: u64,
    /// Frames × arms whose first command was replaced by a later one before it left.
    pub replaced: u64,
    /// Frames used by a tick whose origin is not known.
    pub unknown_origin: u64,
    /// Receipts not matched to exactly one tick (commands before or after the ticks kept, or
    /// identical bytes from two ticks).
    pub unmatched_receipts: u64,
}

impl ChainLatency {
    /// Adds every value of `other`.
    pub fn add(&mut self, other: &ChainLatency) {
        self.glass_to_wire.add(&other.glass_to_wire);
        self.tick_wait.add(&other.tick_wait);
        self.ours.add(&other.ours);
        self.to_server.add(&other.to_server);
        self.tick_to_wire.add(&other.tick_to_wire);
        self.interval_jitter.add(&other.interval_jitter);
        self.matched += other.matched;
        self.replaced += other.replaced;
        self.unknown_origin += other.unknown_origin;
        self.unmatched_receipts += other.unmatched_receipts;
    }
}

/// For each tick, when its command's bytes for one arm were received (`None`: never, or not
/// matched exactly), and how many receipts matched no single tick.
pub fn match_receipts(keys: &[CommandKey], receipts: &[Receipt]) -> (Vec<Option<Nanos>>, u64) {
    let mut out = vec![None; keys.len()];
    let mut next = 0usize;
    let mut unmatched = 0u64;
    for r in receipts {
        let end = (next + MATCH_WINDOW).min(keys.len());
        let mut hits = (next..end).filter(|&k| keys[k] == r.key);
        match (hits.next(), hits.next()) {
            (Some(k), None) => {
                out[k] = Some(r.received);
                next = k + 1;
            }
            _ => unmatched += 1,
        }
    }
    (out, unmatched)
}

/// Where each frame's journey starts.
#[derive(Debug, Clone, Copy)]
pub enum Origins<'a> {
    /// As the device side logged it, by sequence number (e.g. a VR client's send times).
    Frames(&'a FrameLog),
    /// As the input device reported it to the session ([`TickInfo::origin`]; e.g. a leader
    /// arm's bus read start).
    Device,
}

/// Joins the three records of one run (see the module docs). `period_ns`: the control period,
/// for the command regularity.
pub fn join(
    ticks: &[TickInfo],
    keys: &[Bimanual<CommandKey>],
    origins: Origins<'_>,
    receipts: &Bimanual<Vec<Receipt>>,
    period_ns: u64,
) -> ChainLatency {
    let n = ticks.len().min(keys.len());
    let mut out = ChainLatency::default();
    for (arm, rx) in [(0, &receipts.left), (1, &receipts.right)] {
        let arm_keys: Vec<CommandKey> = keys[..n]
            .iter()
            .map(|k| if arm == 0 { k.left } else { k.right })
            .collect();
        let (received, unmatched) = match_receipts(&arm_keys, rx);
        out.unmatched_receipts += unmatched;
        for w in rx.windows(2) {
            let dt = w[1].received.saturating_sub(w[0].received).0;
            out.interval_jitter.record_ns(dt.abs_diff(period_ns));
        }
        for (t, got) in ticks[..n].iter().zip(&received) {
            if !t.new_sample {
                continue;
            }
            let origin = match origins {
                Origins::Frames(f) => f.get(t.seq),
                Origins::Device => (t.origin.0 != 0).then_some(t.origin),
            };
            let Some(origin) = origin else {
                if arm == 0 {
                    out.unknown_origin += 1;
                }
                continue;
            };
            let Some(rx_at) = got else {
                out.replaced += 1;
                continue;
            };
            let g2w = rx_at.saturating_sub(origin).0;
            let wait = t.start.saturating_sub(t.arrival).0;
            out.glass_to_wire.record_ns(g2w);
            out.tick_wait.record_ns(wait);
            out.ours.record_ns(g2w.saturating_sub(wait));
            out.to_server.record_ns(t.arrival.saturating_sub(origin).0);
            out.tick_to_wire.record_ns(rx_at.saturating_sub(t.start).0);
            out.matched += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(v: u32) -> CommandKey {
        [v; 7]
    }

    #[test]
    fn receipts_match_their_ticks_in_order_and_only_when_unique() {
        let keys = [key(1), key(2), key(3), key(3), key(4)];
        let r = |k: u32, t: u64| Receipt {
            key: key(k),
            received: Nanos(t),
        };
        // Tick 1 was replaced by tick 2 before it left; 3 is ambiguous; 9 never existed.
        let (got, unmatched) = match_receipts(&keys, &[r(1, 10), r(3, 30), r(9, 35), r(4, 40)]);
        assert_eq!(
            got,
            vec![Some(Nanos(10)), None, None, None, Some(Nanos(40))]
        );
        assert_eq!(unmatched, 2);
    }

    #[test]
    fn a_frame_s_journey_splits_into_the_tick_wait_and_the_rest() {
        // Frames originate 1 ms before they arrive; ticks every 4 ms; each command is received
        // 50 µs after its tick.
        let frames = FrameLog::new(8);
        let mut ticks = Vec::new();
        let mut keys = Vec::new();
        let mut rx = Vec::new();
        for t in 0..8u64 {
            let start = Nanos(10_000_000 + t * 4_000_000);
            let seq = 1 + t / 2;
            let arrival = Nanos(start.0 - 1_500_000);
            if t % 2 == 0 {
                frames.set(seq, Nanos(arrival.0 - 1_000_000));
            }
            ticks.push(TickInfo {
                start,
                seq,
                new_sample: t % 2 == 0,
                arrival,
                origin: Nanos(arrival.0 - 1_000_000),
            });
            let k = key(100 + t as u32);
            keys.push(Bimanual::new(k, key(200 + t as u32)));
            rx.push(Receipt {
                key: k,
                received: Nanos(start.0 + 50_000),
            });
        }
        let right: Vec<Receipt> = rx
            .iter()
            .enumerate()
            // The right arm's command of tick 2 was replaced before it left.
            .filter(|(i, _)| *i != 2)
            .map(|(i, r)| Receipt {
                key: key(200 + i as u32),
                received: r.received,
            })
            .collect();
        let receipts = Bimanual::new(rx, right);
        let c = join(
            &ticks,
            &keys,
            Origins::Frames(&frames),
            &receipts,
            4_000_000,
        );
        // The device's own account of the origins gives the same journeys here.
        let d = join(&ticks, &keys, Origins::Device, &receipts, 4_000_000);
        assert_eq!(d.glass_to_wire.quantiles(), c.glass_to_wire.quantiles());
        assert_eq!(c.matched, 7);
        assert_eq!(c.replaced, 1);
        assert_eq!(c.unmatched_receipts, 0);
        let q = |l: &Lateness| l.quantiles();
        assert!((q(&c.glass_to_wire).p50 - 2_550_000.0).abs() < 3_000.0);
        assert!((q(&c.tick_wait).p50 - 1_500_000.0).abs() < 2_000.0);
        assert!((q(&c.ours).p50 - 1_050_000.0).abs() < 2_000.0);
        assert!((q(&c.to_server).p50 - 1_000_000.0).abs() < 2_000.0);
        assert!((q(&c.tick_to_wire).p50 - 50_000.0).abs() < 100.0);
        // Regular receipts every 4 ms (the right arm's gap of 8 ms once).
        assert_eq!(q(&c.interval_jitter).p50, 0.0);
        assert!((q(&c.interval_jitter).max - 4_000_000.0).abs() < 5_000.0);
    }

    #[test]
    fn wire_and_command_keys_agree() {
        let mut cmd = JointCommand::hold();
        cmd.mode = unibidex_core::CommandMode::JointVelocity;
        cmd.velocity = unibidex_core::JointVec::from([0.1, -0.2, 0.3, 0.0, 1e-3, -7.5, 2.0]);
        let mut wire = Vec::new();
        for i in 0..7 {
            wire.extend_from_slice(&(cmd.velocity[i] as f32).to_le_bytes());
        }
        wire.push(0);
        assert_eq!(wire_key(&wire), Some(command_key(&cmd)));
        assert_eq!(wire_key(&wire[..20]), None);
    }
}
