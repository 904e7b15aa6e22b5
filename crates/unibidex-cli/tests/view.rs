//! End to end: the live view (`sim --realtime --view`) with ten viewers reading at 60 Hz, one on
//! a link so slow it never reads, one that disconnects after a few updates and one from another
//! origin (refused): the session runs to its end with every tick, each reading viewer keeps
//! getting updates, and the session's tick lateness is reported beside a run without the view.
//! The viewers are minimal WebSocket clients over plain TCP (RFC 6455: handshake, then the
//! server's unmasked frames).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const DURATION_S: f64 = 6.0;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unibidex"));
    c.env("RUST_LOG", "warn").env("NO_COLOR", "1");
    // Real-time priority is not asked for (the same as root and as a user), unless
    // UNIBIDEX_VIEW_TEST_RT is set to measure the lateness as a lab session runs.
    if std::env::var_os("UNIBIDEX_VIEW_TEST_RT").is_none() {
        c.env("UNIBIDEX_NO_RT", "1");
    }
    c
}

/// Opens a WebSocket on `/ws?hz=60`; returns the stream after the handshake, or the HTTP status
/// line when the upgrade was refused.
fn connect(port: u16, origin: Option<&str>) -> Result<BufReader<TcpStream>, String> {
    let s = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .map_err(|e| e.to_string())?;
    let origin = origin
        .map(|o| format!("Origin: {o}\r\n"))
        .unwrap_or_default();
    let req = format!(
        "GET /ws?hz=60 HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{origin}Upgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\n\r\n"
    );
    (&s).write_all(req.as_bytes()).map_err(|e| e.to_string())?;
    let mut r = BufReader::new(s);
    let mut status = String::new();
    r.read_line(&mut status).map_err(|e| e.to_string())?;
    loop {
        let mut h = String::new();
        r.read_line(&mut h).map_err(|e| e.to_string())?;
        if h == "\r\n" || h.is_empty() {
            break;
        }
    }
    if status.starts_with("HTTP/1.1 101") {
        Ok(r)
    } else {
        Err(status.trim().to_string())
    }
}

/// Reads one server frame: (opcode, payload).
fn frame(r: &mut BufReader<TcpStream>) -> std::io::Result<(u8, Vec<u8>)> {
    let mut h = [0u8; 2];
    r.read_exact(&mut h)?;
    let len = match h[1] & 0x7f {
        126 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            u64::from(u16::from_be_bytes(b))
        }
        127 => {
            let mut b = [0u8; 8];
            r.read_exact(&mut b)?;
            u64::from_be_bytes(b)
        }
        n => u64::from(n),
    };
    assert!(len < 1 << 24, "a frame of {len} bytes");
    let mut p = vec![0u8; len as usize];
    r.read_exact(&mut p)?;
    Ok((h[0] & 0x0f, p))
}

/// A masked text frame from a client (a viewer that talks: it must be ignored).
fn client_text(s: &mut TcpStream, text: &str) {
    let key = [1u8, 2, 3, 4];
    let mut f = vec![0x81, 0x80 | text.len() as u8];
    f.extend_from_slice(&key);
    f.extend(text.bytes().enumerate().map(|(i, b)| b ^ key[i % 4]));
    s.write_all(&f).unwrap();
}

struct Run {
    summary: serde_json::Value,
    stderr: String,
}

fn lateness(r: &Run) -> String {
    let l = &r.summary["loop"]["tick_lateness_ns"];
    let us = |k: &str| l[k].as_f64().unwrap_or(f64::NAN) / 1e3;
    format!(
        "p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs, {} overruns, {} ticks",
        us("p50"),
        us("p99"),
        us("p999"),
        us("max"),
        r.summary["loop"]["overruns"],
        r.summary["ticks"]
    )
}

