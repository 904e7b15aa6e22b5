//! V4L2 capture against the scripted fake device: negotiation, stamps, drops, unplug and
//! replug, pixel conversions, listing.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use unibidex_camera::config::{CameraConfig, CameraSource, Exposure, PixelFormat};
use unibidex_camera::error::CameraError;
use unibidex_camera::frame::{CameraMsg, CameraRx, StampSource, camera_channel};
use unibidex_camera::v4l2::clock::clock_monotonic_ns;
use unibidex_camera::v4l2::convert::{decode_mjpeg, yuyv_to_rgb};
use unibidex_camera::v4l2::fake::{FakeCamera, FakeEvent, FakeFormat, FakeFrame};
use unibidex_camera::v4l2::list::list_with;
use unibidex_camera::v4l2::sys;
use unibidex_camera::v4l2::{CaptureOptions, Device, DeviceError, Fract, Opener, V4l2Camera};
use unibidex_core::monotonic_now;

const PATH: &str = "/dev/v4l/by-id/usb-Fake_Camera-video-index0";

fn cfg(w: u32, h: u32, fps: u32, format: PixelFormat) -> CameraConfig {
    CameraConfig {
        name: "wrist_left".into(),
        width: w,
        height: h,
        fps,
        source: CameraSource::V4l2 {
            device: PATH.into(),
            format,
            exposure: Exposure::Auto,
        },
    }
}

fn opts() -> CaptureOptions {
    CaptureOptions {
        reopen_every: Duration::from_millis(20),
        poll: Duration::from_millis(10),
        ..CaptureOptions::default()
    }
}

/// A small camera (64×48, both formats at 30 and 15 fps), so frames are cheap to make.
fn small() -> FakeCamera {
    FakeCamera::new(
        PATH,
        vec![
            FakeFormat {
                fourcc: *b"MJPG",
                description: "Motion-JPEG".into(),
                sizes: vec![(64, 48, vec![30, 15])],
            },
            FakeFormat {
                fourcc: *b"YUYV",
                description: "YUYV 4:2:2".into(),
                sizes: vec![(64, 48, vec![30, 15])],
            },
        ],
    )
}

fn open(fake: &FakeCamera, c: &CameraConfig) -> Result<V4l2Camera, CameraError> {
    V4l2Camera::open_via(c, fake.opener(), opts())
}

fn flat_rgb(w: u32, h: u32, px: [u8; 3]) -> Vec<u8> {
    px.iter()
        .copied()
        .cycle()
        .take((w * h * 3) as usize)
        .collect()
}

fn mjpeg(px: [u8; 3]) -> Vec<u8> {
    unibidex_camera::jpeg::encode_rgb(&flat_rgb(64, 48, px), 64, 48, 95).expect("encode")
}

fn frame(sequence: u32, timestamp_ns: u64, flags: u32, data: Vec<u8>) -> FakeEvent {
    FakeEvent::Frame(FakeFrame {
        sequence,
        timestamp_ns,
        flags,
        data,
    })
}

const MONO: u32 = sys::BUF_FLAG_TIMESTAMP_MONOTONIC | sys::BUF_FLAG_TSTAMP_SRC_SOE;

/// Runs the capture until `done` says so (or 5 s), then stops it; returns every message.
fn capture(
    cam: V4l2Camera,
    capacity: usize,
    mut done: impl FnMut(&[CameraMsg]) -> bool,
) -> Vec<CameraMsg> {
    let (tx, rx): (_, CameraRx) = camera_channel(capacity);
    let stop = Arc::new(AtomicBool::new(false));
    let h = cam.spawn(tx, stop.clone()).expect("spawn");
    let mut msgs = Vec::new();
    let t0 = Instant::now();
    while !done(&msgs) && t0.elapsed() < Duration::from_secs(5) {
        if let Ok(m) = rx.recv_timeout(Duration::from_millis(20)) {
            msgs.push(m);
        }
    }
    stop.store(true, Ordering::Relaxed);
    let r = h.join().expect("capture thread panicked");
    assert!(r.is_ok(), "{r:?}");
    msgs.extend(rx.try_iter());
    msgs
}

fn frames(msgs: &[CameraMsg]) -> Vec<&unibidex_camera::Frame> {
    msgs.iter()
        .filter_map(|m| match m {
            CameraMsg::Frame(f) => Some(f),
            _ => None,
        })
        .collect()
}

