//! `unibidex leader` and `unibidex dxl-emulator`.

use clap::{Args, Subcommand};

/// Leader-arm subcommands.
#[derive(Debug, Subcommand)]
pub enum LeaderCmd {
    /// Find servos on a port.
    Scan,
}

/// Arguments of `unibidex dxl-emulator`.
#[derive(Debug, Args)]
pub struct DxlEmulatorArgs {}

/// Runs a leader subcommand.
pub fn run(_cmd: LeaderCmd) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex leader` is not available yet")
}

/// Runs the Dynamixel bus emulator.
pub fn run_emulator(_args: DxlEmulatorArgs) -> anyhow::Result<()> {
    anyhow::bail!("`unibidex dxl-emulator` is not available yet")
}
