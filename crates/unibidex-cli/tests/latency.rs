//! Latency per stage in the `sim` summary: with scripted input the device → server stage is zero
//! by definition, the step's stages are timed and non-zero, and the text summary prints them. A
//! follower that does not measure its output stages says so; the simulated cell's command out is
//! the command's acceptance (small) and its follower stage one tick (the control period); the
//! xArm driver's follower stage reads servo commands on the 30003 report and says why velocity
//! commands are not measured there; emulated leader arms time their goal-current writes; glass
//! to wire is counted on every tick that used a new sample, from its origin.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

#[test]
fn sim_reports_latency_per_stage() {
    let v = sim_summary(&["--duration", "3", "--follower", "kinematic"]);
    let l = &v["latency_ns"];
    let get = |name: &str, k: &str| stage(l, name, k);
    // Scripted input: every fresh sample, zero device → server.
    assert!(get("device_to_server", "count") > 100, "{l}");
    assert_eq!(get("device_to_server", "max"), 0, "{l}");
    // The scripted operator's samples come at its own rate: a sample waits for its tick, at
    // most one 4 ms period.
    assert!(get("sample_age", "count") > 100, "{l}");
    assert!(get("sample_age", "max") <= 4_000_000, "{l}");
    for stage in ["preprocess", "kinematics", "retarget", "control"] {
        let n = get(stage, "count");
        // 3 s at 250 Hz, timed on one tick in 8.
        assert!((90..=100).contains(&n), "{stage}: {l}");
        assert!(get(stage, "p50") > 0, "{stage}: {l}");
        assert!(get(stage, "p50") <= get(stage, "p99"), "{stage}: {l}");
    }
    assert_eq!(get("step", "count"), 750, "{l}");
    assert!(get("step", "p50") > get("control", "p50"), "{l}");
    assert_eq!(get("command_out", "count"), 0, "{l}");
    assert_eq!(get("follower", "count"), 0, "{l}");
    assert!(l["command_out_note"].is_string(), "{l}");
    assert!(l["follower_note"].is_string(), "{l}");
    assert!(l["clock_offset_uncertainty"].is_null(), "{l}");
    // Glass to wire, on each tick that used a new sample: its age at the tick, plus the step
    // and the hand-off to a follower without a wire of its own.
    assert_eq!(
        get("glass_to_wire", "count"),
        get("sample_age", "count"),
        "{l}"
    );
    assert!(
        get("glass_to_wire", "p50") > get("sample_age", "p50"),
        "{l}"
    );
    assert!(
        get("glass_to_wire", "max") <= get("sample_age", "max") + get("step", "max") + 1_000_000,
        "{l}"
    );

    let out = bin()
        .args(["sim", "--duration", "1", "--follower", "kinematic"])
        .output()
        .expect("run unibidex");
    let text = String::from_utf8_lossy(&out.stdout);
    for stage in ["device_to_server", "sample_age", "control", "step"] {
        assert!(
            text.lines()
                .any(|l| l.starts_with("latency") && l.contains(stage)),
            "{stage}: {text}"
        );
    }
    assert!(
        text.lines()
            .any(|l| l.starts_with("latency command_out") && l.contains("not measured")),
        "{text}"
    );
}

#[test]
fn the_simulated_cell_measures_command_out_and_one_tick_of_follower() {
    let v = sim_summary(&["--duration", "1"]);
    let l = &v["latency_ns"];
    let get = |name: &str, k: &str| stage(l, name, k);
    // One command a tick: 250 of them, applied within microseconds.
    assert_eq!(get("command_out", "count"), 250, "{l}");
    assert!(get("command_out", "p50") < 100_000, "{l}");
    // Reflected by the next tick's state: one 4 ms period, by definition.
    assert_eq!(get("follower", "count"), 250, "{l}");
    for k in ["p50", "max"] {
        assert!(get("follower", k).abs_diff(4_000_000) <= 4_000, "{l}");
    }
    assert!(
        l["command_out_note"].is_null() && l["follower_note"].is_null(),
        "{l}"
    );
}

/// The JSON summary of a successful `unibidex sim --json ARGS`.
fn sim_summary<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> serde_json::Value {
    let out = bin()
        .env("UNIBIDEX_NO_RT", "1")
        .arg("sim")
        .arg("--json")
        .args(args)
        .output()
        .expect("run unibidex");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().expect("output")).expect("json")
}

/// A stage's quantile from a summary's `latency_ns`.
fn stage(l: &serde_json::Value, stage: &str, k: &str) -> u64 {
    l[stage][k]
        .as_u64()
        .unwrap_or_else(|| panic!("{stage}.{k}: {l}"))
}

#[test]
fn leader_haptics_measure_the_goal_currents_hand_off_to_the_bus() {
    let v = sim_summary(&["--duration", "2", "--input", "leader:EMULATED"]);
    let l = &v["latency_ns"];
    // One command a tick and arm (2 s at 250 Hz), each written after the reader's next bus
    // read (the emulated readers run a cycle at most every millisecond).
    assert!(stage(l, "haptic_out", "count") > 2 * 400, "{l}");
    let p50 = stage(l, "haptic_out", "p50");
    assert!(p50 > 0 && p50 < 10_000_000, "{l}");
    assert!(l["haptic_out_note"].is_null(), "{l}");
    // Glass to wire on the leader buses: the bus read's start to the command's hand-off, so at
    // least the read itself (device → server) for every new sample.
    assert_eq!(
        stage(l, "glass_to_wire", "count"),
        stage(l, "device_to_server", "count"),
        "{l}"
    );
    assert!(
        stage(l, "glass_to_wire", "p50") > stage(l, "device_to_server", "p50"),
        "{l}"
    );

    // Scripted input renders no leader haptics: the stage is empty and says nothing.
    let v = sim_summary(&["--duration", "1", "--follower", "kinematic"]);
    assert_eq!(stage(&v["latency_ns"], "haptic_out", "count"), 0, "{v}");
}

