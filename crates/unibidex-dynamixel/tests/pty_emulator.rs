//! The emulator on a pseudo-terminal, read through the serialport transport.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use unibidex_dynamixel::calib::{ALL_IDS, CHECK_POSE};
use unibidex_dynamixel::control_table as ct;
use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, EmulatedTransport, Motion, PtyPort};
use unibidex_dynamixel::serial::SerialTransport;
use unibidex_dynamixel::{Bus, DxlError, Transport};

fn emu() -> BusEmulator {
    BusEmulator::gello(
        &ArmBuild::gello_xarm7(5),
        1_000_000,
        0,
        Motion::Hold {
            q: CHECK_POSE,
            gripper: 1.0,
        },
    )
}

#[test]
fn serial_transport_reads_the_pty_emulator_like_the_in_process_one() {
    let pty = PtyPort::open().expect("pty");
    let path = pty.path().to_string();
    assert!(path.starts_with("/dev/"));
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let server = std::thread::spawn(move || pty.serve(emu(), s2));

    let mut bus = Bus::new(SerialTransport::open(&path, 1_000_000).expect("opens the pty"));
    let mut over_pty = [0u8; 32];
    bus.sync_read(ct::PRESENT_POSITION, 4, &ALL_IDS, &mut over_pty)
        .expect("sync read over the pty");
    let mut local = Bus::new(EmulatedTransport::new(emu(), false, "emu"));
    let mut in_process = [0u8; 32];
    local
        .sync_read(ct::PRESENT_POSITION, 4, &ALL_IDS, &mut in_process)
        .expect("sync read in process");
    assert_eq!(over_pty, in_process, "same build, same pose, same readings");
    assert_eq!(bus.ping(8).expect("pings").model, 1200);

    // The emulator sees the client's baud rate: at 57600 the 1 Mbps servos do not answer.
    bus.transport_mut().set_baud(57_600).expect("sets baud");
    assert!(matches!(bus.ping(1), Err(DxlError::NoAnswer { id: 1, .. })));
    bus.transport_mut().set_baud(1_000_000).expect("sets baud");
    bus.ping(1).expect("answers again");

    stop.store(true, Ordering::Relaxed);
    drop(bus);
    server
        .join()
        .expect("server thread")
        .expect("server ends cleanly");
}
