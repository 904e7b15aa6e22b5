//! End to end: `unibidex view LOG.mcap` on the raw log of a short `sim --record`: the page, the
//! scene and the timeline are served, the state at a few session times (over HTTP `/state?t=` and
//! over the WebSocket, the way the page asks) carries the joints the log's follower message holds
//! for that tick, and a missing, corrupt or empty log is refused with a one-line error.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use unibidex_record::rawlog::{LogEvent, read_log};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unibidex"));
    c.env("RUST_LOG", "warn")
        .env("NO_COLOR", "1")
        .env("UNIBIDEX_NO_RT", "1");
    c
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("unibidex-view-log-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Records a 3 s scripted session and returns its raw log.
fn record(dir: &Path) -> PathBuf {
    let out = bin()
        .args(["sim", "--duration", "3", "--cameras", "none", "--record"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sim --record: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let raw = dir.join("raw");
    let log = std::fs::read_dir(&raw)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"));
    log.unwrap_or_else(|| panic!("no raw log in {}", raw.display()))
}

/// The follower joints of each tick, from the log (the follower message before its cycle).
fn logged_joints(log: &Path) -> HashMap<u64, [[f64; 7]; 2]> {
    let mut joints = HashMap::new();
    let mut q = [[0.0; 7]; 2];
    read_log(log, |ev| match ev {
        LogEvent::Follower(f) => {
            let s = [f.left.to_state(), f.right.to_state()];
            for (d, s) in q.iter_mut().zip(s) {
                for (d, v) in d.iter_mut().zip(s.q.iter()) {
                    *d = *v;
                }
            }
        }
        LogEvent::Cycle(c) => {
            joints.insert(c.tick, q);
        }
        _ => {}
    })
    .unwrap();
    joints
}

struct Server {
    child: Child,
    port: u16,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(log: &Path) -> Server {
    let mut child = bin()
        .args(["view", "--bind", "127.0.0.1", "--port", "0"])
        .arg(log)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("view: http://127.0.0.1:")
                && let Some(port) = rest.split('/').next().and_then(|p| p.parse::<u16>().ok())
            {
                let _ = tx.send(port);
            }
        }
    });
    let port = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the view's address on stderr");
    Server { child, port }
}

/// A plain HTTP/1.1 GET: (status, body).
fn get(port: u16, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    // Chunked bodies: this server sends whole bodies with a length, but be lenient.
    let body = if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        let mut out = String::new();
        let mut rest = body;
        while let Some((len, tail)) = rest.split_once("\r\n") {
            let n = usize::from_str_radix(len.trim(), 16).unwrap_or(0);
            if n == 0 || tail.len() < n {
                break;
            }
            out.push_str(&tail[..n]);
            rest = tail[n..].trim_start_matches("\r\n");
        }
        out
    } else {
        body.to_string()
    };
    (status, body)
}

fn json(body: &str) -> serde_json::Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("not JSON ({e}): {body}"))
}

/// Opens the WebSocket.
fn ws(port: u16) -> BufReader<TcpStream> {
    let s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!(
        "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\n\r\n"
    );
    (&s).write_all(req.as_bytes()).unwrap();
    let mut r = BufReader::new(s);
    let mut status = String::new();
    r.read_line(&mut status).unwrap();
    assert!(status.starts_with("HTTP/1.1 101"), "{status}");
    loop {
        let mut h = String::new();
        r.read_line(&mut h).unwrap();
        if h == "\r\n" || h.is_empty() {
            break;
        }
    }
    r
}

/// Reads one server text frame.
fn ws_text(r: &mut BufReader<TcpStream>) -> String {
    let mut h = [0u8; 2];
    r.read_exact(&mut h).unwrap();
    let len = match h[1] & 0x7f {
        126 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b).unwrap();
            usize::from(u16::from_be_bytes(b))
        }
        127 => {
            let mut b = [0u8; 8];
            r.read_exact(&mut b).unwrap();
            u64::from_be_bytes(b) as usize
        }
        n => usize::from(n),
    };
    assert!(len < 1 << 24);
    let mut p = vec![0u8; len];
    r.read_exact(&mut p).unwrap();
    assert_eq!(h[0] & 0x0f, 1, "a text frame");
    String::from_utf8(p).unwrap()
}

/// Sends a masked text frame (as a browser does).
fn ws_send(r: &mut BufReader<TcpStream>, text: &str) {
    let key = [7u8, 1, 9, 3];
    let mut f = vec![0x81, 0x80 | text.len() as u8];
    f.extend_from_slice(&key);
    f.extend(text.bytes().enumerate().map(|(i, b)| b ^ key[i % 4]));
    r.get_mut().write_all(&f).unwrap();
}

/// The state's joints equal the log's for its tick (to the 4 decimals the message carries), and
/// the state is the last frame at or before `t`, within one frame period (1/60 s).
fn check_state(v: &serde_json::Value, t: f64, log: &HashMap<u64, [[f64; 7]; 2]>) -> u64 {
    let tick = v["tick"].as_u64().expect("tick");
    let st = v["t"].as_f64().expect("t");
    assert!(st <= t + 1e-3, "state at {st} s for {t} s");
    assert!(t - st < 1.0 / 60.0 + 0.01, "state at {st} s for {t} s");
    let want = log
        .get(&tick)
        .unwrap_or_else(|| panic!("tick {tick} not in the log"));
    for (arm, w) in want.iter().enumerate() {
        let q = v["arms"][arm]["q"].as_array().expect("q");
        assert_eq!(q.len(), 7);
        for (j, (g, w)) in q.iter().zip(w).enumerate() {
            let g = g.as_f64().expect("a joint");
            assert!(
                (g - w).abs() <= 6e-5,
                "tick {tick} arm {arm} joint {j}: {g} shown, {w} logged"
            );
        }
    }
    // The simulated cell's log holds its bodies: they are drawn instead of capsule chains.
    assert!(
        v["chain"].is_null(),
        "no capsule chain: the logged cell is drawn"
    );
    tick
}

