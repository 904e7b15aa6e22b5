//! The frames of one episode, held column by column until the episode is saved.

use crate::features::{DType, FeatureSet};
use unibidex_core::CycleRecord;

/// An episode's frames: one row-major `[frames × dim]` buffer per feature, holding the values
/// exactly as they will be stored (already rounded to `f32` / integers).
#[derive(Debug, Clone)]
pub struct EpisodeFrames {
    dtypes: Vec<DType>,
    dims: Vec<usize>,
    values: Vec<Vec<f64>>,
    scratch: Vec<f64>,
    frames: usize,
}

impl EpisodeFrames {
    /// An empty buffer for `features`.
    pub fn new(features: &FeatureSet) -> Self {
        Self {
            dtypes: features.features.iter().map(|f| f.dtype).collect(),
            dims: features.features.iter().map(|f| f.dim()).collect(),
            values: features.features.iter().map(|_| Vec::new()).collect(),
            scratch: vec![0.0; features.features.iter().map(|f| f.dim()).max().unwrap_or(1)],
            frames: 0,
        }
    }

    /// Appends one frame read from `rec`.
    pub fn push(&mut self, features: &FeatureSet, rec: &CycleRecord) {
        for (i, f) in features.features.iter().enumerate() {
            let Some(out) = self.scratch.get_mut(..f.dim()) else {
                continue;
            };
            out.fill(0.0);
            (f.extract)(rec, out);
            let col = &mut self.values[i];
            match self.dtypes[i] {
                DType::F32 => col.extend(out.iter().map(|&v| f64::from(v as f32))),
                DType::I64 => col.extend(out.iter().map(|&v| to_i64(v) as f64)),
            }
        }
        self.frames += 1;
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames
    }

    /// `true` when no frame was recorded.
    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }

    /// The stored values of feature `i` (row-major `[frames × dim]`).
    pub fn column(&self, i: usize) -> &[f64] {
        self.values.get(i).map_or(&[], |v| v.as_slice())
    }

    /// The dim of feature `i`.
    pub fn dim(&self, i: usize) -> usize {
        self.dims.get(i).copied().unwrap_or(1)
    }

    /// Replaces the values of feature `i` (row-major `[frames × dim]`, already rounded), e.g. the
    /// per-row camera columns, which come from the video tracks rather than the cycle records.
    pub fn set_column(&mut self, i: usize, values: Vec<f64>) {
        if let Some(c) = self.values.get_mut(i) {
            *c = values;
        }
    }

    /// Drops every frame, keeping the allocations.
    pub fn clear(&mut self) {
        for v in &mut self.values {
            v.clear();
        }
        self.frames = 0;
    }
}

/// Saturating, NaN-safe conversion to an integer value.
pub fn to_i64(v: f64) -> i64 {
    if v.is_nan() { 0 } else { v.round() as i64 }
}
