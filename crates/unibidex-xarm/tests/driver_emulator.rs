//! The driver against two emulated controllers on loopback (127.0.0.1 and 127.0.0.2).

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};
use unibidex_core::{Bimanual, CommandMode, FollowerState, JointCommand, JointVec};
use unibidex_hal::{BimanualFollower, DeviceError};
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};
use unibidex_xarm::{XarmArm, XarmEndpoint, XarmOptions, XarmPair};

fn emu(last_octet: u8) -> EmulatorHandle {
    emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::new(
        127, 0, 0, last_octet,
    ))))
    .expect("emulator starts")
}

fn endpoint(e: &EmulatorHandle, kind: ReportKind) -> XarmEndpoint {
    let a = e.addrs();
    XarmEndpoint {
        ip: a.command.ip(),
        command_port: a.command.port(),
        report_port: a.report(kind).map(|r| r.port()),
    }
}

fn velocity(dq0: f64) -> JointCommand {
    let mut c = JointCommand {
        mode: CommandMode::JointVelocity,
        ..JointCommand::default()
    };
    c.velocity[0] = dq0;
    c
}

/// Runs a 250 Hz loop for `secs`, calling `f(tick)` for the command of each tick, and returns
/// the longest time a `command` + `read` pair took.
fn run_loop(
    pair: &mut XarmPair,
    secs: f64,
    mut f: impl FnMut(u64, &Bimanual<FollowerState>) -> Bimanual<JointCommand>,
) -> Duration {
    let period = Duration::from_millis(4);
    let mut st = Bimanual::<FollowerState>::default();
    let start = Instant::now();
    let mut next = start;
    let mut worst = Duration::ZERO;
    let mut tick = 0;
    while start.elapsed().as_secs_f64() < secs {
        let t0 = Instant::now();
        let _ = pair.read(&mut st);
        let cmd = f(tick, &st);
        let _ = pair.command(&cmd);
        worst = worst.max(t0.elapsed());
        tick += 1;
        next += period;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    worst
}

#[test]
fn pair_streams_velocity_and_servo_commands_to_two_emulators() {
    let left = emu(1);
    let right = emu(2);
    let opts = XarmOptions::default();
    let mut pair = XarmPair::connect(
        endpoint(&left, ReportKind::Real),
        endpoint(&right, ReportKind::Real),
        &opts,
    )
    .expect("both arms connect");
    assert!(pair.wait_online(Duration::from_secs(2)));
    let q0l = left.snapshot().q;
    let q0r = right.snapshot().q;
    assert_eq!(left.snapshot().mode, 4);
    // 1 s of joint-1 velocity at +0.2 (left) and -0.1 (right) rad/s at 250 Hz.
    let worst = run_loop(&mut pair, 1.0, |_, _| {
        Bimanual::new(velocity(0.2), velocity(-0.1))
    });
    // Deadman: after the last command the arm stops within the duration (0.1 s) + decel.
    std::thread::sleep(Duration::from_millis(300));
    let (l, r) = (left.snapshot(), right.snapshot());
    let dl = l.q[0] - q0l[0];
    let dr = r.q[0] - q0r[0];
    // 1 s of commands plus the 0.1 s deadman, minus the acceleration ramps; the tolerance
    // absorbs scheduling on a loaded 2-core machine.
    assert!((dl - 0.22).abs() < 0.04, "left moved {dl}");
    assert!((dr + 0.11).abs() < 0.03, "right moved {dr}");
    assert_eq!(l.dq[0], 0.0, "deadman stopped the left arm");
    assert_eq!(r.dq[0], 0.0, "deadman stopped the right arm");
    // The driver's view agrees with the emulator.
    let mut st = Bimanual::<FollowerState>::default();
    pair.read(&mut st).expect("both online");
    assert!((st.left.q[0] - l.q[0]).abs() < 1e-3);
    assert!((st.right.q[0] - r.q[0]).abs() < 1e-3);
    assert!(
        st.left.tau[1].abs() > 1.0,
        "gravity torque reported: {:?}",
        st.left.tau
    );
    let stats = pair.arms.left.stats();
    eprintln!(
        "left: {} round trips, p50 {:?}, p99 {:?}, max {:?}, stalls {}, sent {}, superseded {}; worst control-loop call {:?}",
        stats.round_trips,
        stats.rtt_p50,
        stats.rtt_p99,
        stats.rtt_max,
        stats.stalls,
        stats.commands_sent,
        stats.commands_superseded,
        worst
    );
    assert!(stats.commands_sent > 150, "{stats:?}");
    assert!(stats.rtt_p99 < Duration::from_millis(50), "{stats:?}");
    // Sanity bound only (a loaded machine preempts); the stall test below is the real proof
    // that these calls never wait for the controller.
    assert!(
        worst < Duration::from_millis(50),
        "control loop blocked {worst:?}"
    );

    // Servo mode: the driver switches mode and tracks a ramp on joint 2.
    let base = st.left.q;
    run_loop(&mut pair, 0.8, |tick, _| {
        let mut q = base;
        q[1] += 0.25 * (tick as f64 / 150.0).min(1.0);
        let c = JointCommand {
            mode: CommandMode::ServoJoint,
            position: q,
            gripper: 1.0,
            ..JointCommand::default()
        };
        Bimanual::new(c, JointCommand::hold())
    });
    std::thread::sleep(Duration::from_millis(300));
    let l = left.snapshot();
    assert_eq!(l.mode, 1);
    assert!(
        (l.q[1] - (base[1] + 0.25)).abs() < 1e-3,
        "servo target reached: {}",
        l.q[1]
    );
    // The gripper followed the closure command (0 pulses = closed) at its speed.
    assert!(
        l.gripper_pulses < 800.0,
        "gripper moved: {}",
        l.gripper_pulses
    );

    // E-stop from the follower trait.
    pair.estop();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(left.snapshot().state, 4);
    assert_eq!(right.snapshot().state, 4);
    assert!(matches!(pair.read(&mut st), Err(DeviceError::Fault { .. })));
}

#[test]
fn controller_fault_stops_commanding_until_cleared() {
    let e = emu(1);
    let arm = XarmArm::connect("t", endpoint(&e, ReportKind::Real), &XarmOptions::default())
        .expect("connects");
    assert!(arm.wait_online(Duration::from_secs(2)));
    // A joint-limit violation: command J4 into its lower limit at full speed.
    let mut c = velocity(0.0);
    c.velocity[3] = -3.0;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) && !arm.faulted() {
        arm.command(&c);
        std::thread::sleep(Duration::from_millis(4));
    }
    assert!(arm.faulted(), "fault latched");
    assert_eq!(arm.codes().0, 23, "joint-limit error code");
    assert_eq!(e.snapshot().error_code, 23);
    // Commands are not sent while faulted.
    let sent = arm.stats().commands_sent;
    for _ in 0..50 {
        arm.command(&velocity(0.1));
        std::thread::sleep(Duration::from_millis(4));
    }
    assert_eq!(arm.stats().commands_sent, sent);
    // An explicit clear resumes commanding (move away from the limit).
    arm.clear_fault();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) && arm.faulted() {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(!arm.faulted());
    assert_eq!(e.snapshot().error_code, 0);
    let mut up = velocity(0.0);
    up.velocity[3] = 0.5;
    for _ in 0..50 {
        arm.command(&up);
        std::thread::sleep(Duration::from_millis(4));
    }
    assert!(arm.stats().commands_sent > sent + 20);
    assert!(e.snapshot().q[3] > SIM_J4_LOWER + 0.02);
}

