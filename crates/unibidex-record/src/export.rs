//! Raw log → LeRobot dataset: replays the recorded cycles and episode events of a log through the
//! same episode builder and dataset writer as live recording.

use crate::dataset::{DatasetOptions, DatasetWriter};
use crate::episode::EpisodeBuilder;
use crate::error::Result;
use crate::rawlog::{LogEvent, ReadReport, read_log};
use std::path::Path;
use unibidex_core::CycleRecord;

/// What an export did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportReport {
    /// Episodes written.
    pub episodes: u64,
    /// Frames written.
    pub frames: u64,
    /// Episodes discarded in the log (not written).
    pub discarded: u64,
    /// Cycles read.
    pub cycles: u64,
    /// An episode still running when the log ended (crash) was saved.
    pub recovered_partial: bool,
    /// Reading the log.
    pub read: ReadReport,
}

/// Exports the log at `log` into the dataset at `root` (created or appended to). `progress` is
/// called with `(messages done, messages total)`. An episode the log ends inside (a session that
/// was killed) is saved up to the last recorded cycle when `keep_partial` is set.
pub fn export_log(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    keep_partial: bool,
    mut progress: impl FnMut(u64, u64),
) -> Result<ExportReport> {
    let mut total = 0u64;
    read_log(log, |_| total += 1)?;
    let mut writer = DatasetWriter::open(root, opts.clone())?;
    let mut builder = EpisodeBuilder::new(opts.features.clone(), opts.fps);
    let mut rec = CycleRecord::default();
    let mut report = ExportReport::default();
    let mut done = 0u64;
    let mut first_err = None;
    let read = read_log(log, |ev| {
        done += 1;
        if done.is_multiple_of(4096) {
            progress(done, total);
        }
        if first_err.is_some() {
            return;
        }
        match ev {
            LogEvent::Sample(s) => {
                rec.sample = s.to_sample();
            }
            LogEvent::Follower(f) => {
                rec.arms.left.state = f.left.to_state();
                rec.arms.right.state = f.right.to_state();
            }
            LogEvent::Command(c) => {
                rec.arms.left.command = c.left.to_command();
                rec.arms.right.command = c.right.to_command();
            }
            LogEvent::Haptic(h) => {
                rec.arms.left.haptic = h.left.to_cue();
                rec.arms.right.haptic = h.right.to_cue();
            }
            LogEvent::Cycle(c) => {
                c.apply(&mut rec);
                report.cycles += 1;
                builder.push(&rec);
            }
            LogEvent::Episode(e) => {
                let finished = match e.event.as_str() {
                    "start" => builder.start(e.task.as_deref().unwrap_or("")),
                    "stop" => builder.stop(),
                    "discard" => {
                        if builder.discard().is_some() {
                            report.discarded += 1;
                        }
                        None
                    }
                    _ => None,
                };
                if let Some(ep) = finished {
                    match writer.save_episode(&ep.task, &ep.frames) {
                        Ok(Some(s)) => {
                            report.episodes += 1;
                            report.frames += s.frames as u64;
                        }
                        Ok(None) => {}
                        Err(err) => first_err = Some(err),
                    }
                }
            }
        }
    })?;
    if let Some(e) = first_err {
        return Err(e);
    }
    if let Some(ep) = builder.stop() {
        if keep_partial {
            if let Some(s) = writer.save_episode(&ep.task, &ep.frames)? {
                report.episodes += 1;
                report.frames += s.frames as u64;
                report.recovered_partial = true;
            }
        } else {
            tracing::warn!(
                frames = ep.frames.len(),
                "the log ends inside an episode; not exported"
            );
        }
    }
    progress(total, total);
    report.read = read;
    Ok(report)
}
