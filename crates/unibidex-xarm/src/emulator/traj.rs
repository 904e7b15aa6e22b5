//! Trajectory recording and playback (`start_record_trajectory`, `stop_record_trajectory`,
//! `save_record_trajectory`, `load_trajectory`, `playback_trajectory`,
//! `get_trajectory_rw_status`; registers 61–65).
//!
//! Recording runs in teach mode (mode 2, as the SDK documents it; elsewhere it is refused):
//! the joint angles every 10 ms (the controller's 100 Hz, which the SDK's trajectory list
//! assumes), for at most 5 minutes (an emulator policy). Saving and loading set the read/write
//! status (4 saving, 5 saved, 6 save failed; 1 loading, 2 loaded, 3 load failed) and end with
//! an "other finish" feedback event. Playback (mode 0, arm ready) switches to mode 11, moves
//! to the first sample at 30°/s (an emulator policy), then replays the samples `times` times
//! (0 or less: until stopped) at 1, 2 or 4 times their speed; the arm stays in mode 11 when
//! it is done, as the SDK expects (it sets mode 0 itself).
//!
//! The emulator keeps trajectories in memory, or as text files (one sample of seven angles in
//! radians per line) in a directory that outlives the emulator, as the controller's disk does
//! ([`super::EmulatorConfig::trajectory_dir`]).

use super::controller::{ControllerState, Outcome, Refusal};
use super::feedback::{CODE_FAILURE, CODE_SUCCESS, OTHER_FINISH, OTHER_START, Tag};
use super::motion::{JointMove, Queued, Samples};
use super::sim_arm::{MODE_PLAYBACK, MODE_POSITION, MODE_TEACH, SimArm};
use crate::codec::command::{ParamReader, ParamWriter};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

const REG_SET_TRAJ_RECORD: u8 = 61;
const REG_SAVE_TRAJ: u8 = 62;
const REG_LOAD_TRAJ: u8 = 63;
const REG_PLAY_TRAJ: u8 = 64;
const REG_GET_TRAJ_RW_STATUS: u8 = 65;

/// Recording period, s (100 Hz).
pub const SAMPLE_PERIOD: f64 = 0.01;
/// Longest recording, samples (5 minutes at 100 Hz; an emulator policy).
pub const MAX_SAMPLES: usize = 30_000;
/// Joint speed of the move to a trajectory's first sample, rad/s (30°/s; an emulator policy).
const APPROACH_SPEED: f64 = std::f64::consts::PI / 6.0;
/// Joint acceleration of that move, rad/s².
const APPROACH_ACC: f64 = 2.0;

/// `get_trajectory_rw_status` values (`XCONF.TrajState`).
pub mod status {
    /// Nothing loaded or saved yet.
    pub const IDLE: u8 = 0;
    /// Loaded.
    pub const LOAD_SUCCESS: u8 = 2;
    /// Load failed.
    pub const LOAD_FAIL: u8 = 3;
    /// Saved.
    pub const SAVE_SUCCESS: u8 = 5;
    /// Save failed.
    pub const SAVE_FAIL: u8 = 6;
}

/// Where trajectories are kept.
#[derive(Debug, Clone)]
pub enum Store {
    /// In memory, lost when the emulator stops.
    Memory(HashMap<String, Vec<[f64; 7]>>),
    /// Text files in a directory.
    Dir(PathBuf),
}

impl Default for Store {
    fn default() -> Self {
        Self::Memory(HashMap::new())
    }
}

impl Store {
    fn save(&mut self, name: &str, q: &[[f64; 7]]) -> Result<(), String> {
        match self {
            Self::Memory(m) => {
                m.insert(name.to_string(), q.to_vec());
                Ok(())
            }
            Self::Dir(d) => {
                std::fs::create_dir_all(&*d).map_err(|e| e.to_string())?;
                let mut text = String::with_capacity(q.len() * 100);
                for s in q {
                    let line: Vec<String> = s.iter().map(|v| format!("{v:.9}")).collect();
                    text.push_str(&line.join(" "));
                    text.push('\n');
                }
                std::fs::write(d.join(name), text).map_err(|e| e.to_string())
            }
        }
    }

