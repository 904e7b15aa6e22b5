//! `unibidex vr`.

use clap::Subcommand;

/// VR subcommands.
#[derive(Debug, Subcommand)]
pub enum VrCmd {
    /// Send a vibration to a connected controller.
    Buzz,
}

/// Runs a VR subcommand.
pub fn run(_cmd: VrCmd) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex vr` is not available yet")
}
