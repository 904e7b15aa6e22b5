//! Arrow schema and record batches of the `data/` parquet files.

use super::frames::EpisodeFrames;
use crate::error::Result;
use crate::features::{DEFAULT_FEATURES, DType, FeatureSet};
use crate::stats::FeatureStats;
use arrow_array::{ArrayRef, FixedSizeListArray, Float32Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use std::collections::BTreeMap;
use std::sync::Arc;

fn item(dtype: DType) -> Arc<Field> {
    Arc::new(Field::new("item", arrow_type(dtype), true))
}

fn arrow_type(dtype: DType) -> DataType {
    match dtype {
        DType::F32 => DataType::Float32,
        DType::I64 => DataType::Int64,
    }
}

/// The Arrow schema of the data files: every feature as a fixed-size list of its dim (a plain
/// column when the dim is 1, as LeRobot stores shape-`[1]` features), then the bookkeeping
/// columns.
pub fn data_schema(features: &FeatureSet) -> SchemaRef {
    let mut fields: Vec<Field> = features
        .features
        .iter()
        .map(|f| {
            if f.dim() == 1 {
                Field::new(f.key, arrow_type(f.dtype), true)
            } else {
                Field::new(
                    f.key,
                    DataType::FixedSizeList(item(f.dtype), f.dim() as i32),
                    true,
                )
            }
        })
        .collect();
    for (key, dtype) in DEFAULT_FEATURES {
        fields.push(Field::new(key, arrow_type(dtype), true));
    }
    Arc::new(Schema::new(fields))
}

fn column(dtype: DType, dim: usize, values: &[f64]) -> Result<ArrayRef> {
    let flat: ArrayRef = match dtype {
        DType::F32 => Arc::new(Float32Array::from(
            values.iter().map(|&v| v as f32).collect::<Vec<_>>(),
        )),
        DType::I64 => Arc::new(Int64Array::from(
            values.iter().map(|&v| v as i64).collect::<Vec<_>>(),
        )),
    };
    if dim == 1 {
        return Ok(flat);
    }
    Ok(Arc::new(FixedSizeListArray::try_new(
        item(dtype),
        dim as i32,
        flat,
        None,
    )?))
}

/// Where an episode goes in the dataset.
#[derive(Debug, Clone, Copy)]
pub struct EpisodePlacement {
    /// The episode's index.
    pub episode_index: i64,
    /// The global index of its first frame.
    pub first_index: i64,
    /// Its task's index.
    pub task_index: i64,
    /// Frames per second.
    pub fps: u32,
}

/// Builds an episode's record batch and the stats of every column.
pub fn episode_batch(
    features: &FeatureSet,
    schema: &SchemaRef,
    frames: &EpisodeFrames,
    at: EpisodePlacement,
) -> Result<(RecordBatch, BTreeMap<String, FeatureStats>)> {
    let n = frames.len();
    let mut cols: Vec<ArrayRef> = Vec::with_capacity(features.features.len() + 5);
    let mut stats = BTreeMap::new();
    for (i, f) in features.features.iter().enumerate() {
        let values = frames.column(i);
        cols.push(column(f.dtype, f.dim(), values)?);
        stats.insert(f.key.to_string(), FeatureStats::compute(values, f.dim()));
    }
    let fps = f64::from(at.fps.max(1));
    let ts: Vec<f64> = (0..n).map(|k| f64::from((k as f64 / fps) as f32)).collect();
    let frame_index: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let episode_index = vec![at.episode_index as f64; n];
    let index: Vec<f64> = (0..n).map(|k| (at.first_index + k as i64) as f64).collect();
    let task_index = vec![at.task_index as f64; n];
    for ((key, dtype), values) in
        DEFAULT_FEATURES
            .iter()
            .zip([&ts, &frame_index, &episode_index, &index, &task_index])
    {
        cols.push(column(*dtype, 1, values)?);
        stats.insert(key.to_string(), FeatureStats::compute(values, 1));
    }
    Ok((RecordBatch::try_new(schema.clone(), cols)?, stats))
}
