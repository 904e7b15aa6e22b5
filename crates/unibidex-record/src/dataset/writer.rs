//! [`DatasetWriter`]: creates, reopens (appends to) and recovers a LeRobot v3.0 dataset, and
//! saves episodes into it crash-safely.

use super::columns::{EpisodePlacement, data_schema, episode_batch};
use super::frames::EpisodeFrames;
use super::layout::{self, FileId, InfoTotals};
use super::parquet_io::{self, EpisodeMeta, VideoPlacement};
use super::txn::{Txn, restore_backups};
use crate::error::{RecordError, Result};
use crate::features::CameraColumn;
use crate::features::FeatureSet;
use crate::provenance::EpisodeSource;
use crate::quantile::QuantileMixture;
use crate::stats::FeatureStats;
use crate::storage::{ByteBudget, backup_path, create_dir_all, write_bytes_atomic};
use crate::video::TrackEpisode;
use crate::video::encoder::ConcatJob;
use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How a dataset is written.
#[derive(Debug, Clone)]
pub struct DatasetOptions {
    /// Frames per second of the frame grid.
    pub fps: u32,
    /// The `robot_type` written to `meta/info.json`.
    pub robot_type: String,
    /// The recorded features.
    pub features: FeatureSet,
    /// Byte limit on everything written (a full-disk stand-in and a disk-usage cap).
    pub budget: ByteBudget,
    /// A data file is closed and a new one started once it holds this many bytes of (in-memory)
    /// columns. Each save rewrites the current data file, so this bounds the save time.
    pub max_data_file_bytes: usize,
    /// How the video features are encoded.
    pub video: crate::video::VideoSettings,
}

impl Default for DatasetOptions {
    fn default() -> Self {
        Self {
            fps: 30,
            robot_type: "unibidex_bimanual_xarm7".to_string(),
            features: FeatureSet::bimanual_xarm7(),
            budget: ByteBudget::unlimited(),
            max_data_file_bytes: 16 << 20,
            video: crate::video::VideoSettings::default(),
        }
    }
}

/// What saving one episode did.
#[derive(Debug, Clone, PartialEq)]
pub struct SavedEpisode {
    /// The new episode's index.
    pub episode_index: i64,
    /// Its frames.
    pub frames: i64,
    /// Its task index.
    pub task_index: i64,
    /// Wall time the save took.
    pub save_time: Duration,
}

/// What opening an existing dataset found and repaired.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OpenReport {
    /// Episodes already in the dataset.
    pub episodes: i64,
    /// Frames already in the dataset.
    pub frames: i64,
    /// Files restored from an interrupted save.
    pub restored_files: usize,
    /// Episodes dropped because their data was incomplete.
    pub dropped_episodes: usize,
    /// Data rows dropped because no episode referenced them.
    pub dropped_rows: u64,
}

/// Writes episodes into a LeRobot v3.0 dataset directory.
#[derive(Debug)]
pub struct DatasetWriter {
    root: PathBuf,
    opts: DatasetOptions,
    schema: SchemaRef,
    tasks: Vec<String>,
    totals: InfoTotals,
    stats: BTreeMap<String, FeatureStats>,
    /// Every episode's quantile summary per feature, for the dataset-wide quantiles.
    mixtures: BTreeMap<String, QuantileMixture>,
    meta_file: FileId,
    session_rows: Vec<EpisodeMeta>,
    data_file: FileId,
    data_batches: Vec<RecordBatch>,
    data_bytes: usize,
    /// Per video feature: the current mp4 and the frames it holds.
    video_pos: BTreeMap<String, (FileId, u64)>,
    report: OpenReport,
    /// What the dataset's episodes came from and were recorded with.
    provenance: Provenance,
}

/// The dataset-wide view of the episodes' provenance: the `unibidex` key of `meta/info.json`,
/// and which `(raw log, start tick)` episodes are already in the dataset.
#[derive(Debug, Clone, Default)]
struct Provenance {
    controllers: BTreeSet<String>,
    modalities: BTreeSet<String>,
    versions: BTreeSet<String>,
    cut_off: u64,
    /// Raw log id → the start ticks of its episodes in the dataset.
    sources: BTreeMap<String, BTreeSet<i64>>,
}

