//! Command out, the command handed to the driver to its bytes on the socket, against two
//! emulated controllers: small while the command thread is free; with the controllers made to
//! answer a known 20 ms late, a command handed over 5 ms after another waits for that one's
//! reply, and its command-out latency reads the remaining 15 ms. Glass to wire, a sample's
//! origin to its command's bytes: a command made from a sample 7 ms old reads 7 ms plus its
//! command out, and a command from no new sample is not counted.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;
use unibidex_core::{Bimanual, CommandMode, JointCommand};
use unibidex_hal::BimanualFollower;
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};
use unibidex_xarm::{XarmEndpoint, XarmOptions, XarmPair};

fn emu(last_octet: u8) -> EmulatorHandle {
    emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::new(
        127, 0, 0, last_octet,
    ))))
    .expect("emulator starts")
}

fn endpoint(e: &EmulatorHandle) -> XarmEndpoint {
    let a = e.addrs();
    XarmEndpoint {
        ip: a.command.ip(),
        command_port: a.command.port(),
        report_port: a.report(ReportKind::Real).map(|r| r.port()),
    }
}

fn velocity(dq0: f64) -> Bimanual<JointCommand> {
    let mut c = JointCommand {
        mode: CommandMode::JointVelocity,
        ..JointCommand::default()
    };
    c.velocity[0] = dq0;
    Bimanual::splat(c)
}

const MS: u64 = 1_000_000;

/// A pair on `left` and `right` whose sockets carry only the commands, online.
fn commands_only_pair(left: &EmulatorHandle, right: &EmulatorHandle) -> XarmPair {
    let opts = XarmOptions {
        // No error polls in between: only the commands use the socket.
        poll_interval: Duration::from_secs(30),
        // This test's thread hands the commands over from the normal class: a real-time command
        // thread would preempt it between the two arms' hand-overs and, on a loaded machine,
        // leave the second arm's waiting behind other work. (A session hands over from its
        // real-time control thread, above the command threads.)
        command_priority: None,
        ..XarmOptions::default()
    };
    let pair = XarmPair::connect(endpoint(left), endpoint(right), &opts).expect("connect");
    assert!(pair.wait_online(Duration::from_secs(2)));
    pair
}

