//! `unibidex`: bimanual teleoperation from VR controllers or leader arms to two xArm-7 followers.
//!
//! The binary is glue: it parses the command line and calls into the library crates.

// User-facing output goes through `out`, so that a closed pipe ends the program quietly
// instead of panicking (these shadow the standard macros in every module below).
macro_rules! println {
    () => { $crate::out::stdout(format_args!(""), true) };
    ($($arg:tt)*) => { $crate::out::stdout(format_args!($($arg)*), true) };
}
macro_rules! print {
    ($($arg:tt)*) => { $crate::out::stdout(format_args!($($arg)*), false) };
}
macro_rules! eprintln {
    () => { $crate::out::stderr(format_args!(""), true) };
    ($($arg:tt)*) => { $crate::out::stderr(format_args!($($arg)*), true) };
}
macro_rules! eprint {
    ($($arg:tt)*) => { $crate::out::stderr(format_args!($($arg)*), false) };
}

mod cmd;
mod out;

use clap::{Parser, Subcommand};

/// Bimanual teleoperation (VR or leader arms → two xArm-7), with a built-in simulated cell.
#[derive(Debug, Parser)]
#[command(name = "unibidex", version, about, long_about = None)]
struct Cli {
    /// Log filter (e.g. `info`, `unibidex_runtime=debug`); also read from `RUST_LOG`.
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Query the robot model: kinematics and dynamics.
    #[command(subcommand)]
    Model(cmd::model::ModelCmd),
    /// Run a bimanual session in the simulated cell (the main job).
    Sim(cmd::sim::SimArgs),
    /// Benchmark the full bimanual control step per controller.
    Bench(cmd::bench::BenchArgs),
    /// Record a Q_ref file of reference configuration pairs from the input device.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Teleoperate real (or emulated) followers.
    Teleop(cmd::teleop::TeleopArgs),
    /// xArm controller tools.
    #[command(subcommand)]
    Xarm(cmd::xarm::XarmCmd),
    /// Run an xArm controller emulator backed by a simulated arm.
    XarmEmulator(cmd::xarm::EmulatorArgs),
    /// VR tools.
    #[command(subcommand)]
    Vr(cmd::vr::VrCmd),
    /// GELLO leader-arm tools.
    #[command(subcommand)]
    Leader(cmd::leader::LeaderCmd),
    /// Haptics tools: identify the followers' friction for the external-torque estimator.
    #[command(subcommand)]
    Haptics(cmd::haptics::HapticsCmd),
    /// Run a virtual Dynamixel servo bus on a pseudo-terminal.
    ///
    /// Prints the pty's path on stdout, then reads commands on stdin, one per line: `motion
    /// script|hold-calib|hold-check|hold-work|replay:FILE`, `silent ID…`, `crc RATE`, `drop
    /// RATE`, `clear`, `power-cycle`, `help` (docs/reference.md describes each).
    DxlEmulator(cmd::leader::DxlEmulatorArgs),
    /// Replay a recorded raw log through the control stack.
    Replay(cmd::record::ReplayArgs),
    /// Dataset tools.
    #[command(subcommand)]
    Dataset(cmd::record::DatasetCmd),
    /// Run the evaluation suite (the paper's Table I in the simulated cell).
    Eval(cmd::eval::EvalArgs),
    /// Camera tools: list V4L2 devices, check a configured camera, render a simulated view.
    #[command(subcommand)]
    Camera(cmd::camera::CameraCmd),
    /// Open the 3D view on a recorded session (a raw log), with a timeline to play, pause and
    /// scrub.
    View(cmd::view_log::ViewLogArgs),
    /// The state of a running `sim` or `teleop` session started with `--view`: latency per
    /// stage, tick lateness, limiter interventions, engaged and watchdog state, recording and
    /// cameras.
    Status(cmd::status::StatusArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colour codes only on a terminal: a log redirected to a file stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    // Commands that run a control session, the evaluation, the loop benchmark, the emulators,
    // `vr serve`, `camera check` and `dataset export` stop cleanly on SIGINT, SIGTERM and SIGHUP
    // (see `unibidex_runtime::stop`); the others keep the default action of these signals.
    if matches!(
        cli.command,
        Command::Sim(_)
            | Command::Teleop(_)
            | Command::Calibrate(_)
            | Command::Replay(_)
            | Command::XarmEmulator(_)
            | Command::Xarm(cmd::xarm::XarmCmd::Home { .. } | cmd::xarm::XarmCmd::Move { .. })
            | Command::DxlEmulator(_)
            | Command::Eval(_)
            | Command::Vr(cmd::vr::VrCmd::Serve(_))
            | Command::Camera(cmd::camera::CameraCmd::Check { .. })
            | Command::Dataset(cmd::record::DatasetCmd::Export { .. })
            | Command::Bench(cmd::bench::BenchArgs { what: Some(_), .. })
            | Command::View(_)
    ) {
        unibidex_runtime::stop::set_stop_description(match &cli.command {
            Command::Eval(_) => "the trials in progress finish; the report covers the whole trials",
            Command::Dataset(_) => "the episodes written so far are kept",
            Command::Camera(_) => "the report covers the capture so far",
            Command::Bench(_) => "the measurement so far is reported",
            Command::XarmEmulator(_) | Command::DxlEmulator(_) => "the emulator closes",
            Command::Xarm(_) => "the arm stops where it is (set_state 4)",
            Command::Vr(_) | Command::View(_) => "the server closes its connections",
            _ => unibidex_runtime::stop::SESSION_STOP,
        });
        if let Err(e) = unibidex_runtime::stop::install_signal_handlers() {
            eprintln!("error: installing the signal handlers: {e}");
            return std::process::ExitCode::FAILURE;
        }
    }
    let result = match cli.command {
        Command::Model(c) => cmd::model::run(c),
        Command::Sim(a) => cmd::sim::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Teleop(a) => cmd::teleop::run(a),
        Command::Xarm(c) => cmd::xarm::run(c),
        Command::XarmEmulator(a) => cmd::xarm::run_emulator(a),
        Command::Vr(c) => cmd::vr::run(c),
        Command::Leader(c) => cmd::leader::run(c),
        Command::Haptics(c) => cmd::haptics::run(c),
        Command::DxlEmulator(a) => cmd::leader::run_emulator(a),
        Command::Replay(a) => cmd::record::run_replay(a),
        Command::Dataset(c) => cmd::record::run_dataset(c),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Camera(c) => cmd::camera::run(c),
        Command::View(a) => cmd::view_log::run(a),
        Command::Status(a) => cmd::status::run(a),
    };
    match result {
        // 0, or 128 + the signal that stopped the session (130 SIGINT, 143 SIGTERM).
        Ok(()) => std::process::ExitCode::from(unibidex_runtime::stop::exit_status()),
        Err(e) => {
            eprintln!("error: {}", cmd::settings::error_line(&e));
            // A command a signal stopped says so in its status even when it could not finish
            // (128 + the signal), as one that finished does.
            match unibidex_runtime::stop::stop_signal() {
                Some(_) => std::process::ExitCode::from(unibidex_runtime::stop::exit_status()),
                None => std::process::ExitCode::FAILURE,
            }
        }
    }
}
