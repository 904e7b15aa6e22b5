//! Replayed input: a JSON-lines log, one device sample per line.
//!
//! Format (more fields may be present and are ignored):
//!
//! ```json
//! {"t": 0.004, "left": {"position": [x, y, z], "quaternion_wxyz": [w, x, y, z],
//!  "joints": [7 values, optional], "gripper": 0.0, "engaged": true}, "right": {…}}
//! ```
//!
//! Positions in metres in the device's frame, `t` in seconds from the start of the log, samples at
//! any rate (the pipeline resamples to its own tick). An arm that is missing, or has `"tracked":
//! false`, is a dropout for that sample. A line that cannot be parsed is skipped and counted like a
//! dropped sample, never fatal. The modality is `lf` when any sample carries joints, else `vr`.
//!
//! Timestamps must lie in `[0, MAX_TIMESTAMP_S]` and must not go backwards. A sample whose `t`
//! is outside that range, earlier than the sample kept before it, or later than an in-order
//! sample after it (a spike ahead, which would otherwise hide every sample after it) is skipped
//! and counted in [`ReplayInput::bad_timestamps`]; the input goes on with the next good sample.
//! [`MAX_TIMESTAMP_S`] is the stated range's upper end.

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::Deserialize;
use std::io::BufRead;
use unibidex_core::{ArmSample, Bimanual, Buttons, JointVec, Modality, Nanos, Pose, Sample};
use unibidex_hal::{InputDevice, Poll};

#[derive(Debug, Deserialize)]
struct LineArm {
    position: [f64; 3],
    quaternion_wxyz: [f64; 4],
    #[serde(default)]
    joints: Option<[f64; 7]>,
    #[serde(default)]
    gripper: f64,
    #[serde(default = "yes")]
    engaged: bool,
    #[serde(default = "yes")]
    tracked: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
struct LineButtons {
    #[serde(default)]
    record_toggle: bool,
    #[serde(default)]
    discard: bool,
    #[serde(default)]
    estop: bool,
}

#[derive(Debug, Deserialize)]
struct Line {
    t: f64,
    #[serde(default)]
    left: Option<LineArm>,
    #[serde(default)]
    right: Option<LineArm>,
    #[serde(default)]
    buttons: Option<LineButtons>,
}

fn arm(a: Option<LineArm>) -> ArmSample {
    match a {
        None => ArmSample::default(),
        Some(a) => {
            let [w, x, y, z] = a.quaternion_wxyz;
            // The raw quaternion is kept as given (not normalised), so that preprocessing can
            // reject a non-unit one.
            let q = UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
            ArmSample {
                pose: Pose::from_parts(
                    Translation3::new(a.position[0], a.position[1], a.position[2]),
                    q,
                ),
                joints: a.joints.map(JointVec::from),
                gripper: a.gripper,
                engaged: a.engaged,
                tracked: a.tracked,
            }
        }
    }
}

/// The largest timestamp a replayed sample may carry, s (about 11.6 days).
pub const MAX_TIMESTAMP_S: f64 = 1e6;

/// A replayed JSON-lines input log.
#[derive(Debug, Clone)]
pub struct ReplayInput {
    samples: Vec<Sample>,
    next: usize,
    modality: Modality,
    parse_errors: u64,
    bad_timestamps: u64,
    first_bad_timestamp_line: Option<u64>,
    last: Sample,
}

impl ReplayInput {
    /// Reads a whole log. Lines that cannot be parsed, and samples with unusable timestamps,
    /// are counted and skipped, not fatal; I/O errors are.
    pub fn from_reader(r: impl BufRead) -> std::io::Result<Self> {
        let mut parsed: Vec<(f64, Sample)> = vec![];
        let mut parse_errors = 0;
        let mut bad_lines: Vec<u64> = vec![];
        let mut any_joints = false;
        for (i, line) in r.lines().enumerate() {
            let line = line?;
            if line.trim().is_empty() {
                continue;
            }
            let line_no = i as u64 + 1;
            match serde_json::from_str::<Line>(&line) {
                Ok(l) if !(0.0..=MAX_TIMESTAMP_S).contains(&l.t) => {
                    tracing::debug!(line = line_no, t = l.t, "replay: timestamp out of range");
                    bad_lines.push(line_no);
                }
                Ok(l) => {
                    any_joints |= l.left.as_ref().is_some_and(|a| a.joints.is_some())
                        || l.right.as_ref().is_some_and(|a| a.joints.is_some());
                    let b = l.buttons.map_or(Buttons::default(), |b| Buttons {
                        record_toggle: b.record_toggle,
                        discard: b.discard,
                        estop: b.estop,
                    });
                    parsed.push((
                        l.t,
                        Sample {
                            stamp: Nanos::from_secs_f64(l.t),
                            seq: line_no,
                            arms: Bimanual::new(arm(l.left), arm(l.right)),
                            buttons: b,
                        },
                    ));
                }
                Err(_) => {
                    parse_errors += 1;
                    tracing::debug!(
                        line = line_no,
                        "replay: skipping a line that does not parse"
                    );
                }
            }
        }
        // Keep a sample unless it is earlier than the last one kept (it went back), or later
        // than the next one while that one is in order (a spike ahead, which would otherwise
        // hide every sample after it).
        let mut samples = Vec::with_capacity(parsed.len());
        let mut last_kept = f64::NEG_INFINITY;
        for (k, (t, sample)) in parsed.iter().enumerate() {
            let ahead = parsed
                .get(k + 1)
                .is_some_and(|(next, _)| t > next && *next >= last_kept);
            if *t < last_kept || ahead {
                tracing::debug!(line = sample.seq, t, "replay: timestamp out of order");
                bad_lines.push(sample.seq);
            } else {
                last_kept = *t;
                samples.push(*sample);
            }
        }
        bad_lines.sort_unstable();
        Ok(Self {
            samples,
            next: 0,
            modality: if any_joints {
                Modality::Lf
            } else {
                Modality::Vr
            },
            parse_errors,
            bad_timestamps: bad_lines.len() as u64,
            first_bad_timestamp_line: bad_lines.first().copied(),
            last: Sample::default(),
        })
    }

