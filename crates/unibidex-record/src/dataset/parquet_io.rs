//! Reading and writing the parquet files of a dataset: data files, `meta/tasks.parquet` and
//! `meta/episodes/…parquet`.

use crate::error::{RecordError, Result};
use crate::provenance::EpisodeSource;
use crate::quantile::QUANTILES;
use crate::stats::FeatureStats;
use crate::storage::{ByteBudget, write_atomic};
use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type};
use arrow_array::{Array, ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

/// The statistics stored per episode, in this order (then the quantiles, [`QUANTILES`], when
/// the episode has them).
pub const STAT_NAMES: [&str; 5] = ["min", "max", "mean", "std", "count"];

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build()
}

/// Writes `batches` (all with `schema`) to `path` atomically, one row group per batch.
pub fn write_batches(
    path: &Path,
    budget: &ByteBudget,
    schema: &SchemaRef,
    batches: &[RecordBatch],
) -> Result<()> {
    write_atomic(path, budget, |w| {
        let mut writer = ArrowWriter::try_new(w, schema.clone(), Some(props()))
            .map_err(|e| RecordError::parquet(path, e))?;
        for b in batches {
            writer.write(b).map_err(|e| RecordError::parquet(path, e))?;
            writer.flush().map_err(|e| RecordError::parquet(path, e))?;
        }
        writer.close().map_err(|e| RecordError::parquet(path, e))?;
        Ok(())
    })
}

/// Reads every batch of a parquet file.
pub fn read_batches(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(|e| RecordError::io("open", path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| RecordError::parquet(path, e))?
        .build()
        .map_err(|e| RecordError::parquet(path, e))?;
    reader
        .map(|b| b.map_err(RecordError::from))
        .collect::<Result<Vec<_>>>()
}

/// Number of rows of a parquet file (read from its footer only).
pub fn num_rows(path: &Path) -> Result<u64> {
    let file = File::open(path).map_err(|e| RecordError::io("open", path, e))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| RecordError::parquet(path, e))?;
    Ok(b.metadata().file_metadata().num_rows().max(0) as u64)
}

/// Writes `meta/tasks.parquet`: a `task_index` column and the task string, with the pandas
/// metadata that makes `pandas.read_parquet` return the task strings as the index named `task`
/// (the frame LeRobot builds and looks tasks up in).
pub fn write_tasks(path: &Path, budget: &ByteBudget, tasks: &[String]) -> Result<()> {
    let pandas = serde_json::json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "unibidex-record", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    });
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    ));
    let idx: ArrayRef = Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64));
    let names: ArrayRef = Arc::new(StringArray::from_iter_values(tasks.iter()));
    let batch = RecordBatch::try_new(schema.clone(), vec![idx, names])?;
    write_batches(path, budget, &schema, &[batch])
}

/// Reads `meta/tasks.parquet` into a list ordered by task index.
pub fn read_tasks(path: &Path) -> Result<Vec<String>> {
    let mut pairs = Vec::new();
    for b in read_batches(path)? {
        let idx = int_col(&b, "task_index", path)?;
        let task = b
            .column_by_name("task")
            .and_then(|c| c.as_string_opt::<i32>())
            .ok_or_else(|| malformed(path, "no string column `task`"))?;
        for i in 0..b.num_rows() {
            pairs.push((idx.value(i), task.value(i).to_string()));
        }
    }
    pairs.sort_by_key(|p| p.0);
    for (i, (idx, _)) in pairs.iter().enumerate() {
        if *idx != i as i64 {
            return Err(malformed(path, "task indices are not 0..n"));
        }
    }
    Ok(pairs.into_iter().map(|p| p.1).collect())
}

/// One row of `meta/episodes/…parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    /// The episode's index.
    pub episode_index: i64,
    /// Its task strings.
    pub tasks: Vec<String>,
    /// Number of frames.
    pub length: i64,
    /// Chunk of the data file holding its frames.
    pub data_chunk: i64,
    /// Index of that data file in its chunk.
    pub data_file: i64,
    /// Global index of its first frame.
    pub dataset_from_index: i64,
    /// One past the global index of its last frame.
    pub dataset_to_index: i64,
    /// Chunk of the episodes-metadata file holding this row.
    pub meta_chunk: i64,
    /// Index of that metadata file.
    pub meta_file: i64,
    /// Stats per feature key.
    pub stats: BTreeMap<String, FeatureStats>,
    /// Where each video feature's frames of this episode are.
    pub videos: BTreeMap<String, VideoPlacement>,
    /// Where it came from and what recorded it (the `unibidex/*` columns).
    pub source: EpisodeSource,
}

