//! `unibidex replay` and `unibidex dataset`.

use clap::{Args, Subcommand};

/// Arguments of `unibidex replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {}

/// Dataset subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCmd {
    /// Describe a dataset.
    Info,
}

/// Runs `unibidex replay`.
pub fn run_replay(_args: ReplayArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex replay` is not available yet")
}

/// Runs a dataset subcommand.
pub fn run_dataset(_cmd: DatasetCmd) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex dataset` is not available yet")
}
