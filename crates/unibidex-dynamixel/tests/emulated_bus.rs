//! The bus driver against the emulated servos: every instruction, errors, faults, timing.

use std::time::{Duration, Instant};
use unibidex_dynamixel::calib::{self, ALL_IDS};
use unibidex_dynamixel::control_table as ct;
use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, EmulatedTransport, Faults, Motion};
use unibidex_dynamixel::leader::{calibrate_emulated, read_raw_pose};
use unibidex_dynamixel::packet::ErrorKind;
use unibidex_dynamixel::{Bus, DxlError, Transport};

fn hold() -> Motion {
    Motion::Hold {
        q: calib::CALIB_POSE,
        gripper: 0.0,
    }
}

fn bus(baud: u32, realtime: bool) -> Bus<EmulatedTransport> {
    let emu = BusEmulator::gello(&ArmBuild::gello_xarm7(1), baud, 0, hold());
    Bus::new(EmulatedTransport::new(emu, realtime, "emu"))
}

#[test]
fn ping_read_write_and_errors() {
    let mut b = bus(1_000_000, false);
    let p = b.ping(1).expect("servo 1 answers");
    assert_eq!((p.model, p.firmware), (1200, 46));
    assert_eq!(b.read_u16(8, ct::MODEL_NUMBER).expect("reads"), 1200);
    let found = b.broadcast_ping(Duration::from_millis(20)).expect("pings");
    assert_eq!(
        found.iter().map(|p| p.id).collect::<Vec<_>>(),
        ALL_IDS.to_vec()
    );
    // Write, read back.
    b.write_u8(3, ct::LED, 1).expect("writes");
    assert_eq!(b.read_u8(3, ct::LED).expect("reads"), 1);
    // A read-only field is an access error.
    match b.write_u16(3, ct::PRESENT_CURRENT, 5) {
        Err(DxlError::Servo { id: 3, error, .. }) => {
            assert_eq!(error.kind(), Some(ErrorKind::Access))
        }
        other => panic!("expected an access error, got {other:?}"),
    }
    // EEPROM while torque is on is an access error; an invalid mode is a range error.
    b.write_u8(2, ct::OPERATING_MODE, 2)
        .expect_err("mode 2 does not exist");
    b.write_u8(2, ct::TORQUE_ENABLE, 1).expect("torque on");
    assert!(matches!(
        b.write_u8(2, ct::OPERATING_MODE, 0),
        Err(DxlError::Servo { id: 2, .. })
    ));
    b.write_u8(2, ct::TORQUE_ENABLE, 0).expect("torque off");
    b.write_u8(2, ct::OPERATING_MODE, 0).expect("current mode");
    // Changing mode resets Goal Current to the Current Limit.
    assert_eq!(b.read_u16(2, ct::GOAL_CURRENT).expect("reads"), 1750);
    // Goal current beyond the limit is a data-limit error.
    assert!(
        b.write(2, ct::GOAL_CURRENT, &2000i16.to_le_bytes())
            .is_err()
    );
    // A value that needs stuffing (bytes FF FF FD FF) survives the round trip.
    b.write_i32(4, ct::HOMING_OFFSET, -131_073)
        .expect("stuffed write");
    assert_eq!(b.read_i32(4, ct::HOMING_OFFSET).expect("reads"), -131_073);
    // Homing Offset's range is ±1 044 479.
    assert!(b.write_i32(4, ct::HOMING_OFFSET, 0x00FD_FFFF).is_err());
    b.write_i32(4, ct::HOMING_OFFSET, 0).expect("zero offset");
    b.reboot(5).expect("reboots");
}

