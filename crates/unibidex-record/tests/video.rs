//! Video features end to end behind the camera boundary: synthetic cameras whose frames carry
//! their sequence number as a colour, recorded through the real recorder, encoder (ffmpeg) and
//! dataset writer, then decoded back with ffmpeg.

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int64Type};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use unibidex_camera::{CameraMsg, Frame, FrameSchedule, StampSource, camera_channel};
use unibidex_core::{Nanos, monotonic_now};
use unibidex_record::dataset::parquet_io;
use unibidex_record::synth::{PERIOD_NS, record};
use unibidex_record::video::{Feed, VideoSettings};
use unibidex_record::{
    CycleSink, EpisodeCmd, RecordError, Recorder, RecorderCamera, RecorderConfig,
};

const W: u32 = 64;
const H: u32 = 48;

/// A frame whose colour encodes `seq` (red: seq mod 32 × 8, green: seq / 32 mod 32 × 8).
fn frame(seq: u64, stamp: Nanos) -> Frame {
    let (r, g) = ((seq % 32) as u8 * 8, ((seq / 32) % 32) as u8 * 8);
    let rgb: Vec<u8> = (0..W * H).flat_map(|_| [r, g, 128]).collect();
    let jpeg = unibidex_camera::jpeg::encode_rgb(&rgb, W, H, 95).unwrap();
    Frame {
        seq,
        stamp,
        stamp_source: StampSource::Sim,
        ready: stamp,
        width: W,
        height: H,
        rgb,
        jpeg,
        tick: None,
    }
}

fn seq_of(px: &[u8]) -> u64 {
    let r = (u64::from(px[0]) + 4) / 8;
    let g = (u64::from(px[1]) + 4) / 8;
    g * 32 + r
}

/// Every frame of an mp4, decoded to RGB by ffmpeg.
fn decode(path: &Path) -> Vec<Vec<u8>> {
    let out = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
        .chunks_exact((W * H * 3) as usize)
        .map(<[u8]>::to_vec)
        .collect()
}

/// The files of a directory, in name order.
fn sorted_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|d| d.path())
        .collect();
    files.sort();
    files
}

struct Episodes {
    length: Vec<i64>,
    from: Vec<f64>,
    to: Vec<f64>,
    file: Vec<i64>,
}

fn episodes(root: &Path, key: &str) -> Episodes {
    let mut e = Episodes {
        length: vec![],
        from: vec![],
        to: vec![],
        file: vec![],
    };
    for p in sorted_files(&root.join("meta/episodes/chunk-000")) {
        for b in parquet_io::read_batches(&p).unwrap() {
            let i64s = |n: &str| -> Vec<i64> {
                b.column_by_name(n)
                    .unwrap()
                    .as_primitive::<Int64Type>()
                    .values()
                    .to_vec()
            };
            let f64s = |n: &str| -> Vec<f64> {
                b.column_by_name(n)
                    .unwrap()
                    .as_primitive::<arrow_array::types::Float64Type>()
                    .values()
                    .to_vec()
            };
            e.length.extend(i64s("length"));
            e.file.extend(i64s(&format!("videos/{key}/file_index")));
            e.from.extend(f64s(&format!("videos/{key}/from_timestamp")));
            e.to.extend(f64s(&format!("videos/{key}/to_timestamp")));
        }
    }
    e
}

/// Per data row: (seq, repeated, age).
fn camera_rows(root: &Path, name: &str) -> Vec<(i64, i64, f32)> {
    let mut out = Vec::new();
    for p in sorted_files(&root.join("data/chunk-000")) {
        for b in parquet_io::read_batches(&p).unwrap() {
            let f = b
                .column_by_name(&format!("camera.{name}.frame"))
                .unwrap()
                .as_fixed_size_list();
            let a = b
                .column_by_name(&format!("camera.{name}.frame_age"))
                .unwrap()
                .as_primitive::<Float32Type>();
            for i in 0..b.num_rows() {
                let v = f.value(i);
                let v = v.as_primitive::<Int64Type>();
                out.push((v.value(0), v.value(1), a.value(i)));
            }
        }
    }
    out
}

/// A simulated camera driven from the test's "control loop": renders (here: colours) the tick
/// each dataset row holds.
struct SimCam {
    tx: unibidex_camera::CameraTx,
    schedule: FrameSchedule,
    offered: Arc<AtomicU64>,
    seq: u64,
}

impl SimCam {
    fn new() -> (Self, RecorderCamera) {
        let (tx, rx) = camera_channel(64);
        let offered = Arc::new(AtomicU64::new(0));
        let cam = RecorderCamera {
            name: "cam".into(),
            width: W,
            height: H,
            frames: rx,
            feed: Feed::Sim {
                offered: offered.clone(),
            },
        };
        (
            Self {
                tx,
                schedule: FrameSchedule::new(30),
                offered,
                seq: 0,
            },
            cam,
        )
    }

