//! The running session's status for `unibidex status` and the page's HUD (`GET /status.json`):
//! per-stage latency, tick lateness, limiter interventions, engaged and watchdog state,
//! recording state and cameras.
//!
//! ```text
//! control thread ──StatusObserver: one Copy TickSample, try_send──▶ [bounded queue, 4096] ──▶ view server: drained every 50 ms into HDR histograms
//!                                                                                                  └──▶ GET /status.json: quantiles
//! ```
//!
//! The control thread only copies one small fixed-size value per tick into a preallocated
//! bounded queue (`try_send`: never blocks, never allocates; a full queue drops the sample and
//! counts it). The histograms — the same [`StageHistograms`] accounting the session's summary
//! uses — live on the view server's thread, which drains the queue and computes quantiles when
//! asked, so no quantile is computed on the control thread. The follower's output stages
//! (command out, follower) are its own measurements, read from its
//! [`unibidex_hal::OutputStages`] handle when the status is asked for
//! ([`StatusBoard::set_output_stages`]), as the session's summary reads them at the end.
//!
//! Tick lateness is measured here from the ticks' stamps the way the session's loop measures
//! it: against deadlines one period apart, re-based after an overrun (a tick later than one
//! period) and after a tick started early on a sample's arrival (`[loop] phase = "on-sample"`),
//! which is not counted. The grid starts at the first tick's stamp and moves back to any tick
//! that comes before it (counted as on time), so it settles on the loop's own schedule; a stamp
//! is taken just after the loop's wake-up, so values read a little (under a microsecond on an
//! idle machine) above the loop's own.

use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use unibidex_core::CycleRecord;
use unibidex_core::cycle::StageTimes;
use unibidex_hal::LimiterCounts;
use unibidex_runtime::lateness::{Lateness, LatenessQuantiles};
use unibidex_runtime::stages::{StageHistograms, StageLatency};

/// Ticks the queue between the control thread and the status holds (16 s at 250 Hz).
pub const STATUS_QUEUE: usize = 4096;

/// What the control thread hands over per tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickSample {
    /// The control tick.
    pub tick: u64,
    /// Its stamp, ns.
    pub stamp_ns: u64,
    /// Its stage times.
    pub stages: StageTimes,
    /// Whether it used a fresh sample.
    pub fresh: bool,
    /// The control step, ns.
    pub step_ns: u64,
    /// How late the tick started, ns (`None`: an off-line session, or a tick started early on
    /// a sample's arrival).
    pub late_ns: Option<u64>,
    /// The tick started more than one period late.
    pub overrun: bool,
    /// Per arm (left, right): whether it follows its target.
    pub engaged: [bool; 2],
    /// Whether the watchdog holds the arms.
    pub watchdog: bool,
    /// Watchdog trips so far.
    pub watchdog_trips: u32,
}

/// The control-thread side: a [`unibidex_runtime::CycleObserver`] that hands each tick to the
/// status (allocation-free, lock-free, never waits).
#[derive(Debug)]
pub struct StatusObserver {
    tx: SyncSender<TickSample>,
    dropped: Arc<AtomicU64>,
    realtime: bool,
    period_ns: u64,
    /// The loop runs a tick early on a sample's arrival (`[loop] phase = "on-sample"`).
    on_sample: bool,
    /// The deadline grid: the stamp and count of the tick it starts at.
    anchor: Option<(u64, u64)>,
    count: u64,
}

