//! The leader-arm side of `bench latency`: two emulated GELLO leader arms, each on an emulated
//! Dynamixel bus at 4 Mbps with the real wire timing ([`unibidex_dynamixel::LeaderInput::emulated`]:
//! calibrated with the real procedure, then moved by a scripted operator). The bus threads read
//! at most once a millisecond; a sample's origin is the start of the Sync Read that produced it,
//! as the leader input reports it to the session. The start-up engage gate of `teleop` is left
//! out: the emulated follower does not start at the leader's pose.

use super::bench_latency::Rig;
use anyhow::Context;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64};

/// The leader side of the chain.
pub(crate) fn rig(_capacity: usize) -> anyhow::Result<Rig> {
    let leader = unibidex_dynamixel::LeaderInput::emulated(0)
        .context("starting the emulated leader arms")?;
    let haptics = leader.haptics(unibidex_dynamixel::HapticMode::Current);
    Ok(Rig {
        device: Some(Box::new(leader)),
        haptics: Some(Box::new(haptics)),
        frames: None,
        sent: Arc::new(AtomicU64::new(0)),
        stop: Arc::new(AtomicBool::new(false)),
        keep: vec![],
        threads: vec![],
    })
}
