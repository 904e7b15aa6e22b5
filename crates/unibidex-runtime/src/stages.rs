//! Latency per stage: one HDR histogram per stage of the chain from the operator's device to the
//! command bytes and back (device → server, sample age at the tick, the step's stages, command
//! out, follower), filled on the control thread from each tick's [`StageTimes`] without
//! allocating (the histograms are allocated once, when the session starts). The output stages
//! (command out, follower) are the follower's own measurements, added off the control thread
//! from its [`OutputStages`] handle ([`StageHistograms::add_output`]); a stage a follower does
//! not measure carries the follower's reason. The haptic output's own stage (a tick's cue to its
//! bytes on the device: the leader arms' goal currents) comes from its [`HapticStage`] handle
//! ([`StageHistograms::add_haptic`]).

use crate::lateness::Lateness;
use serde::{Deserialize, Serialize};
use unibidex_core::cycle::StageTimes;
use unibidex_hal::{HapticStage, OutputStages, StageSource};

/// The stages, in the order of the chain.
pub const STAGES: [&str; 12] = [
    "device_to_server",
    "sample_age",
    "preprocess",
    "kinematics",
    "retarget",
    "control",
    "safety",
    "step",
    "command_out",
    "follower",
    "haptic_out",
    "glass_to_wire",
];

/// One histogram per stage, ns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StageHistograms {
    /// The sample's origin to its arrival in this process (fresh samples only).
    pub device_to_server: Lateness,
    /// The sample's arrival to the tick that used it (fresh samples only: a stale sample's age
    /// is the input's gap, not a wait).
    pub sample_age: Lateness,
    /// Preprocessing.
    pub preprocess: Lateness,
    /// Forward kinematics, Jacobians and capsules.
    pub kinematics: Lateness,
    /// Retargeting.
    pub retarget: Lateness,
    /// Control law and PD.
    pub control: Lateness,
    /// The safety layer.
    pub safety: Lateness,
    /// The whole step (the stages above and the writing of the cycle record).
    pub step: Lateness,
    /// The tick's command handed to the follower to its bytes written to the socket or bus
    /// (only followers that report it).
    pub command_out: Lateness,
    /// The command's bytes written to the first state report that reflects it (only followers
    /// that report it).
    pub follower: Lateness,
    /// The tick's haptic cue handed to the haptic output, to its bytes written to the device
    /// (only outputs that report it: the leader arms' goal currents).
    pub haptic_out: Lateness,
    /// An input sample's origin to the bytes of the command produced from it (fresh samples
    /// only): measured at the follower's wire where it has one (the xArm driver's socket write),
    /// else to the command's hand-off at the end of the tick.
    pub glass_to_wire: Lateness,
    /// Why `command_out` is empty, where the follower says.
    pub command_out_note: Option<&'static str>,
    /// Why `follower` is empty, where the follower says.
    pub follower_note: Option<&'static str>,
    /// Why `haptic_out` is empty, where the haptic output says.
    pub haptic_out_note: Option<&'static str>,
}

impl StageHistograms {
    /// Empty histograms (the only allocation).
    pub fn new() -> Self {
        Self::default()
    }

    /// Records one tick (allocation-free). `fresh`: the tick used a new sample; the input
    /// stages are recorded only then. The step's stages are recorded on ticks the pipeline timed
    /// (`s.step_timed`), the whole step (`step_ns`) on every tick.
    #[inline]
    pub fn record_tick(&mut self, s: &StageTimes, fresh: bool, step_ns: u64) {
        if fresh {
            self.device_to_server.record_ns(s.device_to_server_ns);
            self.sample_age.record_ns(s.sample_age_ns);
            // 0: the follower measures glass to wire at its own wire.
            if s.glass_to_wire_ns != 0 {
                self.glass_to_wire.record_ns(s.glass_to_wire_ns);
            }
        }
        if s.step_timed {
            self.preprocess.record_ns(u64::from(s.preprocess_ns));
            // A tick with a follower offline runs no kinematics, retargeting or control.
            if s.kinematics_ns != 0 || s.control_ns != 0 {
                self.kinematics.record_ns(u64::from(s.kinematics_ns));
                self.retarget.record_ns(u64::from(s.retarget_ns));
                self.control.record_ns(u64::from(s.control_ns));
                self.safety.record_ns(u64::from(s.safety_ns));
            }
        }
        self.step.record_ns(step_ns);
    }

