//! `unibidex calibrate`: record a Q_ref file of reference configuration pairs.
//!
//! With the scripted operator (the default, in the simulated cell) a leader-arm script is played
//! and the followers' joint pairs are taken at evenly spaced instants of held postures; with a live
//! device (`--input vr`, `--input leader:…`) the person takes each pair with the device's record
//! button (VR), a foot pedal (`--pedal`, or the config's `[pedal] path`) or the terminal (Enter),
//! until `--pairs` are taken, `q` is typed, or Ctrl-C (see [`super::pair_keys`]). GELLO leader
//! arms have no button: the pedal and the terminal take their pairs. A pair is taken only while
//! both arms are engaged (following the device), so every pair is a pose the person chose.

use super::common::open_input;
use super::pair_keys::{PairCmd, PairKeys};
use super::session_args::{ConfigArg, SeedArg};
use super::sim::{FollowerKind, build_follower};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use unibidex_core::{CycleRecord, Modality};
use unibidex_pipeline::ControllerKind;
use unibidex_pipeline::control::qref_record::{QRefRecordError, QRefRecorder, write_qref};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};
use unibidex_station::{InputSpec, build_pipeline};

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
    /// Config file.
    #[command(flatten)]
    pub config: ConfigArg,
    /// A foot pedal (input device) that takes pairs with a live device: the start/stop and next
    /// pedals take one, the discard pedal takes back the last (default: the config's `[pedal]
    /// path`).
    #[arg(long)]
    pub pedal: Option<PathBuf>,
    /// Random seed.
    #[command(flatten)]
    pub seed: SeedArg,
}

struct Taker {
    at: Vec<(f64, String)>,
    from_buttons: bool,
    /// The pairs, taken through the library's recorder (the same code the evaluation suite's
    /// simulated operator records each task's set with).
    recorder: QRefRecorder,
    /// The terminal and the pedal (live devices only).
    keys: PairKeys,
    /// `q` was typed: the pairs taken so far are the result.
    finished: bool,
}

impl Taker {
    /// Takes a pair at `rec`; one the person asks for (`live`) is refused unless both arms are
    /// engaged.
    fn take(&mut self, rec: &CycleRecord, name: String, live: bool) {
        match self.recorder.take(rec, name, live) {
            Ok(n) if live => eprintln!("pair {n} of {} taken", self.recorder.wanted()),
            Ok(_) => {}
            Err(QRefRecordError::NotEngaged) => eprintln!(
                "not taken: both arms must follow the device (engaged) when a pair is taken"
            ),
            Err(e) => eprintln!("not taken: {e}"),
        }
    }
}

impl CycleObserver for Taker {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        if self.recorder.is_full() {
            unibidex_runtime::stop::request_stop();
            return;
        }
        let t = rec.stamp.as_secs_f64();
        if !self.from_buttons {
            if let Some((when, _)) = self.at.first()
                && t >= *when
            {
                let name = self.at.remove(0).1;
                self.take(rec, name, false);
            }
            return;
        }
        let button = rec.input_fresh && rec.sample.buttons.record_toggle;
        let cmd = if button {
            Some(PairCmd::Take)
        } else {
            self.keys.poll()
        };
        match cmd {
            Some(PairCmd::Take) => {
                let name = format!("pair-{}", self.recorder.len() + 1);
                self.take(rec, name, true);
            }
            Some(PairCmd::Undo) => match self.recorder.undo() {
                Some(p) => eprintln!("{} taken back ({} left)", p.name, self.recorder.len()),
                None => eprintln!("no pair to take back"),
            },
            Some(PairCmd::Finish) => {
                self.finished = true;
                unibidex_runtime::stop::request_stop();
            }
            None => {}
        }
    }
}

/// Runs `unibidex calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.pairs >= 1, "--pairs must be at least 1");
    let mut cfg = args.config.load()?;
    let seed = args.seed.of(&cfg);
    let mut input = open_input(&args.input, &cfg, Modality::Lf, seed)?;
    if matches!(&args.input, InputSpec::Leader(s) if s == "EMULATED") {
        // As in `sim`: the simulated followers start where the emulated leaders' script does.
        cfg.sim.home = super::sim::wait_for_leader_pose(input.device.as_mut())?;
    }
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
    let keys = if from_buttons {
        let pedal = match args.pedal.as_deref().or(cfg.pedal.path.as_deref()) {
            Some(path) => Some(
                unibidex_record::PedalInput::start(path, &cfg.pedal)
                    .with_context(|| format!("opening the pedal {}", path.display()))?,
            ),
            None => None,
        };
        let how = match (&pedal, modality) {
            (Some(_), Modality::Vr) => "the record button, the pedal or Enter",
            (Some(_), _) => "the pedal or Enter",
            (None, Modality::Vr) => "the record button or Enter",
            (None, _) => "Enter",
        };
        eprintln!(
            "bring both arms to each reference posture and take it with {how}: {} pairs \
             (u + Enter takes the last one back, q + Enter finishes early, Ctrl-C stops)",
            args.pairs
        );
        PairKeys::start(true, pedal)
    } else {
        PairKeys::start(false, None)
    };
    let limits = unibidex_pipeline::pipeline::arm_limits(
        pipeline.model(),
        pipeline.config().safety.acceleration_limit,
    )?;
    let mut taker = Taker {
        at,
        from_buttons,
        recorder: QRefRecorder::new(limits, args.pairs),
        keys,
        finished: false,
    };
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
        && taker.recorder.is_empty()
    {
        // The exit status (128 + the signal) says how it ended.
        eprintln!(
            "stopped by {} before any reference pair was taken: {} not written",
            unibidex_runtime::stop::signal_name(sig),
            args.output.display()
        );
        return Ok(());
    }
    // The file must load as a Q_ref set within the joint limits before it is written.
    let file = taker.recorder.finish()?;
    write_qref(&args.output, &file, "`unibidex calibrate`")?;
    println!(
        "wrote {} pairs to {}",
        file.pairs.len(),
        args.output.display()
    );
    if file.pairs.len() < args.pairs {
        let why = match unibidex_runtime::stop::stop_signal() {
            Some(sig) => format!("stopped by {}", unibidex_runtime::stop::signal_name(sig)),
            None if taker.finished => "finished early".to_string(),
            None => "the input ended".to_string(),
        };
        eprintln!(
            "{why}: {} of the {} pairs asked for were taken",
            file.pairs.len(),
            args.pairs
        );
    }
    Ok(())
}
