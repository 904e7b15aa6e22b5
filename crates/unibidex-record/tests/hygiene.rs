//! Recording hygiene: every raw log has an identity and every episode its source, so the same
//! episodes are never added to a dataset twice (export twice, export into the live dataset,
//! repair); the controller, modality and version are stored per episode and per dataset; a
//! failed start leaves nothing behind; a cut-off episode follows one rule live and on export.

use std::path::{Path, PathBuf};
use unibidex_record::dataset::{DatasetOptions, DatasetWriter, parquet_io, summarize};
use unibidex_record::rawlog::RawLogWriter;
use unibidex_record::rawlog::wire::WireEpisode;
use unibidex_record::synth::record;
use unibidex_record::{
    ByteBudget, CycleSink, EpisodeCmd, ExportRules, LogIdentity, Recorder, RecorderConfig,
    SessionInfo, export_episodes, export_with,
};

/// How a test session ends.
#[derive(Clone, Copy, PartialEq)]
enum End {
    /// Every episode is stopped.
    Stopped,
    /// The last episode is still running when the recorder finishes (the session's end).
    CutOff,
}

/// Records `episodes` episodes of 200 ticks each into `root`; returns the raw log and the
/// start ticks.
fn session(root: &Path, episodes: usize, end: End, keep_partial: bool) -> (PathBuf, Vec<u64>) {
    let mut cfg = RecorderConfig::new(root);
    cfg.queue_capacity = 1 << 16;
    cfg.session = SessionInfo::new(Some("naive-vr".into()), Some("vr".into()));
    cfg.keep_partial = keep_partial;
    let rec = Recorder::start(cfg).unwrap();
    let log = rec.raw_log_path().unwrap().to_path_buf();
    let mut sink = rec.sink();
    let mut tick = 0;
    let mut starts = Vec::new();
    let push = |sink: &mut unibidex_record::RecorderSink, n: u64, tick: &mut u64| {
        for _ in 0..n {
            sink.push(&record(*tick));
            *tick += 1;
        }
    };
    push(&mut sink, 10, &mut tick);
    for i in 0..episodes {
        // The start event's tick is the last record before the command.
        starts.push(tick - 1);
        sink.episode(EpisodeCmd::Start(rec.intern_task("fold")));
        push(&mut sink, 200, &mut tick);
        if end == End::Stopped || i + 1 < episodes {
            sink.episode(EpisodeCmd::Stop);
            push(&mut sink, 10, &mut tick);
        }
    }
    drop(sink);
    let st = rec.finish().unwrap();
    assert_eq!(st.dropped, 0);
    (log, starts)
}

fn episodes(root: &Path) -> Vec<parquet_io::EpisodeMeta> {
    let mut out = Vec::new();
    for f in walk(&root.join("meta/episodes")) {
        out.extend(parquet_io::read_episodes(&f).unwrap());
    }
    out.sort_by_key(|e| e.episode_index);
    out
}