const SIM_J4_LOWER: f64 = -0.19198;

#[test]
fn connection_loss_reconnects_and_stall_is_detected() {
    let e = emu(1);
    let opts = XarmOptions {
        stall_threshold: Duration::from_millis(30),
        ..XarmOptions::default()
    };
    let arm = XarmArm::connect("t", endpoint(&e, ReportKind::Real), &opts).expect("connects");
    assert!(arm.wait_online(Duration::from_secs(2)));
    e.drop_connections();
    std::thread::sleep(Duration::from_millis(100));
    let mut st = FollowerState::default();
    // Poll traffic finds the loss; the driver reconnects with backoff.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) && arm.stats().reconnects == 0 {
        arm.command(&velocity(0.0));
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(arm.stats().reconnects >= 1, "{:?}", arm.stats());
    assert!(arm.wait_online(Duration::from_secs(3)));
    arm.read(&mut st);
    assert!(st.online);
    // Commands flow again after the reconnection.
    let q0 = e.snapshot().q[0];
    for _ in 0..100 {
        arm.command(&velocity(0.3));
        std::thread::sleep(Duration::from_millis(4));
    }
    assert!(e.snapshot().q[0] - q0 > 0.05);
    // A stalled controller: replies 150 ms late are logged and counted, and the control-loop
    // calls do not wait for them.
    e.set_reply_delay(Duration::from_millis(150));
    let stalls = arm.stats().stalls;
    let mut worst = Duration::ZERO;
    for _ in 0..50 {
        let t0 = Instant::now();
        arm.command(&velocity(0.0));
        arm.read(&mut st);
        worst = worst.max(t0.elapsed());
        std::thread::sleep(Duration::from_millis(4));
    }
    e.set_reply_delay(Duration::ZERO);
    eprintln!(
        "during a 150 ms stall: worst command+read {worst:?}, {:?}",
        arm.stats()
    );
    assert!(arm.stats().stalls > stalls, "{:?}", arm.stats());
    assert!(
        worst < Duration::from_millis(50),
        "command/read waited for the stalled controller: {worst:?}"
    );
    // Latest-value semantics: most commands written during the stall were superseded.
    assert!(arm.stats().commands_superseded > 20, "{:?}", arm.stats());
}

