//! A read-only description of a dataset, for `unibidex dataset info`.

use super::layout::{self, FileId};
use super::parquet_io;
use crate::error::Result;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// One feature as `meta/info.json` declares it.
#[derive(Debug, Clone, Serialize)]
pub struct FeatureSummary {
    /// Column name.
    pub key: String,
    /// dtype name.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<u64>,
}

/// One episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeSummary {
    /// Index.
    pub episode_index: i64,
    /// Frames.
    pub length: i64,
    /// Duration, s.
    pub duration_s: f64,
    /// Tasks.
    pub tasks: Vec<String>,
    /// Data file, relative to the root.
    pub data_file: String,
    /// The controller that recorded it (`unibidex/controller`).
    pub controller: Option<String>,
    /// The input modality (`unibidex/modality`).
    pub modality: Option<String>,
    /// The software version that recorded it (`unibidex/version`).
    pub version: Option<String>,
    /// The raw log it came from (`unibidex/source_log`).
    pub source_log: Option<String>,
    /// The tick of its start event in that log (`unibidex/source_start_tick`).
    pub source_start_tick: Option<i64>,
    /// The recording ended inside it (`unibidex/cut_off`).
    pub cut_off: Option<bool>,
}

/// The whole dataset.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    /// `codebase_version`.
    pub codebase_version: String,
    /// `robot_type`.
    pub robot_type: String,
    /// Frames per second.
    pub fps: u64,
    /// Episodes.
    pub total_episodes: i64,
    /// Frames.
    pub total_frames: i64,
    /// Tasks, by index.
    pub tasks: Vec<String>,
    /// Features.
    pub features: Vec<FeatureSummary>,
    /// Episodes.
    pub episodes: Vec<EpisodeSummary>,
    /// Data files and their row counts.
    pub data_files: Vec<(String, u64)>,
    /// The `unibidex` key of `meta/info.json`: the writing version, the recording versions,
    /// controllers and modalities, the number of cut-off episodes (absent in datasets written
    /// before it existed).
    pub unibidex: Option<Value>,
}

/// Reads a dataset's metadata without modifying anything.
pub fn summarize(root: &Path) -> Result<DatasetSummary> {
    let info = layout::read_info(root)?;
    let s = |k: &str| {
        info.get(k)
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string()
    };
    let fps = info.get("fps").and_then(Value::as_u64).unwrap_or(0);
    let features = info
        .get("features")
        .and_then(Value::as_object)
        .map(|m| {
            m.iter()
                .map(|(k, v)| FeatureSummary {
                    key: k.clone(),
                    dtype: v.get("dtype").and_then(Value::as_str).unwrap_or("").into(),
                    shape: v
                        .get("shape")
                        .and_then(Value::as_array)
                        .map(|a| a.iter().filter_map(Value::as_u64).collect())
                        .unwrap_or_default(),
                })
                .collect()
        })
        .unwrap_or_default();
    let tp = layout::tasks_path(root);
    let tasks = if tp.exists() {
        parquet_io::read_tasks(&tp)?
    } else {
        Vec::new()
    };
    let mut episodes = Vec::new();
    for id in layout::list_files(root, "meta/episodes")? {
        for r in parquet_io::read_episodes(&layout::episodes_file(root, id))? {
            let rel = layout::data_file(
                Path::new(""),
                FileId {
                    chunk: r.data_chunk,
                    file: r.data_file,
                },
            );
            episodes.push(EpisodeSummary {
                episode_index: r.episode_index,
                length: r.length,
                duration_s: if fps > 0 {
                    r.length as f64 / fps as f64
                } else {
                    0.0
                },
                tasks: r.tasks,
                data_file: rel.display().to_string(),
                controller: r.source.controller,
                modality: r.source.modality,
                version: r.source.version,
                source_log: r.source.source_log,
                source_start_tick: r.source.source_start_tick,
                cut_off: r.source.cut_off,
            });
        }
    }
    episodes.sort_by_key(|e| e.episode_index);
    let mut data_files = Vec::new();
    for id in layout::list_files(root, "data")? {
        let p = layout::data_file(root, id);
        let rel = layout::data_file(Path::new(""), id);
        data_files.push((rel.display().to_string(), parquet_io::num_rows(&p)?));
    }
    Ok(DatasetSummary {
        codebase_version: s("codebase_version"),
        robot_type: s("robot_type"),
        fps,
        total_episodes: info
            .get("total_episodes")
            .and_then(Value::as_i64)
            .unwrap_or(0),
        total_frames: info
            .get("total_frames")
            .and_then(Value::as_i64)
            .unwrap_or(0),
        tasks,
        features,
        episodes,
        data_files,
        unibidex: info.get("unibidex").cloned(),
    })
}