impl StatusObserver {
    /// The lateness of a tick stamped `stamp_ns`, and whether it overran (see the module's
    /// documentation).
    fn lateness(&mut self, stamp_ns: u64) -> (Option<u64>, bool) {
        let k = self.count;
        self.count += 1;
        if !self.realtime {
            return (None, false);
        }
        let Some((a, k0)) = self.anchor else {
            self.anchor = Some((stamp_ns, k));
            return (Some(0), false);
        };
        let deadline = a.saturating_add((k - k0).saturating_mul(self.period_ns));
        if stamp_ns < deadline {
            // Before the grid: the grid started on a late tick (the loop's own schedule starts
            // just before the first tick), or, in the on-sample phase, the tick started early on a
            // sample's arrival (not counted, as the loop does). The grid restarts from it.
            self.anchor = Some((stamp_ns, k));
            return (if self.on_sample { None } else { Some(0) }, false);
        }
        let late = stamp_ns - deadline;
        let overrun = late > self.period_ns;
        if overrun {
            self.anchor = Some((stamp_ns, k));
        }
        (Some(late), overrun)
    }
}

impl unibidex_runtime::CycleObserver for StatusObserver {
    #[inline]
    fn on_cycle(&mut self, rec: &CycleRecord) {
        let (late_ns, overrun) = self.lateness(rec.stamp.0);
        let s = TickSample {
            tick: rec.tick,
            stamp_ns: rec.stamp.0,
            stages: rec.stages,
            fresh: rec.input_fresh,
            step_ns: rec.step_ns,
            late_ns,
            overrun,
            engaged: [rec.arms.left.engaged, rec.arms.right.engaged],
            watchdog: rec.watchdog,
            watchdog_trips: rec.watchdog_trips,
        };
        match self.tx.try_send(s) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn finish(&mut self) -> Result<(), unibidex_runtime::RuntimeError> {
        Ok(())
    }
}

/// What the status holds between requests (on the view server's thread).
#[derive(Debug)]
struct Totals {
    stages: StageHistograms,
    lateness: Lateness,
    overruns: u64,
    ticks: u64,
    last: Option<TickSample>,
}

/// The session's status as the view server keeps it: the receiving end of the control
/// thread's queue, the histograms, and what the session says about itself.
#[derive(Debug)]
pub struct StatusBoard {
    rx: Mutex<Option<Receiver<TickSample>>>,
    totals: Mutex<Totals>,
    dropped: Arc<AtomicU64>,
    recording: AtomicBool,
    ended: AtomicBool,
    info: Mutex<SessionInfo>,
    limiter: Mutex<Option<LimiterCounts>>,
    output: Mutex<Option<Arc<dyn unibidex_hal::OutputStages>>>,
    haptic: Mutex<Option<Arc<dyn unibidex_hal::HapticStage>>>,
}

/// What the session says about itself.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SessionInfo {
    /// What runs (`sim · unibidex · vr`).
    pub title: String,
    /// Whether it runs in real time.
    pub realtime: bool,
    /// Control period, s.
    pub period_s: f64,
}

impl Default for StatusBoard {
    fn default() -> Self {
        Self {
            rx: Mutex::new(None),
            totals: Mutex::new(Totals {
                stages: StageHistograms::new(),
                lateness: Lateness::new(),
                overruns: 0,
                ticks: 0,
                last: None,
            }),
            dropped: Arc::new(AtomicU64::new(0)),
            recording: AtomicBool::new(false),
            ended: AtomicBool::new(false),
            info: Mutex::new(SessionInfo::default()),
            limiter: Mutex::new(None),
            output: Mutex::new(None),
            haptic: Mutex::new(None),
        }
    }
}

/// One arm pair of booleans, as JSON.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ArmsEngaged {
    /// The left arm.
    pub left: bool,
    /// The right arm.
    pub right: bool,
}

/// The watchdog, as JSON.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct WatchdogStatus {
    /// Whether it holds the arms now.
    pub holding: bool,
    /// Trips so far.
    pub trips: u32,
}

/// One camera in the status.
#[derive(Debug, Clone, Serialize)]
pub struct CameraStatus {
    /// Its name.
    pub name: String,
    /// Frames the view has taken from it (at most 10 a second).
    pub frames_shown: u64,
    /// Its newest frame's sequence number.
    pub seq: Option<u64>,
    /// Its newest frame's size, pixels.
    pub size: Option<[u32; 2]>,
    /// How old its newest frame is, s.
    pub age_s: Option<f64>,
}

