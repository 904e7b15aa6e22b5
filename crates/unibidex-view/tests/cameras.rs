//! The view server's camera routes: `/cameras.json` and `/camera/<name>.jpg` against a running
//! server, live and on a recording.

use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, TcpStream};
use std::time::Duration;
use unibidex_camera::{Frame, StampSource};
use unibidex_core::{Bimanual, CycleRecord, Nanos, Pose};
use unibidex_view::{RecordingBuilder, SceneDesc, Thumb, ViewConfig, ViewServer};

/// One HTTP/1.1 GET; returns the status, the headers (lower-case names) and the body.
fn get(port: u16, path: &str, extra: &str) -> (u16, Vec<(String, String)>, Vec<u8>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5))).ok();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{extra}Connection: close\r\n\r\n"
    );
    s.write_all(req.as_bytes()).expect("send");
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).expect("read");
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("end of headers");
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let body = raw[split + 4..].to_vec();
    let mut lines = head.lines();
    let status = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .expect("status");
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    (status, headers, body)
}

fn header<'a>(h: &'a [(String, String)], name: &str) -> Option<&'a str> {
    h.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
}

fn cfg() -> ViewConfig {
    ViewConfig {
        bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
        port: 0,
        ..ViewConfig::default()
    }
}

fn frame(seq: u64, stamp_ns: u64, jpeg: &[u8]) -> Frame {
    Frame {
        seq,
        stamp: Nanos(stamp_ns),
        stamp_source: StampSource::Sim,
        ready: Nanos(stamp_ns),
        width: 640,
        height: 480,
        rgb: Vec::new(),
        jpeg: jpeg.to_vec(),
        tick: None,
    }
}

#[test]
fn a_live_camera_is_listed_and_its_newest_frame_served() {
    let desc = SceneDesc::empty(Bimanual::splat(Pose::identity()), 0.1, 0.02);
    let (server, _observer) =
        ViewServer::start(&cfg(), &desc, Bimanual::splat(Pose::identity())).expect("server");
    let port = server.local_addr().port();
    let board = server.cameras();

    let (st, _, body) = get(port, "/cameras.json", "");
    assert_eq!(st, 200);
    let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
    assert_eq!(v["cameras"].as_array().map(Vec::len), Some(0), "{v}");
    assert_eq!(v["max_hz"].as_f64(), Some(10.0));

    let p = board.publisher("scene");
    let (st, _, _) = get(port, "/camera/scene.jpg", "");
    assert_eq!(st, 404, "registered, no frame yet");
    let (st, _, _) = get(port, "/camera/nope.jpg", "");
    assert_eq!(st, 404);

    p.publish(Thumb::of(&frame(7, 1_000_000, b"\xff\xd8jpeg-7\xff\xd9")));
    let (st, h, body) = get(port, "/camera/scene.jpg", "");
    assert_eq!(st, 200);
    assert_eq!(body, b"\xff\xd8jpeg-7\xff\xd9");
    assert_eq!(header(&h, "content-type"), Some("image/jpeg"));
    assert_eq!(header(&h, "x-frame-seq"), Some("7"));
    assert_eq!(header(&h, "x-frame-size"), Some("640x480"));
    let age: f64 = header(&h, "x-frame-age-s")
        .and_then(|a| a.parse().ok())
        .expect("age");
    assert!((0.0..5.0).contains(&age), "{age}");
    let etag = header(&h, "etag").expect("etag").to_string();

    // The viewer already has it: 304, nothing sent.
    let (st, h, body) = get(
        port,
        "/camera/scene.jpg",
        &format!("If-None-Match: {etag}\r\n"),
    );
    assert_eq!(st, 304);
    assert!(body.is_empty());
    assert_eq!(header(&h, "x-frame-seq"), Some("7"));

    // A newer frame replaces it.
    p.publish(Thumb::of(&frame(8, 2_000_000, b"\xff\xd8jpeg-8\xff\xd9")));
    let (st, h, body) = get(
        port,
        "/camera/scene.jpg",
        &format!("If-None-Match: {etag}\r\n"),
    );
    assert_eq!(st, 200);
    assert_eq!(body, b"\xff\xd8jpeg-8\xff\xd9");
    assert_eq!(header(&h, "x-frame-seq"), Some("8"));

    let (_, _, body) = get(port, "/cameras.json", "");
    let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
    let c = &v["cameras"][0];
    assert_eq!(c["name"], "scene");
    assert_eq!(c["seq"], 8);
    assert_eq!(c["width"], 640);
    assert!(c["age_s"].as_f64().is_some(), "{v}");
    assert!(board.requests() >= 6);
    server.shutdown();
}

#[test]
fn a_recording_serves_the_frame_at_the_timeline_instant() {
    let model = unibidex_model::Model::xarm7(&unibidex_model::Xarm7Options::default());
    let mut b = RecordingBuilder::new(Bimanual::splat(Pose::identity()), &model).expect("builder");
    let mut rec = CycleRecord::default();
    for k in 0..500u64 {
        rec.tick = k;
        rec.stamp = Nanos(k * 4_000_000);
        b.push(&rec);
        // A camera at 25 fps: a frame every 10th tick, its bytes naming it.
        if k % 10 == 0 {
            b.push_image(
                "wrist",
                k / 10,
                rec.stamp.0,
                (4, 2),
                format!("f{}", k / 10).into_bytes(),
            );
        }
    }
    let recording = b.finish("t.mcap", "");
    assert_eq!(recording.cameras().names(), vec!["wrist".to_string()]);
    let desc = SceneDesc::empty(Bimanual::splat(Pose::identity()), 0.1, 0.02);
    let server = ViewServer::start_playback(&cfg(), &desc, recording).expect("server");
    let port = server.local_addr().port();

    // At 1.0 s: the last kept frame at or before it (frames kept at ≤ 10 Hz: every 0.12 s).
    let (st, h, body) = get(port, "/camera/wrist.jpg?t=1.0", "");
    assert_eq!(st, 200);
    let stamp: f64 = header(&h, "x-frame-stamp-s")
        .and_then(|s| s.parse().ok())
        .expect("stamp");
    let age: f64 = header(&h, "x-frame-age-s")
        .and_then(|s| s.parse().ok())
        .expect("age");
    assert!(stamp <= 1.0 && 1.0 - stamp < 0.13, "{stamp}");
    assert!(
        (age - (1.0 - stamp)).abs() < 2e-3,
        "age {age} at stamp {stamp}"
    );
    let seq = header(&h, "x-frame-seq").expect("seq");
    assert_eq!(body, format!("f{seq}").into_bytes());
    // Later on the timeline: a later frame.
    let (_, h2, _) = get(port, "/camera/wrist.jpg?t=1.9", "");
    let seq2: u64 = header(&h2, "x-frame-seq")
        .and_then(|s| s.parse().ok())
        .expect("seq");
    assert!(
        seq2 > seq.parse::<u64>().unwrap_or(u64::MAX),
        "{seq2} after {seq}"
    );

    let (_, _, body) = get(port, "/cameras.json?t=0.5", "");
    let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
    assert_eq!(v["cameras"][0]["name"], "wrist");
    assert!(
        v["cameras"][0]["stamp_s"]
            .as_f64()
            .is_some_and(|s| s <= 0.5)
    );
    server.shutdown();
}
