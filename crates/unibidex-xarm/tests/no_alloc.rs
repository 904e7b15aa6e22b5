//! The control-loop side of the driver (`command`, `read`, the `BimanualFollower` calls)
//! allocates nothing: a counting allocator watches the calling thread.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;
use unibidex_core::{Bimanual, CommandMode, FollowerState, JointCommand};
use unibidex_hal::BimanualFollower;
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::{self, EmulatorConfig};
use unibidex_xarm::{XarmEndpoint, XarmOptions, XarmPair};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn command_and_read_do_not_allocate() {
    let start = |o| {
        emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::new(
            127, 0, 0, o,
        ))))
    };
    let (l, r) = (start(1).expect("left"), start(2).expect("right"));
    let ep = |e: &emulator::EmulatorHandle| XarmEndpoint {
        ip: e.addrs().command.ip(),
        command_port: e.addrs().command.port(),
        report_port: e.addrs().report(ReportKind::Real).map(|a| a.port()),
    };
    let mut pair = XarmPair::connect(ep(&l), ep(&r), &XarmOptions::default()).expect("connect");
    assert!(pair.wait_online(Duration::from_secs(2)));
    let mut st = Bimanual::<FollowerState>::default();
    let mut cmd = Bimanual::splat(JointCommand {
        mode: CommandMode::JointVelocity,
        ..JointCommand::default()
    });
    let ((), n) = unibidex_testalloc::count(|| {
        for i in 0..500 {
            cmd.left.velocity[0] = 0.1 * f64::from(i % 3);
            let _ = pair.read(&mut st);
            let _ = pair.command(&cmd);
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    assert_eq!(n, 0, "{n} allocations on the control thread");
    assert!(pair.arms.left.stats().commands_sent > 100);
    // Control: the counter does see an allocation on this thread.
    let (_, n) = unibidex_testalloc::count(|| std::hint::black_box(vec![0u8; 16]));
    assert_eq!(n, 1);
}
