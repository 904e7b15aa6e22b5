//! What converting the cameras' RGB frames to `yuv420p` before the encoder saves: times the
//! conversion of one 640×480 frame here (median), then has ffmpeg (libx264 `superfast`, GOP 2,
//! one thread, the recorder's settings) encode the same frames twice in the same run, fed
//! `rgb24` (ffmpeg converts) and fed `yuv420p` converted here, and prints each encoder
//! process's CPU time per frame.
//!
//!     cargo run --release -p unibidex-record --example yuv_convert -- [FRAMES]

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;
use unibidex_record::video::yuv::rgb_to_yuv420p;

const W: usize = 640;
const H: usize = 480;

/// A gradient with a moving square, roughly as compressible as a rendered cell.
fn picture(k: usize) -> Vec<u8> {
    let mut v = vec![0u8; W * H * 3];
    let (sx, sy) = ((k * 7) % (W - 80), (k * 3) % (H - 80));
    for y in 0..H {
        for x in 0..W {
            let i = (y * W + x) * 3;
            let inside = x >= sx && x < sx + 80 && y >= sy && y < sy + 80;
            v[i] = if inside { 200 } else { (x / 3) as u8 };
            v[i + 1] = if inside { 40 } else { (y / 2) as u8 };
            v[i + 2] = ((x + y) / 5) as u8;
        }
    }
    v
}

/// CPU seconds (user + system) of the children waited for so far.
fn children_cpu() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

fn encode(frames: &[Vec<u8>], pix_fmt: &str) -> f64 {
    let before = children_cpu();
    let mut child = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-f", "rawvideo"])
        .args([
            "-pix_fmt",
            pix_fmt,
            "-s",
            &format!("{W}x{H}"),
            "-framerate",
            "30",
        ])
        .args([
            "-i", "pipe:0", "-an", "-c:v", "libx264", "-g", "2", "-crf", "23",
        ])
        .args([
            "-preset",
            "superfast",
            "-pix_fmt",
            "yuv420p",
            "-bf",
            "0",
            "-threads",
            "1",
        ])
        .args(["-f", "null", "-"])
        .stdin(Stdio::piped())
        .spawn()
        .expect("ffmpeg runs (apt-get install ffmpeg)");
    let mut stdin = child.stdin.take().expect("piped stdin");
    for f in frames {
        stdin.write_all(f).expect("ffmpeg takes frames");
    }
    drop(stdin);
    let status = child.wait().expect("ffmpeg exits");
    assert!(status.success(), "ffmpeg failed: {status}");
    (children_cpu() - before) / frames.len() as f64
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let rgb: Vec<Vec<u8>> = (0..n).map(picture).collect();
    let mut yuv = Vec::new();
    let mut times = Vec::with_capacity(n);
    let mut converted = Vec::with_capacity(n);
    for f in &rgb {
        let t = Instant::now();
        rgb_to_yuv420p(f, W, H, &mut yuv);
        times.push(t.elapsed().as_secs_f64());
        converted.push(yuv.clone());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "convert one {W}×{H} frame to yuv420p here: {:.3} ms (median of {n})",
        times[n / 2] * 1e3
    );
    let a = encode(&rgb, "rgb24");
    let b = encode(&converted, "yuv420p");
    println!("ffmpeg fed rgb24:   {:.3} ms CPU a frame", a * 1e3);
    println!("ffmpeg fed yuv420p: {:.3} ms CPU a frame", b * 1e3);
    println!(
        "saved per frame: {:.3} ms (conversion here included)",
        (a - b - times[n / 2]) * 1e3
    );
}
