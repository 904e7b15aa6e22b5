//! Bus throughput against the emulator with real bus timing: one Sync Read of all 8 servos of a
//! GELLO arm at 4 Mbps (Return Delay Time 0), in-process and through a pty with the serial
//! transport (the path a real U2D2 takes, minus USB latency).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use unibidex_dynamixel::Bus;
use unibidex_dynamixel::calib::{ALL_IDS, CALIB_POSE};
use unibidex_dynamixel::control_table as ct;
use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, EmulatedTransport, Motion, PtyPort};
use unibidex_dynamixel::serial::SerialTransport;

fn main() {
    divan::main();
}

fn emulator(baud: u32) -> BusEmulator {
    BusEmulator::gello(
        &ArmBuild::gello_xarm7(1),
        baud,
        0,
        Motion::Hold {
            q: CALIB_POSE,
            gripper: 0.0,
        },
    )
}

/// GELLO's read: Sync Read @128 ×8 (velocity + position) of IDs 1..8, in-process emulator.
#[divan::bench(args = [1_000_000, 4_000_000])]
fn sync_read_8_servos_in_process(bencher: divan::Bencher, baud: u32) {
    let mut bus = Bus::new(EmulatedTransport::new(emulator(baud), true, "emu"));
    let mut out = [0u8; 64];
    bencher.bench_local(|| {
        bus.sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
            .expect("emulator answers");
        divan::black_box(&out);
    });
}

/// Fast Sync Read of the same fields (one combined reply).
#[divan::bench(args = [4_000_000])]
fn fast_sync_read_8_servos_in_process(bencher: divan::Bencher, baud: u32) {
    let mut bus = Bus::new(EmulatedTransport::new(emulator(baud), true, "emu"));
    let mut out = [0u8; 64];
    bencher.bench_local(|| {
        bus.fast_sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
            .expect("emulator answers");
        divan::black_box(&out);
    });
}

/// Sync Read @128 ×8 through `dxl-emulator`'s pty and the serialport transport.
#[divan::bench(args = [4_000_000])]
fn sync_read_8_servos_pty(bencher: divan::Bencher, baud: u32) {
    let pty = PtyPort::open().expect("pty");
    let path = pty.path().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let emu = emulator(baud);
    let server = std::thread::spawn(move || pty.serve(emu, s2));
    let t = SerialTransport::open(&path, baud).expect("opens the pty");
    let mut bus = Bus::new(t);
    let mut out = [0u8; 64];
    bencher.bench_local(|| {
        bus.sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
            .expect("emulator answers");
        divan::black_box(&out);
    });
    stop.store(true, Ordering::Relaxed);
    drop(bus);
    let _ = server.join();
}

/// Encoding a Sync Write of 8 goal currents (the haptic path's per-tick packet).
#[divan::bench]
fn encode_sync_write_goal_current(bencher: divan::Bencher) {
    let mut params = Vec::with_capacity(64);
    let mut out = Vec::with_capacity(64);
    let data = [
        0x32u8, 0, 0xce, 0xff, 0x64, 0, 0x9c, 0xff, 0xc8, 0, 0, 0, 0x2c, 1, 0, 0,
    ];
    bencher.bench_local(|| {
        unibidex_dynamixel::packet::params::sync_write(&mut params, 102, 2, &ALL_IDS, &data);
        unibidex_dynamixel::packet::encode_instruction(
            &mut out,
            0xFE,
            unibidex_dynamixel::packet::Instruction::SyncWrite,
            &params,
        )
        .expect("fits");
        divan::black_box(&out);
    });
}

/// Both emulated arms free-running (no pacing) on their own threads: time per fresh left-arm
/// sample seen by `poll` (its inverse is the per-arm read rate with two arms read concurrently).
#[divan::bench(sample_count = 50, sample_size = 20)]
fn leader_two_arms_fresh_sample_period(bencher: divan::Bencher) {
    use unibidex_core::{Nanos, Sample};
    use unibidex_dynamixel::{LeaderInput, LeaderOptions};
    use unibidex_hal::InputDevice;
    let mut li = LeaderInput::emulated_with(3, LeaderOptions::default()).expect("emulated leaders");
    let left = li.shared(unibidex_core::Arm::Left);
    let mut out = Sample::default();
    let mut last = left.reading().1;
    bencher.bench_local(|| {
        loop {
            let v = left.reading().1;
            if v != last {
                last = v;
                break;
            }
            std::thread::sleep(std::time::Duration::from_micros(20));
        }
        divan::black_box(li.poll(Nanos::ZERO, &mut out));
    });
}
