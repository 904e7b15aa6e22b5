//! `unibidex leader check --hold --port EMULATED`: an emulated GELLO arm with the leader model's
//! gravity is let go without and with gravity compensation; the check says whether it held.

use std::process::Command;

fn check(extra: &[&str]) -> (bool, serde_json::Value) {
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(["leader", "check", "--hold", "--port", "EMULATED", "--json"])
        .args(["--seconds", "1.5"])
        .args(extra)
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("{e}: {text} {}", String::from_utf8_lossy(&out.stderr)));
    (out.status.success(), v)
}

fn max_drift(v: &serde_json::Value, run: usize) -> f64 {
    v["runs"][run]["max_drift_deg"].as_f64().expect("a drift")
}

#[test]
fn compensation_holds_an_exactly_built_leader_and_the_check_says_when_it_does_not() {
    // Built without assembly errors: without compensation the arm falls tens of degrees, with it
    // it stays within a degree.
    let (ok, v) = check(&["--assembly-error-deg", "0"]);
    assert!(ok, "{v}");
    assert_eq!(v["holds"], true);
    assert_eq!(v["runs"][0]["compensated"], false);
    assert_eq!(v["runs"][1]["compensated"], true);
    assert!(max_drift(&v, 0) > 20.0, "{v}");
    assert!(max_drift(&v, 1) < 1.0, "{v}");
    assert!(v["runs"][1]["max_gravity_nm"].as_f64().expect("gravity") > 0.1);
    // With the emulator's default build (servos up to 2° off their quarter turns, which the
    // calibration cannot see) the model's gravity is computed at joints that far off, and the
    // frictionless emulated arm drifts: the check fails and says so.
    let (ok, v) = check(&[]);
    assert!(!ok, "{v}");
    assert_eq!(v["holds"], false);
    assert!(max_drift(&v, 1) > 1.0, "{v}");
    assert!(max_drift(&v, 1) < max_drift(&v, 0), "{v}");
}

/// One `leader bus rendering` log line's `key=value` fields.
fn fields(line: &str) -> std::collections::HashMap<String, String> {
    line.split_whitespace()
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.trim_matches('"').to_string()))
        .collect()
}

#[test]
fn the_leader_buses_get_the_contact_torque_during_the_press_and_only_compensation_in_free_motion() {
    let dir = std::env::temp_dir().join(format!("unibidex-leader-press-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cfg = dir.join("leader.toml");
    std::fs::write(
        &cfg,
        "[leader_haptics.left]\ngravity = true\n[leader_haptics.right]\ngravity = true\n",
    )
    .expect("config");
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args([
            "--log",
            "info",
            "sim",
            "--scripted",
            "press",
            "--input",
            "leader:EMULATED",
        ])
        .arg("--json")
        .arg("--config")
        .arg(&cfg)
        .env("UNIBIDEX_NO_RT", "1")
        .output()
        .expect("runs");
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).expect("summary");
    for arm in ["left", "right"] {
        // The press happened on the followers, through the leader buses' input.
        assert!(
            summary["contact_events"][arm].as_u64().unwrap_or(0) >= 2,
            "{summary}"
        );
        let line = err
            .lines()
            .find(|l| l.contains("leader bus rendering") && l.contains(&format!("arm=\"{arm}\"")))
            .unwrap_or_else(|| panic!("no rendering line for {arm}: {err}"));
        let f = fields(line);
        let num = |k: &str| -> f64 { f[k].parse().unwrap_or_else(|_| panic!("{k} in {line}")) };
        // Free motion: the reader thread rendered no contact torque at all, only the leader's
        // gravity compensation (and damping).
        assert!(num("free_ticks") > 1000.0, "{line}");
        assert_eq!(num("free_contact_max_nm"), 0.0, "{line}");
        assert!(num("gravity_max_nm") > 0.1, "{line}");
        // In contact: the contact torque the cue asked for, exactly.
        assert!(num("contact_ticks") > 100.0, "{line}");
        assert!(num("contact_max_nm") > 0.1, "{line}");
        assert_eq!(num("contact_error_max_nm"), 0.0, "{line}");
    }
}
