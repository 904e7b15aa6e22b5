//! Paths and the `meta/info.json` document of a LeRobot v3.0 dataset.

use crate::error::{RecordError, Result};
use crate::features::FeatureSet;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The LeRobot dataset format version this crate writes.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Maximum files per chunk directory.
pub const CHUNKS_SIZE: i64 = 1000;
/// Maximum size of a data file, MB (a LeRobot reader setting; our files stay below it).
pub const DATA_FILES_SIZE_IN_MB: i64 = 100;
/// Maximum size of a video file, MB: an episode that would take a file past it starts the next
/// file (LeRobot's default).
pub const VIDEO_FILES_SIZE_IN_MB: i64 = 200;
/// Template of data file paths.
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Template of video file paths.
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// A (chunk, file) pair naming one file of a chunked directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct FileId {
    /// Chunk index.
    pub chunk: i64,
    /// File index within the chunk.
    pub file: i64,
}

impl FileId {
    /// The next file, moving to the next chunk after [`CHUNKS_SIZE`] files.
    pub fn next(self) -> Self {
        if self.file >= CHUNKS_SIZE - 1 {
            Self {
                chunk: self.chunk + 1,
                file: 0,
            }
        } else {
            Self {
                chunk: self.chunk,
                file: self.file + 1,
            }
        }
    }

    fn rel(self, dir: &str) -> String {
        format!(
            "{dir}/chunk-{:03}/file-{:03}.parquet",
            self.chunk, self.file
        )
    }
}

/// `root/data/chunk-XXX/file-YYY.parquet`.
pub fn data_file(root: &Path, id: FileId) -> PathBuf {
    root.join(id.rel("data"))
}

/// `root/meta/episodes/chunk-XXX/file-YYY.parquet`.
pub fn episodes_file(root: &Path, id: FileId) -> PathBuf {
    root.join(id.rel("meta/episodes"))
}

/// `root/videos/<key>/chunk-XXX/file-YYY.mp4`.
pub fn video_file(root: &Path, key: &str, id: FileId) -> PathBuf {
    root.join(format!(
        "videos/{key}/chunk-{:03}/file-{:03}.mp4",
        id.chunk, id.file
    ))
}

/// `root/meta/info.json`.
pub fn info_path(root: &Path) -> PathBuf {
    root.join("meta/info.json")
}

/// `root/meta/stats.json`.
pub fn stats_path(root: &Path) -> PathBuf {
    root.join("meta/stats.json")
}

/// `root/meta/tasks.parquet`.
pub fn tasks_path(root: &Path) -> PathBuf {
    root.join("meta/tasks.parquet")
}

/// Lists `root/<dir>/chunk-*/file-*.parquet` as file ids, sorted.
pub fn list_files(root: &Path, dir: &str) -> Result<Vec<FileId>> {
    let base = root.join(dir);
    let mut out = Vec::new();
    let Ok(chunks) = std::fs::read_dir(&base) else {
        return Ok(out);
    };
    for chunk in chunks.flatten() {
        let name = chunk.file_name().to_string_lossy().into_owned();
        let Some(c) = name
            .strip_prefix("chunk-")
            .and_then(|s| s.parse::<i64>().ok())
        else {
            continue;
        };
        let files = std::fs::read_dir(chunk.path())
            .map_err(|e| RecordError::io("list", chunk.path(), e))?;
        for f in files.flatten() {
            let n = f.file_name().to_string_lossy().into_owned();
            if let Some(i) = n
                .strip_prefix("file-")
                .and_then(|s| s.strip_suffix(".parquet"))
                .and_then(|s| s.parse::<i64>().ok())
            {
                out.push(FileId { chunk: c, file: i });
            }
        }
    }
    out.sort();
    Ok(out)
}

