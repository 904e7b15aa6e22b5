//! `unibidex bench loop`: both loops run, take turns, and report full distributions.

use std::process::Command;

#[test]
fn bench_loop_reports_the_floor_and_our_loop() {
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args([
            "bench",
            "loop",
            "--seconds",
            "1",
            "--block",
            "0.5",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for side in ["floor", "ours"] {
        let q = &v[side];
        // Two turns of 0.5 s at 250 Hz each.
        let ticks = q["ticks"].as_u64().unwrap();
        assert!((240..=260).contains(&ticks), "{side}: {ticks} ticks");
        let (p50, p99, p999, max) = (
            q["p50"].as_f64().unwrap(),
            q["p99"].as_f64().unwrap(),
            q["p999"].as_f64().unwrap(),
            q["max"].as_f64().unwrap(),
        );
        assert!(
            p50 > 0.0 && p50 <= p99 && p99 <= p999 && p999 <= max,
            "{side}: {q}"
        );
    }
    assert_eq!(v["period_ns"], 4_000_000);
    assert_eq!(v["load"], "none");
    assert!(v["p99_ratio"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_loop_refuses_a_bad_duration() {
    let out = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(["bench", "loop", "--seconds", "nan"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("out of range"), "{err}");
}

/// `[loop]` of the config: a pinned control CPU is reported, a CPU the process cannot use and a
/// priority outside 1–99 are refused before anything runs.
#[test]
fn loop_settings_pin_the_control_thread_or_are_refused() {
    let dir = std::env::temp_dir().join(format!("unibidex-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |toml: &str| {
        let p = dir.join("loop.toml");
        std::fs::write(&p, toml).unwrap();
        Command::new(env!("CARGO_BIN_EXE_unibidex"))
            .args([
                "sim",
                "--realtime",
                "--follower",
                "kinematic",
                "--duration",
                "0.5",
                "--json",
            ])
            .arg("--config")
            .arg(&p)
            .output()
            .unwrap()
    };
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    // What a session reports of its scheduling under `toml`.
    let sched_of = |toml: &str| {
        let out = run(toml);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        v["loop"]["scheduling"].as_str().unwrap().to_string()
    };
    if cpus >= 2 {
        let sched = sched_of("[loop]\ncpu = 1\n");
        assert!(sched.ends_with(", CPU 1"), "{sched}");
    }
    // `auto` (the default) gives a real-time session the highest CPU where there are three or
    // more; `none` leaves the control thread unpinned.
    let auto = sched_of("[loop]\n");
    if cpus >= 3 {
        assert!(auto.contains(", CPU "), "{auto}");
    } else {
        assert!(!auto.contains("CPU"), "{auto}");
    }
    let none = sched_of("[loop]\ncpu = \"none\"\n");
    assert!(!none.contains("CPU"), "{none}");
    let out = run("[loop]\ncpu = \"fast\"\n");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("auto") && err.lines().count() == 1, "{err}");
    let out = run("[loop]\ncpu = 4096\n");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("loop.cpu = 4096") && err.lines().count() == 1,
        "{err}"
    );
    let out = run("[loop]\npriority = 100\n");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("loop.priority = 100"));
}