/// The per-episode provenance columns, written after the LeRobot columns of every
/// episodes-metadata file (nullable; every file of a dataset has them, as LeRobot loads all
/// files with one schema).
pub mod source_cols {
    /// The controller (string).
    pub const CONTROLLER: &str = "unibidex/controller";
    /// The input modality (string).
    pub const MODALITY: &str = "unibidex/modality";
    /// The software version that recorded the episode (string).
    pub const VERSION: &str = "unibidex/version";
    /// The raw log's id (string).
    pub const SOURCE_LOG: &str = "unibidex/source_log";
    /// The tick of the episode's start event in the raw log (int64).
    pub const SOURCE_START_TICK: &str = "unibidex/source_start_tick";
    /// The recording ended inside the episode (bool).
    pub const CUT_OFF: &str = "unibidex/cut_off";
}

/// `true` when the episodes-metadata file at `path` has the provenance columns.
pub fn has_source_columns(path: &Path) -> Result<bool> {
    let file = File::open(path).map_err(|e| RecordError::io("open", path, e))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| RecordError::parquet(path, e))?;
    Ok(b.schema().field_with_name(source_cols::SOURCE_LOG).is_ok())
}

/// Where one episode's frames of one video feature are: the file and the time span in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoPlacement {
    /// Chunk of the mp4.
    pub chunk: i64,
    /// File index of the mp4 in its chunk.
    pub file: i64,
    /// Time of the episode's first frame in the file, s.
    pub from_timestamp: f64,
    /// `from_timestamp` + the episode's duration, s.
    pub to_timestamp: f64,
}

impl VideoPlacement {
    /// The placement of `frames` frames after `from_frame` frames of a file: both times are
    /// computed from the integer frame counts, never by summing floats.
    pub fn at(chunk: i64, file: i64, from_frame: u64, frames: u64, fps: u32) -> Self {
        let fps = f64::from(fps.max(1));
        Self {
            chunk,
            file,
            from_timestamp: from_frame as f64 / fps,
            to_timestamp: (from_frame + frames) as f64 / fps,
        }
    }

    /// Frames of the file up to the end of this episode.
    pub fn end_frame(&self, fps: u32) -> u64 {
        (self.to_timestamp * f64::from(fps)).round().max(0.0) as u64
    }
}

/// Reads one string column of an [`EpisodeSource`].
type SourceStr = fn(&EpisodeSource) -> Option<&str>;
/// Reads one integer column of a [`VideoPlacement`].
type VideoInt = fn(&VideoPlacement) -> i64;
/// Reads one float column of a [`VideoPlacement`].
type VideoFloat = fn(&VideoPlacement) -> f64;

const INT_COLS: [&str; 8] = [
    "episode_index",
    "length",
    "data/chunk_index",
    "data/file_index",
    "dataset_from_index",
    "dataset_to_index",
    "meta/episodes/chunk_index",
    "meta/episodes/file_index",
];

