//! The per-tick JSON-lines trace (`unibidex sim --trace FILE`), written off the control thread.
//!
//! One line per tick: `t` (s), `q` (14 measured joint positions, left then right), `dq_cmd` (14
//! commanded joint velocities), `tool` and `target` (per arm `{position, quaternion_wxyz}` in that
//! arm's base frame), `engaged` (true while any arm follows its target), `engaged_arms`
//! (`[left, right]`), `watchdog` (true while the watchdog holds the arms), `qref_index`, `gripper`
//! (commanded, `[left, right]`), `inter_arm_distance_m`, and, when the follower is behind the
//! last-line command limiter ([`TraceWriter::with_limiter`]), `limiter_held` (`[left, right]`,
//! commands the limiter replaced by a hold so far, this tick's included). The haptics stage adds
//! `tau_ext` (14 recorded external joint torques, N·m, left then right) and `contact`
//! (`[left, right]`, the contact detector's state); a simulated follower adds
//! `contact_force_true` (per arm, the normal force the table and objects exert on the arm from the
//! physics engine's contact solver, world frame, N, over the last physics step: the ground truth
//! of the estimate); the press scene's operator adds `contact_force_goal` (per arm, the force it
//! wants at that tick, [`TraceWriter::with_goal`], N).

use crate::{CycleObserver, RuntimeError};
use serde_json::json;
use std::io::Write;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use unibidex_core::{Bimanual, CycleRecord, Pose};
use unibidex_hal::{LimiterCounts, LimiterReport};

fn pose_json(p: &Pose) -> serde_json::Value {
    let q = p.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    json!({
        "position": [p.translation.x, p.translation.y, p.translation.z],
        "quaternion_wxyz": [s * q.w, s * q.i, s * q.j, s * q.k],
    })
}

/// One trace line for a record.
pub fn trace_line(r: &CycleRecord) -> serde_json::Value {
    trace_line_with(r, None)
}

/// One trace line for a record, with the command limiter's counts after that tick's command.
pub fn trace_line_with(r: &CycleRecord, limiter: Option<&LimiterReport>) -> serde_json::Value {
    let q: Vec<f64> = r
        .arms
        .left
        .state
        .q
        .iter()
        .chain(r.arms.right.state.q.iter())
        .copied()
        .collect();
    let v: Vec<f64> = r
        .arms
        .left
        .command
        .velocity
        .iter()
        .chain(r.arms.right.command.velocity.iter())
        .copied()
        .collect();
    let mut line = json!({
        "t": r.stamp.as_secs_f64(),
        "q": q,
        "dq_cmd": v,
        "tool": {"left": pose_json(&r.arms.left.tool), "right": pose_json(&r.arms.right.tool)},
        "target": {"left": pose_json(&r.arms.left.target), "right": pose_json(&r.arms.right.target)},
        "engaged": r.arms.left.engaged || r.arms.right.engaged,
        "engaged_arms": [r.arms.left.engaged, r.arms.right.engaged],
        "watchdog": r.watchdog,
        "qref_index": r.qref_index,
        "gripper": [r.arms.left.command.gripper, r.arms.right.command.gripper],
        "inter_arm_distance_m": r.inter_arm_distance_m,
        "tau_ext": r.arms.left.haptic.tau_ext.iter()
            .chain(r.arms.right.haptic.tau_ext.iter()).copied().collect::<Vec<f64>>(),
        "contact": [r.arms.left.haptic.contact, r.arms.right.haptic.contact],
    });
    if let (Some(l), Some(o)) = (limiter, line.as_object_mut()) {
        o.insert(
            "limiter_held".into(),
            json!([l.arms.left.held, l.arms.right.held]),
        );
    }
    line
}

/// What the writer thread gets per tick: the record, the limiter's counts, the true contact force
/// and the wanted one.
type Line = (
    CycleRecord,
    Option<LimiterReport>,
    Option<Bimanual<[f64; 3]>>,
    Option<Bimanual<[f64; 3]>>,
);

