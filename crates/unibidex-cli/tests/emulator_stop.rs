//! The emulators and `bench loop` stop cleanly on SIGINT and SIGTERM, with the exit status that
//! says so (128 + the signal), instead of dying by the signal.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn stopped_by(args: &[&str], signal: &str, expect: i32) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args(args)
        .env("UNIBIDEX_NO_RT", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "{args:?} ended before the signal"
    );
    let st = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            assert_eq!(st.code(), Some(expect), "{args:?}: {st}");
            return;
        }
        assert!(Instant::now() < end, "{args:?} did not stop");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_xarm_emulator_stops_on_sigint() {
    stopped_by(
        &[
            "xarm-emulator",
            "--port",
            "0",
            "--rt-port",
            "0",
            "--report-port",
            "0",
            "--rich-port",
            "0",
            "--real-port",
            "0",
        ],
        "-INT",
        130,
    );
}

#[test]
fn the_dynamixel_emulator_stops_on_sigterm() {
    stopped_by(&["dxl-emulator"], "-TERM", 143);
}

#[test]
fn bench_loop_stops_on_sigint() {
    stopped_by(&["bench", "loop", "--seconds", "30"], "-INT", 130);
}