#[test]
fn realtime_30000_stream_carries_velocities() {
    let e = emu(1);
    let opts = XarmOptions {
        report: ReportKind::Realtime,
        mode: CommandMode::JointVelocity,
        ..XarmOptions::default()
    };
    let arm = XarmArm::connect("t", endpoint(&e, ReportKind::Realtime), &opts).expect("connects");
    assert!(arm.wait_online(Duration::from_secs(2)));
    let mut st = FollowerState::default();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(600) {
        arm.command(&velocity(0.4));
        std::thread::sleep(Duration::from_millis(4));
    }
    arm.read(&mut st);
    assert!(
        (st.dq[0] - 0.4).abs() < 1e-3,
        "dq from the 30000 frame: {}",
        st.dq[0]
    );
    let r = unibidex_xarm::driver::read_one_report(
        e.addrs().report(ReportKind::Realtime).expect("served"),
        ReportKind::Realtime,
        Duration::from_secs(1),
    )
    .expect("one frame");
    assert_eq!(r.mode, 4);
    assert_eq!(r.q.len(), JointVec::zeros().len());
}

#[test]
fn report_streams_run_at_their_real_rates_and_sizes() {
    use std::io::Read;
    let e = emu(1);
    let handles: Vec<_> = ReportKind::ALL
        .into_iter()
        .map(|kind| {
            let addr = e.addrs().report(kind).expect("served");
            std::thread::spawn(move || {
                let mut s = std::net::TcpStream::connect(addr).expect("connect");
                s.set_read_timeout(Some(Duration::from_secs(2)))
                    .expect("timeout");
                let mut buf = vec![0u8; kind.size()];
                // Skip the first frame (sent on accept), then count for 2 s.
                s.read_exact(&mut buf).expect("first frame");
                let t0 = Instant::now();
                let mut n = 0u32;
                while t0.elapsed() < Duration::from_secs(2) {
                    s.read_exact(&mut buf).expect("frame");
                    assert_eq!(
                        u32::from_be_bytes([buf[0], buf[1], buf[2], buf[3]]) as usize,
                        kind.size()
                    );
                    unibidex_xarm::codec::decode_report(kind, &buf).expect("decodes");
                    n += 1;
                }
                (kind, f64::from(n) / t0.elapsed().as_secs_f64())
            })
        })
        .collect();
    for h in handles {
        let (kind, rate) = h.join().expect("reader");
        eprintln!("{kind:?}: {rate:.1} Hz");
        assert!(
            (rate - kind.rate_hz()).abs() <= 0.15 * kind.rate_hz() + 0.5,
            "{kind:?} at {rate} Hz"
        );
    }
}

#[test]
fn arm_without_gripper_connects_and_moves() {
    let mut cfg = EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::LOCALHOST));
    cfg.arm.gripper = false;
    let e = emulator::start(cfg).expect("emulator");
    let arm = XarmArm::connect("t", endpoint(&e, ReportKind::Real), &XarmOptions::default())
        .expect("connects without a gripper");
    assert!(!arm.has_gripper());
    assert!(
        !arm.faulted(),
        "the probe's error 19 was cleared: {:?}",
        arm.codes()
    );
    assert_eq!(e.snapshot().error_code, 0);
    let q0 = e.snapshot().q[0];
    for _ in 0..100 {
        let mut c = velocity(0.3);
        c.gripper = 1.0;
        arm.command(&c);
        std::thread::sleep(Duration::from_millis(4));
    }
    assert!(e.snapshot().q[0] - q0 > 0.05);
    assert!(!arm.faulted());
}

#[test]
fn unsafe_options_are_rejected() {
    let e = emu(1);
    for opts in [
        XarmOptions {
            velocity_duration_s: 0.0,
            ..XarmOptions::default()
        },
        XarmOptions {
            velocity_duration_s: f32::NAN,
            ..XarmOptions::default()
        },
        XarmOptions {
            mode: CommandMode::Hold,
            ..XarmOptions::default()
        },
    ] {
        assert!(matches!(
            XarmArm::connect("t", endpoint(&e, ReportKind::Real), &opts),
            Err(unibidex_xarm::XarmError::BadOption(_))
        ));
    }
}