    fn load(&self, name: &str) -> Result<Vec<[f64; 7]>, String> {
        match self {
            Self::Memory(m) => m
                .get(name)
                .cloned()
                .ok_or_else(|| "no such file".to_string()),
            Self::Dir(d) => {
                let text = std::fs::read_to_string(d.join(name)).map_err(|e| e.to_string())?;
                let mut out = Vec::new();
                for line in text.lines().filter(|l| !l.trim().is_empty()) {
                    let mut s = [0.0; 7];
                    let mut n = 0;
                    for (i, f) in line.split_whitespace().enumerate() {
                        let v: f64 = f.parse().map_err(|_| "not a trajectory".to_string())?;
                        if i >= 7 || !v.is_finite() {
                            return Err("not a trajectory".to_string());
                        }
                        s[i] = v;
                        n += 1;
                    }
                    if n != 7 || out.len() >= MAX_SAMPLES {
                        return Err("not a trajectory".to_string());
                    }
                    out.push(s);
                }
                if out.is_empty() {
                    return Err("empty trajectory".to_string());
                }
                Ok(out)
            }
        }
    }
}

/// Recording, the stored and loaded trajectories, playback.
#[derive(Debug, Default)]
pub struct Trajectories {
    /// Where trajectories are kept.
    pub store: Store,
    recording: Option<Vec<[f64; 7]>>,
    next_sample: f64,
    recorded: Option<Vec<[f64; 7]>>,
    loaded: Option<Arc<Vec<[f64; 7]>>>,
    status: u8,
    /// Playback repeats until stopped: the samples and their period.
    forever: Option<Samples>,
}

impl Trajectories {
    /// `true` while recording.
    pub fn recording(&self) -> bool {
        self.recording.is_some()
    }

    /// Takes a sample every [`SAMPLE_PERIOD`] while recording. Call once per physics step.
    pub fn step(&mut self, time: f64, q: &[f64; 7]) {
        let Some(rec) = self.recording.as_mut() else {
            return;
        };
        if time + 1e-9 < self.next_sample {
            return;
        }
        if rec.len() >= MAX_SAMPLES {
            tracing::info!("emulator: trajectory recording stopped at its 5-minute limit");
            self.recorded = self.recording.take();
            return;
        }
        rec.push(*q);
        self.next_sample = if self.next_sample <= 0.0 || time - self.next_sample > SAMPLE_PERIOD {
            time + SAMPLE_PERIOD
        } else {
            self.next_sample + SAMPLE_PERIOD
        };
    }

    /// The playback to queue again when an endless playback ran through.
    pub fn repeat(&self) -> Option<Samples> {
        self.forever.clone()
    }

    /// Ends an endless playback.
    pub fn stop_playback(&mut self) {
        self.forever = None;
    }
}

/// `true` for the registers this module answers.
pub(super) fn handles(reg: u8) -> bool {
    (REG_SET_TRAJ_RECORD..=REG_GET_TRAJ_RW_STATUS).contains(&reg)
}

/// A trajectory file name from the SDK's 81 NUL-padded bytes: printable ASCII, no path.
fn file_name(params: &[u8]) -> Option<String> {
    let end = params.iter().position(|&b| b == 0).unwrap_or(params.len());
    let name = std::str::from_utf8(&params[..end]).ok()?;
    let ok = !name.is_empty()
        && name.len() <= 80
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_graphic() && b != b'/' && b != b'\\');
    ok.then(|| name.to_string())
}

