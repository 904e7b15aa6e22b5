//! Dataset writing end to end: episodes, discard, append, refusal of other versions and feature
//! sets, a full disk, repair after an interrupted save, export from the raw log, replay.

use arrow_array::cast::AsArray;
use arrow_array::types::Float32Type;
use std::path::{Path, PathBuf};
use unibidex_core::{Arm, Nanos, Sample};
use unibidex_hal::{InputDevice, Poll};
use unibidex_record::dataset::{
    DatasetOptions, DatasetWriter, EpisodeFrames, parquet_io, summarize,
};
use unibidex_record::rawlog::read_log;
use unibidex_record::synth::{PERIOD_NS, joint, record};
use unibidex_record::{
    ByteBudget, CycleSink, EpisodeCmd, FeatureSet, McapInput, RecordError, Recorder,
    RecorderConfig, export_log,
};

/// Drives a recorder: `idle` records, then per episode `(task, ticks, keep)`.
fn run_session(
    root: &Path,
    first_tick: u64,
    plan: &[(&str, u64, bool)],
) -> (u64, Vec<u64>, PathBuf) {
    let mut cfg = RecorderConfig::new(root);
    cfg.queue_capacity = 1 << 16;
    let rec = Recorder::start(cfg).unwrap();
    let log = rec.raw_log_path().unwrap().to_path_buf();
    let mut sink = rec.sink();
    let mut tick = first_tick;
    let mut starts = Vec::new();
    for _ in 0..10 {
        sink.push(&record(tick));
        tick += 1;
    }
    for (task, n, keep) in plan {
        let id = rec.intern_task(task);
        sink.episode(EpisodeCmd::Start(id));
        if *keep {
            starts.push(tick);
        }
        for _ in 0..*n {
            sink.push(&record(tick));
            tick += 1;
        }
        sink.episode(if *keep {
            EpisodeCmd::Stop
        } else {
            EpisodeCmd::Discard
        });
        for _ in 0..10 {
            sink.push(&record(tick));
            tick += 1;
        }
    }
    drop(sink);
    let st = rec.finish().unwrap();
    assert_eq!(st.dropped, 0);
    (tick, starts, log)
}

/// Frames at 30 fps of an episode of `n` records 4 ms apart.
fn frames_of(n: u64) -> i64 {
    ((n - 1) * PERIOD_NS * 30 / 1_000_000_000 + 1) as i64
}

fn state_column(root: &Path, file: &str) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    for b in parquet_io::read_batches(&root.join(file)).unwrap() {
        let col = b
            .column_by_name("observation.state")
            .unwrap()
            .as_fixed_size_list();
        for i in 0..b.num_rows() {
            let v = col.value(i);
            out.push(v.as_primitive::<Float32Type>().values().to_vec());
        }
    }
    out
}

#[test]
fn episodes_discard_and_append_across_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let (tick, starts1, _) = run_session(
        &root,
        0,
        &[
            ("pick", 500, true),
            ("junk", 200, false),
            ("place", 301, true),
        ],
    );
    let s = summarize(&root).unwrap();
    assert_eq!(s.codebase_version, "v3.0");
    assert_eq!(s.total_episodes, 2);
    assert_eq!(s.episodes[0].length, frames_of(500));
    assert_eq!(s.episodes[1].length, frames_of(301));
    // The discarded take is not in the tasks either.
    assert_eq!(s.tasks, vec!["pick".to_string(), "place".to_string()]);

    // The second episode starts where it was started, not where the discarded take began.
    let state = state_column(&root, "data/chunk-000/file-000.parquet");
    assert_eq!(state.len() as i64, s.total_frames);
    let first = &state[frames_of(500) as usize];
    let t = starts1[1] as f64 * PERIOD_NS as f64 * 1e-9;
    assert_eq!(first[0], joint(Arm::Left, 0, t) as f32);
    // Frame k holds the newest record at or before k/30 s.
    let k = 7u64;
    let tick_k = starts1[0] + k * 1_000_000_000 / 30 / PERIOD_NS;
    assert_eq!(
        state[k as usize][8],
        joint(Arm::Right, 0, tick_k as f64 * 0.004) as f32
    );

    // Append in a new session: new data and metadata files, indices continue.
    let (_, _, _) = run_session(&root, tick, &[("pick", 250, true)]);
    let s = summarize(&root).unwrap();
    assert_eq!(s.total_episodes, 3);
    assert_eq!(s.tasks.len(), 2);
    assert_eq!(s.data_files.len(), 2);
    assert_eq!(s.episodes[2].data_file, "data/chunk-000/file-001.parquet");
    let meta =
        parquet_io::read_episodes(&root.join("meta/episodes/chunk-000/file-001.parquet")).unwrap();
    assert_eq!(meta.len(), 1);
    assert_eq!(meta[0].episode_index, 2);
    assert_eq!(meta[0].dataset_from_index, frames_of(500) + frames_of(301));
    assert_eq!(meta[0].tasks, vec!["pick".to_string()]);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/stats.json")).unwrap())
            .unwrap();
    assert_eq!(stats["index"]["count"][0].as_i64(), Some(s.total_frames));
    assert_eq!(
        stats["index"]["max"][0].as_f64(),
        Some((s.total_frames - 1) as f64)
    );
}