struct Emulator(std::process::Child);

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn teleop_reports_command_out_from_the_xarm_driver() {
    use std::io::BufRead;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let mut emus = vec![];
    for ip in ["127.0.0.31", "127.0.0.32"] {
        let child = bin()
            .args([
                "xarm-emulator",
                "--bind",
                ip,
                "--port",
                &port.to_string(),
                "--rt-port",
                &(port + 1).to_string(),
                "--report-port",
                &(port + 2).to_string(),
                "--rich-port",
                &(port + 3).to_string(),
                "--real-port",
                &(port + 4).to_string(),
                "--initial-q=0,-0.2,0,0.8,0,1.0,0",
                "--duration",
                "60",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("start emulator");
        emus.push(Emulator(child));
    }
    for e in &mut emus {
        let mut line = String::new();
        let out = e.0.stdout.as_mut().expect("stdout");
        std::io::BufReader::new(out)
            .read_line(&mut line)
            .expect("listening line");
        assert!(line.contains("listening"), "{line}");
    }
    let out = bin()
        .args([
            "teleop",
            "--left-ip",
            "127.0.0.31",
            "--right-ip",
            "127.0.0.32",
            "--port",
            &port.to_string(),
            "--report-port",
            &(port + 4).to_string(),
            "--input",
            "scripted",
            "--duration",
            "2",
            "--json",
        ])
        .output()
        .expect("run teleop");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value =
        serde_json::from_str(text.lines().last().expect("output")).expect("json");
    let c = &v["latency_ns"]["command_out"];
    let ticks = v["ticks"].as_u64().expect("ticks");
    // Two arms, one command each per tick, and the hold at the end; a command replaced
    // before the command thread took it is never sent (on a loaded host, many are).
    let n = c["count"].as_u64().expect("count");
    assert!(
        n >= ticks / 4 && n <= 2 * ticks + 4,
        "{n} values for {ticks} ticks: {v}"
    );
    let p50 = c["p50"].as_u64().expect("p50");
    assert!(p50 > 0 && p50 < 4_000_000, "{c}");
    println!("teleop latency_ns: {}", v["latency_ns"]);
    // Glass to wire at the driver's socket write: one value per arm for each command made from
    // a new sample that was written (a superseded command's sample reaches the wire with the
    // next one's), at least the sample's age at its tick.
    let g = &v["latency_ns"]["glass_to_wire"];
    let fresh = v["latency_ns"]["sample_age"]["count"]
        .as_u64()
        .expect("count");
    let ng = g["count"].as_u64().expect("count");
    assert!(
        ng > 0 && ng <= 2 * fresh,
        "{ng} values for {fresh} samples: {v}"
    );
    assert!(
        g["p50"].as_u64().expect("p50")
            >= v["latency_ns"]["sample_age"]["p50"].as_u64().expect("p50"),
        "{v}"
    );
    // Velocity commands on the 30003 report, which carries no joint velocities: the follower
    // stage says why it is empty.
    let l = &v["latency_ns"];
    assert_eq!(l["follower"]["count"], 0, "{l}");
    let why = l["follower_note"].as_str().expect("a reason");
    assert!(why.contains("30000"), "{why}");
    // On the 30000 stream: measured, a report period (5 ms) and a physics step at most at p50.
    let out = bin()
        .args([
            "teleop",
            "--left-ip",
            "127.0.0.31",
            "--right-ip",
            "127.0.0.32",
            "--port",
            &port.to_string(),
            "--report-stream",
            "realtime",
            "--report-port",
            &(port + 1).to_string(),
            "--input",
            "scripted",
            "--duration",
            "2",
            "--json",
        ])
        .output()
        .expect("run teleop");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value =
        serde_json::from_str(text.lines().last().expect("output")).expect("json");
    let f = &v["latency_ns"]["follower"];
    println!("teleop on 30000, follower: {f}");
    assert!(
        f["count"].as_u64().expect("count") > 0,
        "{}",
        v["latency_ns"]
    );
    assert!(f["p50"].as_u64().expect("p50") < 10_000_000, "{f}");
}

#[test]
fn the_raw_log_keeps_the_sessions_latency_with_the_output_stages() {
    let dir = std::env::temp_dir().join(format!("unibidex-latency-log-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let v = sim_summary(&[
        "--duration".as_ref(),
        "1".as_ref(),
        "--cameras".as_ref(),
        "none".as_ref(),
        "--record".as_ref(),
        dir.as_os_str(),
    ]);
    let log = std::fs::read_dir(dir.join("raw"))
        .expect("raw dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a raw log");
    let bytes = std::fs::read(&log).expect("read the log");
    let l = unibidex_record::provenance::read_latency(&bytes).expect("a latency record");
    // The same figures as the summary's.
    let summary: unibidex_runtime::stages::StageLatency =
        serde_json::from_value(v["latency_ns"].clone()).expect("summary latency");
    assert_eq!(l, summary);
    assert_eq!(l.command_out.count, 250);
    assert_eq!(l.follower.count, 250);
    let _ = std::fs::remove_dir_all(&dir);
}