#[test]
fn sync_fast_and_bulk_read_agree_with_single_reads() {
    let mut b = bus(4_000_000, false);
    let mut sync = [0u8; 32];
    b.sync_read(ct::PRESENT_POSITION, 4, &ALL_IDS, &mut sync)
        .expect("sync read");
    let mut fast = [0u8; 32];
    b.fast_sync_read(ct::PRESENT_POSITION, 4, &ALL_IDS, &mut fast)
        .expect("fast sync read");
    assert_eq!(sync, fast);
    for (k, id) in ALL_IDS.iter().enumerate() {
        let single = b.read_i32(*id, ct::PRESENT_POSITION).expect("reads");
        let s = i32::from_le_bytes(sync[4 * k..4 * k + 4].try_into().expect("4 bytes"));
        assert_eq!(single, s, "servo {id}");
        assert!(
            (0..4096).contains(&s),
            "after power-up positions lie in one turn"
        );
    }
    let mut bulk = [0u8; 10];
    b.bulk_read(
        &[
            (1, ct::PRESENT_POSITION, 4),
            (2, ct::MODEL_NUMBER, 2),
            (3, ct::PRESENT_VELOCITY, 4),
        ],
        &mut bulk,
    )
    .expect("bulk read");
    assert_eq!(&bulk[..4], &sync[..4]);
    assert_eq!(u16::from_le_bytes([bulk[4], bulk[5]]), 1200);
    // Sync write of goal currents lands in every servo.
    b.set_torque(&ALL_IDS, false).expect("torque off");
    for id in ALL_IDS {
        b.write_u8(id, ct::OPERATING_MODE, 0).expect("mode 0");
    }
    let cur: Vec<u8> = [50i16, -50, 100, -100, 200, 0, 300, 0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    b.sync_write(ct::GOAL_CURRENT, 2, &ALL_IDS, &cur)
        .expect("sync write");
    assert_eq!(b.read_u16(4, ct::GOAL_CURRENT).expect("reads") as i16, -100);
}

#[test]
fn silent_servo_is_named_and_crc_errors_are_retried() {
    let mut b = bus(4_000_000, true);
    let h = b.transport().handle();
    h.set_faults(Faults {
        silent: vec![5],
        ..Faults::default()
    });
    let mut out = [0u8; 64];
    let e = b
        .sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
        .expect_err("servo 5 is silent");
    let msg = e.to_string();
    assert!(msg.contains("servo 5 did not answer SyncRead"), "{msg}");
    assert!(matches!(
        e,
        DxlError::NoAnswer {
            id: 5,
            attempts: 3,
            ..
        }
    ));
    // Corrupted replies: half of them; retries get through most of the time and never return
    // wrong data.
    h.set_faults(Faults {
        crc_error_rate: 0.3,
        drop_rate: 0.1,
        ..Faults::default()
    });
    let mut ok = 0;
    let mut reference = [0u8; 32];
    for _ in 0..50 {
        if b.read(1, ct::MODEL_NUMBER, &mut reference[..2]).is_ok() {
            assert_eq!(u16::from_le_bytes([reference[0], reference[1]]), 1200);
            ok += 1;
        }
    }
    assert!(ok > 35, "only {ok}/50 reads succeeded with retries");
    assert!(b.stats().failed_attempts > 0);
}

#[test]
fn bus_timing_follows_the_baud_rate() {
    // 57600 baud: a Sync Read of 8 × 8 bytes is 22 + 8·19 = 174 bytes = 30.2 ms on the wire.
    let mut slow = bus(57_600, true);
    let mut out = [0u8; 64];
    let t = Instant::now();
    slow.sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
        .expect("reads");
    let dt = t.elapsed().as_secs_f64();
    assert!((0.029..0.080).contains(&dt), "{dt}");
    // 4 Mbps with Return Delay Time 0: 0.435 ms.
    let mut fast = bus(4_000_000, true);
    let t = Instant::now();
    for _ in 0..100 {
        fast.sync_read(ct::PRESENT_VELOCITY, 8, &ALL_IDS, &mut out)
            .expect("reads");
    }
    let per = t.elapsed().as_secs_f64() / 100.0;
    assert!(per > 0.000_43 && per < 0.004, "{per}");
}

#[test]
fn wrong_baud_gets_no_answer() {
    let mut b = bus(1_000_000, false);
    b.transport_mut().set_baud(57_600).expect("sets");
    assert!(matches!(b.ping(1), Err(DxlError::NoAnswer { id: 1, .. })));
    b.transport_mut().set_baud(1_000_000).expect("sets");
    b.ping(1).expect("answers at its own baud");
}

#[test]
fn calibration_on_the_emulator_recovers_the_build_and_survives_a_power_cycle() {
    let build = ArmBuild::gello_xarm7(3);
    let emu = BusEmulator::gello(&build, 1_000_000, 0, hold());
    let t = EmulatedTransport::new(emu, false, "emu");
    let h = t.handle();
    let mut b = Bus::new(t);
    let cal = calibrate_emulated(&mut b, &h).expect("calibrates");
    for j in 0..7 {
        assert_eq!(cal.signs[j], build.mountings[j].sign, "joint {j}");
        let d = calib::wrap_pi(cal.offsets()[j] - build.mountings[j].offset);
        assert!(d.abs() < 3f64.to_radians(), "joint {j}: {d}");
    }
    // Joint 7 reads 359° in the calibration pose.
    h.set_motion(hold());
    let raw = read_raw_pose(&mut b).expect("reads");
    assert!(
        (raw.joints[6].to_degrees() - 359.0).abs() < 0.2,
        "{}",
        raw.joints[6].to_degrees()
    );
    // Move joint 7 to +3°, power-cycle: it now reads ~2°, and still maps to +3°.
    let mut q = calib::CALIB_POSE;
    q[6] = 3f64.to_radians();
    h.set_motion(Motion::Hold { q, gripper: 0.0 });
    h.power_cycle();
    let raw = read_raw_pose(&mut b).expect("reads");
    assert!(raw.joints[6].to_degrees() < 5.0);
    let mut map = calib::JointMap::new(&cal);
    let mapped = map.map(&raw.joints);
    for j in 0..7 {
        assert!(
            (mapped[j] - q[j]).abs() < 3f64.to_radians(),
            "joint {j}: {} vs {}",
            mapped[j],
            q[j]
        );
    }
    // The check pose passes; the calibration pose does not.
    h.set_motion(Motion::Hold {
        q: calib::CHECK_POSE,
        gripper: 1.0,
    });
    let raw = read_raw_pose(&mut b).expect("reads");
    let mut map = calib::JointMap::new(&cal);
    cal.check(&map.map(&raw.joints), cal.gripper(raw.gripper))
        .expect("check pose matches");
    h.set_motion(hold());
    let raw = read_raw_pose(&mut b).expect("reads");
    let mut map = calib::JointMap::new(&cal);
    let e = cal
        .check(&map.map(&raw.joints), cal.gripper(raw.gripper))
        .expect_err("wrong pose");
    assert!(e.to_string().contains("check pose"), "{e}");
}

#[test]
fn xm430_joints_have_their_own_table_and_current_units() {
    let mut build = ArmBuild::gello_xarm7(1);
    build.joint_model = ct::XM430_W350;
    let emu = BusEmulator::gello(&build, 4_000_000, 0, hold());
    let mut b = Bus::new(EmulatedTransport::new(emu, false, "emu"));
    assert_eq!(b.ping(1).expect("answers").model, 1020);
    assert_eq!(b.ping(8).expect("answers").model, 1200);
    assert_eq!(b.read_u16(1, ct::CURRENT_LIMIT).expect("reads"), 1193);
    assert_eq!(
        b.read_u16(1, ct::PRESENT_INPUT_VOLTAGE).expect("reads"),
        120
    );
    // 4.5 Mbps (index 7) is valid on XM430 only.
    b.write_u8(1, ct::BAUD, 7).expect("XM430 takes 4.5M");
    assert!(b.write_u8(8, ct::BAUD, 7).is_err());
}