fn count_frames(msgs: &[CameraMsg]) -> usize {
    frames(msgs).len()
}

#[test]
fn negotiates_the_configured_format_size_and_rate() {
    let fake = FakeCamera::uvc_like(PATH);
    let cam = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg)).expect("open");
    let n = cam.negotiated();
    assert_eq!(
        (n.width, n.height, n.format),
        (640, 480, PixelFormat::Mjpeg)
    );
    assert_eq!(n.fps, Some(30.0));
    assert_eq!(n.card, "Fake UVC Camera");
    let controls = fake.state().controls.clone();
    assert!(controls.contains(&(sys::CID_EXPOSURE_AUTO, sys::EXPOSURE_APERTURE_PRIORITY)));
    assert!(
        controls.contains(&(sys::CID_EXPOSURE_AUTO_PRIORITY, 0)),
        "{controls:?}"
    );

    let cam = open(&fake, &cfg(1280, 720, 5, PixelFormat::Yuyv)).expect("open yuyv");
    assert_eq!(cam.negotiated().bytesperline, 2560);
}

#[test]
fn manual_exposure_is_set_in_units_of_100_us() {
    let fake = FakeCamera::uvc_like(PATH);
    let mut c = cfg(640, 480, 30, PixelFormat::Mjpeg);
    if let CameraSource::V4l2 { exposure, .. } = &mut c.source {
        *exposure = Exposure::Manual { us: 8000 };
    }
    open(&fake, &c).expect("open");
    let controls = fake.state().controls.clone();
    assert_eq!(
        controls,
        vec![
            (sys::CID_EXPOSURE_AUTO, sys::EXPOSURE_MANUAL),
            (sys::CID_EXPOSURE_ABSOLUTE, 80),
            (sys::CID_EXPOSURE_AUTO_PRIORITY, 0)
        ]
    );
}

#[test]
fn a_size_the_camera_changes_is_refused_with_what_it_offers() {
    let fake = FakeCamera::uvc_like(PATH);
    fake.state().force_size = Some((640, 360));
    let e = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg)).expect_err("mismatch");
    assert!(matches!(e, CameraError::Unsupported { .. }), "{e:?}");
    let t = e.to_string();
    for want in [
        "wrist_left",
        PATH,
        "asked for MJPG 640×480 @ 30 fps",
        "the camera set MJPG 640×360",
        "MJPG (Motion-JPEG): 1280×720 @ 30/15 fps, 640×480 @ 30/15 fps",
        "YUYV (YUYV 4:2:2): 640×480 @ 30/15 fps, 1280×720 @ 10/5 fps",
    ] {
        assert!(t.contains(want), "`{want}` not in: {t}");
    }
    assert!(!t.contains('\n'), "one line: {t}");
}

#[test]
fn a_size_the_camera_does_not_offer_is_refused() {
    let fake = FakeCamera::uvc_like(PATH);
    let e = open(&fake, &cfg(800, 600, 30, PixelFormat::Mjpeg)).expect_err("mismatch");
    let t = e.to_string();
    assert!(t.contains("asked for MJPG 800×600"), "{t}");
    assert!(t.contains("the camera set MJPG 640×480"), "{t}");
}

#[test]
fn a_rate_the_camera_does_not_deliver_is_refused() {
    let fake = FakeCamera::uvc_like(PATH);
    let e = open(&fake, &cfg(1280, 720, 30, PixelFormat::Yuyv)).expect_err("fps");
    let t = e.to_string();
    assert!(t.contains("asked for YUYV 1280×720 @ 30 fps"), "{t}");
    assert!(t.contains("the camera set 10.00 fps"), "{t}");
    assert!(t.contains("at 1280×720 it offers 10/5 fps"), "{t}");

    // A driver that answers with another interval than any it lists.
    let fake = FakeCamera::uvc_like(PATH);
    fake.state().force_interval = Some(Fract { num: 1, den: 25 });
    let t = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg))
        .expect_err("fps")
        .to_string();
    assert!(t.contains("the camera set 25.00 fps"), "{t}");
}

#[test]
fn a_camera_that_cannot_set_its_rate_is_accepted_only_for_a_listed_rate() {
    let fake = FakeCamera::uvc_like(PATH);
    fake.state().timeperframe = false;
    let cam = open(&fake, &cfg(640, 480, 15, PixelFormat::Mjpeg)).expect("listed rate");
    assert_eq!(cam.negotiated().fps, None);
    let t = open(&fake, &cfg(640, 480, 60, PixelFormat::Mjpeg))
        .expect_err("unlisted")
        .to_string();
    assert!(t.contains("cannot set its frame rate"), "{t}");
}

