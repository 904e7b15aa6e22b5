//! Latency per stage in the `sim` summary: with scripted input the device → server stage is zero
//! by definition, the step's stages are timed and non-zero, and the text summary prints them.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

#[test]
fn sim_reports_latency_per_stage() {
    let out = bin()
        .args([
            "sim",
            "--json",
            "--duration",
            "3",
            "--follower",
            "kinematic",
        ])
        .output()
        .expect("run unibidex");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().expect("output");
    let v: serde_json::Value = serde_json::from_str(line).expect("json");
    let l = &v["latency_ns"];
    let get = |stage: &str, k: &str| {
        l[stage][k]
            .as_u64()
            .unwrap_or_else(|| panic!("{stage}.{k}: {l}"))
    };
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
    assert!(l["clock_offset_uncertainty"].is_null(), "{l}");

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
}