impl Provenance {
    fn add(&mut self, s: &EpisodeSource) {
        if let Some(c) = &s.controller {
            self.controllers.insert(c.clone());
        }
        if let Some(m) = &s.modality {
            self.modalities.insert(m.clone());
        }
        if let Some(v) = &s.version {
            self.versions.insert(v.clone());
        }
        if s.cut_off == Some(true) {
            self.cut_off += 1;
        }
        if let Some((log, tick)) = s.key() {
            self.sources.entry(log).or_default().insert(tick);
        }
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "version": crate::provenance::VERSION,
            "recorded_with": self.versions,
            "controllers": self.controllers,
            "modalities": self.modalities,
            "cut_off_episodes": self.cut_off,
        })
    }
}

impl DatasetWriter {
    /// Opens the dataset at `root`, creating it if there is none, or reopening it for appending.
    /// An existing dataset of another format version, frame rate or feature set is refused. An
    /// interrupted save is rolled back and inconsistent tails are repaired.
    pub fn open(root: impl Into<PathBuf>, opts: DatasetOptions) -> Result<Self> {
        let root = root.into();
        if opts.fps == 0 {
            return Err(RecordError::Config("fps must be at least 1".into()));
        }
        let created = crate::storage::first_missing_ancestor(&root);
        let w = Self::open_inner(root, opts);
        if w.is_err()
            && let Some(dir) = created
        {
            // A refused or failed open leaves no half-made dataset behind.
            let _ = std::fs::remove_dir_all(&dir);
        }
        w
    }

