//! Bad input, tried the way a new user would: each case is a command line (and optionally a
//! config file's text and other files) with the exit status it must end with and a piece of the
//! one-line message it must print. Every message is one line (besides clap's own `Usage:` and
//! `For more information` hints for a malformed command line), starts with `error:`, names no
//! Rust internals, prints an OS error at most once and never panics.
//!
//! In `args`, `{dir}` is a fresh directory holding the case's files, `{config}` the config file
//! written from `config`, and `{missing}` a path that does not exist.

use std::path::Path;
use std::process::Command;

struct Case {
    /// What is being tried.
    name: &'static str,
    /// The command line.
    args: &'static [&'static str],
    /// The config file's text, written to `{config}`.
    config: Option<&'static str>,
    /// Other files, `(name in {dir}, text)`.
    files: &'static [(&'static str, &'static str)],
    /// The exit status (1: refused by the program, 2: a malformed command line).
    status: i32,
    /// A piece of the message.
    message: &'static str,
}

const fn case(
    name: &'static str,
    args: &'static [&'static str],
    status: i32,
    message: &'static str,
) -> Case {
    Case {
        name,
        args,
        config: None,
        files: &[],
        status,
        message,
    }
}

const fn config(name: &'static str, text: &'static str, message: &'static str) -> Case {
    Case {
        name,
        args: &["sim", "--follower", "kinematic", "--config", "{config}"],
        config: Some(text),
        files: &[],
        status: 1,
        message,
    }
}

