//! End to end: how sessions end. `--duration` out of range is refused in one line, a huge one
//! reserves nothing; a closed stdout ends a command quietly; SIGINT and SIGTERM on live sessions
//! (VR, emulated leader arms, a replayed log, scripted) stop them cleanly with the arms held, the
//! recording saved (or discarded with `--on-interrupt discard`), the summary printed and the exit
//! status 128 + the signal; a second signal quits at once and leaves a dataset that opens; a
//! summary never reads as success when no arm was engaged; replayed logs with bad timestamps
//! are skipped with a count or refused.

mod support;

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unibidex"));
    // The session says `session running` at info level: the tests wait for it. Real-time
    // priority is not asked for, so that the tests behave the same as root and as a user.
    c.env(
        "RUST_LOG",
        "warn,unibidex_runtime=info,unibidex_record=info",
    )
    .env("UNIBIDEX_NO_RT", "1")
    .env("NO_COLOR", "1");
    c
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("unibidex-stops-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A running `unibidex` whose stderr is collected as it comes. Its stdin is a pipe kept open
/// and silent, as a terminal nobody types on.
struct Running {
    child: Child,
    _stdin: Option<std::process::ChildStdin>,
    err: Arc<Mutex<String>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Running {
    fn spawn(cmd: &mut Command) -> Self {
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn unibidex");
        let stdin = child.stdin.take();
        let err = Arc::new(Mutex::new(String::new()));
        let stderr = child.stderr.take().unwrap();
        let sink = err.clone();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                let mut s = sink.lock().unwrap();
                s.push_str(&line);
                s.push('\n');
            }
        });
        Self {
            child,
            _stdin: stdin,
            err,
            reader: Some(reader),
        }
    }

    fn stderr(&self) -> String {
        self.err.lock().unwrap().clone()
    }

    /// Waits until stderr holds `text` (panics after `secs`, or if the process ends first).
    fn wait_for(&mut self, text: &str, secs: u64) {
        let t0 = Instant::now();
        while !self.stderr().contains(text) {
            if let Ok(Some(st)) = self.child.try_wait() {
                panic!("unibidex ended ({st}) before `{text}`:\n{}", self.stderr());
            }
            assert!(
                t0.elapsed() < Duration::from_secs(secs),
                "no `{text}` within {secs} s:\n{}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn signal(&self, sig: &str) {
        let st = Command::new("kill")
            .args([sig, &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(st.success());
    }

    /// Waits for the end (panics after `secs`) and returns the status, stdout and stderr.
    fn finish(mut self, secs: u64) -> (std::process::ExitStatus, String, String) {
        let t0 = Instant::now();
        let status = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            if t0.elapsed() > Duration::from_secs(secs) {
                let _ = self.child.kill();
                panic!("unibidex did not end within {secs} s:\n{}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut out = String::new();
        if let Some(mut o) = self.child.stdout.take() {
            o.read_to_string(&mut out).unwrap();
        }
        if let Some(r) = self.reader.take() {
            r.join().unwrap();
        }
        (status, out, self.stderr())
    }
}

/// A VR input log of `secs` at 100 Hz, both hands engaged and moving a little; the sample at
/// `toggle_at` s presses the record button.
fn input_log(dir: &Path, secs: f64, toggle_at: Option<f64>) -> PathBuf {
    let log = dir.join("input.jsonl");
    let mut f = std::fs::File::create(&log).unwrap();
    let n = (secs * 100.0) as usize;
    for i in 0..n {
        let t = i as f64 * 0.01;
        let z = -0.3 - 0.02 * (t / secs);
        let buttons = match toggle_at {
            Some(at) if (t - at).abs() < 0.005 => r#", "buttons": {"record_toggle": true}"#,
            _ => "",
        };
        writeln!(
            f,
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, {z}], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}, "right": {{"position": [0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0], "engaged": true}}{buttons}}}"#
        )
        .unwrap();
    }
    log
}

fn dataset_info(ds: &Path) -> serde_json::Value {
    let out = bin()
        .args(["dataset", "info", "--json"])
        .arg(ds)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn raw_events(ds: &Path) -> Vec<String> {
    let raw = std::fs::read_dir(ds.join("raw"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a raw log");
    let mut events = Vec::new();
    unibidex_record::rawlog::read_log(&raw, |ev| {
        if let unibidex_record::rawlog::LogEvent::Episode(e) = ev {
            events.push(e.event);
        }
    })
    .unwrap();
    events
}

fn last_json(out: &str) -> serde_json::Value {
    let line = out.lines().last().unwrap_or_else(|| panic!("no output"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run unibidex")
}

// ---------------------------------------------------------------------------------------------
// --duration

#[test]
fn a_duration_out_of_range_is_refused_in_one_line() {
    let commands: [&[&str]; 3] = [
        &["sim", "--follower", "sim"],
        &["teleop", "--follower", "sim"],
        &[
            "camera",
            "render",
            "--camera",
            "scene",
            "--at",
            "0",
            "--out",
            "/nonexistent",
        ],
    ];
    for cmd in commands {
        for bad in ["inf", "-inf", "NaN", "-1", "0", "1e400", "ten"] {
            let out = bin().args(cmd).args(["--duration", bad]).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{cmd:?} --duration {bad}: {err}"
            );
            let first = err.lines().next().unwrap_or("");
            assert!(
                first.contains("--duration")
                    && first.contains(&format!("'{bad}'"))
                    && first.contains("a finite number of seconds greater than 0"),
                "{cmd:?} --duration {bad}: {err}"
            );
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}

/// Resident memory of a process, kB.
fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

#[test]
fn a_huge_duration_reserves_nothing_and_sigint_ends_it_with_a_summary() {
    let mut p = Running::spawn(bin().args([
        "sim",
        "--follower",
        "kinematic",
        "--duration",
        "1e9",
        "--json",
    ]));
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(500));
    let rss = rss_kb(p.child.id());
    // A reservation by duration would be 2.5e11 ticks: terabytes.
    assert!(rss < 400_000, "resident {rss} kB");
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(err.contains("SIGINT: stopping"), "{err}");
    let v = last_json(&out);
    assert_eq!(v["ended"], "SIGINT", "{v}");
    assert!(v["ticks"].as_u64().unwrap() > 0, "{v}");
    assert!(v["engaged_s"]["left"].as_f64().unwrap() > 0.0, "{v}");
}

// ---------------------------------------------------------------------------------------------
// A closed stdout

/// Runs `args` with stdout a pipe whose reader is already gone.
fn with_closed_stdout(args: &[&str]) -> (std::process::ExitStatus, String) {
    let mut child = bin()
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (child.wait().unwrap(), err)
}

#[test]
fn a_closed_stdout_ends_every_command_quietly() {
    let dir = temp_dir("pipe");
    let ds = dir.join("ds");
    let ds_s = ds.to_str().unwrap();
    // A recording session into a closed stdout still saves its episodes.
    let (st, err) = with_closed_stdout(&[
        "sim",
        "--follower",
        "kinematic",
        "--duration",
        "3",
        "--record",
        ds_s,
    ]);
    assert_eq!(st.code(), Some(0), "{err}");
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
    assert!(dataset_info(&ds)["total_episodes"].as_u64().unwrap() >= 1);
    for args in [
        &["sim", "--follower", "kinematic", "--duration", "0.5"][..],
        &[
            "sim",
            "--follower",
            "kinematic",
            "--duration",
            "0.5",
            "--json",
        ],
        &["dataset", "info", ds_s],
        &["dataset", "info", "--json", ds_s],
        &["model", "info", "--robot", "xarm7"],
        &["bench", "--json"],
        &["--help"],
        &["sim", "--help"],
    ] {
        let (st, err) = with_closed_stdout(args);
        assert_eq!(st.code(), Some(0), "{args:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "{args:?}: {err}"
        );
    }
    // And through a shell pipeline, as a user types it.
    let exe = env!("CARGO_BIN_EXE_unibidex");
    let out = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "set -o pipefail; '{exe}' sim --follower kinematic --duration 0.5 | head -1 && \
             '{exe}' dataset info '{ds_s}' | head -1"
        ))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert_eq!(text.lines().count(), 2, "{text}");
    assert!(text.starts_with("controller unibidex"), "{text}");
    assert!(err.is_empty(), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

// ---------------------------------------------------------------------------------------------
// Signals

#[test]
fn sigint_on_a_recording_replay_session_saves_the_episode_in_progress() {
    let dir = temp_dir("replay-int");
    let log = input_log(&dir, 30.0, Some(0.2));
    let ds = dir.join("ds");
    let mut p = Running::spawn(
        bin()
            .args(["sim", "--follower", "kinematic", "--realtime"])
            .arg("--input")
            .arg(format!("replay:{}", log.display()))
            .arg("--record")
            .arg(&ds),
    );
    p.wait_for("session running", 60);
    p.wait_for("episode started", 10);
    std::thread::sleep(Duration::from_millis(1500));
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(err.contains("recorded 1 episodes"), "{err}");
    assert!(out.contains("stopped by SIGINT"), "{out}");
    assert!(out.contains("tracking error         p50"), "{out}");
    let v = dataset_info(&ds);
    assert_eq!(v["total_episodes"], 1, "{v}");
    // About 1.5 s at 30 fps, far short of the 30 s log.
    let n = v["episodes"][0]["length"].as_i64().unwrap();
    assert!((20..=200).contains(&n), "{n} frames: {v}");
    assert_eq!(raw_events(&ds), ["start", "stop"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigterm_with_on_interrupt_discard_discards_the_episode_in_progress() {
    let dir = temp_dir("replay-term");
    let log = input_log(&dir, 30.0, Some(0.2));
    let ds = dir.join("ds");
    let mut p = Running::spawn(
        bin()
            .args(["sim", "--follower", "kinematic", "--realtime", "--json"])
            .args(["--on-interrupt", "discard"])
            .arg("--input")
            .arg(format!("replay:{}", log.display()))
            .arg("--record")
            .arg(&ds),
    );
    p.wait_for("episode started", 60);
    std::thread::sleep(Duration::from_millis(800));
    p.signal("-TERM");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(143), "{err}");
    assert!(err.contains("recorded 0 episodes"), "{err}");
    assert!(err.contains("discarded (--on-interrupt discard)"), "{err}");
    assert_eq!(last_json(&out)["ended"], "SIGTERM");
    assert_eq!(raw_events(&ds), ["start", "discard"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigint_on_a_scripted_real_time_recording_saves_the_motion_so_far() {
    let dir = temp_dir("scripted");
    let ds = dir.join("ds");
    let mut p = Running::spawn(
        bin()
            .args(["sim", "--follower", "kinematic", "--realtime"])
            .arg("--record")
            .arg(&ds),
    );
    p.wait_for("episode started", 60);
    std::thread::sleep(Duration::from_millis(1000));
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(out.contains("stopped by SIGINT"), "{out}");
    let v = dataset_info(&ds);
    let eps = v["episodes"].as_array().unwrap();
    assert!(!eps.is_empty(), "{v}");
    let events = raw_events(&ds);
    // `unibidex replay` of that raw log, in real time, stops the same way.
    let raw = std::fs::read_dir(ds.join("raw"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let mut r = Running::spawn(bin().arg("replay").arg(&raw).args([
        "--follower",
        "kinematic",
        "--realtime",
        "--json",
    ]));
    r.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(300));
    r.signal("-TERM");
    let (st, out, err) = r.finish(30);
    assert_eq!(st.code(), Some(143), "{err}");
    assert_eq!(last_json(&out)["ended"], "SIGTERM", "{out}");
    assert_eq!(events.first().map(String::as_str), Some("start"));
    assert_eq!(
        events.last().map(String::as_str),
        Some("stop"),
        "{events:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn vr_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("vr.toml");
    std::fs::write(
        &cfg,
        "[vr]\ntransport = \"http\"\nport = 0\ncontrol_port = 0\n",
    )
    .unwrap();
    cfg
}

#[test]
fn sigterm_on_a_vr_session_without_an_operator_says_no_arm_was_engaged() {
    let dir = temp_dir("vr");
    let cfg = vr_config(&dir);
    let ds = dir.join("ds");
    let mut p = Running::spawn(
        bin()
            .args(["sim", "--follower", "kinematic", "--input", "vr"])
            .arg("--config")
            .arg(&cfg)
            .arg("--record")
            .arg(&ds),
    );
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(500));
    p.signal("-TERM");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(143), "{err}");
    assert!(out.contains("stopped by SIGTERM"), "{out}");
    assert!(out.contains("no arm was ever engaged"), "{out}");
    assert!(!out.contains("0.00 mm"), "{out}");
    assert!(
        out.contains("engaged                left 0.00 s · right 0.00 s"),
        "{out}"
    );
    assert!(err.contains("recorded 0 episodes"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigint_on_emulated_leader_arms_stops_with_a_summary() {
    let mut p = Running::spawn(bin().args([
        "sim",
        "--follower",
        "kinematic",
        "--input",
        "leader:EMULATED",
        "--json",
    ]));
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(1500));
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    let v = last_json(&out);
    assert_eq!(v["ended"], "SIGINT", "{v}");
    assert_eq!(v["modality"], "lf", "{v}");
    assert!(v["ticks"].as_u64().unwrap() > 100, "{v}");
    assert!(v["loop"].is_object(), "{v}");
}

#[test]
fn sighup_stops_a_session_with_status_129() {
    let mut p = Running::spawn(bin().args([
        "sim",
        "--follower",
        "kinematic",
        "--input",
        "leader:EMULATED",
    ]));
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(300));
    p.signal("-HUP");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(129), "{err}");
    assert!(out.contains("stopped by SIGHUP"), "{out}");
}

#[test]
fn teleop_with_leader_arms_that_never_pass_the_start_gate_says_so() {
    // The simulated followers start at home, the emulated leaders elsewhere: the start gate
    // never lets an arm engage.
    let mut p = Running::spawn(bin().args([
        "teleop",
        "--follower",
        "sim",
        "--input",
        "leader:EMULATED",
        "--json",
    ]));
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(1500));
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    let v = last_json(&out);
    assert_eq!(v["ended"], "SIGINT", "{v}");
    assert_eq!(v["engaged_s"]["left"], 0.0, "{v}");
    assert_eq!(v["engaged_s"]["right"], 0.0, "{v}");
    assert_eq!(v["engaged_ticks"]["left"], 0, "{v}");
    // Text form: the same, said in words.
    let mut p =
        Running::spawn(bin().args(["teleop", "--follower", "sim", "--input", "leader:EMULATED"]));
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(500));
    p.signal("-TERM");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(143), "{err}");
    assert!(out.contains("no arm was ever engaged"), "{out}");
    assert!(out.contains("stopped by SIGTERM"), "{out}");
}

#[test]
fn sigint_on_calibrate_before_any_pair_writes_nothing() {
    let dir = temp_dir("calibrate");
    let file = dir.join("qref.toml");
    let mut p = Running::spawn(
        bin()
            .args(["calibrate", "--input", "leader:EMULATED", "--output"])
            .arg(&file),
    );
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(500));
    p.signal("-INT");
    let (st, _out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(
        err.contains("stopped by SIGINT before any reference pair was taken"),
        "{err}"
    );
    assert!(!file.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_second_signal_quits_at_once_while_the_first_stop_is_stuck_and_loses_nothing_on_disk() {
    let dir = temp_dir("twice");
    let fifo = dir.join("trace");
    if !support::mkfifo(&fifo) {
        return;
    }
    // A trace reader that opens the FIFO and never reads: the trace writer blocks once the
    // pipe is full, so the clean stop (which waits for the trace) cannot finish.
    let (tx, rx) = std::sync::mpsc::channel();
    let path = fifo.clone();
    std::thread::spawn(move || {
        let f = std::fs::File::open(&path).unwrap();
        let _ = tx.send(f);
    });
    let log = input_log(&dir, 30.0, Some(0.2));
    let ds = dir.join("ds");
    let mut p = Running::spawn(
        bin()
            .args(["sim", "--follower", "kinematic", "--realtime"])
            .arg("--input")
            .arg(format!("replay:{}", log.display()))
            .arg("--trace")
            .arg(&fifo)
            .arg("--record")
            .arg(&ds),
    );
    let _held = rx.recv_timeout(Duration::from_secs(60)).unwrap();
    p.wait_for("episode started", 60);
    std::thread::sleep(Duration::from_millis(1500));
    p.signal("-INT");
    p.wait_for("SIGINT: stopping", 10);
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        p.child.try_wait().unwrap().is_none(),
        "the first stop should be stuck on the trace:\n{}",
        p.stderr()
    );
    let t0 = Instant::now();
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(
        !out.contains("controller"),
        "no summary after a forced quit: {out}"
    );
    // The dataset opens and repairs to a whole state...
    let out = run(&["dataset", "repair", ds.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = dataset_info(&ds);
    let eps = v["episodes"].as_array().unwrap();
    assert_eq!(
        eps.len() as u64,
        v["total_episodes"].as_u64().unwrap(),
        "{v}"
    );
    let frames: i64 = eps.iter().map(|e| e["length"].as_i64().unwrap()).sum();
    assert_eq!(v["total_frames"].as_i64().unwrap(), frames, "{v}");
    // ... and the raw log still holds the take that was cut: exported, it is an episode.
    let raw = std::fs::read_dir(ds.join("raw"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let ds2 = dir.join("ds2");
    let out = bin()
        .args(["dataset", "export", "--keep-partial"])
        .arg(&raw)
        .arg(&ds2)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v2 = dataset_info(&ds2);
    assert_eq!(v2["total_episodes"], 1, "{v2}");
    assert!(v2["total_frames"].as_i64().unwrap() >= 20, "{v2}");
    std::fs::remove_dir_all(&dir).ok();
}

// ---------------------------------------------------------------------------------------------
// Replayed input: counters and timestamps

#[test]
fn replay_counts_unparsed_lines_and_skips_bad_timestamps() {
    let dir = temp_dir("stamps");
    let log = dir.join("input.jsonl");
    let mut text = String::new();
    let line = |t: &str| {
        format!(
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0]}}, "right": {{"position": [0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0]}}}}"#
        ) + "\n"
    };
    for i in 0..200 {
        let t = format!("{}", i as f64 * 0.01);
        text.push_str(&line(&t));
        match i {
            50 => text.push_str(&line("1e300")), // absurd: would end the input far away
            80 => text.push_str(&line("0.5")),   // goes back in time
            100 => text.push_str(&line("-3")),   // negative
            120 => text.push_str("not json\n"),
            _ => {}
        }
    }
    std::fs::write(&log, text).unwrap();
    let input = format!("replay:{}", log.display());
    let out = run(&[
        "sim",
        "--follower",
        "kinematic",
        "--input",
        &input,
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let v = last_json(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(v["input_parse_errors"], 1, "{v}");
    assert_eq!(v["input_bad_timestamps"], 3, "{v}");
    assert_eq!(v["ended"], "duration", "{v}");
    // The input went on to its last sample (1.99 s) and half a second more.
    assert!(
        (v["duration_s"].as_f64().unwrap() - 2.49).abs() < 0.02,
        "{v}"
    );
    assert!(err.contains("skipped lines that do not parse"), "{err}");
    assert!(
        err.contains("timestamp is out of order or out of range"),
        "{err}"
    );
    // The text summary says the same.
    let out = run(&["sim", "--follower", "kinematic", "--input", &input]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("1 input lines, messages or bus reads that do not decode"),
        "{text}"
    );
    assert!(
        text.contains("3 samples with bad timestamps skipped"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_replay_in_reverse_order_is_refused_in_one_line() {
    let dir = temp_dir("reverse");
    let log = dir.join("input.jsonl");
    let mut text = String::new();
    for i in (0..100).rev() {
        let t = i as f64 * 0.01;
        text.push_str(&format!(
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, -0.3], "quaternion_wxyz": [1, 0, 0, 0]}}}}"#
        ));
        text.push('\n');
    }
    std::fs::write(&log, text).unwrap();
    let out = run(&[
        "sim",
        "--follower",
        "kinematic",
        "--input",
        &format!("replay:{}", log.display()),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("99 samples with timestamps out of order") && lines[0].contains("line 1"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_replay_whose_samples_are_all_rejected_says_no_arm_was_engaged() {
    let dir = temp_dir("rejected");
    let log = dir.join("input.jsonl");
    let mut text = String::new();
    for i in 0..200 {
        let t = i as f64 * 0.01;
        // Not unit quaternions: preprocessing rejects every sample.
        text.push_str(&format!(
            r#"{{"t": {t}, "left": {{"position": [-0.2, 1.0, -0.3], "quaternion_wxyz": [2, 0, 0, 0]}}, "right": {{"position": [0.2, 1.0, -0.3], "quaternion_wxyz": [0, 0, 0, 0]}}}}"#
        ));
        text.push('\n');
    }
    std::fs::write(&log, text).unwrap();
    let input = format!("replay:{}", log.display());
    let out = run(&[
        "sim",
        "--follower",
        "kinematic",
        "--input",
        &input,
        "--json",
    ]);
    assert!(out.status.success());
    let v = last_json(&String::from_utf8_lossy(&out.stdout));
    assert!(v["rejected_samples"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(v["engaged_s"]["left"], 0.0, "{v}");
    assert_eq!(v["engaged_s"]["right"], 0.0, "{v}");
    let out = run(&["sim", "--follower", "kinematic", "--input", &input]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("no arm was ever engaged"), "{text}");
    assert!(!text.contains("p50 0.00 mm"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

// ---------------------------------------------------------------------------------------------
// Real followers: two xArm controller emulators over TCP

struct Emulator(Child);

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn sigterm_on_teleop_of_two_xarms_holds_them_and_reports() {
    let port = free_port();
    let ips = ["127.0.0.21", "127.0.0.22"];
    let mut emus = vec![];
    for ip in ips {
        let child = Command::new(env!("CARGO_BIN_EXE_unibidex"))
            .args(["xarm-emulator", "--bind", ip, "--port", &port.to_string()])
            .args(["--rt-port", &(port + 1).to_string()])
            .args(["--report-port", &(port + 2).to_string()])
            .args(["--rich-port", &(port + 3).to_string()])
            .args(["--real-port", &(port + 4).to_string()])
            .args(["--initial-q=0,-0.2,0,0.8,0,1.0,0", "--duration", "60"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start emulator");
        emus.push(Emulator(child));
    }
    for e in &mut emus {
        let mut line = String::new();
        BufReader::new(e.0.stdout.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.contains("listening"), "{line}");
    }
    let mut p = Running::spawn(
        bin()
            .args(["teleop", "--left-ip", ips[0], "--right-ip", ips[1]])
            .args(["--port", &port.to_string()])
            .args(["--report-port", &(port + 4).to_string()])
            .args(["--input", "scripted", "--json"]),
    );
    p.wait_for("session running", 60);
    std::thread::sleep(Duration::from_millis(2000));
    p.signal("-TERM");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(143), "{err}");
    let v = last_json(&out);
    assert_eq!(v["ended"], "SIGTERM", "{v}");
    assert!(v["engaged_s"]["left"].as_f64().unwrap() > 0.5, "{v}");
    assert_eq!(v["loop"]["follower_errors"], 0, "{v}");
    // The controllers hold still and report no error after the stop.
    std::thread::sleep(Duration::from_millis(300));
    for ip in ips {
        let out = run(&[
            "xarm",
            "status",
            "--ip",
            ip,
            "--port",
            &port.to_string(),
            "--report-port",
            &(port + 4).to_string(),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = last_json(&String::from_utf8_lossy(&out.stdout));
        assert_eq!(s["error_code"], 0, "{s}");
        let dq_max = s["dq"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(dq_max < 1e-3, "{ip} still moving: {s}");
    }
}

#[test]
fn sigint_on_eval_reports_the_whole_trials_so_far_and_exits_130() {
    let mut p = Running::spawn(
        bin()
            .args([
                "eval",
                "--trials",
                "200",
                "--subtask",
                "towel-folding",
                "--no-progress",
                "--json",
            ])
            .env("RUST_LOG", "warn,unibidex::cmd::eval=debug"),
    );
    // Wait until every cell has a finished trial (4 cells).
    p.wait_for("done=4 ", 300);
    p.signal("-INT");
    let (st, out, err) = p.finish(120);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(err.contains("eval: stopped by SIGINT after"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json summary");
    let trials = v["trials"].as_u64().expect("trials");
    assert!((1..200).contains(&trials), "{v}");
    let stopped = v["stopped"].as_str().expect("stopped");
    assert!(
        stopped.starts_with(&format!("SIGINT after {trials} of 200")),
        "{stopped}"
    );
    for c in v["results"].as_array().expect("results") {
        assert_eq!(c["overall"]["trials"].as_u64(), Some(trials), "{c}");
    }
}

#[test]
fn sigterm_on_eval_before_any_trial_finished_says_so_and_exits_143() {
    let mut p = Running::spawn(
        bin()
            .args(["eval", "--trials", "200", "--no-progress"])
            .env("RUST_LOG", "warn,unibidex::cmd::eval=debug"),
    );
    p.wait_for("evaluation running", 60);
    p.signal("-TERM");
    let (st, _out, err) = p.finish(120);
    assert_eq!(st.code(), Some(143), "{err}");
    assert!(err.contains("nothing to report"), "{err}");
}

#[test]
fn sigint_on_vr_serve_prints_a_last_stats_line_and_exits_130() {
    let dir = temp_dir("vr-serve-stop");
    let cfg = dir.join("vr");
    let p = Running::spawn(bin().args([
        "vr",
        "serve",
        "--http",
        "--port",
        "0",
        "--no-control",
        "--bind",
        "127.0.0.1",
        "--json",
        "--config-dir",
        cfg.to_str().unwrap(),
    ]));
    // The first line on stdout is the `listening` event; give the server a moment after it.
    std::thread::sleep(Duration::from_millis(1500));
    p.signal("-INT");
    let (st, out, err) = p.finish(30);
    assert_eq!(st.code(), Some(130), "{err}");
    let last: serde_json::Value =
        serde_json::from_str(out.lines().last().expect("a line")).expect("json");
    assert_eq!(last["event"], "stopped", "{out}");
}
