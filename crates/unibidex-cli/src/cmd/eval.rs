//! `unibidex eval`.

use clap::Args;

/// Arguments of `unibidex eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {}

/// Runs `unibidex eval`.
pub fn run(_args: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex eval` is not available yet")
}