#[test]
fn a_format_the_camera_does_not_offer_is_refused() {
    let fake = FakeCamera::new(
        PATH,
        vec![FakeFormat {
            fourcc: *b"YUYV",
            description: "YUYV 4:2:2".into(),
            sizes: vec![(640, 480, vec![30])],
        }],
    );
    let t = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg))
        .expect_err("no mjpeg")
        .to_string();
    assert!(t.contains("does not offer MJPG"), "{t}");
    assert!(t.contains("YUYV (YUYV 4:2:2): 640×480 @ 30 fps"), "{t}");
}

#[test]
fn a_metadata_node_is_refused() {
    let fake = FakeCamera::uvc_like(PATH);
    fake.state().caps.device_caps = sys::CAP_META_CAPTURE | sys::CAP_STREAMING;
    let t = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg))
        .expect_err("meta")
        .to_string();
    assert!(t.contains("not a video capture node"), "{t}");
}

#[test]
fn a_missing_device_is_refused_naming_the_path() {
    let missing = "/dev/v4l/by-id/usb-Nobody_Camera-video-index0";
    let mut c = cfg(640, 480, 30, PixelFormat::Mjpeg);
    if let CameraSource::V4l2 { device, .. } = &mut c.source {
        *device = missing.into();
    }
    let e = V4l2Camera::open(&c).expect_err("missing");
    assert!(matches!(e, CameraError::Open { .. }), "{e:?}");
    let t = e.to_string();
    assert!(t.contains(missing), "{t}");
    assert!(t.contains("plugged in"), "{t}");
    assert!(!t.contains('\n'), "{t}");
}

#[test]
fn a_node_that_is_not_v4l2_is_refused_through_the_real_ioctls() {
    // /dev/null opens but answers VIDIOC_QUERYCAP with ENOTTY.
    let mut c = cfg(640, 480, 30, PixelFormat::Mjpeg);
    if let CameraSource::V4l2 { device, .. } = &mut c.source {
        *device = "/dev/null".into();
    }
    let e = V4l2Camera::open(&c).expect_err("not v4l2");
    assert!(matches!(e, CameraError::Open { .. }), "{e:?}");
    assert!(e.to_string().contains("not a V4L2 device"), "{e}");
    let mut dev = unibidex_camera::v4l2::real::RealDevice::open(Path::new("/dev/null"))
        .expect("open /dev/null");
    let err = dev.capabilities().expect_err("ENOTTY");
    assert_eq!((err.call, err.errno), ("VIDIOC_QUERYCAP", libc::ENOTTY));
}

#[test]
fn a_busy_or_forbidden_device_says_what_to_check() {
    let fake = FakeCamera::uvc_like(PATH);
    fake.state().open_error = Some(libc::EBUSY);
    let t = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg))
        .expect_err("busy")
        .to_string();
    assert!(t.contains(&format!("fuser {PATH}")), "{t}");
    fake.state().open_error = Some(libc::EACCES);
    let t = open(&fake, &cfg(640, 480, 30, PixelFormat::Mjpeg))
        .expect_err("forbidden")
        .to_string();
    assert!(t.contains("video` group"), "{t}");
}

#[test]
fn a_simulated_camera_is_not_opened() {
    let c = CameraConfig::sim_defaults().remove(0);
    let e = V4l2Camera::open(&c).expect_err("sim");
    assert!(e.to_string().contains("simulated"), "{e}");
}

#[test]
fn monotonic_driver_stamps_are_mapped_onto_the_loop_clock() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    // Exposure started 10 ms and 5 ms ago.
    let mono = clock_monotonic_ns();
    let loop_now = monotonic_now().0;
    fake.push([
        frame(0, mono - 10_000_000, MONO, mjpeg([200, 30, 30])),
        frame(1, mono - 5_000_000, MONO, mjpeg([200, 30, 30])),
    ]);
    let msgs = capture(cam, 16, |m| count_frames(m) >= 2);
    let f = frames(&msgs);
    assert_eq!(f.len(), 2);
    for (i, fr) in f.iter().enumerate() {
        assert_eq!(fr.stamp_source, StampSource::Driver);
        let expect = loop_now as i64 - 10_000_000 + 5_000_000 * i as i64;
        let err = fr.stamp.0 as i64 - expect;
        assert!(err.abs() < 2_000_000, "frame {i}: off by {err} ns");
        assert!(fr.ready >= fr.stamp);
    }
    assert_eq!(f[1].stamp.0 - f[0].stamp.0, 5_000_000);
}

