//! Recording hygiene through the binary: exporting a raw log twice (or into the dataset it was
//! recorded into) adds its episodes once; `dataset repair` does not duplicate; controller,
//! modality and version are in the dataset and shown by `dataset info`; a refused start leaves
//! no directory behind and an existing dataset untouched; `sim --record` and `dataset export`
//! treat a cut-off last episode the same way.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use unibidex_record::dataset::parquet_io;

/// A fresh scratch directory, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("unibidex-hyg-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run unibidex")
}

fn ok(args: &[&str]) -> (String, String) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "unibidex {args:?} failed: {err}");
    (String::from_utf8_lossy(&out.stdout).into_owned(), err)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `sim --record` on the kinematic follower (no cameras); returns the session's raw log.
fn record(dir: &Path, extra: &[&str]) -> PathBuf {
    let mut args = vec!["sim", "--follower", "kinematic", "--record", s(dir)];
    args.extend_from_slice(extra);
    ok(&args);
    let logs: Vec<PathBuf> = std::fs::read_dir(dir.join("raw"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    logs[0].clone()
}

fn info(dir: &Path) -> serde_json::Value {
    let (out, _) = ok(&["dataset", "info", s(dir), "--json"]);
    serde_json::from_str(&out).unwrap()
}

/// Per episode: length, task, cut-off mark, source tick.
fn episodes(dir: &Path) -> Vec<(i64, String, Option<bool>, Option<i64>)> {
    info(dir)["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["length"].as_i64().unwrap(),
                e["tasks"][0].as_str().unwrap().to_string(),
                e["cut_off"].as_bool(),
                e["source_start_tick"].as_i64(),
            )
        })
        .collect()
}

/// The data files under `dir`, sorted.
fn data_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = Vec::new();
    for c in std::fs::read_dir(dir.join("data")).unwrap().flatten() {
        for f in std::fs::read_dir(c.path()).unwrap().flatten() {
            files.push(f.path());
        }
    }
    files.sort();
    files
}

/// Asserts that two datasets hold the same frames: every data file's rows, column by column,
/// bit for bit. `observation.velocity` is left out: rebuilt from the raw log it can differ in
/// the last bit of a float32 (a few rows in a thousand, relative 1e-7).
fn same_data(a: &Path, b: &Path) {
    let (fa, fb) = (data_files(a), data_files(b));
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        let (rx, ry) = (
            parquet_io::read_batches(x).unwrap(),
            parquet_io::read_batches(y).unwrap(),
        );
        assert!(!rx.is_empty());
        assert_eq!(rx.len(), ry.len());
        for (bx, by) in rx.iter().zip(&ry) {
            let schema = bx.schema();
            let cols: Vec<usize> = (0..schema.fields().len())
                .filter(|&i| schema.field(i).name() != "observation.velocity")
                .collect();
            assert!(cols.len() + 1 == schema.fields().len());
            assert!(
                bx.project(&cols).unwrap() == by.project(&cols).unwrap(),
                "{} and {} differ",
                x.display(),
                y.display()
            );
        }
    }
}

