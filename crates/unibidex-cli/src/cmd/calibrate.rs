//! `unibidex calibrate`: record a Q_ref file of reference configuration pairs.
//!
//! With the scripted operator (the default, in the simulated cell) a leader-arm script is played
//! and the followers' joint pairs are taken at evenly spaced instants of held postures; with a live
//! device (`--input vr`, `--input leader:…`) each press of the device's record button takes one
//! pair, until `--pairs` are taken or Ctrl-C.

use super::common::{FileConfig, InputSpec, build_pipeline, open_input};
use super::sim::{FollowerKind, build_follower};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use unibidex_core::{CycleRecord, Modality};
use unibidex_pipeline::{ControllerKind, QRefFile, QRefPair};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};

/// Arguments of `unibidex calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Where to write the Q_ref file (TOML, `[[pair]]` tables).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Input: scripted (a leader-arm script in the simulated cell), vr, or leader:…
    #[arg(long, default_value = "scripted")]
    pub input: InputSpec,
    /// Number of pairs to record (the paper uses 8–12).
    #[arg(long, default_value_t = 10, value_parser = super::settings::int_in::<usize>(1, 1000, ""))]
    pub pairs: usize,
    /// Config file (as for `unibidex sim`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Random seed (default: the config's `sim.seed`, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
}

struct Taker {
    at: Vec<(f64, String)>,
    from_buttons: bool,
    pairs: Vec<QRefPair>,
    want: usize,
}

impl CycleObserver for Taker {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        if self.pairs.len() >= self.want {
            unibidex_runtime::stop::request_stop();
            return;
        }
        let t = rec.stamp.as_secs_f64();
        let take = if self.from_buttons {
            rec.input_fresh
                .then(|| {
                    rec.sample
                        .buttons
                        .record_toggle
                        .then(|| format!("pair-{}", self.pairs.len() + 1))
                })
                .flatten()
        } else {
            match self.at.first() {
                Some((when, _)) if t >= *when => Some(self.at.remove(0).1),
                _ => None,
            }
        };
        if let Some(name) = take {
            tracing::info!(name, "reference pair taken");
            self.pairs.push(QRefPair {
                name,
                left: rec.arms.left.state.q.into(),
                right: rec.arms.right.state.q.into(),
            });
        }
    }
}

/// Runs `unibidex calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.pairs >= 1, "--pairs must be at least 1");
    let cfg = FileConfig::load(args.config.as_deref())?;
    let seed = cfg.seed(args.seed);
    let input = open_input(&args.input, &cfg, Modality::Lf, seed)?;
    let modality = input.device.modality();
    let pipeline = build_pipeline(&cfg, ControllerKind::Unibidex, modality)?;
    let follower = build_follower(FollowerKind::Sim, &cfg, seed)?;
    // Scripted: the middle of each motion is where the leader holds its goal posture; a third of
    // the way is its approach posture.
    let mut at: Vec<(f64, String)> = input
        .schedule
        .iter()
        .flat_map(|(a, b, n)| {
            [
                (a + 0.3 * (b - a), format!("{n}-approach")),
                (a + 0.5 * (b - a), (*n).to_string()),
            ]
        })
        .collect();
    at.truncate(args.pairs);
    let from_buttons = input.schedule.is_empty();
    let mut taker = Taker {
        at,
        from_buttons,
        pairs: vec![],
        want: args.pairs,
    };
    if from_buttons {
        eprintln!(
            "press the record button to take each of the {} reference pairs (Ctrl-C to stop)",
            args.pairs
        );
    }
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    session.run(
        SessionOptions {
            realtime: input.live,
            duration_s: input.duration_s,
        },
        &mut [&mut taker],
        &mut |_| {},
    )?;
    drop(input.keep);
    if let Some(sig) = unibidex_runtime::stop::stop_signal()
        && taker.pairs.is_empty()
    {
        // The exit status (128 + the signal) says how it ended.
        eprintln!(
            "stopped by {} before any reference pair was taken: {} not written",
            unibidex_runtime::stop::signal_name(sig),
            args.output.display()
        );
        return Ok(());
    }
    anyhow::ensure!(!taker.pairs.is_empty(), "no reference pair was taken");
    let file = QRefFile { pairs: taker.pairs };
    // The file must load as a Q_ref set before it is written.
    unibidex_pipeline::QRefSet::from_file(&file)?;
    let text = format!(
        "# Q_ref recorded by `unibidex calibrate` ({} pairs)\n{}",
        file.pairs.len(),
        toml::to_string(&file)?
    );
    std::fs::write(&args.output, text)
        .with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "wrote {} pairs to {}",
        file.pairs.len(),
        args.output.display()
    );
    if let Some(sig) = unibidex_runtime::stop::stop_signal()
        && file.pairs.len() < args.pairs
    {
        eprintln!(
            "stopped by {}: {} of the {} pairs asked for were taken",
            unibidex_runtime::stop::signal_name(sig),
            file.pairs.len(),
            args.pairs
        );
    }
    Ok(())
}
