//! `unibidex calibrate`.

use clap::Args;

/// Arguments of `unibidex calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {}

/// Runs `unibidex calibrate`.
pub fn run(_args: CalibrateArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex calibrate` is not available yet")
}
