//! `unibidex bench latency`: the whole chain on loopback (a VR client, the WebXR server, the
//! pipeline, the xArm driver, two xArm emulators), against the floor from the same run.
//!
//! The figures are checked against what is known about them: every journey is its tick wait
//! plus the rest, so `glass_to_wire` dominates both `tick_wait` and `ours`; a frame made a known
//! time before it is sent (`--frame-age`) lengthens `glass_to_wire` and `ours` by that time, and
//! the server's own clock-offset estimate of the device → server stage reads it too; a 250 Hz
//! tick makes a 90 Hz frame wait up to one period, and a tick on the frame's arrival much less;
//! a leader sample's journey starts with the Sync Read on the 4 Mbps bus (0.47 ms on the wire).

use std::process::Command;

fn bench(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(["bench", "latency", "--json", "--block", "0.5"])
        .args(args)
        .output()
        .expect("run unibidex");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// `(p50, p99, max)` in µs of one figure, checked to be ordered and positive.
fn q(v: &serde_json::Value, name: &str) -> (f64, f64, f64) {
    let f = |k: &str| {
        v[name][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}.{k} in {v}"))
    };
    let (p50, p99, max) = (f("p50_us"), f("p99_us"), f("max_us"));
    assert!(
        p50 > 0.0 && p50 <= p99 && p99 <= max,
        "{name}: {p50} {p99} {max}"
    );
    (p50, p99, max)
}

#[test]
fn bench_latency_reports_the_chain_next_to_the_floor() {
    let v = bench(&["--seconds", "2"]);
    let floor = q(&v, "floor");
    let g2w = q(&v, "glass_to_wire");
    let wait = q(&v, "tick_wait");
    let ours = q(&v, "ours");
    // Each journey is its wait plus the rest: quantile by quantile, the whole dominates.
    assert!(g2w.0 >= wait.0 && g2w.0 >= ours.0, "{v}");
    assert!(g2w.2 >= wait.2 && g2w.2 >= ours.2, "{v}");
    // A 90 Hz frame waits within one 4 ms period for a 250 Hz tick, 2 ms on average.
    assert!(wait.0 > 100.0 && wait.0 < 4_000.0, "{v}");
    // The floor is a sleep's lateness: microseconds to a few milliseconds on a loaded host.
    assert!(floor.0 < 2_000.0, "{v}");
    // About 90 frames a second for 2 s, two arms each.
    let matched = v["by_phase"]["fixed"]["matched"].as_u64().unwrap_or(0);
    assert!(matched >= 150, "{v}");
    assert_eq!(v["input"], "vr");
    assert_eq!(v["phase"], "fixed");
    assert!(v["goal_met"].is_boolean());
}

#[test]
fn a_known_frame_age_and_the_tick_phase_show_in_their_stages() {
    let age_ms = 20.0;
    let v = bench(&[
        "--seconds",
        "2",
        "--frame-age",
        "20",
        "--phase",
        "fixed,on-sample",
    ]);
    let age_us = age_ms * 1e3;
    for phase in ["fixed", "on-sample"] {
        let p = &v["by_phase"][phase];
        let g2w = q(p, "glass_to_wire");
        let ours = q(p, "ours");
        let to_server = q(p, "to_server");
        // The age comes on top of a loopback journey of well under 10 ms at the median.
        assert!(g2w.0 >= age_us && g2w.0 < age_us + 10_000.0, "{phase}: {p}");
        assert!(
            ours.0 >= age_us && ours.0 < age_us + 5_000.0,
            "{phase}: {p}"
        );
        assert!(
            to_server.0 >= age_us && to_server.0 < age_us + 5_000.0,
            "{phase}: {p}"
        );
        // The server's estimate through the clock offset of the page's clock reads it as well.
        let d2s = q(p, "device_to_server");
        assert!((d2s.0 - age_us).abs() < 5_000.0, "{phase}: {p}");
    }
    let fixed = q(&v["by_phase"]["fixed"], "tick_wait");
    let on_sample = q(&v["by_phase"]["on-sample"], "tick_wait");
    assert!(fixed.0 > 300.0 && fixed.0 < 3_700.0, "{v}");
    assert!(on_sample.0 < 1_000.0 && on_sample.0 < fixed.0, "{v}");
}

#[test]
fn leader_samples_start_with_their_bus_read() {
    let v = bench(&["--seconds", "1", "--input", "leader"]);
    assert_eq!(v["input"], "leader");
    let p = &v["by_phase"]["fixed"];
    let to_server = q(p, "to_server");
    // A Sync Read of 8 servos at 4 Mbps takes 0.47 ms on the wire alone.
    assert!(to_server.0 >= 450.0 && to_server.0 < 3_000.0, "{p}");
    let g2w = q(p, "glass_to_wire");
    let wait = q(p, "tick_wait");
    assert!(g2w.0 >= to_server.0 && g2w.0 >= wait.0, "{p}");
    // The buses read faster than the loop ticks: a sample waits within one period.
    assert!(wait.0 < 4_000.0, "{p}");
    assert!(p["matched"].as_u64().unwrap_or(0) >= 200, "{p}");
}