    /// Records one command-out latency (allocation-free).
    #[inline]
    pub fn record_command_out(&mut self, ns: u64) {
        self.command_out.record_ns(ns);
    }

    /// Adds the command-out values a follower's driver kept (an HDR histogram of ns), then
    /// returns the refreshed quantiles of that stage.
    pub fn add_command_out(&mut self, driver: &hdrhistogram::Histogram<u64>) -> StageQuantiles {
        self.command_out.add_hdr(driver);
        StageQuantiles::of(&self.command_out)
    }

    /// Adds the output stages a follower measured (command out, follower), or their reasons
    /// for measuring nothing. Allocates: not on the control thread.
    pub fn add_output(&mut self, out: &dyn OutputStages) {
        match out.command_out() {
            StageSource::Measured(h) => self.command_out.add_hdr(&h),
            StageSource::NotMeasured(why) => self.command_out_note = Some(why),
        }
        match out.follower() {
            StageSource::Measured(h) => self.follower.add_hdr(&h),
            StageSource::NotMeasured(why) => self.follower_note = Some(why),
        }
        if let Some(StageSource::Measured(h)) = out.glass_to_wire() {
            self.glass_to_wire.add_hdr(&h);
        }
    }

    /// Adds the stage a haptic output measured (its cue to its bytes on the device), or its
    /// reason for measuring nothing. Allocates: not on the control thread.
    pub fn add_haptic(&mut self, out: &dyn HapticStage) {
        match out.haptic_out() {
            StageSource::Measured(h) => self.haptic_out.add_hdr(&h),
            StageSource::NotMeasured(why) => self.haptic_out_note = Some(why),
        }
    }

    /// The output stages' reasons for a session whose follower gives no [`OutputStages`].
    pub fn note_unmeasured_output(&mut self) {
        const WHY: &str = "this follower does not measure its output";
        self.command_out_note.get_or_insert(WHY);
        self.follower_note.get_or_insert(WHY);
    }

    /// Adds every value of `other`.
    pub fn add(&mut self, other: &StageHistograms) {
        for (a, b) in self.each_mut().into_iter().zip(other.each()) {
            a.add(b);
        }
        self.command_out_note = self.command_out_note.or(other.command_out_note);
        self.follower_note = self.follower_note.or(other.follower_note);
        self.haptic_out_note = self.haptic_out_note.or(other.haptic_out_note);
    }

    fn each(&self) -> [&Lateness; 12] {
        [
            &self.device_to_server,
            &self.sample_age,
            &self.preprocess,
            &self.kinematics,
            &self.retarget,
            &self.control,
            &self.safety,
            &self.step,
            &self.command_out,
            &self.follower,
            &self.haptic_out,
            &self.glass_to_wire,
        ]
    }

    fn each_mut(&mut self) -> [&mut Lateness; 12] {
        [
            &mut self.device_to_server,
            &mut self.sample_age,
            &mut self.preprocess,
            &mut self.kinematics,
            &mut self.retarget,
            &mut self.control,
            &mut self.safety,
            &mut self.step,
            &mut self.command_out,
            &mut self.follower,
            &mut self.haptic_out,
            &mut self.glass_to_wire,
        ]
    }

    /// The quantiles of every stage.
    pub fn report(&self) -> StageLatency {
        let q = |h: &Lateness| StageQuantiles::of(h);
        StageLatency {
            device_to_server: q(&self.device_to_server),
            sample_age: q(&self.sample_age),
            preprocess: q(&self.preprocess),
            kinematics: q(&self.kinematics),
            retarget: q(&self.retarget),
            control: q(&self.control),
            safety: q(&self.safety),
            step: q(&self.step),
            command_out: q(&self.command_out),
            follower: q(&self.follower),
            haptic_out: q(&self.haptic_out),
            glass_to_wire: q(&self.glass_to_wire),
            command_out_note: self
                .command_out_note
                .filter(|_| self.command_out.is_empty()),
            follower_note: self.follower_note.filter(|_| self.follower.is_empty()),
            haptic_out_note: self.haptic_out_note.filter(|_| self.haptic_out.is_empty()),
            clock_offset_uncertainty: None,
        }
    }
}

