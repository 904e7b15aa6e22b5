//! LeRobot v3.0 datasets.
//!
//! Layout written (the LeRobot v3.0 rules):
//!
//! ```text
//! meta/info.json                          codebase_version "v3.0", fps, features, path templates
//! meta/stats.json                         min/max/mean/std/count per feature over all episodes
//! meta/tasks.parquet                      task strings (pandas index `task`) → task_index
//! meta/episodes/chunk-000/file-000.parquet  one row per episode: length, tasks,
//!                                         dataset_from_index/to_index, data/chunk_index,
//!                                         data/file_index, meta/episodes/…, stats/<feature>/<stat>
//! data/chunk-000/file-000.parquet         frames of many episodes, in order
//! videos/<key>/chunk-000/file-000.mp4     one per camera (`observation.images.<name>`): the
//!                                         frames of many episodes, one per row, joined by
//!                                         stream copy; the episodes metadata places each
//!                                         episode with videos/<key>/{chunk_index, file_index,
//!                                         from_timestamp, to_timestamp}
//! ```
//!
//! Crash safety: every file is replaced atomically (temp file + rename), the files a save replaces
//! form a transaction (`txn::Txn`) that is rolled back on any error, and [`DatasetWriter::open`] restores
//! leftovers of an interrupted save and repairs the data files against the episodes metadata, the
//! source of truth. Each session appends to new data and metadata files, as LeRobot does when it
//! resumes recording, so earlier files are never rewritten.

mod columns;
mod frames;
pub mod layout;
pub mod parquet_io;
mod summary;
mod txn;
mod writer;

pub use columns::data_schema;
pub use frames::EpisodeFrames;
pub use layout::CODEBASE_VERSION;
pub use summary::{DatasetSummary, EpisodeSummary, FeatureSummary, summarize};
pub use writer::{DatasetOptions, DatasetWriter, OpenReport, SavedEpisode};
