//! Raw log → LeRobot dataset: replays the recorded cycles and episode events of a log through the
//! same episode builder and dataset writer as live recording, and rebuilds each camera's video
//! feature from the log's `/camera/<name>` frames with the same zero-order hold.

use crate::dataset::{DatasetOptions, DatasetWriter};
use crate::episode::{EpisodeBuilder, FinishedEpisode};
use crate::error::{RecordError, Result};
use crate::features::VideoFeature;
use crate::provenance::{EpisodeSource, LogIdentity};
use crate::rawlog::{LogEvent, ReadReport, read_log};
use crate::video::stats::ImageStatsAcc;
use crate::video::{EpisodeEncoder, RowFrame, TrackEpisode};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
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
    /// Cameras whose frames were turned into video features.
    pub cameras: Vec<String>,
    /// Camera frames read from the log.
    pub camera_frames: u64,
    /// An episode still running when the log ended (crash) was saved.
    pub recovered_partial: bool,
    /// Cut-off episodes (the recording ended inside them) saved, marked `unibidex/cut_off`.
    pub cut_off_saved: u64,
    /// Cut-off episodes not saved (`keep_partial` off).
    pub cut_off_dropped: u64,
    /// Episodes of the log already in the dataset, not written again.
    pub duplicates_skipped: u64,
    /// The log's id (its session id, or `sha1:<hex>` of a log without one).
    pub source_log: String,
    /// The export was stopped (a signal) before the end of the log: the episodes written
    /// before the stop are in the dataset, the one being built was dropped, and the rest of the
    /// log was not read. Running the same export again adds the rest (the episodes already
    /// written are skipped as duplicates).
    pub stopped: bool,
    /// Reading the log.
    pub read: ReadReport,
}

/// How [`export_with`] treats cut-off and already-exported episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExportRules {
    /// Save an episode the recording ended inside (cut off by the session's end, a signal, or a
    /// killed process), marked `unibidex/cut_off`; drop it when `false`. The live recorder's
    /// [`RecorderConfig::keep_partial`](crate::RecorderConfig::keep_partial) is the same rule.
    pub keep_partial: bool,
    /// Write episodes that are already in the dataset (same raw log, same start tick) again.
    pub allow_duplicates: bool,
}

impl Default for ExportRules {
    fn default() -> Self {
        Self {
            keep_partial: true,
            allow_duplicates: false,
        }
    }
}

/// One camera's frames, spilled to a scratch file (JPEG bytes back to back) with an index.
struct CamFrames {
    name: String,
    width: u32,
    height: u32,
    /// `(stamp ns, seq, offset, length)`, in stamp order.
    index: Vec<(u64, u64, u64, u32)>,
    file: std::fs::File,
    path: PathBuf,
}

/// One camera's running episode during the export.
struct CamEpisode {
    encoder: Option<EpisodeEncoder>,
    path: PathBuf,
    rows: Vec<RowFrame>,
    stats: ImageStatsAcc,
    error: Option<String>,
    /// The decoded frame last used: `(index, rgb)`.
    cache: Option<(usize, Vec<u8>)>,
}

struct Videos {
    cams: Vec<CamFrames>,
    running: Vec<CamEpisode>,
    scratch: PathBuf,
    episodes: u64,
    settings: crate::video::VideoSettings,
    fps: u32,
}

impl Videos {
    fn start(&mut self) {
        self.abort();
        self.episodes += 1;
        for c in &self.cams {
            let path = self
                .scratch
                .join(format!("{}-{}.mp4", c.name, self.episodes));
            let (encoder, error) =
                match EpisodeEncoder::start(&self.settings, &path, c.width, c.height, self.fps) {
                    Ok(e) => (Some(e), None),
                    Err(e) => (None, Some(e.to_string())),
                };
            self.running.push(CamEpisode {
                encoder,
                path,
                rows: Vec::new(),
                stats: ImageStatsAcc::default(),
                error,
                cache: None,
            });
        }
    }

    fn abort(&mut self) {
        for r in self.running.drain(..) {
            if let Some(e) = r.encoder {
                e.abort();
            }
        }
    }