fn set_info(root: &Path, key: &str, v: serde_json::Value) {
    let p = root.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    info[key] = v;
    std::fs::write(&p, serde_json::to_string(&info).unwrap()).unwrap();
}

#[test]
fn other_versions_feature_sets_and_fps_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    run_session(&root, 0, &[("pick", 100, true)]);

    let mut fewer = FeatureSet::bimanual_xarm7();
    fewer.features.retain(|f| f.key != "observation.tau_ext");
    let err = DatasetWriter::open(
        &root,
        DatasetOptions {
            features: fewer,
            ..DatasetOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, RecordError::FeatureMismatch { .. }), "{err}");
    assert!(
        err.to_string().contains("extra observation.tau_ext"),
        "{err}"
    );

    let err = DatasetWriter::open(
        &root,
        DatasetOptions {
            fps: 15,
            ..DatasetOptions::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("fps"), "{err}");

    set_info(&root, "codebase_version", serde_json::json!("v2.1"));
    let err = Recorder::start(RecorderConfig::new(&root)).unwrap_err();
    assert!(matches!(err, RecordError::VersionMismatch { .. }), "{err}");
    assert!(err.to_string().contains("v2.1"), "{err}");
}

fn frames(n: u64, from: u64) -> EpisodeFrames {
    let fs = FeatureSet::bimanual_xarm7();
    let mut f = EpisodeFrames::new(&fs);
    for t in from..from + n {
        f.push(&fs, &record(t));
    }
    f
}

fn no_leftovers(root: &Path) {
    for e in walk(root) {
        let n = e.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !n.ends_with(".tmp") && !n.ends_with(".bak"),
            "leftover {}",
            e.display()
        );
    }
}

fn walk(p: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(p).unwrap().flatten() {
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push(e.path());
        }
    }
    out
}

#[test]
fn a_full_disk_fails_the_save_and_keeps_every_earlier_episode() {
    let dir = tempfile::tempdir().unwrap();
    // Measure what one episode costs, then allow a little more than that.
    let probe = ByteBudget::limited(1 << 30);
    let mut w = DatasetWriter::open(
        dir.path().join("probe"),
        DatasetOptions {
            budget: probe.clone(),
            ..DatasetOptions::default()
        },
    )
    .unwrap();
    w.save_episode("pick", &frames(60, 0)).unwrap();
    let used = (1u64 << 30) - probe.remaining().unwrap();

    let root = dir.path().join("ds");
    let budget = ByteBudget::limited(used + used / 3);
    let mut w = DatasetWriter::open(
        &root,
        DatasetOptions {
            budget,
            ..DatasetOptions::default()
        },
    )
    .unwrap();
    assert!(w.save_episode("pick", &frames(60, 0)).unwrap().is_some());
    let err = w.save_episode("place", &frames(60, 100)).unwrap_err();
    assert!(err.is_storage_full(), "{err}");
    assert!(err.to_string().contains("no space left"), "{err}");
    no_leftovers(&root);
    let s = summarize(&root).unwrap();
    assert_eq!(s.total_episodes, 1);
    assert_eq!(s.tasks, vec!["pick".to_string()]);
    assert_eq!(
        s.data_files,
        vec![("data/chunk-000/file-000.parquet".to_string(), 60)]
    );
    let w = DatasetWriter::open(&root, DatasetOptions::default()).unwrap();
    assert_eq!(w.open_report().dropped_rows, 0);
    assert_eq!(w.total_episodes(), 1);
}