    fn tick(&mut self, tick: u64, started: bool) {
        if started {
            self.schedule.rephase();
        }
        let stamp = record(tick).stamp;
        if self.schedule.due(stamp, Nanos(stamp.0 + PERIOD_NS)) {
            self.offered.fetch_add(1, Ordering::Release);
            self.tx
                .send(CameraMsg::Frame(frame(self.seq, stamp)))
                .unwrap();
            self.seq += 1;
        }
    }
}

#[test]
fn forty_episodes_keep_exact_video_times_and_discarded_takes_leave_no_frames() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let mut tick = 0;
    let mut kept_rows = 0i64;
    for session in 0..2 {
        let (mut cam, rc) = SimCam::new();
        let mut cfg = RecorderConfig::new(&root);
        cfg.queue_capacity = 1 << 16;
        cfg.cameras = vec![rc];
        let rec = Recorder::start(cfg).unwrap();
        let task = rec.intern_task("t");
        let mut sink = rec.sink();
        for ep in 0..24u64 {
            sink.episode(EpisodeCmd::Start(task));
            let n = 20 + (ep * 7) % 31;
            for i in 0..n {
                cam.tick(tick, i == 0);
                sink.push(&record(tick));
                tick += 1;
            }
            let keep = ep % 6 != 5;
            sink.episode(if keep {
                EpisodeCmd::Stop
            } else {
                EpisodeCmd::Discard
            });
            if keep {
                kept_rows += ((n - 1) * PERIOD_NS * 30 / 1_000_000_000 + 1) as i64;
            }
            for _ in 0..5 {
                cam.tick(tick, false);
                sink.push(&record(tick));
                tick += 1;
            }
        }
        drop(sink);
        let st = rec.finish().unwrap();
        assert_eq!(st.episodes_saved, 20, "session {session}");
        assert_eq!(st.episodes_discarded, 4);
    }
    let key = "observation.images.cam";
    let e = episodes(&root, key);
    assert_eq!(e.length.len(), 40);
    assert_eq!(e.length.iter().sum::<i64>(), kept_rows);
    // Times from integer frame counts: exact, contiguous, one file (small episodes).
    let mut frames_before = 0i64;
    for i in 0..40 {
        assert_eq!(e.file[i], 0);
        assert_eq!(e.from[i], frames_before as f64 / 30.0, "episode {i}");
        assert_eq!(e.to[i], (frames_before + e.length[i]) as f64 / 30.0);
        frames_before += e.length[i];
    }
    // One video frame per kept row, in order, and each the frame its row names.
    let video = decode(&root.join(format!("videos/{key}/chunk-000/file-000.mp4")));
    assert_eq!(video.len() as i64, kept_rows);
    let rows = camera_rows(&root, "cam");
    assert_eq!(rows.len() as i64, kept_rows);
    for (k, (f, (seq, repeated, age))) in video.iter().zip(&rows).enumerate() {
        assert!(*seq >= 0, "row {k}");
        assert_eq!(seq_of(&f[..3]) as i64 % 1024, seq % 1024, "row {k}");
        assert_eq!(*repeated, 0, "row {k}");
        assert!((0.0..0.004).contains(age), "row {k}: age {age}");
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/stats.json")).unwrap())
            .unwrap();
    let mean = &stats[key]["mean"];
    assert_eq!(mean.as_array().unwrap().len(), 3);
    assert_eq!(
        mean[2][0][0]
            .as_f64()
            .map(|v| (v - 128.0 / 255.0).abs() < 0.02),
        Some(true)
    );
    // The episode files left nothing behind.
    let leftovers: Vec<_> = std::fs::read_dir(root.join("raw"))
        .unwrap()
        .flatten()
        .filter(|d| d.path().is_dir())
        .filter(|d| {
            std::fs::read_dir(d.path())
                .map(|mut r| r.next().is_some())
                .unwrap_or(false)
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_stalled_live_camera_repeats_its_last_frame_flagged_and_recording_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let (tx, rx) = camera_channel(64);
    let mut cfg = RecorderConfig::new(&root);
    cfg.cameras = vec![RecorderCamera {
        name: "cam".into(),
        width: W,
        height: H,
        frames: rx,
        feed: Feed::Live {
            patience: Duration::from_millis(60),
        },
    }];
    let rec = Recorder::start(cfg).unwrap();
    let task = rec.intern_task("t");
    let mut sink = rec.sink();
    // A camera at 30 fps that stalls after 0.5 s and comes back after 1.0 s.
    let cam = std::thread::spawn(move || {
        let t0 = monotonic_now();
        let mut seq = 0;
        let mut lost = false;
        loop {
            let t = monotonic_now().saturating_sub(t0).as_secs_f64();
            if t > 1.6 {
                break;
            }
            if !(0.5..1.0).contains(&t) {
                if lost {
                    let _ = tx.try_send(CameraMsg::Reconnected);
                    lost = false;
                }
                let _ = tx.try_send(CameraMsg::Frame(frame(seq, monotonic_now())));
                seq += 1;
            } else if !lost && t < 0.9 {
                lost = true;
                let _ = tx.try_send(CameraMsg::Disconnected {
                    reason: "unplugged".into(),
                });
            }
            std::thread::sleep(Duration::from_millis(33));
        }
    });
    std::thread::sleep(Duration::from_millis(100));
    sink.episode(EpisodeCmd::Start(task));
    let start = std::time::Instant::now();
    let mut tick = 0;
    while start.elapsed() < Duration::from_millis(1400) {
        let mut r = record(tick);
        r.stamp = monotonic_now();
        sink.push(&r);
        tick += 1;
        std::thread::sleep(Duration::from_millis(4));
    }
    sink.episode(EpisodeCmd::Stop);
    drop(sink);
    cam.join().unwrap();
    let st = rec.finish().unwrap();
    assert_eq!(st.episodes_saved, 1);
    let rows = camera_rows(&root, "cam");
    let repeated = rows.iter().filter(|r| r.1 == 1).count();
    // About 0.5 s of the stall at 30 rows/s repeat; the rest are fresh frames.
    assert!(
        (8..=20).contains(&repeated),
        "{repeated} repeated rows of {}",
        rows.len()
    );
    let max_age = rows.iter().map(|r| r.2).fold(0.0f32, f32::max);
    assert!(
        max_age > 0.4,
        "the held frame's age grows during the stall: {max_age}"
    );
    assert!(rows.iter().all(|r| r.0 >= 0));
    let video = decode(&root.join("videos/observation.images.cam/chunk-000/file-000.mp4"));
    assert_eq!(video.len(), rows.len());
    assert_eq!(st.cameras[0].disconnects, 1);
}

#[test]
fn a_missing_encoder_is_refused_before_recording_naming_the_package() {
    let dir = tempfile::tempdir().unwrap();
    let (_tx, rx) = camera_channel(4);
    let mut cfg = RecorderConfig::new(dir.path().join("ds"));
    cfg.dataset.video = VideoSettings {
        ffmpeg: "/nonexistent/ffmpeg".into(),
        ..VideoSettings::default()
    };
    cfg.cameras = vec![RecorderCamera {
        name: "cam".into(),
        width: W,
        height: H,
        frames: rx,
        feed: Feed::Live {
            patience: Duration::from_millis(100),
        },
    }];
    let err = Recorder::start(cfg).unwrap_err();
    assert!(matches!(err, RecordError::Encoder(_)));
    let msg = err.to_string();
    assert!(msg.contains("apt-get install ffmpeg"), "{msg}");
    assert!(!dir.path().join("ds/meta/info.json").exists());
}

/// An "ffmpeg" that lists the encoders but dies after taking a few frames.
fn dying_ffmpeg(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("ffmpeg-dies");
    std::fs::write(
        &p,
        "#!/bin/sh\ncase \"$*\" in *-encoders*) echo ' V..... libx264 H.264'; exit 0;; esac\n\
         head -c 20000 > /dev/null\necho 'encoder crashed' >&2\nexit 1\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

#[test]
fn an_encoder_that_dies_leaves_the_episode_to_repair_from_the_raw_log() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let (mut cam, rc) = SimCam::new();
    let mut cfg = RecorderConfig::new(&root);
    cfg.queue_capacity = 1 << 16;
    cfg.cameras = vec![rc];
    cfg.dataset.video.ffmpeg = dying_ffmpeg(dir.path());
    let rec = Recorder::start(cfg).unwrap();
    let log = rec.raw_log_path().unwrap().to_path_buf();
    let task = rec.intern_task("t");
    let mut sink = rec.sink();
    let mut tick = 0;
    for _ in 0..5 {
        cam.tick(tick, false);
        sink.push(&record(tick));
        tick += 1;
    }
    sink.episode(EpisodeCmd::Start(task));
    for i in 0..200 {
        cam.tick(tick, i == 0);
        sink.push(&record(tick));
        tick += 1;
    }
    sink.episode(EpisodeCmd::Stop);
    for _ in 0..5 {
        cam.tick(tick, false);
        sink.push(&record(tick));
        tick += 1;
    }
    drop(sink);
    let st = rec.finish().unwrap();
    // The recorder goes on; the episode is not in the dataset but listed for repair.
    assert_eq!(st.episodes_saved, 0);
    assert_eq!(st.episodes_video_failed, 1);
    assert!(st.error.is_none());
    let listed = std::fs::read_to_string(root.join("raw/unsaved-episodes.jsonl")).unwrap();
    let v: serde_json::Value = serde_json::from_str(listed.lines().next().unwrap()).unwrap();
    let start = v["start_tick"].as_u64().unwrap();
    assert_eq!(start, 4);
    // Rebuilt from the raw log with a working encoder: one frame per row again.
    let opts = unibidex_record::DatasetOptions::default();
    let r = unibidex_record::export_episodes(&log, &root, opts, false, Some(&[start]), |_, _| {})
        .unwrap();
    assert_eq!(r.episodes, 1);
    let rows = camera_rows(&root, "cam");
    let video = decode(&root.join("videos/observation.images.cam/chunk-000/file-000.mp4"));
    assert_eq!(rows.len(), video.len());
    assert_eq!(
        rows.len() as u64,
        (199 * PERIOD_NS * 30 / 1_000_000_000) + 1
    );
}
