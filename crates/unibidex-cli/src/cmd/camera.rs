//! `unibidex camera`: list V4L2 devices, check a configured camera, render a simulated view.

use anyhow::{Context, bail};
use clap::Subcommand;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use unibidex_camera::config::{self, CameraConfig, CameraToml};
use unibidex_camera::v4l2::device::{FrameSizes, describe_rates, fourcc_str};
use unibidex_camera::v4l2::{Listing, Negotiated, StatsSnapshot, V4l2Camera, list_devices};
use unibidex_camera::{CameraMsg, StampSource, camera_channel};
use unibidex_core::Nanos;

/// Camera subcommands.
#[derive(Debug, Subcommand)]
pub enum CameraCmd {
    /// List V4L2 capture devices with their formats, sizes and frame rates.
    List {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Open a configured V4L2 camera, capture for a while and report the measured rate, drops,
    /// timestamp jitter and the negotiated format.
    Check {
        /// The camera's name (its `[[cameras]]` table's `name`).
        name: String,
        /// The config file with the `[[cameras]]` tables.
        #[arg(long)]
        config: Option<PathBuf>,
        /// How long to capture, seconds.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Re-run a scripted session of the simulated cell and render one simulated camera at given
    /// instants (PPM files): the reference a recorded video is checked against.
    Render(super::camera_render::RenderArgs),
}

/// Runs a camera subcommand.
pub fn run(cmd: CameraCmd) -> anyhow::Result<()> {
    match cmd {
        CameraCmd::Render(a) => super::camera_render::run(a),
        CameraCmd::List { json } => list(json),
        CameraCmd::Check {
            name,
            config,
            seconds,
            json,
        } => check(&name, config.as_deref(), seconds, json),
    }
}

fn list(json: bool) -> anyhow::Result<()> {
    let l = list_devices();
    if json {
        println!("{}", serde_json::to_string_pretty(&l)?);
    } else {
        print!("{}", listing_text(&l));
    }
    Ok(())
}

/// The listing as text.
fn listing_text(l: &Listing) -> String {
    let mut s = String::new();
    if l.devices.is_empty() {
        s.push_str("No V4L2 capture devices found (looked at /dev/v4l/by-id/* and /dev/video*).\n");
    }
    for d in &l.devices {
        s.push_str(&format!("{}\n", d.node.display()));
        for p in &d.by_id {
            s.push_str(&format!("  id:  {}\n", p.display()));
        }
        s.push_str(&format!(
            "  card: {}   driver: {}   bus: {}\n",
            d.caps.card, d.caps.driver, d.caps.bus_info
        ));
        for o in &d.formats {
            let kind = if o.format.compressed {
                "compressed"
            } else {
                "raw"
            };
            let fmt = match config::PixelFormat::from_fourcc(o.format.fourcc) {
                Some(config::PixelFormat::Mjpeg) => "  (format = \"mjpeg\")",
                Some(config::PixelFormat::Yuyv) => "  (format = \"yuyv\")",
                None => "",
            };
            s.push_str(&format!(
                "  {} {}, {kind}{fmt}\n",
                o.fourcc, o.format.description
            ));
            if let Some(FrameSizes::Stepwise {
                min_w,
                max_w,
                step_w,
                min_h,
                max_h,
                step_h,
            }) = &o.stepwise
            {
                s.push_str(&format!(
                    "    any size {min_w}×{min_h} .. {max_w}×{max_h} in steps of {step_w}×{step_h}\n"
                ));
            }
            for z in &o.sizes {
                s.push_str(&format!(
                    "    {}×{} @ {}\n",
                    z.width,
                    z.height,
                    describe_rates(z)
                ));
            }
        }
    }
    for u in &l.unreadable {
        s.push_str(&format!("{}: {}\n", u.node.display(), u.reason));
    }
    s
}

/// The `[[cameras]]` of a config file (the simulated defaults without one).
fn load_cameras(path: Option<&Path>) -> anyhow::Result<Vec<CameraConfig>> {
    let Some(path) = path else {
        return Ok(CameraConfig::sim_defaults());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the config file {}", path.display()))?;
    let value: toml::Value =
        toml::from_str(&text).with_context(|| format!("in the config file {}", path.display()))?;
    let tables: Vec<CameraToml> = match value.get("cameras") {
        None => Vec::new(),
        Some(toml::Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.clone()
                    .try_into::<CameraToml>()
                    .with_context(|| format!("in {}: [[cameras]] table {}", path.display(), i + 1))
            })
            .collect::<anyhow::Result<_>>()?,
        Some(_) => bail!(
            "in {}: `cameras` must be [[cameras]] tables",
            path.display()
        ),
    };
    let mut cams =
        config::resolve_all(&tables).with_context(|| format!("in {}", path.display()))?;
    // A relative device path is relative to the config file.
    for c in &mut cams {
        if let config::CameraSource::V4l2 { device, .. } = &mut c.source
            && device.is_relative()
            && let Some(dir) = path.parent()
        {
            *device = dir.join(&*device);
        }
    }
    Ok(cams)
}

/// One received frame, as the check measures it.
#[derive(Debug, Clone, Copy)]
struct Sample {
    seq: u64,
    stamp: Nanos,
    ready: Nanos,
    source: StampSource,
    /// The first frame after a reconnect (no interval to the previous one).
    after_gap: bool,
}

/// What a check measured.
#[derive(Debug, Clone, serde::Serialize)]
struct CheckReport {
    camera: String,
    device: PathBuf,
    negotiated: Negotiated,
    configured_fps: u32,
    seconds: f64,
    frames: usize,
    measured_fps: Option<f64>,
    /// Deviation of consecutive frames' stamp intervals from 1/fps, ms.
    jitter_ms: Option<Percentiles>,
    /// From exposure start (the stamp) to hand-over, ms.
    latency_ms: Option<Percentiles>,
    stamp_sources: Vec<(StampSource, usize)>,
    dropped_messages: u64,
    disconnects: usize,
    stats: StatsSnapshot,
    /// Why the capture ended early (a stop signal), if it did.
    stopped: Option<String>,
}

/// p50 / p99 / max.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
struct Percentiles {
    p50: f64,
    p99: f64,
    max: f64,
}

fn percentiles(mut v: Vec<f64>) -> Option<Percentiles> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some(Percentiles {
        p50: at(0.5),
        p99: at(0.99),
        max: v[v.len() - 1],
    })
}

/// Rate and jitter of the received frames: intervals only between consecutive sequence
/// numbers (drops are counted separately), the rate over the whole span.
fn measure(
    samples: &[Sample],
    fps: u32,
) -> (Option<f64>, Option<Percentiles>, Option<Percentiles>) {
    let period = 1e3 / fps.max(1) as f64;
    let mut dev = Vec::new();
    for w in samples.windows(2) {
        if !w[1].after_gap && w[1].seq == w[0].seq + 1 {
            let dt = w[1].stamp.0 as f64 * 1e-6 - w[0].stamp.0 as f64 * 1e-6;
            dev.push((dt - period).abs());
        }
    }
    let rate = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) if samples.len() >= 2 && b.stamp > a.stamp => {
            Some((samples.len() - 1) as f64 / b.stamp.saturating_sub(a.stamp).as_secs_f64())
        }
        _ => None,
    };
    let latency = percentiles(
        samples
            .iter()
            .map(|s| s.ready.saturating_sub(s.stamp).as_secs_f64() * 1e3)
            .collect(),
    );
    (rate, percentiles(dev), latency)
}