    /// The row at `t`: each camera's newest frame at or before it.
    fn row(&mut self, t: u64) {
        for (c, ep) in self.cams.iter_mut().zip(self.running.iter_mut()) {
            let n = c.index.partition_point(|f| f.0 <= t);
            let Some(i) = n.checked_sub(1).or((!c.index.is_empty()).then_some(0)) else {
                ep.error
                    .get_or_insert_with(|| format!("camera {} has no frames", c.name));
                continue;
            };
            let (stamp, seq, off, len) = c.index[i];
            let repeated = ep.cache.as_ref().is_some_and(|(j, _)| *j == i);
            if !repeated {
                let mut jpeg = vec![0u8; len as usize];
                let rgb = c
                    .file
                    .seek(SeekFrom::Start(off))
                    .and_then(|_| c.file.read_exact(&mut jpeg))
                    .map_err(|e| e.to_string())
                    .and_then(|()| {
                        unibidex_camera::jpeg::decode_to_rgb(&jpeg).map_err(|e| e.to_string())
                    });
                match rgb {
                    Ok((rgb, w, h)) if w == c.width && h == c.height => ep.cache = Some((i, rgb)),
                    Ok((_, w, h)) => {
                        ep.error.get_or_insert_with(|| {
                            format!("camera {}: frame {seq} is {w}×{h}", c.name)
                        });
                    }
                    Err(e) => {
                        ep.error
                            .get_or_insert_with(|| format!("camera {}: frame {seq}: {e}", c.name));
                    }
                }
            }
            let Some((_, rgb)) = ep.cache.as_ref() else {
                continue;
            };
            ep.stats.add(rgb, c.width as usize, c.height as usize);
            if let Some(enc) = ep.encoder.as_mut()
                && let Err(e) = enc.push(rgb)
            {
                ep.error = Some(e.to_string());
            }
            ep.rows.push(RowFrame {
                seq: seq as i64,
                age_s: (t as i128 - stamp as i128) as f64 * 1e-9,
                repeated,
            });
        }
    }

    fn finish(&mut self) -> Vec<TrackEpisode> {
        self.running
            .drain(..)
            .map(|r| {
                let mut error = r.error;
                if let Some(enc) = r.encoder
                    && let Err(e) = enc.finish()
                {
                    error.get_or_insert_with(|| e.to_string());
                }
                TrackEpisode {
                    path: r.path,
                    stats: r.stats.finish(),
                    rows: r.rows,
                    error,
                }
            })
            .collect()
    }
}

fn save(
    writer: &mut DatasetWriter,
    videos: &mut Videos,
    ep: FinishedEpisode,
    source: &EpisodeSource,
    report: &mut ExportReport,
) -> Result<()> {
    let v = if videos.cams.is_empty() {
        Vec::new()
    } else {
        videos.finish()
    };
    if let Some(s) = writer.save_episode_from(&ep.task, &ep.frames, &v, source)? {
        report.episodes += 1;
        report.frames += s.frames as u64;
        if source.cut_off == Some(true) {
            report.cut_off_saved += 1;
        }
    }
    Ok(())
}

/// Exports the log at `log` into the dataset at `root` (created or appended to). `progress` is
/// called with `(messages done, messages total)`. A cut-off episode (the recording ended inside
/// it: a stop marked `cut_off`, or a log that ends inside it because the session was killed) is
/// saved up to the last recorded cycle when `keep_partial` is set. Episodes already in the
/// dataset are skipped (see [`export_with`]). The log's cameras become video features (encoded
/// with `opts.video`).
pub fn export_log(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    keep_partial: bool,
    progress: impl FnMut(u64, u64),
) -> Result<ExportReport> {
    export_episodes(log, root, opts, keep_partial, None, progress)
}

/// [`export_log`] of only the episodes whose `start` event has one of the ticks in `only` (all
/// of them with `None`): what `dataset repair` uses to add an episode the recorder could not save.
/// The dataset's existing video features, if any, must be the log's cameras.
pub fn export_episodes(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    keep_partial: bool,
    only: Option<&[u64]>,
    progress: impl FnMut(u64, u64),
) -> Result<ExportReport> {
    let rules = ExportRules {
        keep_partial,
        allow_duplicates: false,
    };
    export_with(log, root, opts, rules, only, progress)
}

/// Exports the episodes of `log` (those whose `start` tick is in `only`, or all) into the
/// dataset at `root`. Each episode records where it came from (the log's id and its start
/// tick) and what recorded it (controller, modality, version: from the log's session record).
/// An episode already in the dataset — the same log and start tick, exported or recorded there
/// before — is skipped and counted in [`ExportReport::duplicates_skipped`] unless
/// `rules.allow_duplicates`. An export that fails into a directory it created removes it again.
pub fn export_with(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    rules: ExportRules,
    only: Option<&[u64]>,
    progress: impl FnMut(u64, u64),
) -> Result<ExportReport> {
    export_until(log, root, opts, rules, only, progress, &|| false)
}

