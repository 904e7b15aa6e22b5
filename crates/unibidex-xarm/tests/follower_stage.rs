//! The follower stage, a command's bytes written to the first report that reflects it, against
//! two emulated controllers: servo-joint commands on the 30003 report (100 Hz) read at most one
//! report period and a physics step; with the emulators writing every report a known 6 ms after
//! the state it carries, every value grows by those 6 ms. Velocity commands are measured on the
//! 30000 stream (joint velocities) and said to be unmeasured on 30003.

use hdrhistogram::Histogram;
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};
use unibidex_core::{Bimanual, CommandMode, FollowerState, JointCommand};
use unibidex_hal::{BimanualFollower, StageSource};
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};
use unibidex_xarm::{XarmEndpoint, XarmOptions, XarmPair};

const MS: u64 = 1_000_000;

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

fn connect(
    left: &EmulatorHandle,
    right: &EmulatorHandle,
    mode: CommandMode,
    kind: ReportKind,
) -> XarmPair {
    let opts = XarmOptions {
        mode,
        report: kind,
        gripper: false,
        poll_interval: Duration::from_secs(30),
        ..XarmOptions::default()
    };
    let pair =
        XarmPair::connect(endpoint(left, kind), endpoint(right, kind), &opts).expect("connect");
    assert!(pair.wait_online(Duration::from_secs(2)));
    pair
}

/// 250 Hz of commands for `secs`, each from `f(tick, start state)`.
fn run(
    pair: &mut XarmPair,
    secs: f64,
    mut f: impl FnMut(u64, &Bimanual<FollowerState>) -> Bimanual<JointCommand>,
) {
    let mut st0 = Bimanual::<FollowerState>::default();
    pair.read(&mut st0).expect("read");
    let start = Instant::now();
    let mut next = start;
    let mut tick = 0;
    while start.elapsed().as_secs_f64() < secs {
        pair.command(&f(tick, &st0)).expect("command");
        tick += 1;
        next += Duration::from_millis(4);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
}

fn servo_ramp(k: u64, st0: &Bimanual<FollowerState>, sign: f64) -> Bimanual<JointCommand> {
    // 0.5 rad/s on joint 1: 2 mrad a tick, far beyond the matching tolerance.
    let c = |s: &FollowerState| {
        let mut c = JointCommand {
            mode: CommandMode::ServoJoint,
            position: s.q,
            ..JointCommand::default()
        };
        c.position[0] += sign * 0.002 * (k + 1) as f64;
        c
    };
    Bimanual::new(c(&st0.left), c(&st0.right))
}

fn q(h: &Histogram<u64>, p: f64) -> f64 {
    h.value_at_quantile(p) as f64 / 1e6
}

#[test]
fn servo_commands_read_one_report_period_and_an_injected_report_delay() {
    let (left, right) = (emu(31), emu(32));
    let mut pair = connect(&left, &right, CommandMode::ServoJoint, ReportKind::Real);
    let stats = pair.command_out();
    run(&mut pair, 1.5, |k, st| servo_ramp(k, st, 1.0));
    std::thread::sleep(Duration::from_millis(50));
    let free = stats.follower_histogram();
    let counts = stats.follower_counts();
    // Two arms, 100 reports a second each: about one value per frame.
    assert!(free.len() >= 150, "{} values; {counts:?}", free.len());
    assert!(counts.tracked >= 400, "{counts:?}");
    // The next frame of a 10 ms stream after a 2 ms physics step (plus scheduling).
    assert!(
        free.value_at_quantile(0.5) <= 9 * MS,
        "p50 {} ms",
        q(&free, 0.5)
    );
    assert!(
        free.value_at_quantile(0.99) <= 16 * MS,
        "p99 {} ms",
        q(&free, 0.99)
    );
    // Reports written 6 ms after their state.
    for e in [&left, &right] {
        e.set_report_delay(Duration::from_millis(6));
    }
    std::thread::sleep(Duration::from_millis(50));
    let before = stats.follower_histogram();
    run(&mut pair, 1.5, |k, st| servo_ramp(k, st, -1.0));
    std::thread::sleep(Duration::from_millis(50));
    let mut late = stats.follower_histogram();
    late.subtract(&before).expect("same bounds");
    println!(
        "follower, servo on 30003: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} values); reports 6 ms late: p50 {:.2} ms, p99 {:.2} ms, min {:.2} ms ({} values)",
        q(&free, 0.5),
        q(&free, 0.99),
        free.max() as f64 / 1e6,
        free.len(),
        q(&late, 0.5),
        q(&late, 0.99),
        late.min() as f64 / 1e6,
        late.len()
    );
    assert!(late.len() >= 150, "{} values", late.len());
    // No report can show a command sooner than the injected delay.
    assert!(
        late.min() >= 6 * MS - 10_000,
        "min {} ms",
        late.min() as f64 / 1e6
    );
    let shift = q(&late, 0.5) - q(&free, 0.5);
    assert!(
        (3.5..=8.5).contains(&shift),
        "p50 moved by {shift:.2} ms, not about 6"
    );
    match pair
        .output_stages()
        .expect("the driver measures")
        .follower()
    {
        StageSource::Measured(h) => assert_eq!(h.len(), stats.follower_histogram().len()),
        StageSource::NotMeasured(why) => panic!("{why}"),
    }
    pair.hold();
}

fn velocity(k: u64) -> Bimanual<JointCommand> {
    let mut c = JointCommand {
        mode: CommandMode::JointVelocity,
        ..JointCommand::default()
    };
    // A new velocity every 20 ms, held in between (each within the acceleration limit).
    c.velocity[0] = 0.05 * ((k / 5) % 8) as f64;
    Bimanual::splat(c)
}

#[test]
fn velocity_commands_are_measured_where_the_report_carries_joint_velocities() {
    let (left, right) = (emu(33), emu(34));
    let mut pair = connect(
        &left,
        &right,
        CommandMode::JointVelocity,
        ReportKind::Realtime,
    );
    let stats = pair.command_out();
    run(&mut pair, 1.0, |k, _| velocity(k));
    pair.hold();
    std::thread::sleep(Duration::from_millis(50));
    let h = stats.follower_histogram();
    println!(
        "follower, velocity on 30000: p50 {:.2} ms, p99 {:.2} ms ({} values; {:?})",
        q(&h, 0.5),
        q(&h, 0.99),
        h.len(),
        stats.follower_counts()
    );
    // A new velocity every 20 ms on each arm: about 50 a second each.
    assert!(
        h.len() >= 60,
        "{} values; {:?}",
        h.len(),
        stats.follower_counts()
    );
    // The velocity reached at 20 rad/s² (a 0.05 rad/s step in two 2 ms physics steps), then
    // the next frame of a 5 ms stream (plus scheduling).
    assert!(h.value_at_quantile(0.5) <= 10 * MS, "p50 {} ms", q(&h, 0.5));
    drop(pair);
    // On 30003, which carries no joint velocities: not measured, and said so.
    let pair = connect(&left, &right, CommandMode::JointVelocity, ReportKind::Real);
    let mut pair = pair;
    run(&mut pair, 0.3, |k, _| velocity(k));
    match pair
        .output_stages()
        .expect("the driver measures")
        .follower()
    {
        StageSource::NotMeasured(why) => assert!(why.contains("30000"), "{why}"),
        StageSource::Measured(h) => panic!("{} values on 30003", h.len()),
    }
    pair.hold();
}