#[test]
fn a_log_exported_twice_or_into_its_own_dataset_adds_its_episodes_once() {
    let tmp = Scratch::new("twice");
    let live = tmp.path().join("live");
    let log = record(
        &live,
        &[
            "--duration",
            "6",
            "--controller",
            "naive-vr",
            "--modality",
            "vr",
        ],
    );
    let out = tmp.path().join("out");
    let (first, _) = ok(&["dataset", "export", s(&log), s(&out)]);
    assert!(first.starts_with("exported 2 episodes"), "{first}");
    let (second, err) = ok(&["dataset", "export", s(&log), s(&out)]);
    assert!(second.starts_with("exported 0 episodes"), "{second}");
    assert!(
        err.contains("2 of its episodes are already in")
            && err.contains("--allow-duplicates")
            && err.contains(s(&log)),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!(info(&out)["total_episodes"], 2);

    // Into the dataset the log was recorded into: nothing new.
    let (again, _) = ok(&["dataset", "export", s(&log), s(&live)]);
    assert!(again.starts_with("exported 0 episodes"), "{again}");
    assert_eq!(info(&live)["total_episodes"], 2);

    // Forced.
    let (forced, _) = ok(&["dataset", "export", "--allow-duplicates", s(&log), s(&out)]);
    assert!(forced.starts_with("exported 2 episodes"), "{forced}");
    assert_eq!(info(&out)["total_episodes"], 4);

    // `dataset repair` asked to rebuild an episode that is already saved adds nothing.
    let tick = episodes(&live)[1].3.unwrap();
    std::fs::write(
        live.join("raw/unsaved-episodes.jsonl"),
        format!(
            "{}\n",
            serde_json::json!({"raw_log": log, "start_tick": tick, "task": "handover",
                "reason": "test"})
        ),
    )
    .unwrap();
    let (rep, _) = ok(&["dataset", "repair", s(&live)]);
    assert!(rep.contains("already in the dataset"), "{rep}");
    assert_eq!(info(&live)["total_episodes"], 2);
    assert!(!live.join("raw/unsaved-episodes.jsonl").exists());
}

#[test]
fn controller_modality_and_version_are_stored_and_shown() {
    let tmp = Scratch::new("meta");
    let live = tmp.path().join("live");
    let log = record(
        &live,
        &[
            "--duration",
            "3",
            "--controller",
            "naive-vr",
            "--modality",
            "vr",
        ],
    );
    let v = info(&live);
    let u = &v["unibidex"];
    assert_eq!(u["controllers"], serde_json::json!(["naive-vr"]));
    assert_eq!(u["modalities"], serde_json::json!(["vr"]));
    assert_eq!(u["version"], env!("CARGO_PKG_VERSION"));
    for e in v["episodes"].as_array().unwrap() {
        assert_eq!(e["controller"], "naive-vr");
        assert_eq!(e["modality"], "vr");
        assert_eq!(e["version"], env!("CARGO_PKG_VERSION"));
        assert!(
            e["source_log"].as_str().is_some_and(|l| l.len() == 32),
            "{e}"
        );
    }
    // The raw log carries them too, so an export fills the same fields.
    let out = tmp.path().join("out");
    ok(&["dataset", "export", s(&log), s(&out)]);
    let w = info(&out);
    assert_eq!(w["unibidex"]["controllers"], u["controllers"]);
    assert_eq!(
        w["episodes"][0]["source_log"],
        v["episodes"][0]["source_log"]
    );
    let (text, _) = ok(&["dataset", "info", s(&live)]);
    assert!(text.contains("controllers    naive-vr"), "{text}");
    assert!(text.contains("modalities     vr"), "{text}");
    assert!(
        text.contains(&format!("naive-vr/vr v{}", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
}

#[test]
fn sim_record_and_export_treat_a_cut_off_last_episode_alike() {
    let tmp = Scratch::new("cutoff");
    // 6 s end inside the second scripted motion: by default it is saved and marked.
    let live = tmp.path().join("live");
    let log = record(&live, &["--duration", "6"]);
    let eps = episodes(&live);
    assert_eq!(eps.len(), 2);
    assert_eq!(eps[0].2, Some(false));
    assert_eq!(eps[1].2, Some(true));
    let out = tmp.path().join("out");
    let (msg, _) = ok(&["dataset", "export", s(&log), s(&out)]);
    assert!(msg.contains("1 cut off"), "{msg}");
    assert_eq!(episodes(&out), eps);
    same_data(&out, &live);

    // A closed-loop replay of that log cuts the same episode off at its own end.
    let replayed = tmp.path().join("replayed");
    ok(&[
        "replay",
        s(&log),
        "--follower",
        "kinematic",
        "--record",
        s(&replayed),
    ]);
    let marks: Vec<Option<bool>> = episodes(&replayed).iter().map(|e| e.2).collect();
    assert_eq!(marks, [Some(false), Some(true)]);

    // --drop-partial: dropped, live and on export.
    let live2 = tmp.path().join("live2");
    let log2 = record(&live2, &["--duration", "6", "--drop-partial"]);
    let eps2 = episodes(&live2);
    assert_eq!(eps2.len(), 1);
    let out2 = tmp.path().join("out2");
    ok(&["dataset", "export", "--drop-partial", s(&log2), s(&out2)]);
    assert_eq!(episodes(&out2), eps2);
    same_data(&out2, &live2);
    let out3 = tmp.path().join("out3");
    ok(&["dataset", "export", "--drop-partial", s(&log), s(&out3)]);
    assert_eq!(episodes(&out3), eps2);

    // The whole script: the last motion ends with the session, complete, not cut off.
    let full = tmp.path().join("full");
    let log3 = record(&full, &[]);
    let eps3 = episodes(&full);
    assert!(eps3.len() >= 3);
    assert!(eps3.iter().all(|e| e.2 == Some(false)), "{eps3:?}");
    let out4 = tmp.path().join("out4");
    ok(&["dataset", "export", "--drop-partial", s(&log3), s(&out4)]);
    assert_eq!(episodes(&out4), eps3);
    same_data(&out4, &full);
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let b = std::fs::read(&p).unwrap();
                out.push((p, b));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_refused_start_leaves_no_directory_and_an_existing_dataset_untouched() {
    let tmp = Scratch::new("refused");
    let new = tmp.path().join("new/ds");
    let no_ffmpeg = tmp.path().join("empty-path");
    std::fs::create_dir(&no_ffmpeg).unwrap();
    let bad_config = tmp.path().join("bad.toml");
    std::fs::write(&bad_config, "[pipeline]\nno_such_key = 1\n").unwrap();
    let bad_cameras = tmp.path().join("cams.toml");
    std::fs::write(
        &bad_cameras,
        "[[cameras]]\nname = \"scene\"\ndevice = \"/dev/nonexistent-video\"\nwidth = 640\n\
         height = 480\nfps = 30\n",
    )
    .unwrap();
    let existing = tmp.path().join("existing");
    record(&existing, &["--duration", "2"]);
    let before = snapshot(&existing);

    for dir in [&new, &existing] {
        let d = s(dir);
        let cases: Vec<(Vec<&str>, Option<&Path>)> = vec![
            // ffmpeg missing, with the default cameras of the simulated cell.
            (
                vec!["sim", "--record", d, "--cameras", "all", "--duration", "1"],
                Some(&no_ffmpeg),
            ),
            // A camera that is not configured.
            (
                vec![
                    "sim",
                    "--record",
                    d,
                    "--cameras",
                    "nosuch",
                    "--duration",
                    "1",
                ],
                None,
            ),
            // A camera device that does not exist.
            (
                vec![
                    "sim",
                    "--record",
                    d,
                    "--config",
                    s(&bad_cameras),
                    "--duration",
                    "1",
                ],
                None,
            ),
            // A config error.
            (
                vec![
                    "sim",
                    "--record",
                    d,
                    "--config",
                    s(&bad_config),
                    "--duration",
                    "1",
                ],
                None,
            ),
            // A pedal that does not exist.
            (
                vec![
                    "sim",
                    "--follower",
                    "kinematic",
                    "--record",
                    d,
                    "--pedal",
                    "/nonexistent/pedal",
                    "--duration",
                    "1",
                ],
                None,
            ),
        ];
        for (args, path) in cases {
            let mut c = bin();
            c.args(&args);
            if let Some(p) = path {
                c.env("PATH", p);
            }
            let out = c.output().unwrap();
            assert!(!out.status.success(), "{args:?} was accepted");
            assert!(
                !tmp.path().join("new").exists(),
                "{args:?} left {}",
                new.display()
            );
        }
    }
    assert_eq!(snapshot(&existing), before);

    // An unwritable place.
    let out = run(&[
        "sim",
        "--follower",
        "kinematic",
        "--record",
        "/proc/unibidex-no/ds",
        "--duration",
        "1",
    ]);
    assert!(!out.status.success());
    assert!(!Path::new("/proc/unibidex-no").exists());

    // A failed export into a new directory.
    let target = tmp.path().join("export/ds");
    let out = run(&["dataset", "export", "/nonexistent.mcap", s(&target)]);
    assert!(!out.status.success());
    assert!(!tmp.path().join("export").exists());
}
