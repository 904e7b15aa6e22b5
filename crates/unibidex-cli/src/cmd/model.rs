//! `unibidex model`: query the robot model.

use clap::Subcommand;

/// Model subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCmd {
    /// Print joints, limits, masses and frames.
    Info,
}

/// Runs a model subcommand.
pub fn run(_cmd: ModelCmd) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex model` is not available yet")
}