/// Writes the episodes-metadata file at `path` (all rows at once, atomically).
pub fn write_episodes(path: &Path, budget: &ByteBudget, rows: &[EpisodeMeta]) -> Result<()> {
    let Some(first) = rows.first() else {
        return Ok(());
    };
    let keys: Vec<&String> = first.stats.keys().collect();
    let mut fields = vec![Field::new("episode_index", DataType::Int64, true)];
    let mut cols: Vec<ArrayRef> = vec![Arc::new(Int64Array::from_iter_values(
        rows.iter().map(|r| r.episode_index),
    ))];
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for r in rows {
        for t in &r.tasks {
            tasks.values().append_value(t);
        }
        tasks.append(true);
    }
    let tasks = tasks.finish();
    fields.push(Field::new("tasks", tasks.data_type().clone(), true));
    cols.push(Arc::new(tasks));
    let ints: [fn(&EpisodeMeta) -> i64; 7] = [
        |r| r.length,
        |r| r.data_chunk,
        |r| r.data_file,
        |r| r.dataset_from_index,
        |r| r.dataset_to_index,
        |r| r.meta_chunk,
        |r| r.meta_file,
    ];
    for (name, get) in INT_COLS[1..].iter().zip(ints) {
        fields.push(Field::new(*name, DataType::Int64, true));
        cols.push(Arc::new(Int64Array::from_iter_values(rows.iter().map(get))));
    }
    let video_keys: Vec<&String> = first.videos.keys().collect();
    for key in video_keys {
        let get = |r: &EpisodeMeta| r.videos.get(key).copied();
        let ints: [(&str, VideoInt); 2] =
            [("chunk_index", |v| v.chunk), ("file_index", |v| v.file)];
        for (n, f) in ints {
            fields.push(Field::new(
                format!("videos/{key}/{n}"),
                DataType::Int64,
                true,
            ));
            cols.push(Arc::new(Int64Array::from_iter(
                rows.iter().map(|r| get(r).map(|v| f(&v))),
            )));
        }
        let floats: [(&str, VideoFloat); 2] = [
            ("from_timestamp", |v| v.from_timestamp),
            ("to_timestamp", |v| v.to_timestamp),
        ];
        for (n, f) in floats {
            fields.push(Field::new(
                format!("videos/{key}/{n}"),
                DataType::Float64,
                true,
            ));
            cols.push(Arc::new(arrow_array::Float64Array::from_iter(
                rows.iter().map(|r| get(r).map(|v| f(&v))),
            )));
        }
    }
    for key in keys {
        for stat in STAT_NAMES {
            let name = format!("stats/{key}/{stat}");
            let col: ArrayRef = if stat == "count" {
                let mut b = ListBuilder::new(Int64Builder::new());
                for r in rows {
                    if let Some(s) = r.stats.get(key) {
                        b.values().append_value(s.count as i64);
                    }
                    b.append(true);
                }
                Arc::new(b.finish())
            } else {
                let mut b = ListBuilder::new(Float64Builder::new());
                for r in rows {
                    if let Some(s) = r.stats.get(key) {
                        let v = match stat {
                            "min" => &s.min,
                            "max" => &s.max,
                            "mean" => &s.mean,
                            _ => &s.std,
                        };
                        b.values().append_slice(v);
                    }
                    b.append(true);
                }
                Arc::new(b.finish())
            };
            fields.push(Field::new(name, col.data_type().clone(), true));
            cols.push(col);
        }
        // Quantile columns only when every row has them (a file is written by one session).
        if rows
            .iter()
            .all(|r| r.stats.get(key).is_some_and(|s| s.quantiles.is_some()))
        {
            for (k, (qname, _)) in QUANTILES.iter().enumerate() {
                let mut b = ListBuilder::new(Float64Builder::new());
                for r in rows {
                    if let Some(q) = r.stats.get(key).and_then(|s| s.quantiles.as_ref()) {
                        b.values().append_slice(&q[k]);
                    }
                    b.append(true);
                }
                let col: ArrayRef = Arc::new(b.finish());
                fields.push(Field::new(
                    format!("stats/{key}/{qname}"),
                    col.data_type().clone(),
                    true,
                ));
                cols.push(col);
            }
        }
    }
    let strings: [(&str, SourceStr); 4] = [
        (source_cols::CONTROLLER, |s| s.controller.as_deref()),
        (source_cols::MODALITY, |s| s.modality.as_deref()),
        (source_cols::VERSION, |s| s.version.as_deref()),
        (source_cols::SOURCE_LOG, |s| s.source_log.as_deref()),
    ];
    for (name, get) in strings {
        fields.push(Field::new(name, DataType::Utf8, true));
        cols.push(Arc::new(StringArray::from_iter(
            rows.iter().map(|r| get(&r.source)),
        )));
    }
    fields.push(Field::new(
        source_cols::SOURCE_START_TICK,
        DataType::Int64,
        true,
    ));
    cols.push(Arc::new(Int64Array::from_iter(
        rows.iter().map(|r| r.source.source_start_tick),
    )));
    fields.push(Field::new(source_cols::CUT_OFF, DataType::Boolean, true));
    cols.push(Arc::new(arrow_array::BooleanArray::from_iter(
        rows.iter().map(|r| r.source.cut_off),
    )));
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols)?;
    write_batches(path, budget, &schema, &[batch])
}

/// Reads the provenance columns of row `i` (absent columns and nulls are `None`).
fn read_source(b: &RecordBatch, i: usize) -> EpisodeSource {
    let string = |name: &str| -> Option<String> {
        let c = b.column_by_name(name)?.as_string_opt::<i32>()?;
        c.is_valid(i).then(|| c.value(i).to_string())
    };
    EpisodeSource {
        controller: string(source_cols::CONTROLLER),
        modality: string(source_cols::MODALITY),
        version: string(source_cols::VERSION),
        source_log: string(source_cols::SOURCE_LOG),
        source_start_tick: b
            .column_by_name(source_cols::SOURCE_START_TICK)
            .and_then(|c| c.as_primitive_opt::<Int64Type>())
            .and_then(|c| c.is_valid(i).then(|| c.value(i))),
        cut_off: b
            .column_by_name(source_cols::CUT_OFF)
            .and_then(|c| c.as_boolean_opt())
            .and_then(|c| c.is_valid(i).then(|| c.value(i))),
    }
}

fn malformed(path: &Path, detail: impl Into<String>) -> RecordError {
    RecordError::Malformed {
        path: path.to_path_buf(),
        detail: detail.into(),
    }
}