fn walk(p: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(p) {
        for e in rd.flatten() {
            if e.path().is_dir() {
                out.extend(walk(&e.path()));
            } else {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

fn export(log: &Path, root: &Path, rules: ExportRules) -> unibidex_record::ExportReport {
    export_with(log, root, DatasetOptions::default(), rules, None, |_, _| {}).unwrap()
}

fn info(root: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(root.join("meta/info.json")).unwrap()).unwrap()
}

#[test]
fn a_log_exported_twice_adds_its_episodes_once() {
    let tmp = tempfile::tempdir().unwrap();
    let live = tmp.path().join("live");
    let (log, starts) = session(&live, 3, End::Stopped, true);
    let out = tmp.path().join("out");

    let first = export(&log, &out, ExportRules::default());
    assert_eq!(first.episodes, 3);
    assert_eq!(first.duplicates_skipped, 0);
    let second = export(&log, &out, ExportRules::default());
    assert_eq!((second.episodes, second.duplicates_skipped), (0, 3));
    assert_eq!(summarize(&out).unwrap().total_episodes, 3);

    // The live dataset already holds the log's episodes: exporting into it adds nothing.
    let into_live = export(&log, &live, ExportRules::default());
    assert_eq!((into_live.episodes, into_live.duplicates_skipped), (0, 3));
    assert_eq!(summarize(&live).unwrap().total_episodes, 3);

    // Both name the same source for the same episode.
    let a = episodes(&live);
    let b = episodes(&out);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.source.source_log, y.source.source_log);
        assert_eq!(x.source.source_start_tick, y.source.source_start_tick);
        assert_eq!(x.length, y.length);
    }
    let ticks: Vec<i64> = a
        .iter()
        .map(|e| e.source.source_start_tick.unwrap())
        .collect();
    assert_eq!(ticks, starts.iter().map(|&t| t as i64).collect::<Vec<_>>());

    // Forced: added again.
    let forced = export(
        &log,
        &out,
        ExportRules {
            allow_duplicates: true,
            ..ExportRules::default()
        },
    );
    assert_eq!((forced.episodes, forced.duplicates_skipped), (3, 0));
    assert_eq!(summarize(&out).unwrap().total_episodes, 6);
}

#[test]
fn repair_style_exports_of_one_episode_do_not_duplicate() {
    let tmp = tempfile::tempdir().unwrap();
    let live = tmp.path().join("live");
    let (log, starts) = session(&live, 2, End::Stopped, true);
    // `dataset repair` re-exports an episode by its start tick: one already saved is skipped.
    let r = export_episodes(
        &log,
        &live,
        DatasetOptions::default(),
        true,
        Some(&starts[1..]),
        |_, _| {},
    )
    .unwrap();
    assert_eq!((r.episodes, r.duplicates_skipped), (0, 1));
    assert_eq!(summarize(&live).unwrap().total_episodes, 2);
}

#[test]
fn controller_modality_version_and_source_are_in_each_episode_and_in_info_json() {
    let tmp = tempfile::tempdir().unwrap();
    let live = tmp.path().join("live");
    let (log, _) = session(&live, 2, End::Stopped, true);
    let id = LogIdentity::of_file(&log).unwrap();
    let session = id.session.clone().expect("the log names its session");
    assert_eq!(session.controller.as_deref(), Some("naive-vr"));
    assert_eq!(session.modality.as_deref(), Some("vr"));
    assert_eq!(session.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(session.session_id.len(), 32);
    assert_eq!(id.id, session.session_id);

    let out = tmp.path().join("out");
    export(&log, &out, ExportRules::default());
    for root in [&live, &out] {
        for e in episodes(root) {
            assert_eq!(e.source.controller.as_deref(), Some("naive-vr"));
            assert_eq!(e.source.modality.as_deref(), Some("vr"));
            assert_eq!(e.source.version.as_deref(), Some(env!("CARGO_PKG_VERSION")));
            assert_eq!(e.source.source_log.as_deref(), Some(id.id.as_str()));
            assert_eq!(e.source.cut_off, Some(false));
        }
        let u = &info(root)["unibidex"];
        assert_eq!(u["version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(u["controllers"], serde_json::json!(["naive-vr"]));
        assert_eq!(u["modalities"], serde_json::json!(["vr"]));
        assert_eq!(
            u["recorded_with"],
            serde_json::json!([env!("CARGO_PKG_VERSION")])
        );
        let s = summarize(root).unwrap();
        assert_eq!(s.unibidex.as_ref().unwrap()["controllers"][0], "naive-vr");
        assert_eq!(s.episodes[0].controller.as_deref(), Some("naive-vr"));
    }
    // A second session with another controller: the dataset lists both.
    let mut cfg = RecorderConfig::new(&live);
    cfg.session = SessionInfo::new(Some("unibidex".into()), Some("lf".into()));
    let rec = Recorder::start(cfg).unwrap();
    let mut sink = rec.sink();
    sink.push(&record(0));
    sink.episode(EpisodeCmd::Start(rec.intern_task("fold")));
    for t in 1..100 {
        sink.push(&record(t));
    }
    sink.episode(EpisodeCmd::Stop);
    drop(sink);
    rec.finish().unwrap();
    let u = &info(&live)["unibidex"];
    assert_eq!(
        u["controllers"],
        serde_json::json!(["naive-vr", "unibidex"])
    );
    assert_eq!(u["modalities"], serde_json::json!(["lf", "vr"]));
}

/// Writes a raw log as recorders did before session ids: no session metadata record.
fn legacy_log(path: &Path, episodes: u64) {
    let mut w = RawLogWriter::create(path, &ByteBudget::unlimited()).unwrap();
    let mut tick = 0;
    for _ in 0..episodes {
        let ev = |event: &str, tick: u64| WireEpisode {
            tick,
            stamp_ns: record(tick).stamp.0,
            event: event.into(),
            task: (event == "start").then(|| "old".to_string()),
            cut_off: false,
        };
        w.write_episode(&ev("start", tick)).unwrap();
        for _ in 0..100 {
            tick += 1;
            w.write_cycle(&record(tick)).unwrap();
        }
        w.write_episode(&ev("stop", tick)).unwrap();
        tick += 1;
        w.write_cycle(&record(tick)).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_log_without_a_session_record_is_identified_by_its_sha1() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("old.mcap");
    legacy_log(&log, 2);
    let id = LogIdentity::of_file(&log).unwrap();
    assert!(id.session.is_none());
    use sha1::Digest;
    let want: String = sha1::Sha1::digest(std::fs::read(&log).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(id.id, format!("sha1:{want}"));

    let out = tmp.path().join("out");
    let first = export(&log, &out, ExportRules::default());
    assert_eq!(first.episodes, 2);
    assert_eq!(first.source_log, id.id);
    let second = export(&log, &out, ExportRules::default());
    assert_eq!((second.episodes, second.duplicates_skipped), (0, 2));
    let eps = episodes(&out);
    assert_eq!(eps.len(), 2);
    for e in &eps {
        assert_eq!(e.source.source_log.as_deref(), Some(id.id.as_str()));
        // No session record: the controller and version are unknown, the modality is what the
        // samples show (poses without joints: VR).
        assert_eq!(e.source.controller, None);
        assert_eq!(e.source.version, None);
        assert_eq!(e.source.modality.as_deref(), Some("vr"));
    }
}

/// Drops the `unibidex/*` columns from every episodes-metadata file: a dataset as written
/// before they existed.
fn strip_source_columns(root: &Path) {
    for f in walk(&root.join("meta/episodes")) {
        let batches = parquet_io::read_batches(&f).unwrap();
        let b = &batches[0];
        let keep: Vec<usize> = (0..b.num_columns())
            .filter(|&i| !b.schema().field(i).name().starts_with("unibidex/"))
            .collect();
        let p = b.project(&keep).unwrap();
        parquet_io::write_batches(&f, &ByteBudget::unlimited(), &p.schema(), &[p]).unwrap();
        assert!(!parquet_io::has_source_columns(&f).unwrap());
    }
}

#[test]
fn a_dataset_from_before_the_columns_gets_them_in_every_file_when_appended_to() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    session(&root, 2, End::Stopped, true);
    strip_source_columns(&root);
    assert_eq!(episodes(&root)[0].source, Default::default());
    session(&root, 1, End::Stopped, true);
    let files = walk(&root.join("meta/episodes"));
    assert_eq!(files.len(), 2);
    for f in &files {
        // One schema for every file: LeRobot loads them as one table.
        assert!(
            parquet_io::has_source_columns(f).unwrap(),
            "{}",
            f.display()
        );
    }
    let eps = episodes(&root);
    assert_eq!(eps.len(), 3);
    assert_eq!(eps[0].source.source_log, None);
    assert!(eps[2].source.source_log.is_some());
}

#[test]
fn a_cut_off_episode_follows_one_rule_live_and_exported() {
    let tmp = tempfile::tempdir().unwrap();
    // Default: saved and marked, live and exported alike.
    let live = tmp.path().join("keep");
    let (log, _) = session(&live, 2, End::CutOff, true);
    let live_eps = episodes(&live);
    assert_eq!(live_eps.len(), 2);
    assert_eq!(live_eps[1].source.cut_off, Some(true));
    assert_eq!(info(&live)["unibidex"]["cut_off_episodes"], 1);
    let out = tmp.path().join("keep-out");
    let r = export(&log, &out, ExportRules::default());
    assert_eq!((r.episodes, r.cut_off_saved), (2, 1));
    let out_eps = episodes(&out);
    for (a, b) in live_eps.iter().zip(&out_eps) {
        assert_eq!(a.length, b.length);
        assert_eq!(a.source.cut_off, b.source.cut_off);
    }
    let state = |root: &Path| -> Vec<parquet_io::EpisodeMeta> { episodes(root) };
    assert_eq!(
        state(&live)
            .iter()
            .map(|e| e.stats.clone())
            .collect::<Vec<_>>(),
        state(&out)
            .iter()
            .map(|e| e.stats.clone())
            .collect::<Vec<_>>()
    );
    // Dropped with the flag, live and exported alike.
    let rules = ExportRules {
        keep_partial: false,
        ..ExportRules::default()
    };
    let drop_out = tmp.path().join("drop-out");
    let r = export(&log, &drop_out, rules);
    assert_eq!((r.episodes, r.cut_off_dropped), (1, 1));
    let live_drop = tmp.path().join("drop");
    let (log2, _) = session(&live_drop, 2, End::CutOff, false);
    assert_eq!(episodes(&live_drop).len(), 1);
    let drop_out2 = tmp.path().join("drop-out2");
    assert_eq!(export(&log2, &drop_out2, rules).episodes, 1);
}

#[test]
fn a_log_that_ends_inside_an_episode_is_cut_off_by_the_same_rule() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("killed.mcap");
    // A session killed inside its episode: no stop event, no footer.
    let mut w = RawLogWriter::create(&log, &ByteBudget::unlimited()).unwrap();
    w.write_episode(&WireEpisode {
        tick: 0,
        stamp_ns: record(0).stamp.0,
        event: "start".into(),
        task: Some("t".into()),
        cut_off: false,
    })
    .unwrap();
    for t in 1..150 {
        w.write_cycle(&record(t)).unwrap();
    }
    w.flush().unwrap();
    std::mem::forget(w);
    let keep = tmp.path().join("keep");
    let r = export(&log, &keep, ExportRules::default());
    assert!(r.read.truncated);
    assert_eq!((r.episodes, r.cut_off_saved), (1, 1));
    assert_eq!(episodes(&keep)[0].source.cut_off, Some(true));
    let dropped = tmp.path().join("drop");
    let r = export(
        &log,
        &dropped,
        ExportRules {
            keep_partial: false,
            ..ExportRules::default()
        },
    );
    assert_eq!((r.episodes, r.cut_off_dropped), (0, 1));
}

fn snapshot(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    walk(root)
        .into_iter()
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect()
}

#[test]
fn a_refused_start_leaves_no_directory_and_an_existing_dataset_untouched() {
    let tmp = tempfile::tempdir().unwrap();
    let camera = || {
        let (_tx, rx) = unibidex_camera::camera_channel(4);
        unibidex_record::RecorderCamera {
            name: "scene".into(),
            width: 64,
            height: 48,
            frames: rx,
            feed: unibidex_record::video::Feed::Live {
                patience: std::time::Duration::from_millis(10),
            },
        }
    };
    // No ffmpeg.
    let new = tmp.path().join("a/b/new");
    let mut cfg = RecorderConfig::new(&new);
    cfg.dataset.video.ffmpeg = PathBuf::from("/nonexistent/ffmpeg");
    cfg.cameras.push(camera());
    assert!(Recorder::start(cfg).is_err());
    assert!(!tmp.path().join("a").exists());

    // The raw log cannot be created after the dataset was: the new directory goes again.
    let mut cfg = RecorderConfig::new(&new);
    cfg.raw_log_path = Some(PathBuf::from("/proc/unibidex-no/raw.mcap"));
    assert!(Recorder::start(cfg).is_err());
    assert!(!tmp.path().join("a").exists());

    // An existing dataset is left byte for byte as it was.
    let existing = tmp.path().join("existing");
    session(&existing, 1, End::Stopped, true);
    let before = snapshot(&existing);
    let mut cfg = RecorderConfig::new(&existing);
    cfg.dataset.video.ffmpeg = PathBuf::from("/nonexistent/ffmpeg");
    cfg.cameras.push(camera());
    assert!(Recorder::start(cfg).is_err());
    let mut cfg = RecorderConfig::new(&existing);
    cfg.dataset.fps = 15;
    assert!(Recorder::start(cfg).is_err());
    assert_eq!(snapshot(&existing), before);

    // A failed export into a new directory removes it too.
    let log = tmp.path().join("missing.mcap");
    let target = tmp.path().join("x/y");
    assert!(
        export_with(
            &log,
            &target,
            DatasetOptions::default(),
            ExportRules::default(),
            None,
            |_, _| {}
        )
        .is_err()
    );
    assert!(!tmp.path().join("x").exists());
    // And a dataset writer refused on open.
    let w = DatasetWriter::open(
        tmp.path().join("z/w"),
        DatasetOptions {
            fps: 0,
            ..DatasetOptions::default()
        },
    );
    assert!(w.is_err());
    assert!(!tmp.path().join("z").exists());
}

#[test]
fn a_lossless_recorder_makes_the_sender_wait_instead_of_dropping() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let mut cfg = RecorderConfig::new(&root);
    // A queue far too short for a sender that never pauses.
    cfg.queue_capacity = 2;
    cfg.lossless = true;
    let rec = Recorder::start(cfg).unwrap();
    let mut sink = rec.sink();
    sink.push(&record(0));
    sink.episode(EpisodeCmd::Start(rec.intern_task("t")));
    for t in 1..=5000 {
        sink.push(&record(t));
    }
    sink.episode(EpisodeCmd::Stop);
    drop(sink);
    let st = rec.finish().unwrap();
    assert_eq!((st.dropped, st.lost_commands), (0, 0));
    assert_eq!(st.pushed, 5001);
    assert_eq!(st.episodes_saved, 1);
    // 5000 records 4 ms apart: 20 s at 30 fps.
    assert_eq!(episodes(&root)[0].length, 600);
    assert_eq!(episodes(&root)[0].source.cut_off, Some(false));
}

#[test]
fn a_stopped_export_keeps_whole_episodes_and_the_same_export_adds_the_rest() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let tmp = tempfile::tempdir().unwrap();
    let live = tmp.path().join("live");
    let (log, _) = session(&live, 6, End::Stopped, true);
    let opts = DatasetOptions::default;
    // How often a whole export asks whether to stop (both passes over the log).
    let calls = AtomicUsize::new(0);
    let whole = tmp.path().join("whole");
    let full = unibidex_record::export_until(
        &log,
        &whole,
        opts(),
        ExportRules::default(),
        None,
        |_, _| {},
        &|| {
            calls.fetch_add(1, Ordering::SeqCst);
            false
        },
    )
    .unwrap();
    assert_eq!(full.episodes, 6);
    assert!(!full.stopped);
    let n = calls.load(Ordering::SeqCst);
    assert!(n >= 8, "{n} checks");

    // Stopped three quarters of the way: in the second pass, inside the episodes.
    let out = tmp.path().join("out");
    let asked = AtomicUsize::new(0);
    let part = unibidex_record::export_until(
        &log,
        &out,
        opts(),
        ExportRules::default(),
        None,
        |_, _| {},
        &|| asked.fetch_add(1, Ordering::SeqCst) + 1 >= n * 3 / 4,
    )
    .unwrap();
    assert!(part.stopped);
    assert!((1..6).contains(&part.episodes), "{}", part.episodes);
    let kept = episodes(&out);
    assert_eq!(kept.len() as u64, part.episodes);
    // Every kept episode is whole: as long as in the full export.
    let all = episodes(&whole);
    for (a, b) in kept.iter().zip(&all) {
        assert_eq!(a.length, b.length);
    }
    // The same export again adds the rest, and nothing twice.
    let rest = export(&log, &out, ExportRules::default());
    assert_eq!(rest.duplicates_skipped, part.episodes);
    assert_eq!(rest.episodes, 6 - part.episodes);
    assert_eq!(episodes(&out).len(), 6);

    // Stopped before any episode was written: no dataset directory is left behind.
    let none = tmp.path().join("none");
    let r = unibidex_record::export_until(
        &log,
        &none,
        opts(),
        ExportRules::default(),
        None,
        |_, _| {},
        &|| true,
    );
    assert!(
        matches!(r, Err(unibidex_record::RecordError::Interrupted)),
        "{r:?}"
    );
    assert!(!none.exists());
}
