//! `unibidex eval --operator leader:EMULATED`: the Table I routine run in real time through the
//! session loop, with the suite's simulated person moving the emulated leader arms; the rows in
//! the results file, and `eval --tabulate` over them.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

fn rows(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .expect("the results file")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON row"))
        .collect()
}

#[test]
fn a_person_at_the_emulated_leaders_completes_a_subtask_and_the_rows_tabulate() {
    let dir = std::env::temp_dir().join(format!("unibidex-eval-operator-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let results = dir.join("results.jsonl");

    let out = bin()
        .args([
            "eval",
            "--operator",
            "leader:EMULATED",
            "--controller",
            "unibidex",
            "--participant",
            "p1",
            "--subtask",
            "item-unpacking",
            "--json",
        ])
        .arg("--results")
        .arg(&results)
        .output()
        .expect("run unibidex eval --operator");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let r = rows(&results);
    assert_eq!(r.len(), 1, "{r:?}");
    let row = &r[0];
    assert_eq!(row["participant"], "p1");
    assert_eq!(row["modality"], "lf");
    assert_eq!(row["operator"], "leader:EMULATED");
    assert_eq!(row["controller"], "unibidex");
    assert_eq!(row["blind"], false);
    assert_eq!(row["subtask"], "item-unpacking");
    assert_eq!(row["success"], true, "{row}\n{stderr}");
    assert_eq!(row["ended"], "success");
    let t = row["time_s"].as_f64().expect("time");
    assert!(t > 1.0 && t < 25.0, "{t}");
    assert!(row["date"].as_str().is_some_and(|d| d.ends_with('Z')));
    // The printed rows are the file's.
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON rows");
    assert_eq!(printed[0], *row);

    // Blind, with a time limit too short for anyone: the row is filed as a timeout, and the
    // controller is revealed only after the run.
    let out = bin()
        .args([
            "eval",
            "--operator",
            "leader:EMULATED",
            "--blind",
            "--participant",
            "p2",
            "--subtask",
            "towel-folding",
            "--time-limit-scale",
            "0.1",
        ])
        .arg("--results")
        .arg(&results)
        .output()
        .expect("run unibidex eval --operator --blind");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("drawn at random"), "{stderr}");
    let reveal = stderr
        .find("the controller was")
        .expect("the controller revealed");
    assert!(
        stderr
            .find("subtask towel-folding:")
            .is_some_and(|i| i < reveal),
        "{stderr}"
    );
    let r = rows(&results);
    assert_eq!(r.len(), 2);
    assert_eq!(r[1]["blind"], true);
    assert_eq!(r[1]["ended"], "timeout", "{}", r[1]);
    let drawn = r[1]["controller"].as_str().expect("controller").to_string();
    assert!(
        stderr.contains(&format!("the controller was {drawn}")),
        "{stderr}"
    );

    let out = bin()
        .args(["eval", "--json", "--tabulate"])
        .arg(&results)
        .output()
        .expect("run unibidex eval --tabulate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON table");
    assert_eq!(t["participants"], 2);
    let cells = t["cells"].as_array().expect("cells");
    let unpack = cells
        .iter()
        .find(|c| c["controller"] == "unibidex" && c["subtask"] == "item-unpacking")
        .expect("the unibidex item-unpacking cell");
    assert_eq!(unpack["successes"], 1);
    assert!(
        unpack["wilson95"]["lo"]
            .as_f64()
            .is_some_and(|lo| lo > 0.0 && lo < 1.0)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn operator_runs_need_a_controller_choice_and_a_participant_for_results() {
    let out = bin()
        .args(["eval", "--operator", "leader:EMULATED"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--blind"));
    let out = bin()
        .args([
            "eval",
            "--operator",
            "vr",
            "--controller",
            "naive",
            "--results",
            "/nonexistent/r.jsonl",
        ])
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--participant"));
    let out = bin()
        .args(["eval", "--operator", "scripted", "--controller", "naive"])
        .output()
        .expect("run");
    assert!(!out.status.success());
}