fn int_col<'a>(b: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a arrow_array::Int64Array> {
    b.column_by_name(name)
        .and_then(|c| c.as_primitive_opt::<Int64Type>())
        .ok_or_else(|| malformed(path, format!("no int64 column `{name}`")))
}

/// Reads an episodes-metadata file.
pub fn read_episodes(path: &Path) -> Result<Vec<EpisodeMeta>> {
    let mut out = Vec::new();
    for b in read_batches(path)? {
        let ints: Vec<&Int64Array> = INT_COLS
            .iter()
            .map(|n| int_col(&b, n, path))
            .collect::<Result<_>>()?;
        let tasks = b
            .column_by_name("tasks")
            .and_then(|c| c.as_list_opt::<i32>())
            .ok_or_else(|| malformed(path, "no list column `tasks`"))?;
        let schema = b.schema();
        let mut stat_keys: Vec<String> = schema
            .fields()
            .iter()
            .filter_map(|f| {
                f.name()
                    .strip_prefix("stats/")
                    .and_then(|s| s.strip_suffix("/count"))
                    .map(str::to_string)
            })
            .collect();
        stat_keys.sort();
        let video_keys: Vec<String> = schema
            .fields()
            .iter()
            .filter_map(|f| {
                f.name()
                    .strip_prefix("videos/")
                    .and_then(|s| s.strip_suffix("/chunk_index"))
                    .map(str::to_string)
            })
            .collect();
        for i in 0..b.num_rows() {
            let t = tasks.value(i);
            let t = t
                .as_string_opt::<i32>()
                .ok_or_else(|| malformed(path, "`tasks` is not a list of strings"))?;
            let mut stats = BTreeMap::new();
            for key in &stat_keys {
                let f = |stat: &str| -> Result<Vec<f64>> {
                    let c = b
                        .column_by_name(&format!("stats/{key}/{stat}"))
                        .and_then(|c| c.as_list_opt::<i32>())
                        .ok_or_else(|| malformed(path, format!("no stats/{key}/{stat}")))?;
                    let v = c.value(i);
                    let v = v
                        .as_primitive_opt::<Float64Type>()
                        .ok_or_else(|| malformed(path, format!("stats/{key}/{stat} not f64")))?;
                    Ok(v.values().to_vec())
                };
                let count = b
                    .column_by_name(&format!("stats/{key}/count"))
                    .and_then(|c| c.as_list_opt::<i32>())
                    .and_then(|c| {
                        let v = c.value(i);
                        v.as_primitive_opt::<Int64Type>()
                            .and_then(|a| (!a.is_empty()).then(|| a.value(0)))
                    })
                    .ok_or_else(|| malformed(path, format!("bad stats/{key}/count")))?;
                let has_q = QUANTILES
                    .iter()
                    .all(|(q, _)| b.column_by_name(&format!("stats/{key}/{q}")).is_some());
                let quantiles = if has_q {
                    let q: Vec<Vec<f64>> =
                        QUANTILES.iter().map(|(q, _)| f(q)).collect::<Result<_>>()?;
                    q.try_into().ok()
                } else {
                    None
                };
                stats.insert(
                    key.clone(),
                    FeatureStats {
                        min: f("min")?,
                        max: f("max")?,
                        mean: f("mean")?,
                        std: f("std")?,
                        count: count.max(0) as u64,
                        quantiles,
                    },
                );
            }
            let mut videos = BTreeMap::new();
            for key in &video_keys {
                let int = |n: &str| -> Result<i64> {
                    let c = int_col(&b, &format!("videos/{key}/{n}"), path)?;
                    Ok(c.value(i))
                };
                let float = |n: &str| -> Result<f64> {
                    b.column_by_name(&format!("videos/{key}/{n}"))
                        .and_then(|c| c.as_primitive_opt::<Float64Type>())
                        .map(|c| c.value(i))
                        .ok_or_else(|| malformed(path, format!("no float64 videos/{key}/{n}")))
                };
                videos.insert(
                    key.clone(),
                    VideoPlacement {
                        chunk: int("chunk_index")?,
                        file: int("file_index")?,
                        from_timestamp: float("from_timestamp")?,
                        to_timestamp: float("to_timestamp")?,
                    },
                );
            }
            out.push(EpisodeMeta {
                source: read_source(&b, i),
                videos,
                episode_index: ints[0].value(i),
                tasks: (0..t.len()).map(|j| t.value(j).to_string()).collect(),
                length: ints[1].value(i),
                data_chunk: ints[2].value(i),
                data_file: ints[3].value(i),
                dataset_from_index: ints[4].value(i),
                dataset_to_index: ints[5].value(i),
                meta_chunk: ints[6].value(i),
                meta_file: ints[7].value(i),
                stats,
            });
        }
    }
    Ok(out)
}