fn check(name: &str, config: Option<&Path>, seconds: f64, json: bool) -> anyhow::Result<()> {
    if !seconds.is_finite() || seconds <= 0.0 || seconds > 3600.0 {
        bail!("--seconds {seconds}: give a duration in 0..3600 s");
    }
    let cams = load_cameras(config)?;
    let Some(cfg) = cams.iter().find(|c| c.name == name) else {
        let names: Vec<&str> = cams.iter().map(|c| c.name.as_str()).collect();
        let from = config.map_or("the built-in simulated cameras".to_string(), |p| {
            p.display().to_string()
        });
        bail!(
            "no camera named `{name}` in {from} (cameras: {})",
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        );
    };
    let config::CameraSource::V4l2 { device, .. } = &cfg.source else {
        bail!(
            "camera `{name}` is a simulated camera: `camera check` is for V4L2 cameras (a table \
             with `device = \"/dev/v4l/by-id/…\"`)"
        );
    };
    let cam = V4l2Camera::open(cfg)?;
    if !json {
        eprintln!(
            "capturing `{name}` from {} for {seconds} s …",
            device.display()
        );
    }
    let stop = || {
        unibidex_runtime::stop::stop_requested().then(|| {
            unibidex_runtime::stop::stop_signal()
                .map_or("a stop request", unibidex_runtime::stop::signal_name)
        })
    };
    let report = capture_report(cam, cfg, device, seconds, &stop)?;
    if let Some(why) = &report.stopped {
        eprintln!("camera check: {why}");
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report_text(&report));
    }
    if report.frames == 0 {
        bail!("no frames from `{name}` in {:.1} s", report.seconds);
    }
    Ok(())
}