#[test]
fn non_monotonic_timestamps_fall_back_to_arrival() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let stats = cam.stats();
    let before = monotonic_now();
    // Timestamp flags "unknown", and a monotonic stamp from an hour ago (implausible).
    fake.push([
        frame(0, 12_345, 0, mjpeg([10, 200, 10])),
        frame(
            1,
            clock_monotonic_ns().saturating_sub(3_600_000_000_000),
            MONO,
            mjpeg([10, 200, 10]),
        ),
    ]);
    let msgs = capture(cam, 16, |m| count_frames(m) >= 2);
    let after = monotonic_now();
    for fr in frames(&msgs) {
        assert_eq!(fr.stamp_source, StampSource::Arrival);
        assert!(fr.stamp >= before && fr.stamp <= after);
    }
    assert_eq!(stats.snapshot().arrival_stamps, 2);
}

#[test]
fn sequence_gaps_are_counted_as_drops() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let stats = cam.stats();
    let j = mjpeg([90, 90, 90]);
    let t = clock_monotonic_ns();
    fake.push(
        [7u32, 8, 9, 12, 13, 17]
            .iter()
            .map(|&s| frame(s, t, MONO, j.clone())),
    );
    let msgs = capture(cam, 64, |m| count_frames(m) >= 6);
    let drops: Vec<u64> = msgs
        .iter()
        .filter_map(|m| match m {
            CameraMsg::Dropped(n) => Some(*n),
            _ => None,
        })
        .collect();
    assert_eq!(drops, vec![2, 3]);
    let seqs: Vec<u64> = frames(&msgs).iter().map(|f| f.seq).collect();
    assert_eq!(seqs, vec![7, 8, 9, 12, 13, 17]);
    let s = stats.snapshot();
    assert_eq!((s.frames, s.drops), (6, 5));
}

#[test]
fn an_unplug_disconnects_and_the_camera_comes_back() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let stats = cam.stats();
    let j = mjpeg([1, 2, 250]);
    let t = clock_monotonic_ns();
    fake.push([
        frame(0, t, MONO, j.clone()),
        frame(1, t, MONO, j.clone()),
        FakeEvent::Unplug { absent_opens: 3 },
        // After the replug the driver counts from 0 again.
        frame(0, t, MONO, j.clone()),
        frame(1, t, MONO, j.clone()),
        frame(2, t, MONO, j.clone()),
    ]);
    let msgs = capture(cam, 64, |m| count_frames(m) >= 5);
    let kinds: Vec<&str> = msgs
        .iter()
        .map(|m| match m {
            CameraMsg::Frame(_) => "frame",
            CameraMsg::Disconnected { .. } => "disconnected",
            CameraMsg::Reconnected => "reconnected",
            CameraMsg::Dropped(_) => "dropped",
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "frame",
            "frame",
            "disconnected",
            "reconnected",
            "frame",
            "frame",
            "frame"
        ]
    );
    let reason = msgs.iter().find_map(|m| match m {
        CameraMsg::Disconnected { reason } => Some(reason.clone()),
        _ => None,
    });
    assert!(reason.is_some_and(|r| r.contains("VIDIOC_DQBUF")));
    // Frame numbers keep going up across the replug.
    let seqs: Vec<u64> = frames(&msgs).iter().map(|f| f.seq).collect();
    assert_eq!(seqs, vec![0, 1, 2, 3, 4]);
    let s = stats.snapshot();
    assert_eq!((s.disconnects, s.reconnects, s.drops), (1, 1, 0));
    let st = fake.state();
    // The first open, three failed reopen attempts, the successful one.
    assert_eq!(st.opens, 2);
    assert_eq!(st.starts, 2);
    // Same settings after the replug.
    assert!(
        st.controls
            .iter()
            .filter(|c| **c == (sys::CID_EXPOSURE_AUTO_PRIORITY, 0))
            .count()
            == 2
    );
}