    /// Reads a log file.
    pub fn open(path: &std::path::Path) -> std::io::Result<Self> {
        let f = std::fs::File::open(path)?;
        Self::from_reader(std::io::BufReader::new(f))
    }

    /// Lines that could not be parsed.
    pub fn parse_errors(&self) -> u64 {
        self.parse_errors
    }

    /// Samples skipped for a timestamp that is out of range (not finite, negative, above
    /// [`MAX_TIMESTAMP_S`]) or out of order.
    pub fn bad_timestamps(&self) -> u64 {
        self.bad_timestamps
    }

    /// The line of the first sample skipped for its timestamp (1-based).
    pub fn first_bad_timestamp_line(&self) -> Option<u64> {
        self.first_bad_timestamp_line
    }

    /// Samples read.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether no sample was read.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Time of the last sample, s.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.stamp.as_secs_f64())
    }
}

impl InputDevice for ReplayInput {
    fn modality(&self) -> Modality {
        self.modality
    }

    fn decode_counts(&self) -> unibidex_hal::DecodeCounts {
        unibidex_hal::DecodeCounts {
            parse_errors: self.parse_errors,
            bad_timestamps: self.bad_timestamps,
        }
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let mut fresh = false;
        while self.next < self.samples.len() && self.samples[self.next].stamp <= now {
            self.last = self.samples[self.next];
            self.next += 1;
            fresh = true;
        }
        *out = self.last;
        if fresh {
            Poll::Fresh
        } else if self.next >= self.samples.len() {
            Poll::Ended
        } else {
            Poll::Stale
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_form_and_counts_bad_lines() {
        let log = r#"{"t": 0.0, "left": {"position": [0,1,0], "quaternion_wxyz": [1,0,0,0], "gripper": 0.5, "engaged": true}, "right": {"position": [0.2,1,0], "quaternion_wxyz": [1,0,0,0], "engaged": false}}
not json
{"t": 0.01, "left": {"position": [0,1,0.01], "quaternion_wxyz": [1,0,0,0], "joints": [0,0,0,0,0,0,0], "engaged": true}}
{"t": "x"}
"#;
        let mut r = ReplayInput::from_reader(log.as_bytes()).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r.parse_errors(), 2);
        assert_eq!(r.modality(), Modality::Lf);
        let mut s = Sample::default();
        assert_eq!(r.poll(Nanos::from_secs_f64(0.005), &mut s), Poll::Fresh);
        assert!(s.arms.left.engaged && !s.arms.right.engaged);
        assert_eq!(s.arms.left.gripper, 0.5);
        assert_eq!(r.poll(Nanos::from_secs_f64(0.006), &mut s), Poll::Stale);
        assert_eq!(r.poll(Nanos::from_secs_f64(0.02), &mut s), Poll::Fresh);
        assert!(!s.arms.right.tracked);
        assert_eq!(r.poll(Nanos::from_secs_f64(0.03), &mut s), Poll::Ended);
    }

    fn log_of(ts: &[&str]) -> String {
        ts.iter()
            .map(|t| {
                format!(
                    "{{\"t\": {t}, \"left\": {{\"position\": [0,1,0], \"quaternion_wxyz\": [1,0,0,0]}}}}\n"
                )
            })
            .collect()
    }

    fn stamps(r: &ReplayInput) -> Vec<f64> {
        // To the microsecond: the stamps are integer nanoseconds.
        r.samples
            .iter()
            .map(|s| (s.stamp.as_secs_f64() * 1e6).round() / 1e6)
            .collect()
    }

    #[test]
    fn absurd_timestamps_are_skipped_and_counted() {
        let r = ReplayInput::from_reader(
            log_of(&["0.0", "0.01", "1e300", "-0.5", "0.02", "1e400", "0.03"]).as_bytes(),
        )
        .unwrap();
        // 1e300 and -0.5 are out of range; 1e400 is not a number serde_json accepts.
        assert_eq!(stamps(&r), [0.0, 0.01, 0.02, 0.03]);
        assert_eq!(r.bad_timestamps(), 2);
        assert_eq!(r.parse_errors(), 1);
        assert_eq!(r.first_bad_timestamp_line(), Some(3));
        assert_eq!(r.decode_counts().bad_timestamps, 2);
        assert!((r.duration() - 0.03).abs() < 1e-12);
    }

    #[test]
    fn out_of_order_samples_are_skipped_and_the_input_goes_on() {
        // A spike ahead (5.0) would hide every later sample; 0.015 goes back.
        let r = ReplayInput::from_reader(
            log_of(&["0.0", "0.01", "5.0", "0.02", "0.03", "0.015", "0.04"]).as_bytes(),
        )
        .unwrap();
        assert_eq!(stamps(&r), [0.0, 0.01, 0.02, 0.03, 0.04]);
        assert_eq!(r.bad_timestamps(), 2);
        assert_eq!(r.first_bad_timestamp_line(), Some(3));
        let mut r = r;
        let mut s = Sample::default();
        let mut fresh = 0;
        for k in 0..50 {
            if r.poll(Nanos::from_secs_f64(k as f64 * 0.001), &mut s) == Poll::Fresh {
                fresh += 1;
            }
        }
        assert_eq!(fresh, 5);
        assert_eq!(s.seq, 7);
    }

    #[test]
    fn a_log_in_reverse_order_keeps_one_sample() {
        let r = ReplayInput::from_reader(log_of(&["0.3", "0.2", "0.1", "0.0"]).as_bytes()).unwrap();
        assert_eq!(stamps(&r), [0.0]);
        assert_eq!(r.bad_timestamps(), 3);
    }
}
