//! `unibidex xarm home` and `unibidex xarm move` against the xArm emulator: the arm reaches the
//! target, a target past a joint limit is refused with the controller's error, and SIGTERM
//! stops the arm where it is.

use std::net::{IpAddr, Ipv4Addr};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};

fn emulator() -> EmulatorHandle {
    emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::LOCALHOST))).unwrap()
}

fn cli(emu: &EmulatorHandle, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unibidex"));
    c.args(args)
        .args([
            "--ip",
            "127.0.0.1",
            "--port",
            &emu.addrs().command.port().to_string(),
        ])
        .env("UNIBIDEX_NO_RT", "1")
        .stdin(Stdio::null());
    c
}

fn run(emu: &EmulatorHandle, args: &[&str]) -> Output {
    cli(emu, args).output().unwrap()
}

#[test]
fn move_reaches_the_joints_and_home_goes_to_zero() {
    let emu = emulator();
    let t0 = Instant::now();
    let out = run(
        &emu,
        &[
            "xarm",
            "move",
            "--joints=10,-20,0,30,0,60,5",
            "--speed",
            "60",
        ],
    );
    let took = t0.elapsed();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let q = emu.snapshot().q;
    let want = [10.0f64, -20.0, 0.0, 30.0, 0.0, 60.0, 5.0].map(f64::to_radians);
    for (a, b) in q.iter().zip(&want) {
        assert!((a - b).abs() < 1e-5, "{q:?}");
    }
    // The farthest joint (J1 from 0° to 10°, J2 from −28.6° to −20°, J6 from 68.8° to 60°…)
    // travels at most 28.6°: the command waits for the move (well over 0.3 s at 60°/s).
    assert!(took > Duration::from_millis(300), "{took:?}");
    assert_eq!(emu.snapshot().state, 2);
    let out = run(&emu, &["xarm", "home", "--speed", "60"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(emu.snapshot().q.iter().all(|v| v.abs() < 1e-5));
}

#[test]
fn a_target_past_a_joint_limit_is_refused_by_the_controller() {
    let emu = emulator();
    let q0 = emu.snapshot().q;
    // J4's lower limit is −11°.
    let out = run(&emu, &["xarm", "move", "--joints=0,0,0,-30,0,0,0"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("controller error 23"), "{err}");
    assert_eq!(emu.snapshot().q, q0);
}

#[test]
fn sigterm_stops_the_arm_where_it_is() {
    let emu = emulator();
    let mut child = cli(
        &emu,
        &["xarm", "move", "--joints=90,0,0,30,0,60,0", "--speed", "10"],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    // Wait until the arm moves, then stop the command.
    let end = Instant::now() + Duration::from_secs(10);
    while emu.snapshot().state != 1 {
        assert!(Instant::now() < end, "the arm never moved");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let end = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < end, "the command did not end");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(143));
    let s = emu.snapshot();
    // Stopped (state 4), well short of the 90° target, and no longer moving.
    assert_eq!(s.state, 4);
    assert!(s.q[0] > 0.0 && s.q[0] < 45f64.to_radians(), "{:?}", s.q);
    std::thread::sleep(Duration::from_millis(300));
    let later = emu.snapshot();
    assert!(later.dq.iter().all(|v| v.abs() < 1e-9), "{:?}", later.dq);
}