/// Quantiles of one stage, ns (HDR values: 3 significant digits; all 0 when `count` is 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StageQuantiles {
    /// Values recorded.
    pub count: u64,
    /// Median, ns.
    pub p50: u64,
    /// 99th percentile, ns.
    pub p99: u64,
    /// 99.9th percentile, ns.
    pub p999: u64,
    /// Largest, ns.
    pub max: u64,
}

impl StageQuantiles {
    /// The quantiles of `h`.
    pub fn of(h: &Lateness) -> Self {
        let q = h.quantiles();
        Self {
            count: q.ticks,
            p50: q.p50 as u64,
            p99: q.p99 as u64,
            p999: q.p999 as u64,
            max: q.max as u64,
        }
    }
}

/// Every stage's quantiles: the `latency_ns` object of the session summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct StageLatency {
    /// The sample's origin to its arrival in this process (0 for replayed and scripted input).
    pub device_to_server: StageQuantiles,
    /// The sample's arrival to the tick that used it.
    pub sample_age: StageQuantiles,
    /// Preprocessing.
    pub preprocess: StageQuantiles,
    /// Forward kinematics, Jacobians and capsules.
    pub kinematics: StageQuantiles,
    /// Retargeting.
    pub retarget: StageQuantiles,
    /// Control law and PD.
    pub control: StageQuantiles,
    /// The safety layer.
    pub safety: StageQuantiles,
    /// The whole step.
    pub step: StageQuantiles,
    /// The tick's command to its bytes written (followers that report it; else `count` 0).
    pub command_out: StageQuantiles,
    /// The command's bytes written to the first report that reflects it (followers that report
    /// it; else `count` 0).
    pub follower: StageQuantiles,
    /// The tick's haptic cue to its bytes written to the device (the leader arms' goal-current
    /// Sync Writes; else `count` 0).
    pub haptic_out: StageQuantiles,
    /// An input sample's origin to its command's bytes (the follower's wire where it has one,
    /// else the command's hand-off).
    pub glass_to_wire: StageQuantiles,
    /// Why `command_out` is empty (the follower's reason; `None` when measured).
    #[serde(skip_deserializing, skip_serializing_if = "Option::is_none")]
    pub command_out_note: Option<&'static str>,
    /// Why `follower` is empty (the follower's reason; `None` when measured).
    #[serde(skip_deserializing, skip_serializing_if = "Option::is_none")]
    pub follower_note: Option<&'static str>,
    /// Why `haptic_out` is empty (the haptic output's reason; `None` when measured or when the
    /// session's haptic output measures nothing).
    #[serde(skip_deserializing, skip_serializing_if = "Option::is_none")]
    pub haptic_out_note: Option<&'static str>,
    /// The uncertainty of the device clock's offset, ns, that `device_to_server` carries (half
    /// the best round trip of the clock probes; `None` where no clock offset is involved).
    pub clock_offset_uncertainty: Option<u64>,
}

impl StageLatency {
    /// `(name, quantiles)` of every stage, in the order of the chain.
    pub fn stages(&self) -> [(&'static str, StageQuantiles); 12] {
        let v = [
            self.device_to_server,
            self.sample_age,
            self.preprocess,
            self.kinematics,
            self.retarget,
            self.control,
            self.safety,
            self.step,
            self.command_out,
            self.follower,
            self.haptic_out,
            self.glass_to_wire,
        ];
        std::array::from_fn(|i| (STAGES[i], v[i]))
    }

    /// Why a stage is empty, where its source said (the output stages).
    pub fn note(&self, stage: &str) -> Option<&'static str> {
        match stage {
            "command_out" => self.command_out_note,
            "follower" => self.follower_note,
            "haptic_out" => self.haptic_out_note,
            _ => None,
        }
    }

