//! How long saving an episode with cameras takes after it stops: records `EPISODES` episodes of
//! `SECONDS` s of 250 Hz control with three 640×480 cameras at 30 fps, paced in real time (the
//! encoders run alongside, as in a session), and prints each save's time from the stop command
//! to the episode being in the dataset (waiting for the last rows' frames, closing the encoders,
//! appending the mp4s).
//!
//!     cargo run --release -p unibidex-record --example video_save -- [SECONDS] [EPISODES]

use std::time::{Duration, Instant};
use unibidex_camera::{CameraMsg, Frame, StampSource, camera_channel};
use unibidex_core::monotonic_now;
use unibidex_record::video::Feed;
use unibidex_record::{CycleSink, EpisodeCmd, Recorder, RecorderCamera, RecorderConfig};

const W: u32 = 640;
const H: u32 = 480;

/// A frame with a gradient background and a square moving with `k`: roughly as compressible as
/// a rendered cell.
fn picture(k: u64, cam: u64) -> Vec<u8> {
    let mut v = vec![0u8; (W * H * 3) as usize];
    let (sx, sy) = (
        (k * 7 + cam * 100) % (W as u64 - 80),
        (k * 3 + cam * 50) % (H as u64 - 80),
    );
    for y in 0..H as u64 {
        for x in 0..W as u64 {
            let i = ((y * W as u64 + x) * 3) as usize;
            let inside = x >= sx && x < sx + 80 && y >= sy && y < sy + 80;
            v[i] = if inside { 200 } else { (x / 3) as u8 };
            v[i + 1] = if inside { 40 } else { (y / 2) as u8 };
            v[i + 2] = (cam * 60) as u8 + 40;
        }
    }
    v
}

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let episodes: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(2);
    let dir = std::env::temp_dir().join(format!("unibidex-video-save-{}", std::process::id()));
    let mut cfg = RecorderConfig::new(&dir);
    cfg.queue_capacity = 1 << 16;
    let mut cams = Vec::new();
    for (i, name) in ["scene", "wrist_left", "wrist_right"].iter().enumerate() {
        let (tx, rx) = camera_channel(64);
        cfg.cameras.push(RecorderCamera {
            name: (*name).into(),
            width: W,
            height: H,
            frames: rx,
            feed: Feed::Live {
                patience: Duration::from_millis(250),
            },
        });
        cams.push((tx, i as u64));
    }
    let rec = match Recorder::start(cfg) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let task = rec.intern_task("video save");
    let mut sink = rec.sink();
    // Camera threads: 30 fps, stamped at capture.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let threads: Vec<_> = cams
        .into_iter()
        .map(|(tx, cam)| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let frames: Vec<Vec<u8>> = (0..60).map(|k| picture(k, cam)).collect();
                // A camera at 30 fps: frame k at t0 + k/30.
                let t0 = monotonic_now();
                let mut k = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let now = monotonic_now();
                    if now.0 >= t0.0 + k * 1_000_000_000 / 30 {
                        let f = Frame {
                            seq: k,
                            stamp: now,
                            stamp_source: StampSource::Arrival,
                            ready: now,
                            width: W,
                            height: H,
                            rgb: frames[(k % 60) as usize].clone(),
                            jpeg: Vec::new(),
                            tick: None,
                        };
                        let _ = tx.try_send(CameraMsg::Frame(f));
                        k += 1;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
        })
        .collect();
    let mut tick = 0u64;
    let period = Duration::from_millis(4);
    for ep in 0..episodes {
        sink.episode(EpisodeCmd::Start(task));
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < seconds {
            let mut r = unibidex_record::synth::record(tick);
            r.stamp = monotonic_now();
            sink.push(&r);
            tick += 1;
            std::thread::sleep(period);
        }
        let saved = rec.status().episodes_saved;
        let t = Instant::now();
        sink.episode(EpisodeCmd::Stop);
        while rec.status().episodes_saved == saved && t.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(1));
        }
        println!(
            "episode {ep}: {seconds:.0} s, 3 cameras: saved {:.0} ms after the stop",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    drop(sink);
    match rec.finish() {
        Ok(st) => {
            for c in &st.cameras {
                println!(
                    "camera {}: {} rows, {} repeated",
                    c.name, c.rows, c.repeated
                );
            }
        }
        Err(e) => eprintln!("error: {e}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
