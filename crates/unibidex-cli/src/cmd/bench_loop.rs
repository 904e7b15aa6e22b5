//! `unibidex bench loop`: the control loop's tick lateness against the machine's floor, measured
//! in the same run.
//!
//! Two loops take turns, in blocks of `--block` seconds, on the same thread and in the same
//! scheduling class (`SCHED_FIFO` where the process may): the floor, a bare `clock_nanosleep`
//! loop that only wakes at absolute deadlines one control period apart, and ours, the real
//! session loop (`Session::run` in real time: scripted operator, full pipeline, simulated cell).
//! Taking turns means both meet the same load. `--load cameras` runs a recording session with
//! the three default simulated cameras and their video encoders in a child process meanwhile (in
//! the normal scheduling class), the heaviest thing the tool does next to a control loop.

use super::common::open_input;
use super::sim::{FollowerKind, build_follower};
use anyhow::Context;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use unibidex_core::Modality;
use unibidex_core::setting::Range;
use unibidex_pipeline::ControllerKind;
use unibidex_runtime::lateness::{Lateness, LatenessQuantiles, floor_loop};
use unibidex_runtime::rt::{
    Scheduling, apply_loop_settings, configured_priority, lower_control_thread,
    prepare_control_thread, raise_control_thread,
};
use unibidex_runtime::{Session, SessionOptions};
use unibidex_station::{FileConfig, InputSpec, build_pipeline};

/// What runs beside the two loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Load {
    /// Nothing (the machine as it is).
    None,
    /// A `unibidex sim --realtime --record` session with the three default simulated cameras
    /// (640×480, 30 fps) and their encoders, in a child process.
    Cameras,
}

/// Arguments of `unibidex bench loop`.
#[derive(Debug, Args)]
pub struct LoopArgs {
    /// Seconds of each loop in all (the run takes twice this).
    #[arg(long, default_value_t = 10.0, value_parser = super::settings::f64_in(Range::closed(1.0, 3600.0).unit("s")))]
    pub seconds: f64,
    /// Seconds of one turn before the other loop's.
    #[arg(long, default_value_t = 1.0, value_parser = super::settings::f64_in(Range::closed(0.1, 60.0).unit("s")))]
    pub block: f64,
    /// What runs meanwhile.
    #[arg(long, value_enum, default_value = "none")]
    pub load: Load,
    /// Config file (as for `unibidex sim`; its control rate sets the period).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object: `{"floor": {…}, "ours": {…}, "p99_ratio", "scheduling", "load"}`.
    #[arg(long)]
    pub json: bool,
}

/// The `--load cameras` child, killed when dropped.
struct LoadProcess {
    child: Child,
    dir: PathBuf,
}

impl LoadProcess {
    fn start(seconds: f64) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("finding the unibidex binary")?;
        let dir = std::env::temp_dir().join(format!("unibidex-bench-loop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let child = Command::new(exe)
            .args(["sim", "--realtime", "--cameras", "all", "--duration"])
            .arg(format!("{seconds:.0}"))
            .arg("--record")
            .arg(dir.join("ds"))
            // Only the measured loops run in the real-time class.
            .env("UNIBIDEX_NO_RT", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting the recording session that loads the machine")?;
        // Let its cameras and encoders start.
        std::thread::sleep(Duration::from_secs(2));
        Ok(Self { child, dir })
    }

    /// Whether it is still running (it should be, all through the measurement).
    fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for LoadProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// One turn of the machine's floor: the bare `clock_nanosleep` loop for `block_s` seconds on
/// this thread, in the control loop's scheduling class (raised for the turn, lowered after).
pub(super) fn floor_turn(period: Duration, block_s: f64, floor: &mut Lateness) {
    prepare_control_thread();
    let raised = raise_control_thread(configured_priority());
    floor_loop(period, Duration::from_secs_f64(block_s), floor);
    if matches!(raised, Scheduling::Fifo(_)) {
        lower_control_thread();
    }
}

/// One turn of the real session loop, `seconds` long; its ticks' lateness is added to `out`.
fn our_turn(cfg: &FileConfig, seconds: f64, out: &mut Lateness) -> anyhow::Result<String> {
    let input = open_input(&InputSpec::Scripted, cfg, Modality::Vr, 0)?;
    let pipeline = build_pipeline(cfg, ControllerKind::Unibidex, Modality::Vr)?;
    let follower = build_follower(FollowerKind::Sim, cfg, 0)?;
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    let (_, report) = session.run(
        SessionOptions {
            realtime: true,
            duration_s: Some(seconds),
        },
        &mut [],
        &mut |_| {},
    )?;
    drop(input.keep);
    out.add(&report.tick_lateness);
    Ok(report.scheduling)
}

fn row(name: &str, q: &LatenessQuantiles) -> String {
    format!(
        "{name:<6} p50 {:>9.2} µs   p99 {:>9.2} µs   p99.9 {:>9.2} µs   max {:>9.2} µs   ({} ticks)",
        q.p50 / 1e3,
        q.p99 / 1e3,
        q.p999 / 1e3,
        q.max / 1e3,
        q.ticks
    )
}

/// Runs `unibidex bench loop`.
pub fn run(args: LoopArgs) -> anyhow::Result<()> {
    let cfg = FileConfig::load(args.config.as_deref())?;
    apply_loop_settings(&cfg.loop_settings, true)?;
    let period = Duration::from_secs_f64(cfg.pipeline.dt());
    let mut load = match args.load {
        Load::None => None,
        Load::Cameras => Some(LoadProcess::start(2.0 * args.seconds + 10.0)?),
    };
    let mut floor = Lateness::new();
    let mut ours = Lateness::new();
    let turns = (args.seconds / args.block).ceil().max(1.0) as u32;
    let mut scheduling = String::from("normal");
    for _ in 0..turns {
        if unibidex_runtime::stop::stop_requested() {
            break;
        }
        floor_turn(period, args.block, &mut floor);
        scheduling = our_turn(&cfg, args.block, &mut ours)?;
    }
    let load_ok = load.as_mut().is_none_or(LoadProcess::running);
    drop(load);
    let (f, o) = (floor.quantiles(), ours.quantiles());
    let ratio = if f.p99 > 0.0 { o.p99 / f.p99 } else { 0.0 };
    let load_name = match args.load {
        Load::None => "none",
        Load::Cameras => "cameras",
    };
    if args.json {
        let v = serde_json::json!({
            "floor": f,
            "ours": o,
            "p99_ratio": ratio,
            "period_ns": period.as_nanos() as u64,
            "scheduling": scheduling,
            "load": load_name,
            "load_ran_throughout": load_ok,
        });
        println!("{}", serde_json::to_string(&v)?);
    } else {
        println!(
            "tick lateness at {:.0} Hz, {scheduling}, load: {load_name} ({turns} turns of {:.1} s each)",
            1.0 / period.as_secs_f64(),
            args.block
        );
        println!("{}", row("floor", &f));
        println!("{}", row("ours", &o));
        println!("ours / floor at p99: {ratio:.3}");
    }
    anyhow::ensure!(
        load_ok,
        "the recording session that loaded the machine ended early: the figures are not under load"
    );
    Ok(())
}