#[test]
fn a_stalled_stream_is_reopened() {
    let fake = small();
    let mut o = opts();
    o.stall_timeout = Some(Duration::from_millis(100));
    let cam =
        V4l2Camera::open_via(&cfg(64, 48, 30, PixelFormat::Mjpeg), fake.opener(), o).expect("open");
    let msgs = capture(cam, 16, |m| {
        m.iter().any(|m| matches!(m, CameraMsg::Reconnected))
    });
    let reason = msgs.iter().find_map(|m| match m {
        CameraMsg::Disconnected { reason } => Some(reason.clone()),
        _ => None,
    });
    assert!(reason.is_some_and(|r| r.contains("no frames")));
}

#[test]
fn mjpeg_frames_keep_their_jpeg_and_decode_to_rgb() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let j = mjpeg([200, 100, 50]);
    fake.push([frame(0, clock_monotonic_ns(), MONO, j.clone())]);
    let msgs = capture(cam, 16, |m| count_frames(m) >= 1);
    let f = frames(&msgs)[0];
    assert_eq!(f.jpeg, j);
    assert_eq!((f.width, f.height, f.rgb.len()), (64, 48, 64 * 48 * 3));
    let mid = ((24 * 64 + 32) * 3) as usize;
    for (c, want) in [200i32, 100, 50].iter().enumerate() {
        assert!(
            (f.rgb[mid + c] as i32 - want).abs() <= 4,
            "{:?}",
            &f.rgb[mid..mid + 3]
        );
    }
}

#[test]
fn yuyv_frames_are_converted_and_encoded() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Yuyv)).expect("open");
    // BT.601 limited-range red: Y 81, Cb 90, Cr 240.
    let data: Vec<u8> = [81u8, 90, 81, 240].repeat(32 * 48);
    fake.push([frame(0, clock_monotonic_ns(), MONO, data)]);
    let msgs = capture(cam, 16, |m| count_frames(m) >= 1);
    let f = frames(&msgs)[0];
    assert!(
        f.rgb[0] >= 250 && f.rgb[1] <= 3 && f.rgb[2] <= 3,
        "{:?}",
        &f.rgb[..3]
    );
    let (rgb, w, h) = decode_mjpeg(&f.jpeg).expect("the encoded frame decodes");
    assert_eq!((w, h), (64, 48));
    assert!(rgb[0] > 230 && rgb[1] < 30, "{:?}", &rgb[..3]);
}

#[test]
fn bad_frames_are_skipped_and_counted() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let stats = cam.stats();
    let t = clock_monotonic_ns();
    let good = mjpeg([5, 5, 5]);
    fake.push([
        frame(0, t, MONO, b"not a jpeg at all".to_vec()),
        frame(1, t, MONO | sys::BUF_FLAG_ERROR, good.clone()),
        frame(
            2,
            t,
            MONO,
            unibidex_camera::jpeg::encode_rgb(&flat_rgb(32, 24, [1, 1, 1]), 32, 24, 90)
                .expect("encode"),
        ),
        frame(3, t, MONO, good),
    ]);
    let msgs = capture(cam, 16, |m| count_frames(m) >= 1);
    assert_eq!(
        frames(&msgs).iter().map(|f| f.seq).collect::<Vec<_>>(),
        vec![3]
    );
    let s = stats.snapshot();
    assert_eq!((s.frames, s.decode_errors, s.drops), (1, 3, 0));
}

#[test]
fn frames_that_do_not_fit_the_queue_are_dropped_not_waited_for() {
    let fake = small();
    let cam = open(&fake, &cfg(64, 48, 30, PixelFormat::Mjpeg)).expect("open");
    let stats = cam.stats();
    let j = mjpeg([5, 5, 5]);
    let t = clock_monotonic_ns();
    fake.push((0..6).map(|s| frame(s, t, MONO, j.clone())));
    let (tx, rx) = camera_channel(2);
    let stop = Arc::new(AtomicBool::new(false));
    let h = cam.spawn(tx, stop.clone()).expect("spawn");
    let t0 = Instant::now();
    while fake.remaining() > 0 && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    stop.store(true, Ordering::Relaxed);
    assert!(h.join().expect("join").is_ok());
    let s = stats.snapshot();
    assert_eq!((s.frames, s.queue_full), (2, 4));
    assert_eq!(rx.try_iter().count(), 2);
}

