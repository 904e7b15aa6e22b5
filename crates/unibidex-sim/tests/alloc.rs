//! `read` and `command` are called every control tick: they must not allocate.

use unibidex_core::{Bimanual, FollowerState, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{SimCell, SimConfig};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn read_and_command_do_not_allocate() {
    let mut cfg = SimConfig::default();
    cfg.noise.q = 1e-4;
    cfg.noise.tau = 0.05;
    let mut cell = SimCell::new(cfg).expect("cell");
    let mut state = Bimanual::<FollowerState>::default();
    let mut cmd = Bimanual::splat(JointCommand::default());
    cmd.left.velocity = JointVec::repeat(0.1);
    cell.advance(0.004);
    let before = unibidex_testalloc::total();
    for _ in 0..100 {
        cell.command(&cmd).expect("command");
        cell.read(&mut state).expect("read");
    }
    let after = unibidex_testalloc::total();
    assert_eq!(after - before, 0, "read/command allocated");
}
