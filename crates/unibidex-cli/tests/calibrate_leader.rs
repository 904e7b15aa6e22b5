//! `unibidex calibrate` with leader arms, which have no record button: Q_ref pairs are taken from
//! the terminal and from a foot pedal, taken back, and a run that ends with fewer pairs than
//! asked for says so.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};
mod support;

use support::press;

const LEFT: u16 = 30; // KEY_A: discard = take back
const MIDDLE: u16 = 48; // KEY_B: start / stop = take

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("unibidex-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `calibrate --input leader:EMULATED` with piped stdin and its stderr lines on a channel.
fn start(out: &std::path::Path, extra: &[&str]) -> (Child, ChildStdin, Receiver<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args([
            "calibrate",
            "--input",
            "leader:EMULATED",
            "--pairs",
            "5",
            "-o",
        ])
        .arg(out)
        .args(extra)
        .env("UNIBIDEX_NO_RT", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdin = child.stdin.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, stdin, rx)
}

/// Waits up to `within` for a stderr line containing `what`.
fn wait_for(rx: &Receiver<String>, what: &str, within: Duration) -> bool {
    let end = Instant::now() + within;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) if line.contains(what) => return true,
            Ok(_) => {}
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return false,
        }
    }
}

/// Asks (by `ask`) until the `n`-th pair is reported taken: a press before the arms are engaged
/// is refused, as it should be.
fn take(rx: &Receiver<String>, n: usize, mut ask: impl FnMut()) {
    let end = Instant::now() + Duration::from_secs(60);
    while Instant::now() < end {
        ask();
        if wait_for(
            rx,
            &format!("pair {n} of 5 taken"),
            Duration::from_millis(700),
        ) {
            return;
        }
    }
    panic!("pair {n} was never taken");
}

fn pairs_in(path: &std::path::Path) -> Vec<(Vec<f64>, Vec<f64>)> {
    #[derive(serde::Deserialize)]
    struct Pair {
        left: Vec<f64>,
        right: Vec<f64>,
    }
    #[derive(serde::Deserialize)]
    struct File {
        pair: Vec<Pair>,
    }
    let text = std::fs::read_to_string(path).unwrap();
    let f: File = toml::from_str(&text).unwrap();
    f.pair.into_iter().map(|p| (p.left, p.right)).collect()
}

fn finish(mut child: Child, mut stdin: ChildStdin, rx: &Receiver<String>) {
    writeln!(stdin, "q").unwrap();
    assert!(
        wait_for(
            rx,
            "finished early: 2 of the 5 pairs asked for were taken",
            Duration::from_secs(30)
        ),
        "no shortfall message"
    );
    let st = child.wait().unwrap();
    assert!(st.success(), "{st}");
}

#[test]
fn leader_pairs_are_taken_from_the_terminal() {
    let dir = temp_dir("terminal");
    let out = dir.join("qref.toml");
    let (child, mut stdin, rx) = start(&out, &[]);
    assert!(
        wait_for(&rx, "take it with Enter", Duration::from_secs(60)),
        "no prompt"
    );
    for n in 1..=3 {
        take(&rx, n, || writeln!(stdin, "t").unwrap());
        // Let the scripted leader move on, so the pairs differ.
        std::thread::sleep(Duration::from_millis(800));
    }
    writeln!(stdin, "u").unwrap();
    assert!(wait_for(
        &rx,
        "pair-3 taken back (2 left)",
        Duration::from_secs(10)
    ));
    finish(child, stdin, &rx);
    let pairs = pairs_in(&out);
    assert_eq!(pairs.len(), 2);
    assert_ne!(pairs[0], pairs[1], "both pairs are the same pose");
    assert!(
        pairs
            .iter()
            .all(|(l, r)| l.len() == 7 && r.len() == 7 && l.iter().chain(r).all(|v| v.is_finite()))
    );
}

#[test]
fn leader_pairs_are_taken_with_a_foot_pedal() {
    let dir = temp_dir("pedal");
    let fifo = dir.join("pedal");
    if !support::mkfifo(&fifo) {
        return;
    }
    let out = dir.join("qref.toml");
    let fifo_arg = fifo.to_string_lossy().into_owned();
    let (child, stdin, rx) = start(&out, &["--pedal", &fifo_arg]);
    // Opening a FIFO for writing waits for its reader (the pedal thread).
    let mut pedal = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
    assert!(
        wait_for(
            &rx,
            "take it with the pedal or Enter",
            Duration::from_secs(60)
        ),
        "no prompt"
    );
    let mut t_ms = 0;
    for n in 1..=3 {
        take(&rx, n, || {
            t_ms += 1000;
            pedal.write_all(&press(t_ms, MIDDLE)).unwrap();
            pedal.flush().unwrap();
        });
        std::thread::sleep(Duration::from_millis(800));
    }
    t_ms += 1000;
    pedal.write_all(&press(t_ms, LEFT)).unwrap();
    pedal.flush().unwrap();
    assert!(wait_for(
        &rx,
        "pair-3 taken back (2 left)",
        Duration::from_secs(10)
    ));
    finish(child, stdin, &rx);
    assert_eq!(pairs_in(&out).len(), 2);
}