/// One logged `/scene/poses` message: its stamp, 7 numbers per body.
type LoggedPoses = (u64, Vec<Option<f32>>);

/// The logged body labels and cell body poses, in order.
fn logged_scene(log: &Path) -> (Vec<String>, Vec<LoggedPoses>) {
    let mut labels = Vec::new();
    let mut poses = Vec::new();
    read_log(log, |ev| match ev {
        LogEvent::SceneModel(m) => labels = m.labels.clone(),
        LogEvent::ScenePoses(p) => poses.push((p.stamp_ns, p.poses.clone())),
        _ => {}
    })
    .unwrap();
    (labels, poses)
}

/// The state's body poses are the last ones logged at or before its time.
fn check_poses(v: &serde_json::Value, logged: &[LoggedPoses]) {
    let t_ns = (v["t"].as_f64().expect("t") * 1e9).round() as u64;
    let k = logged.partition_point(|(s, _)| *s <= t_ns + 500_000);
    let (_, want) = &logged[k.saturating_sub(1)];
    let got = v["poses"].as_array().expect("poses");
    assert_eq!(got.len(), want.len(), "one pose per logged body");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let (g, w) = (g.as_f64().expect("a number"), f64::from(w.expect("finite")));
        assert!(
            (g - w).abs() <= 6e-5,
            "pose value {i}: {g} shown, {w} logged"
        );
    }
}

#[test]
fn a_recording_is_served_with_its_timeline_and_the_logged_joints_at_each_time() {
    let dir = scratch("ok");
    let log = record(&dir);
    let joints = logged_joints(&log);
    assert!(joints.len() > 100, "{} cycles", joints.len());
    let server = serve(&log);
    let port = server.port;

    let (status, page) = get(port, "/");
    assert_eq!(status, 200);
    assert!(
        page.contains("id=\"timeline\""),
        "the page has the timeline"
    );
    let (status, scene) = get(port, "/scene.json");
    assert_eq!(status, 200);
    let scene = json(&scene);
    assert!(
        scene["statics"].as_array().is_some_and(|s| !s.is_empty()),
        "the simulated cell's fixed geometry"
    );
    // The cell as logged: every body (the scripted session has no items).
    let (labels, logged) = logged_scene(&log);
    assert!(logged.len() > 80, "{} pose messages in 3 s", logged.len());
    let bodies: Vec<&str> = scene["bodies"]
        .as_array()
        .expect("bodies")
        .iter()
        .filter_map(|b| b["label"].as_str())
        .collect();
    assert_eq!(bodies, labels, "the logged bodies, in order");
    for b in ["table", "left gripper", "right finger 1", "left link 6"] {
        assert!(bodies.contains(&b), "{b} in {bodies:?}");
    }
    let (status, tl) = get(port, "/timeline.json");
    assert_eq!(status, 200);
    let tl = json(&tl);
    let (start, end) = (
        tl["start_s"].as_f64().unwrap(),
        tl["end_s"].as_f64().unwrap(),
    );
    assert!(start < 0.1 && (end - 3.0).abs() < 0.1, "{start}–{end} s");
    assert!(
        tl["episodes"].as_array().is_some_and(|e| !e.is_empty()),
        "the scripted session's episodes: {tl}"
    );

    // Over HTTP: a few times; the arms move between them.
    let mut ticks = Vec::new();
    let mut shown = Vec::new();
    for t in [0.0, 0.75, 1.5, 2.25, end] {
        let (status, body) = get(port, &format!("/state?t={t}"));
        assert_eq!(status, 200, "{body}");
        let v = json(&body);
        ticks.push(check_state(&v, t.max(start), &joints));
        check_poses(&v, &logged);
        shown.push(v["arms"][0]["q"].clone());
    }
    assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{ticks:?}");
    assert_ne!(shown[0], shown[2], "the left arm moved");

    // Over the WebSocket, as the page asks: the first frame unasked, then one answer per time.
    let mut w = ws(port);
    let first = json(&ws_text(&mut w));
    check_state(&first, start, &joints);
    for t in [2.0, 0.5, 1.234] {
        ws_send(&mut w, &t.to_string());
        let v = json(&ws_text(&mut w));
        check_state(&v, t, &joints);
    }
    // Something that is not a time is ignored; the next time is answered.
    ws_send(&mut w, "{\"t\":1}");
    ws_send(&mut w, "1.0");
    let t0 = Instant::now();
    let v = json(&ws_text(&mut w));
    check_state(&v, 1.0, &joints);
    assert!(t0.elapsed() < Duration::from_secs(5));
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

fn refused(file: &Path) -> String {
    let out = bin()
        .args(["view", "--bind", "127.0.0.1", "--port", "0"])
        .arg(file)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    err
}

#[test]
fn a_missing_corrupt_or_empty_log_is_refused_in_one_line() {
    let dir = scratch("bad");
    let err = refused(&dir.join("nope.mcap"));
    assert!(err.contains("no such file"), "{err}");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not an mcap file at all").unwrap();
    let err = refused(&junk);
    assert!(err.contains("not an MCAP file"), "{err}");
    // Only the magic: a log cut before its first message.
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"\x89MCAP0\r\n").unwrap();
    let err = refused(&empty);
    assert!(err.contains("no control cycle"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
