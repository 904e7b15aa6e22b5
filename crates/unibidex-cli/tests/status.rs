//! End to end: `unibidex status --json` (and the text form) against a running
//! `sim --realtime --view`: the stage counts are real (non-zero) and grow between two asks, the
//! tick lateness and the limiter count ticks, the arms' engaged and watchdog state and the
//! cameras are there; the last status agrees with the session's own summary; and `status` on a
//! port where no session listens fails in one line.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unibidex"));
    c.env("RUST_LOG", "warn")
        .env("NO_COLOR", "1")
        .env("UNIBIDEX_NO_RT", "1");
    c
}

fn status(port: u16, json: bool) -> (bool, String, String) {
    let mut c = bin();
    c.args(["status", "--port", &port.to_string()]);
    if json {
        c.arg("--json");
    }
    let out = c.output().expect("run unibidex status");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn count(v: &serde_json::Value, stage: &str) -> u64 {
    v["latency_ns"][stage]["count"].as_u64().unwrap_or(0)
}

#[test]
fn status_reads_a_running_session() {
    let mut sim = bin()
        .args([
            "sim",
            "--realtime",
            "--json",
            "--duration",
            "6",
            "--view",
            "--view-bind",
            "127.0.0.1",
            "--view-port",
            "0",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sim");
    // The view's address on stderr.
    let stderr = sim.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.split("http://127.0.0.1:").nth(1)
                && let Some(port) = rest.split('/').next().and_then(|p| p.parse::<u16>().ok())
            {
                let _ = tx.send(port);
            }
        }
    });
    let port = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the view's address");

    std::thread::sleep(Duration::from_millis(1500));
    let t1 = Instant::now();
    let (ok, out, err) = status(port, true);
    assert!(ok, "{err}");
    let a: serde_json::Value = serde_json::from_str(out.trim()).expect("status JSON");
    std::thread::sleep(Duration::from_millis(1000));
    let (ok, out, err) = status(port, true);
    let between = t1.elapsed().as_secs_f64();
    assert!(ok, "{err}");
    let b: serde_json::Value = serde_json::from_str(out.trim()).expect("status JSON");

    // Real counts, growing: the scripted operator's samples, the timed step stages, every tick.
    for stage in [
        "sample_age",
        "preprocess",
        "kinematics",
        "retarget",
        "control",
        "step",
    ] {
        let (ca, cb) = (count(&a, stage), count(&b, stage));
        assert!(ca > 0, "{stage}: {a}");
        assert!(cb > ca, "{stage}: {ca} then {cb}");
        assert!(
            b["latency_ns"][stage]["p99"].as_u64().unwrap_or(0) > 0,
            "{stage}: {b}"
        );
    }
    // 250 Hz: about 250 ticks a second between the two asks.
    let ticks = count(&b, "step") - count(&a, "step");
    assert!(
        ticks as f64 > 100.0 * between && (ticks as f64) < 300.0 * between,
        "{ticks} ticks in {between:.2} s"
    );
    let (la, lb) = (
        a["tick_lateness_ns"]["ticks"].as_u64().unwrap_or(0),
        b["tick_lateness_ns"]["ticks"].as_u64().unwrap_or(0),
    );
    assert!(la > 0 && lb > la, "lateness ticks {la} then {lb}");
    assert!(b["tick_lateness_ns"]["p99"].as_f64().is_some());
    let (ka, kb) = (
        a["limiter"]["checked"].as_u64().unwrap_or(0),
        b["limiter"]["checked"].as_u64().unwrap_or(0),
    );
    assert!(ka > 0 && kb > ka, "limiter checked {ka} then {kb}");
    assert_eq!(b["session"]["realtime"], true);
    assert!(
        b["session"]["title"]
            .as_str()
            .is_some_and(|t| t.starts_with("sim"))
    );
    assert!(b["engaged"]["left"].is_boolean() && b["engaged"]["right"].is_boolean());
    assert_eq!(b["watchdog"]["holding"], false);
    assert_eq!(b["recording"], false);
    assert_eq!(b["dropped_ticks"], 0);
    let cams: Vec<&str> = b["cameras"]
        .as_array()
        .map(|c| c.iter().filter_map(|c| c["name"].as_str()).collect())
        .unwrap_or_default();
    assert_eq!(cams, ["scene", "wrist_left", "wrist_right"], "{b}");

    // The text form names every part.
    let (ok, text, err) = status(port, false);
    assert!(ok, "{err}");
    for part in [
        "session",
        "latency",
        "step",
        "sample_age",
        "tick lateness",
        "limiter",
        "watchdog",
        "camera",
    ] {
        assert!(text.contains(part), "no `{part}` in:\n{text}");
    }

    let out = sim.wait_with_output().expect("sim ends");
    assert!(out.status.success());
    let summary: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .lines()
            .last()
            .unwrap_or(""),
    )
    .expect("summary JSON");
    // The status saw a part of the session: never more ticks than the session ran.
    let total = summary["latency_ns"]["step"]["count"].as_u64().unwrap_or(0);
    assert!(
        total >= count(&b, "step"),
        "{total} < {}",
        count(&b, "step")
    );
    assert!(
        summary["loop"]["tick_lateness_ns"]["ticks"]
            .as_u64()
            .unwrap_or(0)
            >= lb,
        "{summary}"
    );

    // Nobody there: one line, failure.
    let (ok, _, err) = status(port, true);
    assert!(!ok);
    assert!(err.contains("no session's view"), "{err}");
}