#[test]
fn yuyv_conversion_of_known_values() {
    // Black, white, mid grey, then red / green / blue (BT.601 limited range).
    let px = [
        [16u8, 128, 16, 128],
        [235, 128, 235, 128],
        [126, 128, 126, 128],
        [81, 90, 81, 240],
        [145, 54, 145, 34],
        [41, 240, 41, 110],
    ];
    let want = [
        [0u8, 0, 0],
        [255, 255, 255],
        [128, 128, 128],
        [255, 0, 0],
        [0, 255, 0],
        [0, 0, 255],
    ];
    for (p, w) in px.iter().zip(want) {
        let rgb = yuyv_to_rgb(p, 2, 1, 4).expect("convert");
        for k in 0..2 {
            for c in 0..3 {
                let got = rgb[3 * k + c] as i32;
                assert!(
                    (got - w[c] as i32).abs() <= 2,
                    "{p:?} → {rgb:?}, want {w:?}"
                );
            }
        }
    }
    // Rows with padding at the end (bytesperline > 2·width), and a short buffer.
    let mut padded = vec![0u8; 2 * 8];
    padded[..4].copy_from_slice(&[235, 128, 235, 128]);
    padded[8..12].copy_from_slice(&[16, 128, 16, 128]);
    let rgb = yuyv_to_rgb(&padded, 2, 2, 8).expect("strided");
    assert_eq!(&rgb[..3], &[255, 255, 255]);
    assert_eq!(&rgb[6..9], &[0, 0, 0]);
    assert!(yuyv_to_rgb(&padded[..10], 2, 2, 8).is_err());
}

#[test]
fn mjpeg_decode_of_a_small_jpeg() {
    let mut rgb = Vec::new();
    for y in 0..16u32 {
        for x in 0..16u32 {
            rgb.extend_from_slice(&[
                if x < 8 { 250 } else { 5 },
                if y < 8 { 250 } else { 5 },
                128,
            ]);
        }
    }
    let j = unibidex_camera::jpeg::encode_rgb(&rgb, 16, 16, 95).expect("encode");
    let (out, w, h) = decode_mjpeg(&j).expect("decode");
    assert_eq!((w, h, out.len()), (16, 16, 16 * 16 * 3));
    let at = |x: usize, y: usize| &out[(y * 16 + x) * 3..(y * 16 + x) * 3 + 3];
    assert!(at(2, 2)[0] > 200 && at(2, 2)[1] > 200, "{:?}", at(2, 2));
    assert!(at(13, 13)[0] < 50 && at(13, 13)[1] < 50, "{:?}", at(13, 13));
    assert!(decode_mjpeg(b"\xff\xd8 broken").is_err());
}

/// Several fake cameras at their paths.
struct Bench(Vec<(PathBuf, FakeCamera)>);

impl Opener for Bench {
    fn open(&mut self, path: &Path) -> Result<Box<dyn Device>, DeviceError> {
        match self.0.iter().find(|(p, _)| p == path) {
            Some((_, f)) => f.device(),
            None => Err(DeviceError::new("open", libc::ENOENT)),
        }
    }
}

#[test]
fn listing_skips_metadata_nodes_and_reports_unreadable_ones() {
    let video = FakeCamera::uvc_like("/dev/video0");
    let meta = FakeCamera::uvc_like("/dev/video1");
    meta.state().caps.device_caps = sys::CAP_META_CAPTURE | sys::CAP_STREAMING;
    let locked = FakeCamera::uvc_like("/dev/video2");
    locked.state().open_error = Some(libc::EACCES);
    let mut bench = Bench(vec![
        ("/dev/video0".into(), video),
        ("/dev/video1".into(), meta),
        ("/dev/video2".into(), locked),
    ]);
    let nodes = vec![
        (PathBuf::from("/dev/video0"), vec![PathBuf::from(PATH)]),
        (PathBuf::from("/dev/video1"), vec![]),
        (PathBuf::from("/dev/video2"), vec![]),
    ];
    let l = list_with(&mut bench, &nodes);
    assert_eq!(l.devices.len(), 1);
    let d = &l.devices[0];
    assert_eq!(d.by_id, vec![PathBuf::from(PATH)]);
    assert_eq!(d.formats.len(), 2);
    assert_eq!(d.formats[0].fourcc, "MJPG");
    assert_eq!(d.formats[0].sizes[0].fps, vec![30.0, 15.0]);
    assert_eq!(l.unreadable.len(), 1);
    assert!(l.unreadable[0].reason.contains("video` group"));
}
