//! `unibidex sim`.

use clap::Args;

/// Arguments of `unibidex sim`.
#[derive(Debug, Args)]
pub struct SimArgs {}

/// Runs `unibidex sim`.
pub fn run(_args: SimArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex sim` is not available yet")
}
