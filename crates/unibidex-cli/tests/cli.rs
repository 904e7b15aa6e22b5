//! End-to-end tests of the `unibidex` binary: the main job, its JSON summary and trace, replayed
//! input, the benchmark's JSON, and teleoperation of two emulated xArm controllers over TCP.

use std::io::Write;
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

fn json_out(args: &[&str]) -> serde_json::Value {
    let out = bin().args(args).output().expect("run unibidex");
    assert!(
        out.status.success(),
        "unibidex {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().expect("output");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

fn spread(v: &serde_json::Value, key: &str) -> (f64, f64, f64) {
    let s = &v[key];
    (
        s["p50"].as_f64().unwrap(),
        s["p95"].as_f64().unwrap(),
        s["max"].as_f64().unwrap(),
    )
}

#[test]
fn sim_json_summary_has_every_field_and_sane_values() {
    let v = json_out(&[
        "sim",
        "--json",
        "--duration",
        "6",
        "--follower",
        "kinematic",
    ]);
    for k in [
        "tracking_error_m",
        "tracking_error_rad",
        "joint_limit_hits",
        "velocity_limit_hits",
        "watchdog_trips",
        "min_inter_arm_distance_m",
        "ik_residual",
        "step_time_ns",
    ] {
        assert!(v.get(k).is_some(), "missing {k}: {v}");
    }
    let (p50, p95, max) = spread(&v, "tracking_error_m");
    assert!(p50 <= p95 && p95 <= max && max < 0.05, "{v}");
    assert!(v["step_time_ns"]["p50"].as_f64().unwrap() > 0.0);
    assert_eq!(v["watchdog_trips"].as_u64(), Some(0));
    assert_eq!(v["ticks"].as_u64(), Some(1500));
}

#[test]
fn sim_on_the_physics_cell_tracks_every_controller() {
    for (c, m) in [
        ("unibidex", "vr"),
        ("naive-vr", "vr"),
        ("naive-lf", "lf"),
        ("unibidex", "lf"),
    ] {
        let v = json_out(&[
            "sim",
            "--json",
            "--duration",
            "4",
            "--controller",
            c,
            "--modality",
            m,
        ]);
        let (_, p95, _) = spread(&v, "tracking_error_m");
        assert!(p95 < 0.03, "{c}/{m}: {v}");
        assert_eq!(v["joint_limit_violated"].as_bool(), Some(false), "{c}/{m}");
        assert_eq!(v["controller"].as_str(), Some(c));
        assert_eq!(v["modality"].as_str(), Some(m));
    }
}

#[test]
fn trace_has_one_line_per_tick_with_the_documented_fields() {
    let dir = std::env::temp_dir().join(format!("unibidex-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("trace.jsonl");
    let v = json_out(&[
        "sim",
        "--json",
        "--duration",
        "2",
        "--follower",
        "kinematic",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&trace).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, v["ticks"].as_u64().unwrap());
    let l = &lines[300];
    assert_eq!(l["q"].as_array().unwrap().len(), 14);
    assert_eq!(l["dq_cmd"].as_array().unwrap().len(), 14);
    for side in ["left", "right"] {
        assert_eq!(l["tool"][side]["position"].as_array().unwrap().len(), 3);
        assert_eq!(
            l["target"][side]["quaternion_wxyz"]
                .as_array()
                .unwrap()
                .len(),
            4
        );
    }
    assert!(l["engaged"].is_boolean() && l["watchdog"].is_boolean());
    assert!((l["t"].as_f64().unwrap() - 1.2).abs() < 1e-9);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replayed_input_moves_the_arms_and_skips_bad_lines() {
    let dir = std::env::temp_dir().join(format!("unibidex-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("input.jsonl");
    let mut f = std::fs::File::create(&log).unwrap();
    // 3 s at 100 Hz: the left hand moves 8 cm forward in the WebXR frame (−z), the right hand
    // stays; two garbage lines in between.
    for i in 0..300 {
        let t = i as f64 * 0.01;
        let z = -0.3 - 0.08 * (t / 3.0);
        writeln!(
            f,
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, {z}], "quaternion_wxyz": [1, 0, 0, 0], "gripper": 0.0, "engaged": true}}, "right": {{"position": [0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}}}"#
        )
        .unwrap();
        if i == 100 {
            writeln!(f, "this is not json").unwrap();
            writeln!(f, r#"{{"t": 1.0, "left": {{"position": [0, 0]}}}}"#).unwrap();
        }
    }
    drop(f);
    let trace = dir.join("trace.jsonl");
    let input = format!("replay:{}", log.display());
    let v = json_out(&[
        "sim",
        "--json",
        "--input",
        &input,
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(v["ticks"].as_u64().unwrap() >= 750);
    let text = std::fs::read_to_string(&trace).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let x = |l: &serde_json::Value, side: &str| l["tool"][side]["position"][0].as_f64().unwrap();
    let (first, last) = (&lines[5], lines.last().unwrap());
    // WebXR −z is the robot's +x: the left tool moved ≈ 8 cm forward, the right one stayed.
    let dl = x(last, "left") - x(first, "left");
    let dr = x(last, "right") - x(first, "right");
    assert!((dl - 0.08).abs() < 0.01, "left moved {dl}");
    assert!(dr.abs() < 0.005, "right moved {dr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_json_has_every_controller() {
    let v = json_out(&["bench", "--json", "--ticks", "400", "--rounds", "1"]);
    for c in ["unibidex", "naive-vr", "naive-lf"] {
        let t = &v["controllers"][c];
        assert!(t["median_ns"].as_f64().unwrap() > 0.0, "{v}");
        assert!(t["p99_ns"].as_f64().unwrap() >= t["median_ns"].as_f64().unwrap());
    }
}

struct Emulator(std::process::Child);

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn teleop_drives_two_emulated_xarms_over_tcp_end_to_end() {
    let port = free_port();
    let mut emus = vec![];
    for ip in ["127.0.0.11", "127.0.0.12"] {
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
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start emulator");
        emus.push(Emulator(child));
    }
    // Wait for both to print their listening line.
    for e in &mut emus {
        let mut line = String::new();
        let out = e.0.stdout.as_mut().unwrap();
        let mut r = std::io::BufReader::new(out);
        std::io::BufRead::read_line(&mut r, &mut line).unwrap();
        assert!(line.contains("listening"), "{line}");
    }
    let v = json_out(&[
        "teleop",
        "--left-ip",
        "127.0.0.11",
        "--right-ip",
        "127.0.0.12",
        "--port",
        &port.to_string(),
        "--report-port",
        &(port + 4).to_string(),
        "--input",
        "scripted",
        "--duration",
        "4",
        "--json",
    ]);
    let (_, p95, _) = spread(&v, "tracking_error_m");
    assert!(p95 < 0.02, "{v}");
    assert_eq!(v["watchdog_trips"].as_u64(), Some(0), "{v}");
    assert!(v["ticks"].as_u64().unwrap() >= 990, "{v}");
}

#[test]
fn the_example_config_parses_and_typos_are_refused() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
    let v = json_out(&[
        "sim",
        "--json",
        "--duration",
        "1",
        "--follower",
        "kinematic",
        "--config",
        root.to_str().unwrap(),
    ]);
    assert_eq!(v["ticks"].as_u64(), Some(250));
    let dir = std::env::temp_dir().join(format!("unibidex-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[pipeline.control]\nkpp = 3.0\n").unwrap();
    let out = bin()
        .args(["sim", "--duration", "1", "--config", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("kpp"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn calibrate_records_a_qref_file_that_sim_then_uses() {
    let dir = std::env::temp_dir().join(format!("unibidex-cal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let q = dir.join("qref.toml");
    let out = bin()
        .args(["calibrate", "-o", q.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&q).unwrap();
    assert_eq!(text.matches("[[pair]]").count(), 10, "{text}");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, "qref = \"qref.toml\"\n").unwrap();
    let v = json_out(&[
        "sim",
        "--json",
        "--duration",
        "2",
        "--follower",
        "kinematic",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(v["ticks"].as_u64(), Some(500));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn teleop_records_episodes_started_and_discarded_from_the_terminal() {
    let dir = std::env::temp_dir().join(format!("unibidex-keys-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut child = bin()
        .args([
            "teleop",
            "--follower",
            "sim",
            "--input",
            "scripted",
            "--duration",
            "4",
            "--record",
            dir.to_str().unwrap(),
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let pause = |ms| std::thread::sleep(std::time::Duration::from_millis(ms));
    pause(600);
    // Keep one take, discard the next, keep the last (saved when the session ends).
    for (key, wait) in [("s", 1000), ("x", 300), ("s", 500), ("d", 300), ("s", 500)] {
        writeln!(stdin, "{key}").unwrap();
        pause(wait);
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("recorded 2 episodes"), "{err}");
    let info = bin()
        .args(["dataset", "info", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&info.stdout).contains("episodes       2"));
    std::fs::remove_dir_all(&dir).ok();
}
