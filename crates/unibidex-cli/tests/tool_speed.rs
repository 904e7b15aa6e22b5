//! The tool-speed limit holds at the tool: a fast replay (both hands swinging ±0.3 m at 1.2 Hz,
//! peak hand speed 2.26 m/s) through the simulated physics cell, with the tool speed measured from
//! the follower's measured tool poses over 40 ms windows; and a NaN limit is refused before
//! anything moves.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The default limit, m/s.
const LIMIT_M_S: f64 = 1.0;
/// Tolerance on the measured tool speed over 40 ms windows: 2 % (the follower is a physics
/// simulation whose servo lags its command; see `control/mod.rs` for how the limit accounts for
/// it).
const TOLERANCE: f64 = 0.02;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("unibidex-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Writes the swing: 1 s at rest, then both hands swing sideways ±`amp` m at `hz` Hz, 90 Hz
/// samples, 6 s in all.
fn write_swing(path: &Path, amp: f64, hz: f64) {
    let mut text = String::new();
    for k in 0..540 {
        let t = f64::from(k) / 90.0;
        let s = if t < 1.0 {
            0.0
        } else {
            amp * (std::f64::consts::TAU * hz * (t - 1.0)).sin()
        };
        let arm = |x0: f64| {
            serde_json::json!({
                "position": [x0 + s, 1.0, -0.4],
                "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0],
                "gripper": 0.0,
                "engaged": true,
            })
        };
        let line = serde_json::json!({"t": t, "left": arm(-0.3), "right": arm(0.3)});
        text.push_str(&line.to_string());
        text.push('\n');
    }
    std::fs::write(path, text).expect("write the input log");
}

/// The largest tool speed of each arm over windows of `window_s`, from the trace's measured
/// tool positions.
fn max_window_speed(trace: &Path, window_s: f64) -> [f64; 2] {
    let text = std::fs::read_to_string(trace).expect("trace");
    let rows: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("trace line"))
        .collect();
    assert!(rows.len() > 100, "{} trace lines", rows.len());
    let t = |i: usize| rows[i]["t"].as_f64().expect("t");
    let dt = t(1) - t(0);
    let w = (window_s / dt).round() as usize;
    let mut best = [0.0f64; 2];
    for (k, arm) in ["left", "right"].into_iter().enumerate() {
        let p = |i: usize| -> [f64; 3] {
            let v = &rows[i]["tool"][arm]["position"];
            std::array::from_fn(|j| v[j].as_f64().expect("position"))
        };
        for i in 0..rows.len() - w {
            let (a, b) = (p(i), p(i + w));
            let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            best[k] = best[k].max(d / (t(i + w) - t(i)));
        }
    }
    best
}

#[test]
fn a_fast_replay_keeps_the_measured_tool_speed_within_the_limit() {
    let dir = temp_dir("tool-speed");
    for (amp, hz) in [(0.3, 1.2), (0.4, 1.0)] {
        let input = dir.join(format!("swing-{amp}-{hz}.jsonl"));
        let trace = dir.join(format!("trace-{amp}-{hz}.jsonl"));
        write_swing(&input, amp, hz);
        let out = bin()
            .args(["sim", "--input"])
            .arg(format!("replay:{}", input.display()))
            .arg("--trace")
            .arg(&trace)
            .output()
            .expect("run unibidex");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let speed = max_window_speed(&trace, 0.04);
        for s in speed {
            // The hands move at more than twice the limit: the limit is what holds the tool.
            assert!(
                s > 0.9 * LIMIT_M_S,
                "the swing did not reach the limit: {speed:?}"
            );
            assert!(
                s <= LIMIT_M_S * (1.0 + TOLERANCE),
                "±{amp} m at {hz} Hz: measured tool speed over 40 ms {s:.3} m/s exceeds {LIMIT_M_S} m/s + {}%",
                TOLERANCE * 100.0
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_nan_tool_speed_limit_is_refused_before_anything_moves() {
    let dir = temp_dir("tool-speed-nan");
    let input = dir.join("swing.jsonl");
    let trace = dir.join("trace.jsonl");
    let config = dir.join("nan.toml");
    write_swing(&input, 0.3, 1.2);
    std::fs::write(&config, "[pipeline.safety]\nmax_tool_speed_m_s = nan\n").expect("config");
    let out = bin()
        .args(["sim", "--input"])
        .arg(format!("replay:{}", input.display()))
        .arg("--trace")
        .arg(&trace)
        .arg("--config")
        .arg(&config)
        .output()
        .expect("run unibidex");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s"
        ),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!trace.exists(), "the session started");
    let _ = std::fs::remove_dir_all(&dir);
}