/// Captures from `cam` for `seconds` (or until `should_stop` names why it should end, which the report
/// then says) and measures what arrived.
fn capture_report(
    cam: V4l2Camera,
    cfg: &CameraConfig,
    device: &Path,
    seconds: f64,
    should_stop: &dyn Fn() -> Option<&'static str>,
) -> anyhow::Result<CheckReport> {
    let name = cfg.name.as_str();
    let negotiated = cam.negotiated().clone();
    let stats = cam.stats();
    let (tx, rx) = camera_channel(64);
    let stop = Arc::new(AtomicBool::new(false));
    let handle = cam.spawn(tx, stop.clone())?;
    let mut samples: Vec<Sample> = Vec::new();
    let mut dropped = 0u64;
    let mut disconnects = 0usize;
    let mut after_gap = false;
    let began = Instant::now();
    let end = began + Duration::from_secs_f64(seconds);
    let mut seconds = seconds;
    let mut stopped = None;
    loop {
        let now = Instant::now();
        if now >= end {
            break;
        }
        if let Some(by) = should_stop() {
            // Report what was measured so far, over the time it took.
            seconds = now.duration_since(began).as_secs_f64();
            stopped = Some(format!("stopped by {by} after {seconds:.1} s"));
            break;
        }
        match rx.recv_timeout((end - now).min(Duration::from_millis(200))) {
            Ok(CameraMsg::Frame(f)) => {
                samples.push(Sample {
                    seq: f.seq,
                    stamp: f.stamp,
                    ready: f.ready,
                    source: f.stamp_source,
                    after_gap,
                });
                after_gap = false;
            }
            Ok(CameraMsg::Dropped(n)) => dropped += n,
            Ok(CameraMsg::Disconnected { reason }) => {
                disconnects += 1;
                after_gap = true;
                eprintln!("warning: `{name}` disconnected: {reason}");
            }
            Ok(CameraMsg::Reconnected) => eprintln!("`{name}` reconnected"),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    stop.store(true, Ordering::Relaxed);
    match handle.join() {
        Ok(r) => r?,
        Err(_) => bail!("the capture thread of `{name}` panicked"),
    }
    let (measured_fps, jitter_ms, latency_ms) = measure(&samples, cfg.fps);
    let mut stamp_sources: Vec<(StampSource, usize)> = Vec::new();
    for s in &samples {
        match stamp_sources.iter_mut().find(|(k, _)| *k == s.source) {
            Some((_, n)) => *n += 1,
            None => stamp_sources.push((s.source, 1)),
        }
    }
    let report = CheckReport {
        camera: name.to_string(),
        device: device.to_path_buf(),
        negotiated,
        configured_fps: cfg.fps,
        seconds,
        frames: samples.len(),
        measured_fps,
        jitter_ms,
        latency_ms,
        stamp_sources,
        dropped_messages: dropped,
        disconnects,
        stats: stats.snapshot(),
        stopped,
    };
    Ok(report)
}

fn report_text(r: &CheckReport) -> String {
    let n = &r.negotiated;
    let mut s = format!(
        "camera `{}` at {}\n  {} ({}, {})\n  format: {} {}×{} @ {}\n",
        r.camera,
        r.device.display(),
        n.card,
        n.driver,
        n.bus_info,
        fourcc_str(n.format.fourcc()),
        n.width,
        n.height,
        n.fps
            .map_or("? fps (the camera does not report it)".into(), |f| format!(
                "{f:.2} fps"
            )),
    );
    s.push_str(&format!(
        "  frames: {} in {:.1} s, measured {} (configured {})\n",
        r.frames,
        r.seconds,
        r.measured_fps.map_or("—".into(), |f| format!("{f:.2} fps")),
        r.configured_fps
    ));
    if let Some(w) = &r.stopped {
        s.push_str(&format!("  {w}\n"));
    }
    s.push_str(&format!(
        "  drops: {} by the driver (sequence gaps), {} queue overflows, {} bad frames, {} \
         disconnects\n",
        r.stats.drops, r.stats.queue_full, r.stats.decode_errors, r.disconnects
    ));
    let p = |x: &Option<Percentiles>| {
        x.map_or("—".into(), |p| {
            format!(
                "p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
                p.p50, p.p99, p.max
            )
        })
    };
    s.push_str(&format!(
        "  jitter (|interval − 1/fps|): {}\n",
        p(&r.jitter_ms)
    ));
    s.push_str(&format!("  stamp to hand-over: {}\n", p(&r.latency_ms)));
    let src: Vec<String> = r
        .stamp_sources
        .iter()
        .map(|(k, c)| {
            let k = match k {
                StampSource::Driver => "driver (CLOCK_MONOTONIC, mapped onto the loop clock)",
                StampSource::Arrival => "arrival (the driver gave no monotonic timestamp)",
                StampSource::Sim => "simulated",
            };
            format!("{k}: {c}")
        })
        .collect();
    s.push_str(&format!(
        "  stamps: {}\n",
        if src.is_empty() {
            "—".into()
        } else {
            src.join(", ")
        }
    ));
    if let Some(f) = r.measured_fps
        && f < r.configured_fps as f64 * 0.95
    {
        s.push_str(
            "  note: slower than configured: with auto exposure a dim scene stretches frames \
             (more light, or a fixed `exposure` in µs); on a shared USB 2 bus use MJPEG\n",
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u64, ms: f64) -> Sample {
        Sample {
            seq,
            stamp: Nanos((ms * 1e6) as u64),
            ready: Nanos((ms * 1e6) as u64 + 3_000_000),
            source: StampSource::Driver,
            after_gap: false,
        }
    }

    #[test]
    fn jitter_skips_drops_and_the_rate_spans_the_capture() {
        // 30 fps with one frame 2 ms late and one dropped frame.
        let s = vec![
            sample(0, 100.0),
            sample(1, 133.333),
            sample(2, 168.667),
            sample(4, 233.333),
            sample(5, 266.667),
        ];
        let (rate, jitter, latency) = measure(&s, 30);
        let j = jitter.expect("jitter");
        assert!((j.max - 2.0).abs() < 0.01, "{j:?}");
        assert!(j.p50 < 0.01 || (j.p50 - 2.0).abs() < 0.01);
        let rate = rate.expect("rate");
        assert!((rate - 4.0 / 0.166667).abs() < 0.01, "{rate}");
        assert!((latency.expect("latency").p50 - 3.0).abs() < 1e-6);
    }

    #[test]
    fn cameras_are_read_from_the_config_file() {
        let dir = std::env::temp_dir().join(format!("unibidex-camera-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("cams.toml");
        std::fs::write(
            &p,
            "[pipeline]\n[[cameras]]\nname = \"wrist_left\"\ndevice = \"/dev/video0\"\nfps = 15\n\
             [[cameras]]\nname = \"scene\"\nmount = \"world\"\nposition = [0, -1, 1]\n\
             look_at = [0, 0, 0.5]\n",
        )
        .expect("write");
        let cams = load_cameras(Some(&p)).expect("load");
        assert_eq!(cams.len(), 2);
        assert_eq!(cams[0].fps, 15);
        let e = check("scene", Some(&p), 1.0, false).expect_err("sim");
        assert!(e.to_string().contains("is for V4L2 cameras"), "{e}");
        let e = check("nope", Some(&p), 1.0, false).expect_err("unknown");
        assert!(e.to_string().contains("wrist_left, scene"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_stopped_check_reports_what_it_measured_so_far() {
        use unibidex_camera::config::{CameraSource, Exposure, PixelFormat};
        use unibidex_camera::v4l2::CaptureOptions;
        use unibidex_camera::v4l2::fake::{FakeCamera, FakeEvent, FakeFrame};
        use unibidex_camera::v4l2::sys;
        let path = PathBuf::from("/dev/v4l/by-id/usb-Fake_Camera-video-index0");
        let cfg = CameraConfig {
            name: "wrist_left".into(),
            width: 640,
            height: 480,
            fps: 30,
            source: CameraSource::V4l2 {
                device: path.clone(),
                format: PixelFormat::Mjpeg,
                exposure: Exposure::Auto,
            },
        };
        let fake = FakeCamera::uvc_like(&path);
        let jpeg = unibidex_camera::jpeg::encode_rgb(&vec![90u8; 640 * 480 * 3], 640, 480, 80)
            .expect("encode");
        // The loop clock's epoch must precede the stamps for them to map onto it.
        let _ = unibidex_core::monotonic_now();
        std::thread::sleep(Duration::from_millis(450));
        let t0 = unibidex_camera::v4l2::clock::clock_monotonic_ns();
        // Twelve frames 1/30 s apart, then the camera goes quiet (as if the check were left
        // running); the stop comes while it waits.
        fake.push((0..12u32).map(|k| {
            FakeEvent::Frame(FakeFrame {
                sequence: k,
                // Exposed in the past (a stamp is never later than the frame's arrival).
                timestamp_ns: t0 - u64::from(12 - k) * 33_333_333,
                flags: sys::BUF_FLAG_TIMESTAMP_MONOTONIC | sys::BUF_FLAG_TSTAMP_SRC_SOE,
                data: jpeg.clone(),
            })
        }));
        let opts = CaptureOptions {
            poll: Duration::from_millis(10),
            ..CaptureOptions::default()
        };
        let cam = V4l2Camera::open_via(&cfg, fake.opener(), opts).expect("open");
        let began = Instant::now();
        let stop = || (began.elapsed() > Duration::from_millis(600)).then_some("SIGINT");
        let r = capture_report(cam, &cfg, &path, 60.0, &stop).expect("report");
        assert!(
            began.elapsed() < Duration::from_secs(5),
            "the stop was not seen"
        );
        assert_eq!(r.frames, 12);
        assert!(r.seconds < 5.0, "{}", r.seconds);
        let why = r.stopped.as_deref().expect("stopped");
        assert!(why.starts_with("stopped by SIGINT after"), "{why}");
        let json = serde_json::to_value(&r).expect("json");
        assert_eq!(json["frames"], 12);
        assert!(
            json["stopped"]
                .as_str()
                .is_some_and(|s| s.contains("SIGINT"))
        );
        assert!(
            r.measured_fps.is_some_and(|f| (f - 30.0).abs() < 0.5),
            "{:?}",
            r.measured_fps
        );
    }

    #[test]
    fn an_empty_listing_says_so() {
        let t = listing_text(&Listing::default());
        assert!(t.starts_with("No V4L2 capture devices found"), "{t}");
    }
}
