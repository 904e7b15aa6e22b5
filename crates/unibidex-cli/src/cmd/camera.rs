//! `unibidex camera`: list V4L2 devices, check a configured camera, render a simulated view.

use clap::Subcommand;

/// Camera subcommands.
#[derive(Debug, Subcommand)]
pub enum CameraCmd {
    /// List V4L2 capture devices with their formats, sizes and frame rates.
    List {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a camera subcommand.
pub fn run(cmd: CameraCmd) -> anyhow::Result<()> {
    match cmd {
        CameraCmd::List { .. } => anyhow::bail!("camera list: not implemented yet"),
    }
}