/// [`export_with`] that ends early when `stop()` turns true (checked between messages of the
/// log): the episodes finished before are written, the one being built is dropped, and the
/// report says [`ExportReport::stopped`]. A stop before the first episode was written leaves
/// no dataset the export created ([`RecordError::Interrupted`]).
pub fn export_until(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    rules: ExportRules,
    only: Option<&[u64]>,
    progress: impl FnMut(u64, u64),
    stop: &dyn Fn() -> bool,
) -> Result<ExportReport> {
    let created = crate::storage::first_missing_ancestor(root);
    let mut r = export_inner(log, root, opts, rules, only, progress, stop);
    if r.as_ref().is_ok_and(|rep| rep.stopped && rep.episodes == 0) {
        r = Err(RecordError::Interrupted);
    }
    if r.is_err()
        && let Some(dir) = created
    {
        let _ = std::fs::remove_dir_all(&dir);
    }
    r
}

fn export_inner(
    log: &Path,
    root: &Path,
    mut opts: DatasetOptions,
    rules: ExportRules,
    only: Option<&[u64]>,
    mut progress: impl FnMut(u64, u64),
    stop: &dyn Fn() -> bool,
) -> Result<ExportReport> {
    let mut report = ExportReport::default();
    let mut identity = LogIdentity::of_file(log)?;
    report.source_log = identity.id.clone();
    let mut saw_sample = false;
    let mut saw_joints = false;
    let scratch = root
        .join("raw")
        .join(format!(".export-{}", std::process::id()));
    let mut cams: Vec<CamFrames> = Vec::new();
    let mut total = 0u64;
    let mut spill_err = None;
    let mut stopped = false;
    read_log(log, |ev| {
        total += 1;
        if stopped || (total.is_multiple_of(1024) && stop()) {
            stopped = true;
            return;
        }
        if let LogEvent::Sample(s) = &ev
            && !saw_joints
        {
            let s = s.to_sample();
            saw_sample = true;
            saw_joints = s.arms.left.joints.is_some() || s.arms.right.joints.is_some();
        }
        let LogEvent::Image(img) = ev else { return };
        if spill_err.is_some() {
            return;
        }
        let Some(jpeg) = img.jpeg() else {
            return;
        };
        let i = match cams.iter().position(|c| c.name == img.camera) {
            Some(i) => i,
            None => {
                let path = scratch.join(format!("{}.jpegs", img.camera));
                let file = crate::storage::create_dir_all(&scratch).and_then(|()| {
                    std::fs::OpenOptions::new()
                        .create(true)
                        .truncate(true)
                        .read(true)
                        .write(true)
                        .open(&path)
                        .map_err(|e| RecordError::io("create", &path, e))
                });
                match file {
                    Ok(file) => cams.push(CamFrames {
                        name: img.camera.clone(),
                        width: img.width,
                        height: img.height,
                        index: Vec::new(),
                        file,
                        path,
                    }),
                    Err(e) => {
                        spill_err = Some(e);
                        return;
                    }
                }
                cams.len() - 1
            }
        };
        let c = &mut cams[i];
        let off = c.index.last().map_or(0, |l| l.2 + u64::from(l.3));
        if let Err(e) = c.file.write_all(&jpeg) {
            spill_err = Some(RecordError::io("write", &c.path, e));
            return;
        }
        c.index
            .push((img.stamp_ns(), img.seq, off, jpeg.len() as u32));
    })?;
    if let Some(e) = spill_err {
        let _ = std::fs::remove_dir_all(&scratch);
        return Err(e);
    }
    if stopped {
        let _ = std::fs::remove_dir_all(&scratch);
        return Err(RecordError::Interrupted);
    }
    if identity.session.is_none() && saw_sample {
        identity.inferred_modality = Some(if saw_joints { "lf" } else { "vr" }.to_string());
    }
    cams.sort_by(|a, b| a.name.cmp(&b.name));
    for c in &mut cams {
        c.index.sort_by_key(|f| f.0);
        report.camera_frames += c.index.len() as u64;
        report.cameras.push(c.name.clone());
        if !opts.features.videos.iter().any(|v| v.name == c.name) {
            let v = VideoFeature::new(&c.name, c.width, c.height, opts.video.codec);
            opts.features = opts.features.clone().with_camera(v);
        }
    }
    if !cams.is_empty()
        && let Err(e) = opts.video.check_encoder()
    {
        let _ = std::fs::remove_dir_all(&scratch);
        return Err(e);
    }
    let result = export_pass(
        log,
        &identity,
        root,
        opts,
        rules,
        only,
        cams,
        &scratch,
        total,
        &mut progress,
        stop,
        &mut report,
    );
    let _ = std::fs::remove_dir_all(&scratch);
    result?;
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn export_pass(
    log: &Path,
    identity: &LogIdentity,
    root: &Path,
    opts: DatasetOptions,
    rules: ExportRules,
    only: Option<&[u64]>,
    cams: Vec<CamFrames>,
    scratch: &Path,
    total: u64,
    progress: &mut impl FnMut(u64, u64),
    stop: &dyn Fn() -> bool,
    report: &mut ExportReport,
) -> Result<()> {
    let mut writer = DatasetWriter::open(root, opts.clone())?;
    let mut builder = EpisodeBuilder::new(opts.features.clone(), opts.fps);
    let mut videos = Videos {
        cams,
        running: Vec::new(),
        scratch: scratch.to_path_buf(),
        episodes: 0,
        settings: opts.video.clone(),
        fps: opts.fps,
    };
    let mut rec = CycleRecord::default();
    let mut done = 0u64;
    let mut first_err = None;
    // The start tick of the episode being built.
    let mut start_tick = 0u64;
    let source = |tick: u64, cut_off: bool| EpisodeSource::of(identity, tick, cut_off);
    let read = read_log(log, |ev| {
        done += 1;
        if done.is_multiple_of(4096) {
            progress(done, total);
        }
        if first_err.is_some() || report.stopped {
            return;
        }
        if done.is_multiple_of(1024) && stop() {
            report.stopped = true;
            return;
        }
        if ev.apply_to(&mut rec) {
            report.cycles += 1;
            let rows = builder.push(&rec);
            if !videos.cams.is_empty() {
                for k in rows {
                    if let Some(t) = builder.row_instant(k) {
                        videos.row(t.0);
                    }
                }
            }
        } else if let LogEvent::Episode(e) = ev {
            let finished = match e.event.as_str() {
                "start" => {
                    let prev = builder.stop();
                    if let Some(p) = prev
                        && let Err(err) = save(
                            &mut writer,
                            &mut videos,
                            p,
                            &source(start_tick, false),
                            report,
                        )
                    {
                        first_err = Some(err);
                        return;
                    }
                    let wanted = only.is_none_or(|o| o.contains(&e.tick));
                    let duplicate = wanted
                        && !rules.allow_duplicates
                        && writer.contains_episode(&identity.id, e.tick);
                    if duplicate {
                        report.duplicates_skipped += 1;
                    } else if wanted {
                        start_tick = e.tick;
                        builder.start(e.task.as_deref().unwrap_or(""));
                        if !videos.cams.is_empty() {
                            videos.start();
                        }
                    }
                    None
                }
                "stop" if e.cut_off && !rules.keep_partial => {
                    videos.abort();
                    if builder.discard().is_some() {
                        report.cut_off_dropped += 1;
                    }
                    None
                }
                "stop" => builder.stop().map(|ep| (ep, e.cut_off)),
                "discard" => {
                    videos.abort();
                    if builder.discard().is_some() {
                        report.discarded += 1;
                    }
                    None
                }
                _ => None,
            };
            if let Some((ep, cut_off)) = finished
                && let Err(err) = save(
                    &mut writer,
                    &mut videos,
                    ep,
                    &source(start_tick, cut_off),
                    report,
                )
            {
                first_err = Some(err);
            }
        }
    })?;
    if let Some(e) = first_err {
        videos.abort();
        return Err(e);
    }
    if report.stopped {
        // The episode being built when the stop came is not written.
        videos.abort();
        let _ = builder.discard();
        report.read = read;
        return Ok(());
    }
    if let Some(ep) = builder.stop() {
        if rules.keep_partial {
            let before = report.episodes;
            save(
                &mut writer,
                &mut videos,
                ep,
                &source(start_tick, true),
                report,
            )?;
            report.recovered_partial = report.episodes > before;
        } else {
            videos.abort();
            report.cut_off_dropped += 1;
            tracing::warn!(
                frames = ep.frames.len(),
                "the log ends inside an episode; not exported"
            );
        }
    }
    progress(total, total);
    report.read = read;
    Ok(())
}