/// Handles one of the registers of [`handles`]; `tag` is the request's feedback tag.
pub(super) fn request(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    reg: u8,
    params: &[u8],
    tag: Tag,
    w: &mut ParamWriter<'_>,
) -> Outcome {
    let time = arm.snapshot().time;
    let t = &mut ctl.traj;
    match reg {
        REG_GET_TRAJ_RW_STATUS => {
            w.u8(t.status);
        }
        REG_SET_TRAJ_RECORD => match params.first() {
            Some(1) => {
                if arm.snapshot().mode != MODE_TEACH {
                    return Outcome::Refused(Refusal::UnsupportedValue(
                        "trajectory recording outside teach mode (mode 2)",
                    ));
                }
                t.recording = Some(Vec::new());
                t.next_sample = 0.0;
                tracing::info!("emulator: trajectory recording started");
            }
            Some(0) => {
                if let Some(rec) = t.recording.take() {
                    tracing::info!(
                        samples = rec.len(),
                        "emulator: trajectory recording stopped"
                    );
                    t.recorded = Some(rec);
                }
            }
            _ => return Outcome::Refused(Refusal::BadParameters),
        },
        REG_SAVE_TRAJ | REG_LOAD_TRAJ => {
            let Some(name) = file_name(params) else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            let tag = Tag { other: true, ..tag };
            ctl.feedback.emit(tag, OTHER_START, CODE_SUCCESS, time);
            let t = &mut ctl.traj;
            let ok = if reg == REG_SAVE_TRAJ {
                let result = match &t.recorded {
                    Some(q) if !q.is_empty() => t.store.save(&name, q),
                    _ => Err("nothing recorded".to_string()),
                };
                if let Err(e) = &result {
                    tracing::warn!(%name, error = %e, "emulator: trajectory not saved");
                }
                t.status = if result.is_ok() {
                    status::SAVE_SUCCESS
                } else {
                    status::SAVE_FAIL
                };
                result.is_ok()
            } else {
                match t.store.load(&name) {
                    Ok(q) => {
                        t.loaded = Some(Arc::new(q));
                        t.status = status::LOAD_SUCCESS;
                        true
                    }
                    Err(e) => {
                        tracing::warn!(%name, error = %e, "emulator: trajectory not loaded");
                        t.status = status::LOAD_FAIL;
                        false
                    }
                }
            };
            let code = if ok { CODE_SUCCESS } else { CODE_FAILURE };
            ctl.feedback.emit(tag, OTHER_FINISH, code, time);
        }
        REG_PLAY_TRAJ => {
            let mut r = ParamReader::new(params);
            let Ok(b) = r.bytes(4) else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            let times = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            let spdx = match r.bytes(4) {
                Ok(b) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                Err(_) => 1,
            };
            if !matches!(spdx, 1 | 2 | 4) {
                return Outcome::Refused(Refusal::BadParameters);
            }
            let Some(q) = t.loaded.clone() else {
                tracing::warn!("emulator: playback without a loaded trajectory");
                return Outcome::Refused(Refusal::BadParameters);
            };
            if !arm.ready() {
                return Outcome::Done;
            }
            if arm.snapshot().mode != MODE_POSITION {
                return Outcome::Refused(Refusal::UnsupportedValue("playback outside mode 0"));
            }
            let Some(&first) = q.first() else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            let cfg = *arm.config();
            if q.iter()
                .any(|s| (0..7).any(|i| s[i] < cfg.lower[i] || s[i] > cfg.upper[i]))
            {
                arm.raise_error(crate::codec::codes::ERR_JOINT_LIMIT);
                return Outcome::Done;
            }
            ctl.planner.clear();
            arm.set_mode(MODE_PLAYBACK);
            arm.set_state(0);
            let samples = Samples {
                q,
                dt: SAMPLE_PERIOD / f64::from(spdx),
            };
            let start = arm.snapshot().q;
            ctl.planner.push_queued(
                Queued::Joint(JointMove {
                    target: first,
                    speed: APPROACH_SPEED,
                    acc: APPROACH_ACC,
                }),
                Some(start),
            );
            let n = if times <= 0 { 1 } else { times.min(1000) };
            for k in 0..n {
                if k + 1 == n && times > 0 {
                    ctl.planner
                        .set_request_tag(Some(Tag { other: true, ..tag }));
                }
                if !ctl
                    .planner
                    .push_queued(Queued::Samples(samples.clone()), Some(start))
                {
                    break;
                }
            }
            ctl.planner.set_request_tag(None);
            let _ = arm.track_planned(start);
            ctl.traj.forever = (times <= 0).then_some(samples);
            tracing::info!(times, spdx, "emulator: trajectory playback started");
        }
        _ => return Outcome::Refused(Refusal::NotEmulated),
    }
    Outcome::Done
}
