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
