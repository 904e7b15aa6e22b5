//! `unibidex teleop`.

use clap::Args;

/// Arguments of `unibidex teleop`.
#[derive(Debug, Args)]
pub struct TeleopArgs {}

/// Runs `unibidex teleop`.
pub fn run(_args: TeleopArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex teleop` is not available yet")
}
