//! The recording flags `sim`, `teleop` and `replay` share, declared once.

use clap::Args;
use std::path::PathBuf;

/// Where and how a session is recorded.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Record a LeRobot v3 dataset and an MCAP raw log into this directory. Episodes: one per
    /// motion of the scripted operator; with a device, started, stopped and discarded from its
    /// buttons, from --pedal and (teleop) from the terminal (s / x / d + Enter); a replay keeps
    /// the recorded episodes.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// With --record: what a stop by Ctrl-C (SIGINT), SIGTERM or SIGHUP does with the episode
    /// being recorded.
    #[arg(long, value_enum, default_value = "save")]
    pub on_interrupt: super::common::OnInterrupt,
    /// With --record: drop an episode the session ends inside (at --duration, at the end of the
    /// input, or by a signal) instead of saving it marked as cut off.
    #[arg(long)]
    pub drop_partial: bool,
}

/// How episodes of a live session are named and controlled.
#[derive(Debug, Clone, Args)]
pub struct EpisodeArgs {
    /// Task string of episodes started from the device's buttons, the pedal or the terminal.
    #[arg(long, default_value = "bimanual teleoperation")]
    pub task: String,
    /// With --record: a USB foot pedal (or a file or FIFO of Linux input events) that starts,
    /// stops and discards episodes, e.g. /dev/input/by-id/usb-…-event-kbd. Default keys of a
    /// 3-pedal switch: left (KEY_A) discard, middle (KEY_B) start/stop, right (KEY_C) save and
    /// start the next; change them in the config's [pedal] table.
    #[arg(long, value_name = "PATH")]
    pub pedal: Option<PathBuf>,
}
