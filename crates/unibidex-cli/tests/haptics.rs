//! `unibidex haptics identify`, `haptics check` and `sim --scripted press` against the simulated
//! cell: the identification is stored per arm and loaded by a session through the config; in the
//! press scene the simulator's contact force follows the commanded profile, and the session's
//! estimator finds every press the contact solver reports, with no false contact, where the
//! static formula reports contact in free motion.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("unibidex-haptics-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn unibidex(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(args)
        .env("UNIBIDEX_NO_RT", "1")
        .output()
        .expect("run unibidex")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn identify_stores_each_arm_and_a_session_loads_it_through_the_config() {
    let dir = temp_dir("identify");
    let file = dir.join("haptics_identification.toml");
    let out = unibidex(&[
        "haptics",
        "identify",
        "--duration",
        "3",
        "--json",
        "--out",
        file.to_str().expect("path"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    for arm in ["sim/left", "sim/right"] {
        let e = &v[arm];
        let before = e["rms_before_nm"].as_array().expect("rms before");
        let after = e["rms_after_nm"].as_array().expect("rms after");
        assert_eq!(before.len(), 7);
        for (b, a) in before.iter().zip(after) {
            let (b, a) = (b.as_f64().expect("f64"), a.as_f64().expect("f64"));
            // A least-squares fit with an offset never leaves more than it was given.
            assert!(
                a <= b + 1e-9 && a.is_finite(),
                "{arm}: {a} after, {b} before"
            );
        }
        assert!(e["samples"].as_u64().expect("samples") > 400, "{e}");
    }
    let stored = std::fs::read_to_string(&file).expect("stored file");
    assert!(
        stored.contains("[arms.\"sim/left\"]") && stored.contains("[arms.\"sim/right\"]"),
        "{stored}"
    );
    // A session loads it (a relative path is taken from the config file's directory).
    let cfg = dir.join("cfg.toml");
    std::fs::write(
        &cfg,
        "haptics_identification = \"haptics_identification.toml\"\n",
    )
    .expect("config");
    let run = unibidex(&[
        "sim",
        "--duration",
        "0.5",
        "--json",
        "--config",
        cfg.to_str().expect("path"),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    // A missing file is refused with what to do.
    std::fs::write(&cfg, "haptics_identification = \"missing.toml\"\n").expect("config");
    let run = unibidex(&[
        "sim",
        "--duration",
        "0.5",
        "--config",
        cfg.to_str().expect("path"),
    ]);
    assert!(!run.status.success());
    let e = text(&run.stderr);
    assert!(
        e.contains("missing.toml") && e.contains("haptics identify"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_press_scene_is_detected_by_the_observer_and_not_only_by_the_static_formula() {
    let out = unibidex(&["haptics", "check", "--scripted", "press", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    println!("{v}");
    let est = v["estimators"].as_array().expect("estimators");
    let (obs, stat) = (&est[0], &est[1]);
    assert_eq!(obs["estimator"], "momentum");
    assert_eq!(stat["estimator"], "static");
    // Three presses per arm (5, 10 and 20 N), every one found, nothing else. The force rises
    // over a second, so the estimate reaches the detection threshold (1 N·m, about 4 N at the
    // tool) a while after the true force passes 2 N.
    assert!(obs["detected"].as_u64().expect("detected") >= 6, "{obs}");
    assert_eq!(obs["missed"], 0, "{obs}");
    assert_eq!(obs["false_contacts"], 0, "{obs}");
    assert!(
        obs["latency_max_ms"].as_f64().expect("latency") <= 400.0,
        "{obs}"
    );
    assert_eq!(v["contact_events"]["left"], 3, "{v}");
    assert_eq!(v["contact_events"]["right"], 3, "{v}");
    // The estimated force along the true one within 10% RMS over the presses.
    let rel = obs["force_rms_error_n"].as_f64().expect("error")
        / obs["true_force_rms_n"].as_f64().expect("truth");
    assert!(rel < 0.1, "{rel}");
    // The simulator's force follows the commanded profile: within 0.5 N over the holds, within
    // 1.5 N RMS over the whole presses (the first touch of each press is most of it).
    let p = &v["press_profile"];
    assert!(p["press_ticks"].as_u64().expect("ticks") > 4000, "{p}");
    assert!(p["hold_rms_error_n"].as_f64().expect("hold") < 0.5, "{p}");
    assert!(p["rms_error_n"].as_f64().expect("rms") < 1.5, "{p}");
    // In free motion the observer stays below the deadband; the static formula does not, and
    // reports contacts where there are none.
    let peak = |e: &serde_json::Value| {
        e["free_raw_max_nm"]
            .as_array()
            .expect("max")
            .iter()
            .map(|x| x.as_f64().expect("f64"))
            .fold(0.0, f64::max)
    };
    assert!(peak(obs) < 0.3, "{obs}");
    assert!(peak(stat) > 1.0, "{stat}");
    assert!(
        stat["false_contacts"].as_u64().expect("false") > 0,
        "{stat}"
    );
}

#[test]
fn the_press_trace_carries_the_true_contact_force_and_the_contact_flags() {
    let dir = temp_dir("press-trace");
    let trace = dir.join("trace.jsonl");
    let out = unibidex(&[
        "sim",
        "--scripted",
        "press",
        "--duration",
        "4.6",
        "--trace",
        trace.to_str().expect("path"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .expect("trace")
        .lines()
        .map(|l| serde_json::from_str(l).expect("line"))
        .collect();
    let force = |l: &serde_json::Value, key: &str, arm: &str| -> f64 {
        l[key][arm]
            .as_array()
            .expect("force")
            .iter()
            .map(|x| x.as_f64().expect("f64").powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let first_true = lines
        .iter()
        .position(|l| force(l, "contact_force_true", "left") >= 2.0);
    let first_flag = lines.iter().position(|l| l["contact"][0] == true);
    let (Some(a), Some(b)) = (first_true, first_flag) else {
        panic!("no press in the trace: {first_true:?} {first_flag:?}");
    };
    // Flagged after the true force passes 2 N (the touch), within 100 ticks: the wanted force
    // rises over a second, and the estimate reaches the detection threshold (1 N·m, about 4 N)
    // on the way.
    assert!(
        b >= a && b <= a + 100,
        "true contact at tick {a}, flagged at {b}"
    );
    // The first hold (5 N from 3.5 s on): the true force is the wanted one.
    for l in lines.iter().filter(|l| l["t"].as_f64().expect("t") >= 3.6) {
        for arm in ["left", "right"] {
            let want = force(l, "contact_force_goal", arm);
            let got = force(l, "contact_force_true", arm);
            assert_eq!(want, 5.0, "{l}");
            assert!((got - want).abs() < 0.5, "{arm}: {got} N against {want} N");
        }
    }
    assert_eq!(lines[a]["tau_ext"].as_array().expect("tau_ext").len(), 14);
    let _ = std::fs::remove_dir_all(&dir);
}