/// `GET /status.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// What runs.
    pub session: SessionInfo,
    /// Ticks seen so far.
    pub ticks: u64,
    /// The last tick.
    pub tick: Option<u64>,
    /// Session time of the last tick, s.
    pub t_s: Option<f64>,
    /// Whether the session has ended.
    pub ended: bool,
    /// Latency per stage, ns (`count`, `p50`, `p99`, `p999`, `max`), accounted as the session's
    /// summary does (`command_out`, `follower` and `glass_to_wire` from the follower's own
    /// measurements so far where it has them,
    /// or with the reason it gives for measuring nothing).
    pub latency_ns: StageLatency,
    /// Tick lateness, ns (`ticks`, `p50`, `p99`, `p999`, `max`; empty off-line).
    pub tick_lateness_ns: LatenessQuantiles,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// The last-line command limiter's interventions (`None`: not reported by this session).
    pub limiter: Option<unibidex_hal::LimiterReport>,
    /// Engaged state of each arm at the last tick.
    pub engaged: Option<ArmsEngaged>,
    /// The watchdog at the last tick.
    pub watchdog: Option<WatchdogStatus>,
    /// Whether the session records (`--record`).
    pub recording: bool,
    /// The cameras the view shows.
    pub cameras: Vec<CameraStatus>,
    /// Viewers of the live view.
    pub viewers: usize,
    /// Ticks the status could not take (its queue was full): they are missing from its
    /// counts, never from the session's.
    pub dropped_ticks: u64,
}

impl StatusBoard {
    /// The control-thread observer feeding this board (`realtime`: the session keeps wall-clock
    /// deadlines `period_s` apart). A second call replaces the first observer's queue.
    pub fn observer(&self, realtime: bool, period_s: f64) -> StatusObserver {
        let (tx, rx) = sync_channel(STATUS_QUEUE);
        *self.rx.lock().unwrap_or_else(|p| p.into_inner()) = Some(rx);
        {
            let mut info = self.info.lock().unwrap_or_else(|p| p.into_inner());
            info.realtime = realtime;
            info.period_s = period_s;
        }
        StatusObserver {
            tx,
            dropped: self.dropped.clone(),
            realtime,
            period_ns: (period_s.max(1e-6) * 1e9) as u64,
            on_sample: unibidex_runtime::rt::configured_phase()
                == unibidex_runtime::rt::Phase::OnSample,
            anchor: None,
            count: 0,
        }
    }

    /// Names what runs (shown by `unibidex status`).
    pub fn set_title(&self, title: &str) {
        self.info.lock().unwrap_or_else(|p| p.into_inner()).title = title.to_string();
    }

    /// The session's command limiter, whose counters the status reads.
    pub fn set_limiter(&self, counts: LimiterCounts) {
        *self.limiter.lock().unwrap_or_else(|p| p.into_inner()) = Some(counts);
    }

    /// The session follower's output stages (command out, follower), read when the status is
    /// asked for (`None`: a follower that measures neither, said as such).
    pub fn set_output_stages(&self, out: Option<Arc<dyn unibidex_hal::OutputStages>>) {
        *self.output.lock().unwrap_or_else(|p| p.into_inner()) = out;
    }

    /// The session haptic output's own stage (its cue to the device's bytes), read when the
    /// status is asked for (`None`: an output that measures none).
    pub fn set_haptic_stage(&self, stage: Option<Arc<dyn unibidex_hal::HapticStage>>) {
        *self.haptic.lock().unwrap_or_else(|p| p.into_inner()) = stage;
    }

    /// Shows the session as recording (or not).
    pub fn set_recording(&self, on: bool) {
        self.recording.store(on, Ordering::Relaxed);
    }

    /// Marks the session as ended.
    pub fn set_ended(&self) {
        self.ended.store(true, Ordering::Relaxed);
    }

