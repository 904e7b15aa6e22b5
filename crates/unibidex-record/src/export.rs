//! Raw log → LeRobot dataset: replays the recorded cycles and episode events of a log through the
//! same episode builder and dataset writer as live recording, and rebuilds each camera's video
//! feature from the log's `/camera/<name>` frames with the same zero-order hold.

use crate::dataset::{DatasetOptions, DatasetWriter};
use crate::episode::{EpisodeBuilder, FinishedEpisode};
use crate::error::{RecordError, Result};
use crate::features::VideoFeature;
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
    /// Reading the log.
    pub read: ReadReport,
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
    report: &mut ExportReport,
) -> Result<()> {
    let v = if videos.cams.is_empty() {
        Vec::new()
    } else {
        videos.finish()
    };
    if let Some(s) = writer.save_episode_with_videos(&ep.task, &ep.frames, &v)? {
        report.episodes += 1;
        report.frames += s.frames as u64;
    }
    Ok(())
}

/// Exports the log at `log` into the dataset at `root` (created or appended to). `progress` is
/// called with `(messages done, messages total)`. An episode the log ends inside (a session that
/// was killed) is saved up to the last recorded cycle when `keep_partial` is set. The log's
/// cameras become video features (encoded with `opts.video`).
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
    mut opts: DatasetOptions,
    keep_partial: bool,
    only: Option<&[u64]>,
    mut progress: impl FnMut(u64, u64),
) -> Result<ExportReport> {
    let mut report = ExportReport::default();
    let scratch = root
        .join("raw")
        .join(format!(".export-{}", std::process::id()));
    let mut cams: Vec<CamFrames> = Vec::new();
    let mut total = 0u64;
    let mut spill_err = None;
    read_log(log, |ev| {
        total += 1;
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
    if !cams.is_empty() {
        opts.video.check_encoder()?;
    }
    let result = export_pass(
        log,
        root,
        opts,
        keep_partial,
        only,
        cams,
        &scratch,
        total,
        &mut progress,
        &mut report,
    );
    let _ = std::fs::remove_dir_all(&scratch);
    result?;
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn export_pass(
    log: &Path,
    root: &Path,
    opts: DatasetOptions,
    keep_partial: bool,
    only: Option<&[u64]>,
    cams: Vec<CamFrames>,
    scratch: &Path,
    total: u64,
    progress: &mut impl FnMut(u64, u64),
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
            LogEvent::Image(_) => {}
            LogEvent::Cycle(c) => {
                c.apply(&mut rec);
                report.cycles += 1;
                let rows = builder.push(&rec);
                if !videos.cams.is_empty() {
                    for k in rows {
                        if let Some(t) = builder.row_instant(k) {
                            videos.row(t.0);
                        }
                    }
                }
            }
            LogEvent::Episode(e) => {
                let finished = match e.event.as_str() {
                    "start" => {
                        let prev = builder.stop();
                        if let Some(p) = prev
                            && let Err(err) = save(&mut writer, &mut videos, p, report)
                        {
                            first_err = Some(err);
                            return;
                        }
                        if only.is_none_or(|o| o.contains(&e.tick)) {
                            builder.start(e.task.as_deref().unwrap_or(""));
                            if !videos.cams.is_empty() {
                                videos.start();
                            }
                        }
                        None
                    }
                    "stop" => builder.stop(),
                    "discard" => {
                        videos.abort();
                        if builder.discard().is_some() {
                            report.discarded += 1;
                        }
                        None
                    }
                    _ => None,
                };
                if let Some(ep) = finished
                    && let Err(err) = save(&mut writer, &mut videos, ep, report)
                {
                    first_err = Some(err);
                }
            }
        }
    })?;
    if let Some(e) = first_err {
        videos.abort();
        return Err(e);
    }
    if let Some(ep) = builder.stop() {
        if keep_partial {
            let before = report.episodes;
            save(&mut writer, &mut videos, ep, report)?;
            report.recovered_partial = report.episodes > before;
        } else {
            videos.abort();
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
