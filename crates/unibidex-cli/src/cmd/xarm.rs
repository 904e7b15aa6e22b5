//! `unibidex xarm` and `unibidex xarm-emulator`.

use clap::{Args, Subcommand};

/// xArm subcommands.
#[derive(Debug, Subcommand)]
pub enum XarmCmd {
    /// Print state, mode, errors and joints of a controller.
    Status,
}

/// Arguments of `unibidex xarm-emulator`.
#[derive(Debug, Args)]
pub struct EmulatorArgs {}

/// Runs an xArm subcommand.
pub fn run(_cmd: XarmCmd) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex xarm` is not available yet")
}

/// Runs the xArm emulator.
pub fn run_emulator(_args: EmulatorArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex xarm-emulator` is not available yet")
}