    /// Moves every queued tick into the histograms (the view server calls this every 50 ms and
    /// before answering). Returns how many it took.
    pub fn drain(&self) -> usize {
        let rx = self.rx.lock().unwrap_or_else(|p| p.into_inner());
        let Some(rx) = rx.as_ref() else { return 0 };
        let mut t = self.totals.lock().unwrap_or_else(|p| p.into_inner());
        let mut n = 0;
        while let Ok(s) = rx.try_recv() {
            t.stages.record_tick(&s.stages, s.fresh, s.step_ns);
            if let Some(l) = s.late_ns {
                t.lateness.record_ns(l.max(1));
            }
            t.overruns += u64::from(s.overrun);
            t.ticks += 1;
            t.last = Some(s);
            n += 1;
        }
        n
    }

    /// The status now; `cameras` and `viewers` are the view's.
    pub fn status(&self, cameras: Vec<CameraStatus>, viewers: usize) -> Status {
        self.drain();
        let t = self.totals.lock().unwrap_or_else(|p| p.into_inner());
        let last = t.last;
        let output = self
            .output
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let haptic = self
            .haptic
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let mut stages = t.stages.clone();
        match output {
            Some(o) => stages.add_output(o.as_ref()),
            None => stages.note_unmeasured_output(),
        }
        if let Some(h) = haptic {
            stages.add_haptic(h.as_ref());
        }
        let latency_ns = stages.report();
        Status {
            session: self.info.lock().unwrap_or_else(|p| p.into_inner()).clone(),
            ticks: t.ticks,
            tick: last.map(|s| s.tick),
            t_s: last.map(|s| s.stamp_ns as f64 * 1e-9),
            ended: self.ended.load(Ordering::Relaxed),
            latency_ns,
            tick_lateness_ns: t.lateness.quantiles(),
            overruns: t.overruns,
            limiter: self
                .limiter
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .as_ref()
                .map(LimiterCounts::report),
            engaged: last.map(|s| ArmsEngaged {
                left: s.engaged[0],
                right: s.engaged[1],
            }),
            watchdog: last.map(|s| WatchdogStatus {
                holding: s.watchdog,
                trips: s.watchdog_trips,
            }),
            recording: self.recording.load(Ordering::Relaxed),
            cameras,
            viewers,
            dropped_ticks: self.dropped.load(Ordering::Relaxed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_core::Nanos;
    use unibidex_runtime::CycleObserver;

    fn rec(tick: u64, stamp_ns: u64) -> CycleRecord {
        let mut r = CycleRecord {
            tick,
            stamp: Nanos(stamp_ns),
            step_ns: 1_000 + tick,
            input_fresh: tick.is_multiple_of(2),
            ..CycleRecord::default()
        };
        r.stages.sample_age_ns = 500_000;
        r.stages.step_timed = true;
        r.stages.preprocess_ns = 100;
        r.stages.kinematics_ns = 400;
        r.stages.control_ns = 300;
        r.arms.left.engaged = true;
        r
    }

    #[test]
    fn the_status_counts_what_the_control_thread_handed_over() {
        let board = StatusBoard::default();
        board.set_title("sim");
        let mut obs = board.observer(true, 0.004);
        // 4 ms ticks, 20 µs late, one 9 ms late (an overrun: the grid restarts from it).
        let mut grid = 1_000_000_000u64;
        for k in 0..100u64 {
            let late = match k {
                0 => 0,
                50 => 9_000_000,
                _ => 20_000,
            };
            let stamp = grid + late;
            obs.on_cycle(&rec(k, stamp));
            if k == 50 {
                grid = stamp;
            }
            grid += 4_000_000;
        }
        let mut stamp = grid;
        let s = board.status(Vec::new(), 0);
        assert_eq!(s.ticks, 100);
        assert_eq!(s.tick, Some(99));
        assert_eq!(s.latency_ns.step.count, 100);
        assert_eq!(s.latency_ns.sample_age.count, 50, "fresh ticks only");
        assert_eq!(s.latency_ns.control.count, 100);
        assert_eq!(s.overruns, 1);
        assert_eq!(s.tick_lateness_ns.ticks, 100);
        assert!(
            (s.tick_lateness_ns.p50 - 20_000.0).abs() <= 21.0,
            "{:?}",
            s.tick_lateness_ns
        );
        assert!(s.tick_lateness_ns.max >= 8_900_000.0);
        assert_eq!(s.engaged.map(|e| (e.left, e.right)), Some((true, false)));
        assert_eq!(s.dropped_ticks, 0);
        assert_eq!(s.session.title, "sim");
        // More ticks: the counts grow.
        for k in 100..150u64 {
            obs.on_cycle(&rec(k, stamp));
            stamp += 4_000_000;
        }
        assert_eq!(board.status(Vec::new(), 0).latency_ns.step.count, 150);
    }

    /// A follower whose driver measured 3 ms of command out and nothing of the follower stage.
    #[derive(Debug)]
    struct Driver;

    impl unibidex_hal::OutputStages for Driver {
        fn command_out(&self) -> unibidex_hal::StageSource {
            let h = unibidex_hal::SharedHistogram::new();
            h.record_ns(3_000_000);
            unibidex_hal::StageSource::Measured(h.copy())
        }
        fn follower(&self) -> unibidex_hal::StageSource {
            unibidex_hal::StageSource::NotMeasured("no report")
        }
    }

    #[test]
    fn the_status_shows_the_followers_output_stages_live() {
        let board = StatusBoard::default();
        let mut obs = board.observer(false, 0.004);
        obs.on_cycle(&rec(0, 0));
        let s = board.status(Vec::new(), 0);
        assert_eq!(s.latency_ns.command_out.count, 0);
        assert!(s.latency_ns.command_out_note.is_some(), "said why");
        board.set_output_stages(Some(std::sync::Arc::new(Driver)));
        let s = board.status(Vec::new(), 0);
        assert_eq!(s.latency_ns.command_out.count, 1);
        assert!(s.latency_ns.command_out.p50.abs_diff(3_000_000) <= 3_000);
        assert_eq!(s.latency_ns.follower_note, Some("no report"));
        let json = serde_json::to_value(&s).expect("json");
        assert_eq!(json["latency_ns"]["follower_note"], "no report");
        // Asked again: the driver's values are not added twice.
        assert_eq!(board.status(Vec::new(), 0).latency_ns.command_out.count, 1);
    }

    #[test]
    fn a_full_queue_drops_and_counts_never_waits() {
        let board = StatusBoard::default();
        let mut obs = board.observer(false, 0.004);
        for k in 0..(STATUS_QUEUE as u64 + 10) {
            obs.on_cycle(&rec(k, k * 4_000_000));
        }
        let s = board.status(Vec::new(), 0);
        assert_eq!(s.ticks, STATUS_QUEUE as u64);
        assert_eq!(s.dropped_ticks, 10);
        assert_eq!(s.tick_lateness_ns.ticks, 0, "off-line: no lateness");
    }

    #[test]
    fn a_tick_before_the_grid_restarts_it() {
        // The fixed phase (the default): the grid restarts at a tick before it, counted on time.
        let board = StatusBoard::default();
        let mut obs = board.observer(true, 0.004);
        obs.on_cycle(&rec(0, 2_000_000)); // the first tick came late: the grid starts late
        obs.on_cycle(&rec(1, 4_010_000)); // before the grid (6 ms): the grid moves back to it
        obs.on_cycle(&rec(2, 8_030_000)); // 20 µs late on the new grid
        obs.on_cycle(&rec(3, 12_010_500));
        let s = board.status(Vec::new(), 0);
        assert_eq!(s.tick_lateness_ns.ticks, 4);
        assert!(
            (s.tick_lateness_ns.max - 20_000.0).abs() <= 21.0,
            "{:?}",
            s.tick_lateness_ns
        );
        assert_eq!(s.overruns, 0);
    }
}