/// Writes the trace from a background thread.
pub struct TraceWriter {
    tx: Option<SyncSender<Line>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<u64>>>,
    lossless: bool,
    dropped: u64,
    limiter: Option<LimiterCounts>,
    goal: Option<unibidex_core::ContactFeed>,
}

impl TraceWriter {
    /// Creates `path` and starts the writer. With `lossless`, a full queue makes the control loop
    /// wait (fine when not in real time); otherwise records are dropped and counted.
    pub fn create(path: &std::path::Path, lossless: bool) -> Result<Self, RuntimeError> {
        let f = std::fs::File::create(path).map_err(|e| RuntimeError::Io {
            what: "creating the trace file",
            source: e,
        })?;
        let (tx, rx): (SyncSender<Line>, Receiver<Line>) = sync_channel(8192);
        let thread = std::thread::Builder::new()
            .name("unibidex-trace".into())
            .spawn(move || {
                let mut w = std::io::BufWriter::new(f);
                let mut n = 0;
                for (r, l, f, g) in rx {
                    let mut line = trace_line_with(&r, l.as_ref());
                    for (key, v) in [("contact_force_true", f), ("contact_force_goal", g)] {
                        if let (Some(v), Some(o)) = (v, line.as_object_mut()) {
                            o.insert(key.into(), json!({"left": v.left, "right": v.right}));
                        }
                    }
                    serde_json::to_writer(&mut w, &line)?;
                    w.write_all(b"\n")?;
                    n += 1;
                }
                w.flush()?;
                Ok(n)
            })
            .map_err(|e| RuntimeError::Io {
                what: "starting the trace writer",
                source: e,
            })?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            lossless,
            dropped: 0,
            limiter: None,
            goal: None,
        })
    }

    /// Adds the command limiter's holds (read after each tick's command) to every line.
    pub fn with_limiter(mut self, counts: LimiterCounts) -> Self {
        self.limiter = Some(counts);
        self
    }

    /// Adds the force the press scene's operator wants, read from `feed` after each tick, to
    /// every line (`contact_force_goal`).
    pub fn with_goal(mut self, feed: unibidex_core::ContactFeed) -> Self {
        self.goal = Some(feed);
        self
    }
}

impl TraceWriter {
    fn send(&mut self, rec: &CycleRecord, force: Option<Bimanual<[f64; 3]>>) {
        let Some(tx) = &self.tx else { return };
        let line = (
            *rec,
            self.limiter.as_ref().map(LimiterCounts::report),
            force,
            self.goal
                .as_ref()
                .and_then(unibidex_core::ContactFeed::latest),
        );
        if self.lossless {
            if tx.send(line).is_err() {
                self.dropped += 1;
            }
        } else if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(line)
        {
            self.dropped += 1;
        }
    }
}

impl CycleObserver for TraceWriter {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        self.send(rec, None);
    }

    fn on_cycle_with(&mut self, rec: &CycleRecord, follower: &dyn unibidex_hal::BimanualFollower) {
        self.send(rec, follower.contact_force());
    }

    fn finish(&mut self) -> Result<(), RuntimeError> {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            match t.join() {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => {
                    return Err(RuntimeError::Io {
                        what: "writing the trace",
                        source: e,
                    });
                }
                Err(_) => return Err(RuntimeError::Thread("trace writer")),
            }
        }
        if self.dropped > 0 {
            tracing::warn!(dropped = self.dropped, "trace: records dropped");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limiter_holds_are_on_the_line_only_with_a_limiter() {
        let r = CycleRecord::default();
        let plain = trace_line(&r);
        assert!(plain.get("limiter_held").is_none());
        let mut rep = LimiterReport::default();
        rep.arms.left.held = 3;
        rep.arms.right.held = 1;
        let with = trace_line_with(&r, Some(&rep));
        assert_eq!(with["limiter_held"], json!([3, 1]));
        // Everything else is the same line.
        let mut stripped = with.clone();
        stripped.as_object_mut().map(|o| o.remove("limiter_held"));
        assert_eq!(stripped, plain);
    }
}