/// A short replay: both hands still, engaged, for half a second.
const REPLAY: &str = r#"{"t": 0.0, "left": {"position": [-0.3, 1.0, -0.4], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}, "right": {"position": [0.3, 1.0, -0.4], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}
{"t": 0.5, "left": {"position": [-0.3, 1.0, -0.4], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}, "right": {"position": [0.3, 1.0, -0.4], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}
"#;

const CASES: &[Case] = &[
    // ---- every table of the config file: values outside their stated range ----
    config(
        "a NaN tool-speed limit",
        "[pipeline.safety]\nmax_tool_speed_m_s = nan\n",
        "pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s",
    ),
    config(
        "an infinite null-space gain",
        "[pipeline.control]\nnullspace_gain = inf\n",
        "pipeline.control.nullspace_gain = inf is out of range: must be within [0, 1]",
    ),
    config(
        "a zero acceleration limit",
        "[pipeline.safety]\nacceleration_limit = 0.0\n",
        "pipeline.safety.acceleration_limit = 0 is out of range: must be within (0, 1000] rad/s²",
    ),
    config(
        "a negative hold time",
        "[pipeline.watchdog]\nhold_s = -1.0\n",
        "pipeline.watchdog.hold_s = -1 is out of range: must be within [0, 60] s",
    ),
    config(
        "a negative gain",
        "[pipeline.control]\nkp = -15.0\n",
        "pipeline.control.kp = -15 is out of range",
    ),
    config(
        "an absurd control rate",
        "[pipeline]\nrate_hz = 1e9\n",
        "pipeline.rate_hz = 1000000000 is out of range: must be within [10, 5000] Hz",
    ),
    config(
        "a zero stale timeout",
        "[pipeline.preprocess]\nstale_timeout_s = 0.0\n",
        "pipeline.preprocess.stale_timeout_s = 0 is out of range",
    ),
    config(
        "a negative retargeting scale",
        "[pipeline.retarget]\ntranslation_scale = -1.0\n",
        "pipeline.retarget.translation_scale = -1 is out of range",
    ),
    config(
        "a NaN in a haptics array",
        "[pipeline.haptics]\ntorque_scale = [1.0, 1.0, 1.0, nan, 1.0, 1.0, 1.0]\n",
        "pipeline.haptics.torque_scale[3] = NaN is out of range",
    ),
    config(
        "inter-arm slow-down distance below the stop distance",
        "[pipeline.safety]\ninter_arm_slow_m = 0.01\n",
        "pipeline.safety.inter_arm_slow_m = 0.01: must exceed inter_arm_stop_m (0.02 m)",
    ),
    config(
        "an infinite base yaw",
        "[cell]\nleft_base_yaw_deg = inf\n",
        "cell.left_base_yaw_deg = inf is out of range",
    ),
    config(
        "negative sensor noise",
        "[sim.noise]\nq = -0.1\n",
        "sim.noise.q = -0.1 is out of range: must be within [0, 1] rad",
    ),
    config(
        "a zero servo gain",
        "[sim.servo]\nkp = [4000.0, 4000.0, 0.0, 1500.0, 300.0, 300.0, 60.0]\n",
        "sim.servo.kp[2] = 0 is out of range",
    ),
    config(
        "a physics step of a second",
        "[sim.physics]\nsubstep = 1.0\n",
        "sim.physics.substep = 1 is out of range: must be within (0.00001, 0.02] s",
    ),
    config(
        "a start configuration outside the joint limits",
        "[sim.home]\nleft = [0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0]\nright = [0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0]\n",
        "sim.home.left[3] = 5 is out of range: must be within [-0.19198",
    ),
    config(
        "arm mounts set in [sim] instead of [cell]",
        "[sim.mounts.left]\nposition = [0.0, 0.5, 0.0]\n[sim.mounts.right]\nposition = [0.0, -0.3, 0.0]\n",
        "sim.mounts is not used: the arm bases are set in [cell]",
    ),
    config(
        "a gripper setting that another key overrides",
        "[sim.gripper]\nenabled = false\n",
        "sim.gripper.enabled = false disagrees with gripper = true",
    ),
    config(
        "negative scripted noise",
        "[scripted]\nnoise_m = -1.0\n",
        "scripted.noise_m = -1 is out of range: must be within [0, 0.1] m",
    ),
    config(
        "a zero scripted device rate",
        "[scripted]\nvr_rate_hz = 0.0\n",
        "scripted.vr_rate_hz = 0 is out of range",
    ),
    config(
        "a negative engage threshold",
        "engage_threshold_rad = -0.2\n",
        "engage_threshold_rad = -0.2 is out of range",
    ),
    config(
        "a zero VR stale time",
        "[vr]\nstale_ms = 0\n",
        "vr.stale_ms = 0 is out of range",
    ),
    config(
        "a VR engage threshold above 1",
        "[vr.controls]\nengage_threshold = 2.0\n",
        "vr.controls.engage_threshold = 2 is out of range: must be within [0, 1]",
    ),
    config(
        "a pedal debounce of an hour",
        "[pedal]\ndebounce_ms = 3600000\n",
        "pedal.debounce_ms = 3600000 is out of range",
    ),
    // ---- the config file itself ----
    config(
        "an unknown key",
        "[pipeline]\nrate = 250.0\n",
        "unknown field `rate`, expected one of `rate_hz`",
    ),
    config(
        "a value of the wrong type",
        "[pipeline]\nrate_hz = \"fast\"\n",
        "line 2, column 11",
    ),
    config(
        "a TOML syntax error",
        "[pipeline\nrate_hz = 250.0\n",
        "in the config file",
    ),
    config(
        "an unknown controller name in the file",
        "[pipeline]\ncontroller = \"fast\"\n",
        "unknown variant `fast`",
    ),
    Case {
        name: "the file's controller is used without --controller",
        args: &["sim", "--input", "vr", "--config", "{config}"],
        config: Some("[pipeline]\ncontroller = \"naive-lf\"\n"),
        files: &[],
        status: 1,
        message: "the naive-lf controller copies leader-arm joints",
    },
    config(
        "an unknown key names its whole dotted path",
        "[pipeline.safety]\nmax_tool_speed_mps = 1.0\n",
        "line 2, column 1: pipeline.safety.max_tool_speed_mps: unknown field `max_tool_speed_mps`",
    ),
    config(
        "a misspelt camera key names the camera table",
        "[[cameras]]\nname = \"a\"\nwidht = 3\n",
        "cameras[0].widht: unknown field `widht`",
    ),
    config(
        "a value of the wrong type names its key",
        "[pipeline.safety]\nmax_tool_speed_m_s = \"fast\"\n",
        "pipeline.safety.max_tool_speed_m_s: invalid type: string \"fast\", expected f64",
    ),
    config(
        "a VR message rate of zero",
        "[vr]\nmax_messages_per_s = 0\n",
        "[vr] max_messages_per_s 0 is outside 1..=100000",
    ),
    config(
        "a VR message limit below one pose frame",
        "[vr]\nmax_message_bytes = 8\n",
        "[vr] max_message_bytes 8 is below a pose frame",
    ),
    config(
        "one pedal key for two actions",
        "[pedal]\ntoggle = [\"KEY_A\"]\n",
        "pedal.toggle and pedal.discard both list KEY_A: give each pedal key one action",
    ),
    Case {
        name: "a Q_ref joint outside the joint limits",
        args: &["sim", "--follower", "kinematic", "--config", "{config}"],
        config: Some("qref = \"qref.toml\"\n"),
        files: &[(
            "qref.toml",
            "[[pair]]\nname = \"bad\"\nleft = [0.0, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0]\nright = [0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0]\n",
        )],
        status: 1,
        message: "qref.toml: pair[0].left[3] = 5 is out of range: must be within [-0.19198",
    },
    Case {
        name: "a missing Q_ref file",
        args: &["sim", "--follower", "kinematic", "--config", "{config}"],
        config: Some("qref = \"nowhere.toml\"\n"),
        files: &[],
        status: 1,
        message: "reading the Q_ref file",
    },
    Case {
        name: "an empty Q_ref file",
        args: &["sim", "--follower", "kinematic", "--config", "{config}"],
        config: Some("qref = \"empty.toml\"\n"),
        files: &[("empty.toml", "")],
        status: 1,
        message: "Q_ref has no pairs",
    },
    case(
        "a config file that does not exist",
        &["sim", "--config", "{missing}"],
        1,
        "reading the config file",
    ),
    case(
        "a directory as the config file",
        &["sim", "--config", "{dir}"],
        1,
        "Is a directory",
    ),
    // ---- combinations that mean nothing ----
    case(
        "naive-lf with VR input",
        &["sim", "--input", "vr", "--controller", "naive-lf"],
        1,
        "the naive-lf controller copies leader-arm joints, which VR input does not have",
    ),
    case(
        "naive-lf with the scripted VR operator",
        &["sim", "--modality", "vr", "--controller", "naive-lf"],
        1,
        "the naive-lf controller copies leader-arm joints",
    ),
    Case {
        name: "--modality with replay input",
        args: &[
            "sim",
            "--input",
            "replay:{dir}/in.jsonl",
            "--modality",
            "lf",
        ],
        config: None,
        files: &[("in.jsonl", REPLAY)],
        status: 1,
        message: "--modality lf only applies to the scripted operator",
    },
    case(
        "the same address for both arms",
        &[
            "teleop",
            "--left-ip",
            "127.0.0.1",
            "--right-ip",
            "127.0.0.1",
        ],
        1,
        "both arms are given the same xArm address (127.0.0.1)",
    ),
    case(
        "the same port for both leader arms",
        &["sim", "--input", "leader:/dev/ttyUSB0,/dev/ttyUSB0"],
        1,
        "both arms are given the same leader port",
    ),
    // ---- inputs ----
    case(
        "an unknown input",
        &["sim", "--input", "joystick"],
        2,
        "unknown input `joystick`",
    ),
    case(
        "leader input without two ports",
        &["sim", "--input", "leader:/dev/ttyUSB0"],
        1,
        "leader input wants leader:EMULATED or leader:LEFT_PORT,RIGHT_PORT",
    ),
    case(
        "a replay log that does not exist",
        &["sim", "--input", "replay:{missing}"],
        1,
        "reading the input log",
    ),
    Case {
        name: "an empty replay log",
        args: &["sim", "--input", "replay:{dir}/empty.jsonl"],
        config: None,
        files: &[("empty.jsonl", "")],
        status: 1,
        message: "has no usable sample",
    },
    Case {
        name: "a replay log of garbage",
        args: &["sim", "--input", "replay:{dir}/junk.jsonl"],
        config: None,
        files: &[("junk.jsonl", "hello\nworld\n")],
        status: 1,
        message: "has no usable sample",
    },
    case(
        "an unknown controller",
        &["sim", "--controller", "fast"],
        2,
        "unknown controller `fast`",
    ),
    case(
        "a trace file that is a directory",
        &["sim", "--follower", "kinematic", "--trace", "{dir}"],
        1,
        "opening the trace file",
    ),
    case(
        "a pedal without --record",
        &["sim", "--pedal", "/dev/input/event0"],
        1,
        "--pedal starts and stops recorded episodes",
    ),
    // ---- numeric flags ----
    case(
        "a NaN request rate",
        &["xarm", "rtt", "--ip", "127.0.0.1", "--rate", "nan"],
        2,
        "NaN is out of range: must be within (0, 10000] Hz",
    ),
    case(
        "zero requests",
        &["xarm", "rtt", "--ip", "127.0.0.1", "--count", "0"],
        2,
        "0 is out of range: must be a whole number within [1, 10000000]",
    ),
    case(
        "zero trials",
        &["eval", "--trials", "0"],
        2,
        "0 is out of range",
    ),
    case(
        "negative trials",
        &["eval", "--trials", "-3"],
        2,
        "unexpected argument '-3' found",
    ),
    case(
        "zero bench ticks",
        &["bench", "--ticks", "0"],
        2,
        "0 is out of range",
    ),
    case(
        "zero calibration pairs",
        &["calibrate", "--pairs", "0"],
        2,
        "0 is out of range",
    ),
    case(
        "a drop rate above 1",
        &["dxl-emulator", "--drop-rate", "2"],
        2,
        "2 is out of range: must be within [0, 1]",
    ),
    case(
        "a NaN joint for the emulated xArm",
        &["xarm-emulator", "--initial-q=nan,0,0,0,0,0,0"],
        2,
        "NaN is out of range: must be within [-7, 7] rad",
    ),
    case(
        "a servo return delay beyond the Dynamixel range",
        &["dxl-emulator", "--return-delay-us", "9999"],
        2,
        "9999 is out of range: must be a whole number within [0, 508] µs",
    ),
    case(
        "a vibration stronger than full",
        &["vr", "buzz", "--intensity", "5"],
        2,
        "5 is out of range: must be within [0, 1]",
    ),
    case(
        "a zero stats period",
        &["vr", "serve", "--every", "0"],
        2,
        "0 is out of range: must be within (0, 3600] s",
    ),
    case(
        "a replay at zero fps",
        &["replay", "{missing}", "--fps", "0"],
        2,
        "0 is out of range",
    ),
    // ---- addresses and ports ----
    case(
        "an IP address with a part above 255",
        &["teleop", "--left-ip", "300.1.1.1", "--right-ip", "10.0.0.2"],
        2,
        "invalid value '300.1.1.1' for '--left-ip <LEFT_IP>'",
    ),
    case(
        "a host name instead of an address",
        &["xarm", "status", "--ip", "robot.local"],
        2,
        "invalid value 'robot.local' for '--ip <IP>'",
    ),
    case(
        "port 0 for a controller",
        &[
            "teleop",
            "--left-ip",
            "10.0.0.1",
            "--right-ip",
            "10.0.0.2",
            "--port",
            "0",
        ],
        2,
        "0 is out of range: must be a whole number within [1, 65535]",
    ),
    case(
        "a port above 65535",
        &["xarm", "status", "--ip", "127.0.0.1", "--port", "70000"],
        2,
        "70000 is out of range",
    ),
    case(
        "xArm followers without addresses",
        &["teleop"],
        1,
        "--follower xarm needs --left-ip and --right-ip",
    ),
    // ---- files given to other commands ----
    case(
        "a URDF that does not exist",
        &["model", "info", "--urdf", "{missing}"],
        1,
        "cannot read",
    ),
    Case {
        name: "a URDF that is not XML",
        args: &["model", "info", "--urdf", "{config}"],
        config: Some("[pipeline]\n"),
        files: &[],
        status: 1,
        message: "loading",
    },
    case(
        "a dataset that does not exist",
        &["dataset", "info", "{missing}"],
        1,
        "error:",
    ),
    case(
        "a raw log that does not exist",
        &["replay", "{missing}"],
        1,
        "error:",
    ),
    Case {
        name: "a raw log that is not MCAP",
        args: &["replay", "{dir}/log.mcap"],
        config: None,
        files: &[("log.mcap", "not an mcap file")],
        status: 1,
        message: "error:",
    },
    case(
        "a serial port that does not exist",
        &["leader", "scan", "--port", "{missing}"],
        1,
        "error:",
    ),
    case(
        "an unknown subcommand",
        &["simulate"],
        2,
        "unrecognized subcommand 'simulate'",
    ),
];

fn run_case(c: &Case, root: &Path, index: usize) -> Result<(), String> {
    let dir = root.join(format!("case-{index}"));
    std::fs::create_dir_all(&dir).expect("case dir");
    let config = dir.join("config.toml");
    if let Some(text) = c.config {
        std::fs::write(&config, text).expect("config");
    }
    for (name, text) in c.files {
        std::fs::write(dir.join(name), text).expect("file");
    }
    let missing = dir.join("does-not-exist");
    let args: Vec<String> = c
        .args
        .iter()
        .map(|a| {
            a.replace("{config}", &config.display().to_string())
                .replace("{missing}", &missing.display().to_string())
                .replace("{dir}", &dir.display().to_string())
        })
        .collect();
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(&args)
        .current_dir(&dir)
        .env_remove("RUST_LOG")
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("run unibidex");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let what = format!("{} (unibidex {})", c.name, args.join(" "));
    if out.status.code() != Some(c.status) {
        return Err(format!(
            "{what}: exit status {:?}, not {}\nstderr: {stderr}\nstdout: {stdout}",
            out.status.code(),
            c.status
        ));
    }
    for text in [&stderr, &stdout] {
        for bad in [
            "panicked",
            "stack backtrace",
            "RUST_BACKTRACE",
            "Some(",
            "None,",
        ] {
            if text.contains(bad) {
                return Err(format!("{what}: `{bad}` in the output:\n{text}"));
            }
        }
    }
    let lines: Vec<&str> = stderr
        .lines()
        .map(str::trim_end)
        .filter(|l| {
            !l.is_empty()
                && !l.starts_with("For more information, try")
                && !l.starts_with("Usage:")
                && !l.starts_with("  ")
                && !l.starts_with("tip:")
        })
        .collect();
    if lines.len() != 1 || !lines[0].starts_with("error:") {
        return Err(format!("{what}: not one `error:` line:\n{stderr}"));
    }
    let line = lines[0];
    if !line.contains(c.message) {
        return Err(format!("{what}: message lacks `{}`:\n{line}", c.message));
    }
    if line.matches("(os error").count() > 1 {
        return Err(format!("{what}: an OS error twice: {line}"));
    }
    if line.contains('\x1b') {
        return Err(format!("{what}: colour codes: {line}"));
    }
    Ok(())
}

#[test]
fn every_bad_input_is_refused_in_one_line() {
    let root = std::env::temp_dir().join(format!("unibidex-bad-input-{}", std::process::id()));
    let failures: Vec<String> = CASES
        .iter()
        .enumerate()
        .filter_map(|(i, c)| run_case(c, &root, i).err())
        .collect();
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n\n")
    );
}

#[test]
fn model_info_names_the_same_default_frame_for_the_exported_urdf() {
    let bin = env!("CARGO_BIN_EXE_unibidex");
    let dir = std::env::temp_dir().join(format!("unibidex-urdf-tip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let info = |extra: &[&str]| -> serde_json::Value {
        let out = Command::new(bin)
            .args(["model", "info", "--json"])
            .args(extra)
            .output()
            .expect("model info");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("json")
    };
    for tip in [None, Some("tcp")] {
        let mut args = vec!["model", "urdf"];
        args.extend(tip.iter().flat_map(|t| ["--tip", t]));
        let urdf = Command::new(bin).args(&args).output().expect("model urdf");
        assert!(urdf.status.success());
        let path = dir.join("exported.urdf");
        std::fs::write(&path, &urdf.stdout).expect("write");
        let mut builtin_args = vec![];
        builtin_args.extend(tip.iter().flat_map(|t| ["--tip", t]));
        let builtin = info(&builtin_args);
        let loaded = info(&["--urdf", path.to_str().expect("utf-8 path")]);
        assert_eq!(builtin["tip"], loaded["tip"], "tip {tip:?}");
        assert!(builtin["tip"].is_string(), "{builtin}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