#[test]
fn the_recorder_stops_cleanly_on_a_full_disk() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let mut cfg = RecorderConfig::new(&root);
    cfg.raw_log = false;
    cfg.queue_capacity = 1 << 16;
    cfg.dataset.budget = ByteBudget::limited(400_000);
    let rec = Recorder::start(cfg).unwrap();
    let task = rec.intern_task("pick");
    let mut sink = rec.sink();
    let mut tick = 0;
    for _ in 0..40 {
        sink.episode(EpisodeCmd::Start(task));
        for _ in 0..250 {
            sink.push(&record(tick));
            tick += 1;
        }
        sink.episode(EpisodeCmd::Stop);
    }
    drop(sink);
    let err = rec.finish().unwrap_err();
    assert!(err.is_storage_full(), "{err}");
    let s = summarize(&root).unwrap();
    assert!(
        s.total_episodes >= 1 && s.total_episodes < 40,
        "{}",
        s.total_episodes
    );
    let rows: u64 = s.data_files.iter().map(|f| f.1).sum();
    assert_eq!(rows as i64, s.total_frames);
    no_leftovers(&root);
}

#[test]
fn an_interrupted_save_is_rolled_back_on_open() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let snap = dir.path().join("snap");
    let mut w = DatasetWriter::open(&root, DatasetOptions::default()).unwrap();
    w.save_episode("pick", &frames(90, 0)).unwrap();
    copy_dir(&root, &snap);
    w.save_episode("place", &frames(45, 200)).unwrap();
    drop(w);
    // A crash after the data file was replaced but before the episodes metadata was: the old
    // metadata is still in place (here: its backup, as the save leaves it).
    let meta = "meta/episodes/chunk-000/file-000.parquet";
    std::fs::copy(
        snap.join(meta),
        root.join("meta/episodes/chunk-000/.file-000.parquet.bak"),
    )
    .unwrap();
    std::fs::copy(
        snap.join("meta/info.json"),
        root.join("meta/.info.json.bak"),
    )
    .unwrap();
    std::fs::write(
        root.join("data/chunk-000/.file-000.parquet.tmp"),
        b"partial",
    )
    .unwrap();
    let w = DatasetWriter::open(&root, DatasetOptions::default()).unwrap();
    let r = w.open_report().clone();
    assert_eq!(r.restored_files, 2);
    assert_eq!(r.episodes, 1);
    assert_eq!(r.dropped_rows, 45);
    drop(w);
    no_leftovers(&root);
    let s = summarize(&root).unwrap();
    assert_eq!(s.total_episodes, 1);
    assert_eq!(s.total_frames, 90);
    assert_eq!(s.data_files[0].1, 90);
}

fn copy_dir(from: &Path, to: &Path) {
    for f in walk(from) {
        let rel = f.strip_prefix(from).unwrap();
        std::fs::create_dir_all(to.join(rel).parent().unwrap()).unwrap();
        std::fs::copy(&f, to.join(rel)).unwrap();
    }
}

#[test]
fn export_of_the_raw_log_reproduces_the_recorded_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let live = dir.path().join("live");
    let (_, _, log) = run_session(
        &live,
        0,
        &[
            ("pick", 400, true),
            ("junk", 120, false),
            ("place", 333, true),
        ],
    );
    let exported = dir.path().join("exported");
    let mut calls = 0;
    let rep = export_log(&log, &exported, DatasetOptions::default(), false, |d, t| {
        calls += 1;
        assert!(d <= t);
    })
    .unwrap();
    assert!(calls >= 1);
    assert_eq!(rep.episodes, 2);
    assert_eq!(rep.discarded, 1);
    assert!(!rep.read.truncated);
    let a = parquet_io::read_batches(&live.join("data/chunk-000/file-000.parquet")).unwrap();
    let b = parquet_io::read_batches(&exported.join("data/chunk-000/file-000.parquet")).unwrap();
    assert_eq!(a, b);
    let ea =
        parquet_io::read_episodes(&live.join("meta/episodes/chunk-000/file-000.parquet")).unwrap();
    let eb = parquet_io::read_episodes(&exported.join("meta/episodes/chunk-000/file-000.parquet"))
        .unwrap();
    assert_eq!(ea, eb);
}