#[test]
fn command_out_reads_the_wait_for_a_late_reply() {
    let (left, right) = (emu(21), emu(22));
    let mut pair = commands_only_pair(&left, &right);
    let stats = pair.command_out();
    // A free command thread: one command every 10 ms.
    for k in 0..40 {
        pair.command(&velocity(0.001 * k as f64)).expect("command");
        std::thread::sleep(Duration::from_millis(10));
    }
    let free = stats.histogram();
    assert!(free.len() >= 60, "{} values", free.len());
    let p50 = free.value_at_quantile(0.5);
    assert!(p50 > 0 && p50 < 2 * MS, "free p50 {p50} ns");
    // Replies 20 ms late: A is sent at once, B (5 ms later) waits for A's reply.
    for e in [&left, &right] {
        e.set_reply_delay(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(50));
    let rounds = 8;
    for k in 0..rounds {
        pair.command(&velocity(0.01 + 0.001 * k as f64)).expect("A");
        std::thread::sleep(Duration::from_millis(5));
        pair.command(&velocity(-0.01 - 0.001 * k as f64))
            .expect("B");
        std::thread::sleep(Duration::from_millis(80));
    }
    for e in [&left, &right] {
        e.set_reply_delay(Duration::ZERO);
    }
    let mut late = stats.histogram();
    late.subtract(&free).expect("same bounds");
    println!(
        "command out, free: p50 {:.1} µs, p99 {:.1} µs ({} values); 20 ms replies: p50 {:.2} ms, max {:.2} ms ({} values)",
        p50 as f64 / 1e3,
        free.value_at_quantile(0.99) as f64 / 1e3,
        free.len(),
        late.value_at_quantile(0.5) as f64 / 1e6,
        late.max() as f64 / 1e6,
        late.len()
    );
    // Every B (two arms, `rounds` rounds) waited about 15 ms (a gripper read after A can add
    // another reply's 20 ms).
    let waited = late.count_between(12 * MS, 40 * MS);
    assert!(
        waited >= 2 * rounds as u64 - 2,
        "{waited} of {} late values in 12..40 ms; max {} ns",
        late.len(),
        late.max()
    );
    assert!(late.max() < 60 * MS, "max {} ns", late.max());
    pair.hold();
}

#[test]
fn glass_to_wire_reads_the_samples_age_plus_the_command_out() {
    use unibidex_hal::{OutputStages, StageSource};
    let (left, right) = (emu(25), emu(26));
    let mut pair = commands_only_pair(&left, &right);
    let stats = pair.command_out();
    let rounds = 20;
    for k in 0..rounds {
        // A sample that originated 7 ms ago, then a tick with no new sample.
        let origin = unibidex_core::Nanos(unibidex_core::monotonic_now().0 - 7 * MS);
        assert!(
            pair.wire_origin(Some(origin)),
            "the driver measures at its socket"
        );
        pair.command(&velocity(0.001 * k as f64)).expect("command");
        std::thread::sleep(Duration::from_millis(10));
        assert!(pair.wire_origin(None));
        pair.command(&velocity(-0.001 * k as f64)).expect("command");
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = stats.histogram();
    let Some(StageSource::Measured(glass)) = stats.glass_to_wire() else {
        panic!("the xArm pair reports glass to wire");
    };
    println!(
        "glass to wire: p50 {:.3} ms, max {:.3} ms ({} values); command out p50 {:.1} µs ({} values)",
        glass.value_at_quantile(0.5) as f64 / 1e6,
        glass.max() as f64 / 1e6,
        glass.len(),
        out.value_at_quantile(0.5) as f64 / 1e3,
        out.len()
    );
    // One value per arm for each command made from a new sample, none for the others.
    assert_eq!(glass.len(), 2 * rounds, "{} values", glass.len());
    assert!(
        out.len() >= 4 * rounds - 4,
        "{} command-out values",
        out.len()
    );
    // 7 ms, plus the command out (well under 2 ms on a free command thread).
    assert!(glass.min() >= 7 * MS, "min {} ns", glass.min());
    assert!(
        glass.value_at_quantile(0.5) < 9 * MS,
        "p50 {} ns",
        glass.value_at_quantile(0.5)
    );
    pair.hold();
}

/// The scheduling policy and priority of each of this process's threads named `name`.
fn policies_of(name: &str) -> Vec<(i32, i32)> {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for t in dir.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        let tid = t.file_name().to_str().and_then(|s| s.parse::<i32>().ok());
        let (true, Some(tid)) = (comm.trim() == name, tid) else {
            continue;
        };
        // SAFETY: plain queries of another thread of this process; `p` is a valid out struct.
        let policy = unsafe { libc::sched_getscheduler(tid) };
        let mut p = libc::sched_param { sched_priority: 0 };
        unsafe { libc::sched_getparam(tid, &mut p) };
        out.push((policy, p.sched_priority));
    }
    out
}

/// Whether this process may put a thread in `SCHED_FIFO` (tried on a throwaway thread).
fn may_use_fifo() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: changes only this throwaway thread's policy.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

#[test]
fn the_command_thread_runs_in_sched_fifo_at_its_priority_where_allowed() {
    if std::env::var_os("UNIBIDEX_NO_RT").is_some() {
        return;
    }
    let (left, right) = (emu(23), emu(24));
    let opts = XarmOptions {
        command_priority: Some(44),
        ..XarmOptions::default()
    };
    let pair = XarmPair::connect(endpoint(&left), endpoint(&right), &opts).expect("connect");
    assert!(pair.wait_online(Duration::from_secs(2)));
    // The thread raises itself as it starts. (Other tests' drivers, with the default priority,
    // may run in this process too.)
    let fifo44 = (libc::SCHED_FIFO, 44);
    let deadline = std::time::Instant::now() + Duration::from_secs(2);
    let mut seen = policies_of("xarm-left-cmd");
    while !seen.contains(&fifo44) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
        seen = policies_of("xarm-left-cmd");
    }
    assert!(!seen.is_empty(), "the command thread exists");
    if may_use_fifo() {
        assert!(seen.contains(&fifo44), "{seen:?}");
    } else {
        assert!(
            seen.iter().all(|&(p, _)| p == libc::SCHED_OTHER),
            "without the right it stays normal: {seen:?}"
        );
    }
    drop(pair);
    let bad = XarmOptions {
        command_priority: Some(0),
        ..XarmOptions::default()
    };
    assert!(bad.validate().is_err());
}
