//! End to end: a foot pedal drives the recorded episodes of a `unibidex sim --record` session.
//! The pedal is a FIFO fed with Linux `input_event` records as a USB foot switch sends them
//! (press, release, autorepeat, a bounce, a malformed record, a record split across writes).

mod support;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::press;
use unibidex_record::pedal::InputEvent;
use unibidex_record::pedal::event::KEY_REPEAT;
use unibidex_record::rawlog::{LogEvent, read_log};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
}

const LEFT: u16 = 30; // KEY_A: discard
const MIDDLE: u16 = 48; // KEY_B: start / stop
const RIGHT: u16 = 46; // KEY_C: save and start the next

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("unibidex-pedal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 9 s VR input log at 100 Hz: both hands still, engaged.
fn input_log(dir: &Path) -> PathBuf {
    let log = dir.join("input.jsonl");
    let mut f = std::fs::File::create(&log).unwrap();
    for i in 0..900 {
        let t = i as f64 * 0.01;
        let z = -0.3 - 0.02 * (t / 9.0);
        writeln!(
            f,
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, {z}], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}, "right": {{"position": [0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}}}"#
        )
        .unwrap();
    }
    log
}

#[test]
fn a_pedal_starts_stops_and_discards_recorded_episodes() {
    let dir = temp_dir("e2e");
    let fifo = dir.join("pedal");
    if !support::mkfifo(&fifo) {
        return;
    }
    let log = input_log(&dir);
    let ds = dir.join("ds");
    let child = bin()
        .args([
            "sim",
            "--follower",
            "kinematic",
            "--realtime",
            "--duration",
            "7.5",
            "--task",
            "pedal task",
        ])
        .arg("--input")
        .arg(format!("replay:{}", log.display()))
        .arg("--record")
        .arg(&ds)
        .arg("--pedal")
        .arg(&fifo)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Opening the FIFO for writing waits for the session's pedal reader to open it.
    let mut pedal = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
    let t0 = Instant::now();
    let at = |ms: u64| {
        let when = Duration::from_millis(ms);
        if let Some(wait) = when.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
    };
    let mut send = |bytes: &[u8]| {
        pedal.write_all(bytes).unwrap();
        pedal.flush().unwrap();
    };
    // Take 1, kept: middle down at 0.5 s, held long enough to autorepeat, middle again at 1.5 s.
    at(500);
    send(&press(500, MIDDLE)[..30]); // split across two writes
    send(&press(500, MIDDLE)[30..]);
    send(&InputEvent::key(1_700_000_000_000_000 + 800_000, MIDDLE, KEY_REPEAT).encode());
    at(1500);
    send(&press(1500, MIDDLE));
    // Take 2, thrown away: middle at 2.0 s, left at 2.6 s.
    at(2000);
    send(&press(2000, MIDDLE));
    send(&[0xff; unibidex_record::pedal::EVENT_SIZE]); // a malformed record is skipped
    at(2600);
    send(&press(2600, LEFT));
    // Takes 3 and 4 back to back with the right pedal (one bounce 40 ms after the first press),
    // the last one stopped with the middle pedal.
    at(3000);
    send(&press(3000, RIGHT));
    send(&press(3040, RIGHT));
    at(4000);
    send(&press(4000, RIGHT));
    at(5000);
    send(&press(5000, MIDDLE));
    // Discard with nothing running does nothing; then the pedal goes away mid-session.
    at(5500);
    send(&press(5500, LEFT));
    drop(pedal);

    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("recorded 3 episodes"), "{err}");
    assert!(
        err.contains("KEY_B = start/stop, KEY_A = discard, KEY_C = save and start the next"),
        "{err}"
    );

    let info = bin()
        .args(["dataset", "info", "--json"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(info.status.success());
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["total_episodes"], 3, "{v}");
    let eps = v["episodes"].as_array().unwrap();
    for (i, e) in eps.iter().enumerate() {
        // Each take is 1 s at 30 fps; the slack covers a loaded machine's scheduling.
        let n = e["length"].as_i64().unwrap();
        assert!((22..=40).contains(&n), "episode {i}: {n} frames ({v})");
        assert_eq!(e["tasks"][0], "pedal task");
    }

    // The raw log has the commands in order: the discarded take is marked, nothing else.
    let raw = std::fs::read_dir(ds.join("raw"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let mut events = Vec::new();
    read_log(&raw, |ev| {
        if let LogEvent::Episode(e) = ev {
            events.push(e.event);
        }
    })
    .unwrap();
    assert_eq!(
        events,
        [
            "start", "stop", "start", "discard", "start", "stop", "start", "stop"
        ],
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_pedal_is_refused_before_the_session_and_needs_record() {
    let dir = temp_dir("missing");
    let out = bin()
        .args(["sim", "--follower", "kinematic", "--duration", "0.2"])
        .arg("--record")
        .arg(dir.join("ds"))
        .args(["--pedal", "/dev/input/by-id/no-such-pedal-event-kbd"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no such device"), "{err}");
    let out = bin()
        .args(["sim", "--follower", "kinematic", "--duration", "0.2"])
        .args(["--pedal", "/dev/null"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("add --record DIR"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
