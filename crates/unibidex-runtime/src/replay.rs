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

/// A replayed JSON-lines input log.
#[derive(Debug, Clone)]
pub struct ReplayInput {
    samples: Vec<Sample>,
    next: usize,
    modality: Modality,
    parse_errors: u64,
    last: Sample,
}

impl ReplayInput {
    /// Reads a whole log. Lines that cannot be parsed are counted, not fatal; I/O errors are.
    pub fn from_reader(r: impl BufRead) -> std::io::Result<Self> {
        let mut samples = vec![];
        let mut parse_errors = 0;
        let mut any_joints = false;
        for (i, line) in r.lines().enumerate() {
            let line = line?;
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<Line>(&line) {
                Ok(l) if l.t.is_finite() => {
                    any_joints |= l.left.as_ref().is_some_and(|a| a.joints.is_some())
                        || l.right.as_ref().is_some_and(|a| a.joints.is_some());
                    let b = l.buttons.map_or(Buttons::default(), |b| Buttons {
                        record_toggle: b.record_toggle,
                        discard: b.discard,
                        estop: b.estop,
                    });
                    samples.push(Sample {
                        stamp: Nanos::from_secs_f64(l.t),
                        seq: i as u64 + 1,
                        arms: Bimanual::new(arm(l.left), arm(l.right)),
                        buttons: b,
                    });
                }
                Ok(_) | Err(_) => {
                    parse_errors += 1;
                    tracing::debug!(line = i + 1, "replay: skipping a line that does not parse");
                }
            }
        }
        Ok(Self {
            samples,
            next: 0,
            modality: if any_joints {
                Modality::Lf
            } else {
                Modality::Vr
            },
            parse_errors,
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
}