#[test]
fn replay_yields_the_recorded_samples_at_their_offsets_and_survives_truncation() {
    let dir = tempfile::tempdir().unwrap();
    let (ticks, _, log) = run_session(&dir.path().join("ds"), 0, &[("pick", 200, true)]);
    let mut input = McapInput::open(&log).unwrap();
    assert_eq!(input.len() as u64, ticks.div_ceil(2));
    let t0 = 77_000_000_000u64;
    let mut out = Sample::default();
    let mut fresh = 0;
    let mut tick = 0u64;
    loop {
        let now = Nanos(t0 + tick * PERIOD_NS);
        match input.poll(now, &mut out) {
            Poll::Fresh => {
                fresh += 1;
                // Recorded 1 ms before the tick that used it.
                assert_eq!(out.stamp.0, now.0 - 1_000_000);
                let rec = record(tick);
                assert_eq!(out.arms.left.gripper, rec.sample.arms.left.gripper);
                assert_eq!(out.seq, rec.sample.seq);
            }
            Poll::Stale => assert_eq!(tick % 2, 1),
            Poll::Ended => break,
            Poll::Disconnected => panic!("disconnected"),
        }
        tick += 1;
    }
    assert_eq!(fresh, input.len());

    // A log cut off by a crash reads up to the cut.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut n = 0;
    let rep = read_log(&cut, |_| n += 1).unwrap();
    assert!(rep.truncated);
    assert!(n > 0);
    assert!(McapInput::open(&cut).is_ok());
    // Garbage is an error, not a panic.
    std::fs::write(&cut, b"not an mcap file at all").unwrap();
    assert!(McapInput::open(&cut).is_err() || McapInput::open(&cut).unwrap().is_empty());
}

#[test]
fn stats_with_quantiles_are_the_same_whether_appended_or_written_at_once() {
    let lens = [40u64, 200, 75, 500, 120];
    let at_once = tempfile::tempdir().unwrap();
    let appended = tempfile::tempdir().unwrap();
    let mut from = 0;
    let mut eps = Vec::new();
    for n in lens {
        eps.push(frames(n, from));
        from += n + 13;
    }
    {
        let mut w = DatasetWriter::open(at_once.path(), DatasetOptions::default()).unwrap();
        for f in &eps {
            w.save_episode("t", f).unwrap();
        }
    }
    for part in [&eps[..2], &eps[2..4], &eps[4..]] {
        let mut w = DatasetWriter::open(appended.path(), DatasetOptions::default()).unwrap();
        for f in part {
            w.save_episode("t", f).unwrap();
        }
    }
    let read = |root: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(root.join("meta/stats.json")).unwrap()).unwrap()
    };
    let (a, b) = (read(at_once.path()), read(appended.path()));
    assert_eq!(a, b);
    let s = &a["observation.state"];
    for q in ["q01", "q10", "q50", "q90", "q99"] {
        let v = s[q].as_array().unwrap();
        assert_eq!(v.len(), 16, "{q}");
        for (j, x) in v.iter().enumerate() {
            let x = x.as_f64().unwrap();
            let (lo, hi) = (s["min"][j].as_f64().unwrap(), s["max"][j].as_f64().unwrap());
            assert!(lo <= x && x <= hi, "{q}[{j}] = {x} outside [{lo}, {hi}]");
        }
    }
    // Quantiles are stored per episode too.
    let rows = parquet_io::read_episodes(
        &at_once
            .path()
            .join("meta/episodes/chunk-000/file-000.parquet"),
    )
    .unwrap();
    assert!(rows.iter().all(|r| r.stats["action"].quantiles.is_some()));
}