    fn open_inner(root: PathBuf, opts: DatasetOptions) -> Result<Self> {
        create_dir_all(&root)?;
        let schema = data_schema(&opts.features);
        let mut w = Self {
            root,
            schema,
            tasks: Vec::new(),
            totals: InfoTotals {
                total_episodes: 0,
                total_frames: 0,
                total_tasks: 0,
            },
            stats: BTreeMap::new(),
            mixtures: BTreeMap::new(),
            meta_file: FileId::default(),
            session_rows: Vec::new(),
            data_file: FileId::default(),
            data_batches: Vec::new(),
            data_bytes: 0,
            video_pos: BTreeMap::new(),
            report: OpenReport::default(),
            provenance: Provenance::default(),
            opts,
        };
        if layout::info_path(&w.root).exists() {
            w.reopen()?;
        } else {
            w.write_info()?;
        }
        Ok(w)
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// What [`open`](Self::open) found.
    pub fn open_report(&self) -> &OpenReport {
        &self.report
    }

    /// Episodes in the dataset.
    pub fn total_episodes(&self) -> i64 {
        self.totals.total_episodes
    }

    /// Frames in the dataset.
    pub fn total_frames(&self) -> i64 {
        self.totals.total_frames
    }

    /// The options.
    pub fn options(&self) -> &DatasetOptions {
        &self.opts
    }

    fn reopen(&mut self) -> Result<()> {
        let info = layout::read_info(&self.root)?;
        layout::check_compatible(&self.root, &info, &self.opts.features, self.opts.fps)?;
        self.report.restored_files = restore_backups(&self.root.join("meta"))?
            + restore_backups(&self.root.join("data"))?
            + restore_backups(&self.root.join("videos"))?;
        let tp = layout::tasks_path(&self.root);
        if tp.exists() {
            self.tasks = parquet_io::read_tasks(&tp)?;
        }
        let mut rows = Vec::new();
        let meta_files = layout::list_files(&self.root, "meta/episodes")?;
        for id in &meta_files {
            rows.extend(parquet_io::read_episodes(&layout::episodes_file(
                &self.root, *id,
            ))?);
        }
        rows.sort_by_key(|r| r.episode_index);
        let before = rows.len();
        let rows = self.valid_prefix(rows)?;
        self.report.dropped_episodes = before - rows.len();
        self.repair_data_files(&rows)?;
        if self.report.dropped_episodes > 0 {
            self.rewrite_meta_files(&meta_files, &rows)?;
        }
        self.add_source_columns(&meta_files, &rows)?;
        for r in &rows {
            self.provenance.add(&r.source);
            self.totals.total_episodes += 1;
            self.totals.total_frames += r.length;
            merge_stats(&mut self.stats, &r.stats);
            push_mixtures(&mut self.mixtures, &r.stats);
        }
        refresh_quantiles(&mut self.stats, &self.mixtures);
        if let Some(last) = rows.last() {
            for (key, v) in &last.videos {
                self.video_pos.insert(
                    key.clone(),
                    (
                        FileId {
                            chunk: v.chunk,
                            file: v.file,
                        },
                        v.end_frame(self.opts.fps),
                    ),
                );
            }
        }
        self.totals.total_tasks = self.tasks.len() as i64;
        self.meta_file = meta_files.last().map_or(FileId::default(), |m| m.next());
        self.data_file = layout::list_files(&self.root, "data")?
            .last()
            .map_or(FileId::default(), |d| d.next());
        self.report.episodes = self.totals.total_episodes;
        self.report.frames = self.totals.total_frames;
        // Derived files are rewritten from the episodes, the source of truth.
        self.write_stats()?;
        self.write_info()?;
        if self.report.dropped_episodes > 0 || self.report.dropped_rows > 0 {
            tracing::warn!(
                dropped_episodes = self.report.dropped_episodes,
                dropped_rows = self.report.dropped_rows,
                "repaired a dataset left by an interrupted save"
            );
        }
        Ok(())
    }

    /// The longest prefix of episodes that is contiguous and whose data rows are all present.
    fn valid_prefix(&self, rows: Vec<EpisodeMeta>) -> Result<Vec<EpisodeMeta>> {
        let mut out: Vec<EpisodeMeta> = Vec::new();
        let mut file_rows: BTreeMap<FileId, u64> = BTreeMap::new();
        let mut used: BTreeMap<FileId, u64> = BTreeMap::new();
        for r in rows {
            let expect_from = out.last().map_or(0, |p| p.dataset_to_index);
            let task_ok = r
                .tasks
                .iter()
                .all(|t| self.tasks.iter().any(|known| known == t));
            if r.episode_index != out.len() as i64
                || r.dataset_from_index != expect_from
                || r.dataset_to_index != r.dataset_from_index + r.length
                || !task_ok
            {
                break;
            }
            let id = FileId {
                chunk: r.data_chunk,
                file: r.data_file,
            };
            let have = match file_rows.get(&id) {
                Some(n) => *n,
                None => {
                    let p = layout::data_file(&self.root, id);
                    let n = if p.exists() {
                        parquet_io::num_rows(&p)?
                    } else {
                        0
                    };
                    file_rows.insert(id, n);
                    n
                }
            };
            let u = used.entry(id).or_insert(0);
            if *u + r.length.max(0) as u64 > have {
                break;
            }
            let videos_ok = self.opts.features.videos.iter().all(|v| {
                r.videos.get(&v.key).is_some_and(|p| {
                    layout::video_file(
                        &self.root,
                        &v.key,
                        FileId {
                            chunk: p.chunk,
                            file: p.file,
                        },
                    )
                    .exists()
                })
            });
            if !videos_ok {
                break;
            }
            *u += r.length.max(0) as u64;
            out.push(r);
        }
        Ok(out)
    }

    /// Truncates data files to the rows the episodes reference and removes unreferenced ones.
    fn repair_data_files(&mut self, rows: &[EpisodeMeta]) -> Result<()> {
        let mut used: BTreeMap<FileId, u64> = BTreeMap::new();
        for r in rows {
            *used
                .entry(FileId {
                    chunk: r.data_chunk,
                    file: r.data_file,
                })
                .or_insert(0) += r.length.max(0) as u64;
        }
        for id in layout::list_files(&self.root, "data")? {
            let p = layout::data_file(&self.root, id);
            let keep = used.get(&id).copied().unwrap_or(0);
            let have = parquet_io::num_rows(&p)?;
            if keep == 0 {
                std::fs::remove_file(&p).map_err(|e| RecordError::io("remove", &p, e))?;
                self.report.dropped_rows += have;
            } else if have > keep {
                let batches = parquet_io::read_batches(&p)?;
                let mut left = keep as usize;
                let mut kept = Vec::new();
                for b in batches {
                    if left == 0 {
                        break;
                    }
                    let n = b.num_rows().min(left);
                    kept.push(b.slice(0, n));
                    left -= n;
                }
                let schema = kept
                    .first()
                    .map_or_else(|| self.schema.clone(), |b| b.schema());
                parquet_io::write_batches(&p, &self.opts.budget, &schema, &kept)?;
                self.report.dropped_rows += have - keep;
            }
        }
        Ok(())
    }

    /// Rewrites the episodes-metadata files written before the provenance columns existed with
    /// those columns (empty), so every file of the dataset has one schema (LeRobot loads them
    /// all as one table, which fails on differing columns).
    fn add_source_columns(&self, files: &[FileId], rows: &[EpisodeMeta]) -> Result<()> {
        for id in files {
            let p = layout::episodes_file(&self.root, *id);
            if !p.exists() || parquet_io::has_source_columns(&p)? {
                continue;
            }
            let mine: Vec<EpisodeMeta> = rows
                .iter()
                .filter(|r| r.meta_chunk == id.chunk && r.meta_file == id.file)
                .cloned()
                .collect();
            if !mine.is_empty() {
                tracing::info!(file = %p.display(), "adding the unibidex/* episode columns");
                parquet_io::write_episodes(&p, &self.opts.budget, &mine)?;
            }
        }
        Ok(())
    }

    /// How many of the dataset's episodes came from the raw log with id `log`.
    pub fn episodes_from_log(&self, log: &str) -> usize {
        self.provenance.sources.get(log).map_or(0, BTreeSet::len)
    }

    /// `true` when the episode of raw log `log` that started at tick `start_tick` is already in
    /// the dataset.
    pub fn contains_episode(&self, log: &str, start_tick: u64) -> bool {
        let Ok(t) = i64::try_from(start_tick) else {
            return false;
        };
        self.provenance
            .sources
            .get(log)
            .is_some_and(|ticks| ticks.contains(&t))
    }

    fn rewrite_meta_files(&self, files: &[FileId], rows: &[EpisodeMeta]) -> Result<()> {
        for id in files {
            let p = layout::episodes_file(&self.root, *id);
            let mine: Vec<EpisodeMeta> = rows
                .iter()
                .filter(|r| r.meta_chunk == id.chunk && r.meta_file == id.file)
                .cloned()
                .collect();
            if mine.is_empty() {
                std::fs::remove_file(&p).map_err(|e| RecordError::io("remove", &p, e))?;
            } else {
                parquet_io::write_episodes(&p, &self.opts.budget, &mine)?;
            }
        }
        Ok(())
    }

    fn info_bytes(&self) -> Vec<u8> {
        let mut v = layout::info_json(
            &self.opts.features,
            self.opts.fps,
            &self.opts.robot_type,
            &self.totals,
        );
        if let Some(o) = v.as_object_mut() {
            o.insert("unibidex".into(), self.provenance.to_json());
        }
        serde_json::to_vec_pretty(&v).unwrap_or_default()
    }

    fn stats_bytes(&self) -> Vec<u8> {
        let m: serde_json::Map<String, serde_json::Value> = self
            .stats
            .iter()
            .map(|(k, s)| {
                let is_video = self.opts.features.videos.iter().any(|v| &v.key == k);
                let j = if is_video {
                    s.to_json_image()
                } else {
                    s.to_json()
                };
                (k.clone(), j)
            })
            .collect();
        serde_json::to_vec_pretty(&serde_json::Value::Object(m)).unwrap_or_default()
    }

    fn write_info(&self) -> Result<()> {
        write_bytes_atomic(
            &layout::info_path(&self.root),
            &self.opts.budget,
            &self.info_bytes(),
        )
    }

    fn write_stats(&self) -> Result<()> {
        if self.stats.is_empty() {
            return Ok(());
        }
        write_bytes_atomic(
            &layout::stats_path(&self.root),
            &self.opts.budget,
            &self.stats_bytes(),
        )
    }

    /// Saves one episode. An empty episode is skipped (`Ok(None)`). On error nothing of the
    /// episode remains on disk and the dataset is exactly as before.
    pub fn save_episode(
        &mut self,
        task: &str,
        frames: &EpisodeFrames,
    ) -> Result<Option<SavedEpisode>> {
        self.save_episode_with_videos(task, frames, &[])
    }

    /// Saves one episode with its videos (one per video feature, in order: each an mp4 of
    /// exactly one frame per row, appended by stream copy to the feature's current file, or
    /// starting the next file when the current one would pass the size limit). The episode's
    /// mp4s are consumed. On error the dataset is exactly as before.
    pub fn save_episode_with_videos(
        &mut self,
        task: &str,
        frames: &EpisodeFrames,
        videos: &[TrackEpisode],
    ) -> Result<Option<SavedEpisode>> {
        self.save_episode_from(task, frames, videos, &EpisodeSource::default())
    }

    /// [`save_episode_with_videos`](Self::save_episode_with_videos) of an episode whose
    /// provenance (raw log, start tick, controller, modality, version) is `source`.
    pub fn save_episode_from(
        &mut self,
        task: &str,
        frames: &EpisodeFrames,
        videos: &[TrackEpisode],
        source: &EpisodeSource,
    ) -> Result<Option<SavedEpisode>> {
        if frames.is_empty() {
            return Ok(None);
        }
        let specs = self.opts.features.videos.clone();
        if videos.len() != specs.len() {
            return Err(RecordError::Encoder(format!(
                "the episode has {} videos, the dataset {} video features",
                videos.len(),
                specs.len()
            )));
        }
        for (v, spec) in videos.iter().zip(&specs) {
            if let Some(e) = &v.error {
                return Err(RecordError::Encoder(format!("{}: {e}", spec.key)));
            }
            if v.rows.len() != frames.len() {
                return Err(RecordError::Encoder(format!(
                    "{}: {} video frames for {} rows",
                    spec.key,
                    v.rows.len(),
                    frames.len()
                )));
            }
        }
        let filled;
        let frames = if videos.is_empty() {
            frames
        } else {
            let mut f = frames.clone();
            for (i, feat) in self.opts.features.features.iter().enumerate() {
                let Some((vi, col)) = feat.camera else {
                    continue;
                };
                let rows = &videos[vi].rows;
                let values: Vec<f64> = match col {
                    CameraColumn::Age => rows.iter().map(|r| f64::from(r.age_s as f32)).collect(),
                    CameraColumn::SeqRepeated => rows
                        .iter()
                        .flat_map(|r| [r.seq as f64, f64::from(u8::from(r.repeated))])
                        .collect(),
                };
                f.set_column(i, values);
            }
            filled = f;
            &filled
        };
        let t0 = Instant::now();
        let (task_index, new_task) = match self.tasks.iter().position(|t| t == task) {
            Some(i) => (i as i64, false),
            None => (self.tasks.len() as i64, true),
        };
        let at = EpisodePlacement {
            episode_index: self.totals.total_episodes,
            first_index: self.totals.total_frames,
            task_index,
            fps: self.opts.fps,
        };
        let (batch, mut stats) = episode_batch(&self.opts.features, &self.schema, frames, at)?;
        // Where each video goes: the current file, or the next one past the size limit.
        let limit = layout::VIDEO_FILES_SIZE_IN_MB as u64 * 1024 * 1024;
        let mut placements: Vec<(String, FileId, u64, VideoPlacement)> = Vec::new();
        let mut video_rows = BTreeMap::new();
        for (v, spec) in videos.iter().zip(&specs) {
            stats.insert(spec.key.clone(), v.stats.clone());
            let (mut id, mut before) = self
                .video_pos
                .get(&spec.key)
                .copied()
                .unwrap_or((FileId::default(), 0));
            let cur = layout::video_file(&self.root, &spec.key, id);
            let cur_size = std::fs::metadata(&cur).map_or(0, |m| m.len());
            let add = std::fs::metadata(&v.path).map_or(0, |m| m.len());
            if cur_size > 0 && cur_size + add > limit {
                id = id.next();
                before = 0;
            } else if cur_size == 0 {
                before = 0;
            }
            let n = frames.len() as u64;
            let p = VideoPlacement::at(id.chunk, id.file, before, n, self.opts.fps);
            video_rows.insert(spec.key.clone(), p);
            placements.push((spec.key.clone(), id, before + n, p));
        }
        let bytes = batch.get_array_memory_size();
        let mut data_file = self.data_file;
        let mut keep_batches = self.data_batches.len();
        if keep_batches > 0 && self.data_bytes + bytes > self.opts.max_data_file_bytes {
            data_file = data_file.next();
            keep_batches = 0;
        }
        let mut all: Vec<RecordBatch> =
            self.data_batches[self.data_batches.len() - keep_batches..].to_vec();
        all.push(batch);
        let row = EpisodeMeta {
            episode_index: at.episode_index,
            tasks: vec![task.to_string()],
            length: frames.len() as i64,
            data_chunk: data_file.chunk,
            data_file: data_file.file,
            dataset_from_index: at.first_index,
            dataset_to_index: at.first_index + frames.len() as i64,
            meta_chunk: self.meta_file.chunk,
            meta_file: self.meta_file.file,
            stats: stats.clone(),
            videos: video_rows,
            source: source.clone(),
        };
        let mut rows = self.session_rows.clone();
        rows.push(row);
        let mut new_stats = self.stats.clone();
        merge_stats(&mut new_stats, &stats);
        let mixed = self
            .mixtures
            .values()
            .next()
            .map_or(0, QuantileMixture::len);
        push_mixtures(&mut self.mixtures, &stats);
        refresh_quantiles(&mut new_stats, &self.mixtures);
        let mut tasks = self.tasks.clone();
        if new_task {
            tasks.push(task.to_string());
        }
        let new_totals = InfoTotals {
            total_episodes: self.totals.total_episodes + 1,
            total_frames: self.totals.total_frames + frames.len() as i64,
            total_tasks: tasks.len() as i64,
        };

        let data_path = layout::data_file(&self.root, data_file);
        let meta_path = layout::episodes_file(&self.root, self.meta_file);
        let mut txn = Txn::default();
        let ffmpeg = videos
            .first()
            .map(|_| self.opts.video.ffmpeg.clone())
            .unwrap_or_default();
        let result = (|| -> Result<()> {
            // Every camera's file is joined at once (one ffmpeg each), then waited for.
            let mut jobs = Vec::new();
            let mut first_err = None;
            for ((key, id, _, _), v) in placements.iter().zip(videos) {
                let dst = layout::video_file(&self.root, key, *id);
                let step = (|| -> Result<Option<ConcatJob>> {
                    create_dir_all(dst.parent().unwrap_or(&self.root))?;
                    let existed = dst.exists();
                    txn.replace(&dst)?;
                    if existed {
                        Ok(Some(ConcatJob::spawn(
                            &ffmpeg,
                            &backup_path(&dst),
                            &v.path,
                            &dst,
                        )?))
                    } else {
                        // The episode's file becomes the video file (same file system).
                        std::fs::rename(&v.path, &dst)
                            .or_else(|_| std::fs::copy(&v.path, &dst).map(|_| ()))
                            .map_err(|e| RecordError::io("move video", &dst, e))?;
                        Ok(None)
                    }
                })();
                match step {
                    Ok(Some(j)) => jobs.push(j),
                    Ok(None) => {}
                    Err(e) => {
                        first_err = Some(e);
                        break;
                    }
                }
            }
            for j in jobs {
                if let Err(e) = j.wait() {
                    first_err.get_or_insert(e);
                }
            }
            if let Some(e) = first_err {
                return Err(e);
            }
            if new_task {
                let p = layout::tasks_path(&self.root);
                txn.replace(&p)?;
                parquet_io::write_tasks(&p, &self.opts.budget, &tasks)?;
            }
            create_dir_all(data_path.parent().unwrap_or(&self.root))?;
            txn.replace(&data_path)?;
            parquet_io::write_batches(&data_path, &self.opts.budget, &self.schema, &all)?;
            create_dir_all(meta_path.parent().unwrap_or(&self.root))?;
            txn.replace(&meta_path)?;
            parquet_io::write_episodes(&meta_path, &self.opts.budget, &rows)?;
            let sp = layout::stats_path(&self.root);
            txn.replace(&sp)?;
            let saved = std::mem::replace(&mut self.stats, new_stats.clone());
            let r = write_bytes_atomic(&sp, &self.opts.budget, &self.stats_bytes());
            self.stats = saved;
            r?;
            let ip = layout::info_path(&self.root);
            txn.replace(&ip)?;
            let saved = std::mem::replace(&mut self.totals, new_totals.clone());
            let saved_prov = self.provenance.clone();
            self.provenance.add(source);
            let r = write_bytes_atomic(&ip, &self.opts.budget, &self.info_bytes());
            self.totals = saved;
            self.provenance = saved_prov;
            r
        })();
        if let Err(e) = result {
            txn.rollback();
            for m in self.mixtures.values_mut() {
                m.truncate(mixed);
            }
            return Err(e);
        }
        txn.commit(&meta_path);
        for v in videos {
            let _ = std::fs::remove_file(&v.path);
        }
        for (key, id, end, _) in placements {
            self.video_pos.insert(key, (id, end));
        }

        if data_file != self.data_file {
            self.data_batches.clear();
            self.data_bytes = 0;
            self.data_file = data_file;
        }
        if let Some(b) = all.pop() {
            self.data_batches.push(b);
        }
        self.data_bytes += bytes;
        self.session_rows = rows;
        self.provenance.add(source);
        self.stats = new_stats;
        self.tasks = tasks;
        self.totals = new_totals;
        Ok(Some(SavedEpisode {
            episode_index: at.episode_index,
            frames: frames.len() as i64,
            task_index,
            save_time: t0.elapsed(),
        }))
    }
}

fn merge_stats(into: &mut BTreeMap<String, FeatureStats>, add: &BTreeMap<String, FeatureStats>) {
    for (k, s) in add {
        let merged = match into.get(k) {
            Some(prev) => prev.merge(s),
            None => s.clone(),
        };
        into.insert(k.clone(), merged);
    }
}

/// Adds one episode's quantile summaries to the per-feature mixtures.
fn push_mixtures(
    into: &mut BTreeMap<String, QuantileMixture>,
    add: &BTreeMap<String, FeatureStats>,
) {
    let episodes = into.values().next().map_or(0, QuantileMixture::len);
    for (k, s) in add {
        let m = into.entry(k.clone()).or_insert_with(|| {
            // A feature first seen now: earlier episodes had no summary of it.
            let mut m = QuantileMixture::new(s.mean.len());
            for _ in 0..episodes {
                m.push(0, &[], &[], None);
            }
            m
        });
        m.push(s.count, &s.min, &s.max, s.quantiles.as_ref());
    }
}

/// Sets every feature's dataset-wide quantiles from its mixture (none where an episode lacks
/// them).
fn refresh_quantiles(
    stats: &mut BTreeMap<String, FeatureStats>,
    mixtures: &BTreeMap<String, QuantileMixture>,
) {
    for (k, s) in stats.iter_mut() {
        s.quantiles = mixtures.get(k).and_then(QuantileMixture::quantiles);
    }
}
