//! `unibidex eval --qref`: the per-task Q_ref sets side by side with the global one, and the
//! recorded sets in the file format `unibidex calibrate` writes.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

/// The `[[pair]]` tables of a Q_ref file: each pair's keys, in order.
fn pair_keys(text: &str) -> Vec<Vec<String>> {
    let v: toml::Value = toml::from_str(text).expect("a TOML Q_ref file");
    v["pair"]
        .as_array()
        .expect("[[pair]] tables")
        .iter()
        .map(|p| {
            let mut k: Vec<String> = p.as_table().expect("table").keys().cloned().collect();
            k.sort();
            k
        })
        .collect()
}

#[test]
fn eval_qref_both_quick_reports_both_and_writes_loadable_task_sets() {
    let dir = std::env::temp_dir().join(format!("unibidex-eval-qref-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let report = dir.join("report");
    let out = bin()
        .args([
            "eval",
            "--quick",
            "--qref",
            "both",
            "--json",
            "--no-progress",
        ])
        .arg("--report")
        .arg(&report)
        .output()
        .expect("run unibidex eval");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let cells: Vec<(String, String, String)> = v["results"]
        .as_array()
        .expect("results")
        .iter()
        .map(|c| {
            (
                c["modality"].as_str().unwrap_or("").to_string(),
                c["controller"].as_str().unwrap_or("").to_string(),
                c["qref"].as_str().unwrap_or("-").to_string(),
            )
        })
        .collect();
    let want = [
        ("vr", "unibidex", "task"),
        ("vr", "unibidex", "global"),
        ("vr", "naive-vr", "-"),
        ("lf", "unibidex", "task"),
        ("lf", "unibidex", "global"),
        ("lf", "naive-lf", "-"),
    ];
    assert_eq!(
        cells,
        want.map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()))
    );
    // Task against global Q_ref is tested for both modalities, per subtask and overall.
    let task_vs_global = v["comparisons"]
        .as_array()
        .expect("comparisons")
        .iter()
        .filter(|c| c["method_qref"] == "task" && c["baseline_qref"] == "global")
        .count();
    assert_eq!(task_vs_global, 2 * 6);
    assert_eq!(v["task_qref"].as_array().map(Vec::len), Some(5));
    let table = std::fs::read_to_string(report.join("table.md")).expect("table.md");
    assert!(table.contains("UniBiDex (LF), task Q_ref"), "{table}");
    assert!(table.contains("UniBiDex (LF), global Q_ref"), "{table}");

    // A set recorded by eval has the format `unibidex calibrate` writes, and a config's
    // `qref = …` loads it.
    let recorded = report.join("qref-shelf-organization-seed0.toml");
    let eval_text = std::fs::read_to_string(&recorded).expect("recorded set");
    let cal = dir.join("calibrated.toml");
    let out = bin()
        .arg("calibrate")
        .arg("-o")
        .arg(&cal)
        .output()
        .expect("run unibidex calibrate");
    assert!(out.status.success());
    let cal_text = std::fs::read_to_string(&cal).expect("calibrated set");
    assert!(eval_text.starts_with("# Q_ref recorded by `unibidex eval`"));
    assert!(cal_text.starts_with("# Q_ref recorded by `unibidex calibrate`"));
    let (e, c) = (pair_keys(&eval_text), pair_keys(&cal_text));
    assert_eq!(e.len(), 10);
    assert_eq!(e[0], c[0]);
    assert!(e.iter().all(|k| k == &e[0]));
    let cfg = report.join("cfg.toml");
    std::fs::write(&cfg, "qref = \"qref-shelf-organization-seed0.toml\"\n").expect("write");
    let out = bin()
        .args([
            "sim",
            "--json",
            "--duration",
            "1",
            "--follower",
            "kinematic",
        ])
        .arg("--config")
        .arg(&cfg)
        .output()
        .expect("run unibidex sim");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}
