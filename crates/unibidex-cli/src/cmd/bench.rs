//! `unibidex bench`.

use clap::Args;

/// Arguments of `unibidex bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {}

/// Runs `unibidex bench`.
pub fn run(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex bench` is not available yet")
}