/// Runs a real-time session; with `viewers`, the view is on and `viewers` is called with its
/// port while the session runs.
fn session(viewers: Option<&dyn Fn(u16)>) -> Run {
    let mut c = bin();
    c.args(["sim", "--realtime", "--json", "--duration"])
        .arg(DURATION_S.to_string());
    if viewers.is_some() {
        c.args(["--view", "--view-bind", "127.0.0.1", "--view-port", "0"]);
    }
    let mut child = c
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = Arc::new(Mutex::new(String::new()));
    let port = Arc::new(AtomicU64::new(0));
    let stderr = child.stderr.take().unwrap();
    let (e2, p2) = (err.clone(), port.clone());
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix("view: http://127.0.0.1:")
                && let Some(p) = rest.split('/').next().and_then(|p| p.parse::<u64>().ok())
            {
                p2.store(p, Ordering::Release);
            }
            e2.lock().unwrap().push_str(&(line + "\n"));
        }
    });
    if let Some(f) = viewers {
        let t0 = Instant::now();
        while port.load(Ordering::Acquire) == 0 {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "no view address: {}",
                err.lock().unwrap()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        f(port.load(Ordering::Acquire) as u16);
    }
    let out = child.wait_with_output().unwrap();
    reader.join().unwrap();
    let stderr = err.lock().unwrap().clone();
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: serde_json::Value = serde_json::from_str(text.trim().lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("no JSON summary ({e}): {text}"));
    Run { summary, stderr }
}

#[test]
fn ten_viewers_a_stalled_and_a_disconnecting_one_leave_the_session_running() {
    let quiet = session(None);
    eprintln!("without the view:  {}", lateness(&quiet));

    let counts: Arc<Mutex<Vec<u64>>> = Arc::new(Mutex::new(Vec::new()));
    let most_viewers = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let (c2, m2, s2) = (counts.clone(), most_viewers.clone(), stop.clone());
    let watch = move |port: u16| {
        // Another origin is refused.
        match connect(port, Some("http://elsewhere.example")) {
            Err(status) => assert!(status.contains("403"), "{status}"),
            Ok(_) => panic!("a viewer from another origin was let in"),
        }
        // On a link that never reads: it must hold back nobody else.
        let stalled = connect(port, None).unwrap();
        // Reads three updates, says something (ignored: read-only) and goes.
        let mut leaving = connect(port, Some(&format!("http://127.0.0.1:{port}"))).unwrap();
        for _ in 0..3 {
            assert_eq!(frame(&mut leaving).unwrap().0, 1, "a text frame");
        }
        client_text(leaving.get_mut(), r#"{"engage":true}"#);
        drop(leaving);
        let readers: Vec<_> = (0..10)
            .map(|_| {
                let (c3, m3, s3) = (c2.clone(), m2.clone(), s2.clone());
                let mut ws = connect(port, None).unwrap();
                std::thread::spawn(move || {
                    let mut n = 0u64;
                    while !s3.load(Ordering::Relaxed) {
                        match frame(&mut ws) {
                            Ok((1, p)) => {
                                n += 1;
                                let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
                                m3.fetch_max(v["viewers"].as_u64().unwrap_or(0), Ordering::Relaxed);
                            }
                            Ok((8, _)) | Err(_) => break, // closed at the session's end
                            Ok(_) => {}
                        }
                    }
                    c3.lock().unwrap().push(n);
                })
            })
            .collect();
        std::thread::sleep(Duration::from_secs_f64(DURATION_S - 2.0));
        s2.store(true, Ordering::Relaxed);
        for r in readers {
            r.join().unwrap();
        }
        drop(stalled);
    };
    let viewed = session(Some(&watch));
    eprintln!("with 10+2 viewers: {}", lateness(&viewed));

    let counts = counts.lock().unwrap().clone();
    eprintln!("updates per reading viewer over ~3.5 s at 60 Hz: {counts:?}");
    assert_eq!(counts.len(), 10);
    // At 60 Hz for about 3.5 s: each viewer got most of its updates.
    assert!(counts.iter().all(|&n| n >= 100), "{counts:?}");
    assert!(
        most_viewers.load(Ordering::Relaxed) >= 11,
        "the server counted {} viewers",
        most_viewers.load(Ordering::Relaxed)
    );
    // Every tick ran: the view never held the loop back.
    assert_eq!(
        viewed.summary["ticks"], quiet.summary["ticks"],
        "{}",
        viewed.stderr
    );
    for r in [&quiet, &viewed] {
        let l = &r.summary["loop"]["tick_lateness_ns"];
        assert!(l["p50"].is_number() && l["p99"].is_number() && l["max"].is_number());
    }
}
