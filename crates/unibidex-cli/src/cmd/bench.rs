//! `unibidex bench`: the full bimanual control step per controller, median and p99; `unibidex
//! bench loop`: the loop's tick lateness against the machine's floor ([`super::bench_loop`]);
//! `unibidex bench latency`: the whole chain ([`super::bench_latency`]).

use clap::{Args, Subcommand};
use unibidex_core::Modality;
use unibidex_pipeline::ControllerKind;
use unibidex_runtime::bench::{StepTiming, record_ticks, time_steps, timer_overhead_ns};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_station::{FileConfig, build_pipeline, scripted_operator};

/// What `unibidex bench` measures besides the control step.
#[derive(Debug, Subcommand)]
pub enum BenchCmd {
    /// Tick lateness of the real-time loop against a bare `clock_nanosleep` loop (the machine's
    /// floor), taking turns in the same run.
    Loop(super::bench_loop::LoopArgs),
    /// The whole chain, an input frame to its command's bytes at an emulated xArm, against the
    /// machine's floor in the same run.
    Latency(super::bench_latency::LatencyArgs),
}

/// Arguments of `unibidex bench`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    /// Another benchmark than the control step.
    #[command(subcommand)]
    pub what: Option<BenchCmd>,
    /// Print `{"controllers": {name: {median_ns, p99_ns}}}`.
    #[arg(long)]
    pub json: bool,
    /// Config file.
    #[command(flatten)]
    pub config: super::session_args::ConfigArg,
    /// Recorded ticks per controller.
    #[arg(long, default_value_t = 5000, value_parser = super::settings::int_in::<usize>(1, 10_000_000, "ticks"))]
    pub ticks: usize,
    /// Timed passes over the recorded ticks.
    #[arg(long, default_value_t = 4, value_parser = super::settings::int_in::<usize>(1, 1000, ""))]
    pub rounds: usize,
    /// Time only this controller (repeatable; default: all three, and unibidex on leader input).
    /// Useful under a profiler.
    #[arg(long, value_parser = super::sim::parse_controller)]
    pub controller: Vec<ControllerKind>,
}

/// Times `kind` on recorded ticks of the scripted operator in `modality`.
fn time_controller(
    cfg: &FileConfig,
    args: &BenchArgs,
    kind: ControllerKind,
    modality: Modality,
) -> anyhow::Result<StepTiming> {
    let op = scripted_operator(cfg, modality, 1, 1)?;
    let cell = KinematicCell::new(cfg.follower_model(), cfg.home())?;
    let ticks = record_ticks(
        build_pipeline(cfg, kind, modality)?,
        Box::new(op),
        cell,
        args.ticks,
    );
    let p = build_pipeline(cfg, kind, modality)?;
    Ok(time_steps(&p, &ticks, args.rounds))
}

/// Runs `unibidex bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        Some(BenchCmd::Loop(a)) => return super::bench_loop::run(a),
        Some(BenchCmd::Latency(a)) => return super::bench_latency::run(a),
        None => {}
    }
    let cfg = args.config.load()?;
    let mut out = serde_json::Map::new();
    let overhead = timer_overhead_ns();
    let selected = |k: ControllerKind| args.controller.is_empty() || args.controller.contains(&k);
    for kind in ControllerKind::ALL {
        if !selected(kind) {
            continue;
        }
        // Each controller gets the input of its own modality, as in the paper (naive-lf is a
        // leader-arm law; the others are timed on VR input, where Eq. (1) has no joint term).
        let modality = if kind == ControllerKind::NaiveLf {
            Modality::Lf
        } else {
            Modality::Vr
        };
        let t = time_controller(&cfg, &args, kind, modality)?;
        if !args.json {
            println!(
                "{:<10} median {:>7.0} ns   p99 {:>7.0} ns   ({} steps, both arms; whole tick \
                 median {:.0} ns, p99 {:.0} ns)",
                kind.name(),
                t.median_ns,
                t.p99_ns,
                t.steps,
                t.tick_median_ns,
                t.tick_p99_ns
            );
        }
        out.insert(kind.name().into(), serde_json::to_value(t)?);
    }
    // The joint-matching term costs a second factorisation: time unibidex on leader input too.
    let lf = if selected(ControllerKind::Unibidex) {
        Some(time_controller(
            &cfg,
            &args,
            ControllerKind::Unibidex,
            Modality::Lf,
        )?)
    } else {
        None
    };
    if args.json {
        let mut v = serde_json::json!({ "controllers": out, "timer_overhead_ns": overhead });
        if let Some(lf) = lf {
            v["unibidex_lf"] = serde_json::to_value(lf)?;
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        if let Some(lf) = lf {
            println!(
                "{:<10} median {:>7.0} ns   p99 {:>7.0} ns   (unibidex on leader input)",
                "", lf.median_ns, lf.p99_ns
            );
        }
        println!("timer overhead included in each figure: ~{overhead:.0} ns");
    }
    Ok(())
}