/// What `meta/info.json` records besides the features.
#[derive(Debug, Clone, PartialEq)]
pub struct InfoTotals {
    /// Episodes in the dataset.
    pub total_episodes: i64,
    /// Frames in the dataset.
    pub total_frames: i64,
    /// Distinct tasks.
    pub total_tasks: i64,
}

/// Builds `meta/info.json`.
pub fn info_json(features: &FeatureSet, fps: u32, robot_type: &str, t: &InfoTotals) -> Value {
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": t.total_episodes,
        "total_frames": t.total_frames,
        "total_tasks": t.total_tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": fps,
        "splits": {"train": format!("0:{}", t.total_episodes)},
        "data_path": DATA_PATH,
        "video_path": if features.videos.is_empty() { Value::Null } else { json!(VIDEO_PATH) },
        "features": features.info_json(fps),
    })
}

/// Reads and parses `meta/info.json`.
pub fn read_info(root: &Path) -> Result<Value> {
    let p = info_path(root);
    let text = std::fs::read_to_string(&p).map_err(|e| RecordError::io("read", &p, e))?;
    serde_json::from_str(&text).map_err(|e| RecordError::Malformed {
        path: p,
        detail: e.to_string(),
    })
}

/// Checks that an existing dataset's info is compatible with appending `features` at `fps`.
pub fn check_compatible(root: &Path, info: &Value, features: &FeatureSet, fps: u32) -> Result<()> {
    let found = info
        .get("codebase_version")
        .and_then(Value::as_str)
        .unwrap_or("<missing>");
    if found != CODEBASE_VERSION {
        return Err(RecordError::VersionMismatch {
            path: root.to_path_buf(),
            found: found.to_string(),
            expected: CODEBASE_VERSION,
        });
    }
    let found_fps = info.get("fps").and_then(Value::as_u64);
    if found_fps != Some(u64::from(fps)) {
        return Err(RecordError::FeatureMismatch {
            path: root.to_path_buf(),
            what: "fps",
            detail: match found_fps {
                Some(f) => format!("the dataset is {f} fps, the recorder {fps} fps"),
                None => format!("the dataset names no fps, the recorder {fps} fps"),
            },
        });
    }
    let want = features.info_json(fps);
    let have = info.get("features").cloned().unwrap_or(Value::Null);
    if have != want {
        let (Some(h), Some(w)) = (have.as_object(), want.as_object()) else {
            return Err(RecordError::FeatureMismatch {
                path: root.to_path_buf(),
                what: "feature set",
                detail: "no `features` object".into(),
            });
        };
        let mut diffs = Vec::new();
        for k in w.keys() {
            match h.get(k) {
                None => diffs.push(format!("missing {k}")),
                Some(v) if v != &w[k] => diffs.push(format!("{k} differs")),
                _ => {}
            }
        }
        for k in h.keys().filter(|k| !w.contains_key(*k)) {
            diffs.push(format!("extra {k}"));
        }
        return Err(RecordError::FeatureMismatch {
            path: root.to_path_buf(),
            what: "feature set",
            detail: diffs.join(", "),
        });
    }
    Ok(())
}

/// The video features `meta/info.json` declares (camera name, size, codec), in key order.
pub fn video_features(info: &Value) -> Vec<crate::features::VideoFeature> {
    let Some(f) = info.get("features").and_then(Value::as_object) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (key, v) in f {
        if v.get("dtype").and_then(Value::as_str) != Some("video") {
            continue;
        }
        let Some(name) = key.strip_prefix("observation.images.") else {
            continue;
        };
        let i = &v["info"];
        let dim = |k: &str| i.get(k).and_then(Value::as_u64).unwrap_or(0) as u32;
        let codec = i
            .get("video.codec")
            .and_then(Value::as_str)
            .and_then(crate::video::VideoCodec::from_name)
            .unwrap_or(crate::video::VideoCodec::H264);
        out.push(crate::features::VideoFeature::new(
            name,
            dim("video.width"),
            dim("video.height"),
            codec,
        ));
    }
    out
}