    /// The text table of the summary: one line per stage that recorded something.
    pub fn lines(&self) -> Vec<String> {
        let us = |ns: u64| ns as f64 / 1e3;
        let mut out = Vec::new();
        for (name, q) in self.stages() {
            if q.count == 0 {
                if let Some(why) = self.note(name) {
                    out.push(format!("latency {name:<17} not measured: {why}"));
                }
                continue;
            }
            out.push(format!(
                "latency {:<17} p50 {:>9.2} µs  p99 {:>9.2} µs  p99.9 {:>9.2} µs  max {:>9.2} µs  ({} values)",
                name,
                us(q.p50),
                us(q.p99),
                us(q.p999),
                us(q.max),
                q.count
            ));
        }
        if let Some(u) = self.clock_offset_uncertainty {
            out.push(format!(
                "latency device_to_server carries the device clock offset's uncertainty of ±{:.2} ms",
                u as f64 / 1e6
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_fills_its_stages() {
        let mut h = StageHistograms::new();
        let s = StageTimes {
            device_to_server_ns: 2_000_000,
            sample_age_ns: 1_000_000,
            preprocess_ns: 100,
            kinematics_ns: 400,
            retarget_ns: 200,
            control_ns: 800,
            safety_ns: 150,
            step_timed: true,
            glass_to_wire_ns: 3_002_000,
        };
        h.record_tick(&s, true, 1_600);
        h.record_tick(&s, false, 1_600);
        // A tick with a follower offline: only preprocessing and the step.
        let offline = StageTimes {
            preprocess_ns: 50,
            step_timed: true,
            ..StageTimes::default()
        };
        h.record_tick(&offline, false, 90);
        // An untimed tick: the whole step only.
        h.record_tick(&StageTimes::default(), false, 1_500);
        h.record_command_out(30_000);
        h.follower_note = Some("no report");
        let r = h.report();
        assert_eq!(r.device_to_server.count, 1);
        assert_eq!(r.sample_age.count, 1);
        assert_eq!(r.kinematics.count, 2);
        assert_eq!(r.preprocess.count, 3);
        assert_eq!(r.step.count, 4);
        assert_eq!(r.command_out.count, 1);
        // Glass to wire on the fresh tick only.
        assert_eq!(r.glass_to_wire.count, 1);
        assert!(r.glass_to_wire.p50.abs_diff(3_002_000) <= 3_000);
        assert!(r.device_to_server.p50.abs_diff(2_000_000) <= 2_000);
        assert!(r.control.p99.abs_diff(800) <= 1);
        assert_eq!(r.safety.count, 2);
        assert!(r.safety.p99.abs_diff(150) <= 1);
        assert_eq!(r.step.max, 1_600);
        let mut m = StageHistograms::new();
        m.add(&h);
        m.add(&h);
        assert_eq!(m.report().step.count, 8);
        let lines = r.lines();
        assert!(lines.iter().any(|l| l.contains("command_out")));
        assert!(
            lines
                .iter()
                .any(|l| l.contains("follower") && l.contains("no report"))
        );
        assert_eq!(r.note("follower"), Some("no report"));
        let json = serde_json::to_value(r).expect("json");
        assert_eq!(json["control"]["count"], 2);
        assert_eq!(json["follower_note"], "no report");
        assert!(json.get("command_out_note").is_none());
    }

    /// A follower that measured 10 ms of follower stage and no command out.
    #[derive(Debug)]
    struct Known;

    impl OutputStages for Known {
        fn command_out(&self) -> StageSource {
            StageSource::NotMeasured("no bytes")
        }
        fn follower(&self) -> StageSource {
            let mut h = hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3).unwrap();
            h.record(10_000_000).unwrap();
            h.record(10_000_000).unwrap();
            StageSource::Measured(h)
        }
    }

    #[test]
    fn a_followers_output_stages_join_the_summary_with_their_reasons() {
        let mut h = StageHistograms::new();
        h.add_output(&Known);
        let r = h.report();
        assert_eq!(r.follower.count, 2);
        assert!(r.follower.p50.abs_diff(10_000_000) <= 10_000);
        assert_eq!(r.command_out.count, 0);
        assert_eq!(r.command_out_note, Some("no bytes"));
        assert_eq!(r.follower_note, None);
        let lines = r.lines();
        assert!(
            lines
                .iter()
                .any(|l| l.contains("command_out") && l.contains("not measured: no bytes")),
            "{lines:?}"
        );
        let mut none = StageHistograms::new();
        none.note_unmeasured_output();
        assert!(none.report().follower_note.is_some());
        // A reason read back from JSON is not kept; the quantiles are.
        let back: StageLatency = serde_json::from_value(serde_json::to_value(r).unwrap()).unwrap();
        assert_eq!(back.follower, r.follower);
    }
}
