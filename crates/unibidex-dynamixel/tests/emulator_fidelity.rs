//! The emulated servos do what the real ones do (ROBOTIS e-Manual): indirect addressing, Fast
//! Sync Read and Fast Bulk Read, Factory Reset with its options, Clear Multi-turn, Reg Write and
//! Action, position moves timed by the profile, and refusals with the real status errors.

use unibidex_dynamixel::control_table::{self as ct, XL330_M288, XM430_W350};
use unibidex_dynamixel::emulator::{ArmBuild, ArmFrame, BusEmulator, EmulatedServo, Motion, Shaft};
use unibidex_dynamixel::packet::{self, BROADCAST_ID, Instruction, Scan};

fn hold() -> Motion {
    Motion::Hold {
        q: [0.0; 7],
        gripper: 0.0,
    }
}

fn emulator() -> BusEmulator {
    BusEmulator::gello(&ArmBuild::gello_xarm7(3), 1_000_000, 0, hold())
}

/// Sends one instruction; returns every reply packet (ID, error byte, data).
fn txrx(emu: &mut BusEmulator, id: u8, inst: Instruction, params: &[u8]) -> Vec<Vec<u8>> {
    let mut pkt = Vec::new();
    packet::encode_instruction(&mut pkt, id, inst, params).expect("encodes");
    let mut out = Vec::new();
    emu.feed(&pkt, &mut out);
    out.into_iter().map(|r| r.bytes).collect()
}

fn status(bytes: &[u8]) -> (u8, u8, Vec<u8>) {
    let mut scratch = Vec::new();
    let s = packet::decode_status(bytes, &mut scratch).expect("a status packet");
    (s.id, s.error.0, s.data.to_vec())
}

fn one(emu: &mut BusEmulator, id: u8, inst: Instruction, params: &[u8]) -> (u8, u8, Vec<u8>) {
    let r = txrx(emu, id, inst, params);
    assert_eq!(r.len(), 1, "one reply to {inst:?}");
    status(&r[0])
}

fn write(emu: &mut BusEmulator, id: u8, addr: u16, data: &[u8]) -> u8 {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend_from_slice(data);
    one(emu, id, Instruction::Write, &p).1
}

fn read(emu: &mut BusEmulator, id: u8, addr: u16, len: u16) -> Result<Vec<u8>, u8> {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend_from_slice(&len.to_le_bytes());
    let (_, e, d) = one(emu, id, Instruction::Read, &p);
    if e == 0 { Ok(d) } else { Err(e) }
}

fn read_i32(emu: &mut BusEmulator, id: u8, addr: u16) -> i32 {
    let d = read(emu, id, addr, 4).expect("reads");
    i32::from_le_bytes([d[0], d[1], d[2], d[3]])
}

#[test]
fn indirect_data_mirrors_its_targets_on_the_models_addresses() {
    let mut emu = emulator();
    // XL330-M288: Indirect Address 1 at 168, Indirect Data 1 at 208 (20 entries).
    let (ia, id0) = (168u16, 208u16);
    for (k, target) in [116u16, 117, 118, 119, 65].iter().enumerate() {
        assert_eq!(
            write(&mut emu, 1, ia + 2 * k as u16, &target.to_le_bytes()),
            0
        );
    }
    for (k, target) in [132u16, 133, 134, 135, 122].iter().enumerate() {
        assert_eq!(
            write(&mut emu, 1, ia + 10 + 2 * k as u16, &target.to_le_bytes()),
            0
        );
    }
    assert_eq!(write(&mut emu, 1, ct::TORQUE_ENABLE, &[1]), 0);
    // Writing Indirect Data 1–5 writes Goal Position and LED.
    let mut d = 3000i32.to_le_bytes().to_vec();
    d.push(1);
    assert_eq!(write(&mut emu, 1, id0, &d), 0);
    assert_eq!(read_i32(&mut emu, 1, ct::GOAL_POSITION), 3000);
    assert_eq!(read(&mut emu, 1, ct::LED, 1), Ok(vec![1]));
    // Indirect Data 6–10 read Present Position and Moving, the same bytes as a direct read.
    let ind = read(&mut emu, 1, id0 + 5, 5).expect("reads");
    let direct_pos = read(&mut emu, 1, ct::PRESENT_POSITION, 4).expect("reads");
    assert_eq!(&ind[..4], &direct_pos[..]);
    // Through the indirection a read-only target stays read-only.
    assert_eq!(write(&mut emu, 1, id0 + 5, &[0, 0, 0, 0]), 7);
    // An Indirect Address outside 64..=227 is out of range; the XL330 has no address 228.
    assert_eq!(write(&mut emu, 1, ia, &10u16.to_le_bytes()), 4);
    assert_eq!(write(&mut emu, 1, ia, &228u16.to_le_bytes()), 4);
    assert_eq!(read(&mut emu, 1, 224, 5), Err(7));
    assert_eq!(write(&mut emu, 1, 224, &[0; 5]), 7);
}

#[test]
fn xm430_has_56_indirect_entries_from_224_and_634() {
    let mut s = EmulatedServo::new(
        XM430_W350,
        1,
        3,
        Shaft::Gripper {
            open_deg: 10.0,
            closed_deg: 20.0,
        },
    );
    s.refresh(0.0, &ArmFrame::default());
    // Defaults: each Indirect Address names its own data byte.
    assert_eq!(s.read(168, 2).expect("reads"), 224u16.to_le_bytes());
    assert_eq!(s.read(578, 2).expect("reads"), 634u16.to_le_bytes());
    assert_eq!(s.write(578, &132u16.to_le_bytes()).0, 0);
    assert_eq!(s.write(580, &133u16.to_le_bytes()).0, 0);
    let pos = s.read(132, 2).expect("reads");
    assert_eq!(s.read(634, 2).expect("reads"), pos);
    assert!(s.read(661, 1).is_ok());
    assert_eq!(s.read(662, 1), Err(packet::StatusError(7)));
}

#[test]
fn fast_sync_and_fast_bulk_read_answer_in_one_packet() {
    let mut emu = emulator();
    for id in 1..=3u8 {
        assert_eq!(write(&mut emu, id, ct::LED, &[id % 2]), 0);
    }
    let mut want = Vec::new();
    for id in 1..=3u8 {
        want.push(read(&mut emu, id, ct::PRESENT_POSITION, 4).expect("reads"));
    }
    // Fast Sync Read of Present Position, IDs 1–3.
    let mut p = Vec::new();
    packet::params::sync_read(&mut p, ct::PRESENT_POSITION, 4, &[1, 2, 3]);
    let r = txrx(&mut emu, BROADCAST_ID, Instruction::FastSyncRead, &p);
    assert_eq!(r.len(), 1);
    let pkt = &r[0];
    assert!(matches!(
        packet::scan(pkt),
        Scan::Packet { crc_ok: true, .. }
    ));
    assert_eq!(pkt[4], BROADCAST_ID);
    assert_eq!(pkt.len(), packet::fast_sync_reply_len(3, 4));
    for (k, w) in want.iter().enumerate() {
        let e = packet::fast_sync_entry(pkt, 4, k).expect("entry");
        assert_eq!((e.id, e.error.0), (k as u8 + 1, 0));
        assert_eq!(e.data, &w[..]);
    }
    // Fast Bulk Read: ID 1 Present Position (4 bytes), ID 2 LED (1 byte), ID 3 ID (1 byte).
    let mut p = Vec::new();
    packet::params::bulk_read(&mut p, &[(1, 132, 4), (2, 65, 1), (3, 7, 1)]);
    let r = txrx(&mut emu, BROADCAST_ID, Instruction::FastBulkRead, &p);
    assert_eq!(r.len(), 1);
    let pkt = &r[0];
    assert!(matches!(
        packet::scan(pkt),
        Scan::Packet { crc_ok: true, .. }
    ));
    assert_eq!(pkt.len(), 8 + (4 + 4) + (1 + 4) + (1 + 4));
    assert_eq!(&pkt[8..10], &[0, 1]);
    assert_eq!(&pkt[10..14], &want[0][..]);
    assert_eq!(&pkt[16..19], &[0, 2, 0]);
    assert_eq!(&pkt[21..24], &[0, 3, 3]);
}

#[test]
fn factory_reset_options_keep_or_reset_id_and_baud() {
    // 0x02: everything but ID and baud.
    let mut emu = emulator();
    assert_eq!(write(&mut emu, 4, ct::LED, &[1]), 0);
    assert_eq!(write(&mut emu, 4, ct::RETURN_DELAY, &[0]), 0);
    let (id, e, _) = one(&mut emu, 4, Instruction::FactoryReset, &[0x02]);
    assert_eq!((id, e), (4, 0));
    assert_eq!(read(&mut emu, 4, ct::RETURN_DELAY, 1), Ok(vec![250]));
    assert_eq!(read(&mut emu, 4, ct::LED, 1), Ok(vec![0]));
    // 0x01: the ID stays, the baud rate goes back to 57 600.
    let (id, e, _) = one(&mut emu, 4, Instruction::FactoryReset, &[0x01]);
    assert_eq!((id, e), (4, 0));
    assert!(txrx(&mut emu, 4, Instruction::Ping, &[]).is_empty());
    emu.set_line_baud(57_600);
    assert_eq!(read(&mut emu, 4, ct::BAUD, 1), Ok(vec![1]));
    // 0xFF: ID 1 as well (the answer still comes from ID 4).
    let (id, e, _) = one(&mut emu, 4, Instruction::FactoryReset, &[0xFF]);
    assert_eq!((id, e), (4, 0));
    assert!(txrx(&mut emu, 4, Instruction::Ping, &[]).is_empty());
    assert_eq!(emu.servos()[3].id(), 1);
    // An unknown option is a Data Range Error and changes nothing.
    emu.set_line_baud(1_000_000);
    let (_, e, _) = one(&mut emu, 5, Instruction::FactoryReset, &[0x07]);
    assert_eq!(e, 4);
    assert_eq!(emu.servos()[4].id(), 5);
    // A broadcast Reset All is not executed.
    assert!(txrx(&mut emu, BROADCAST_ID, Instruction::FactoryReset, &[0xFF]).is_empty());
    assert_eq!(emu.servos()[5].id(), 6);
}

#[test]
fn clear_multi_turn_brings_the_position_within_one_turn() {
    let mut emu = emulator();
    let clear = [0x01, 0x44, 0x58, 0x4C, 0x22];
    assert_eq!(write(&mut emu, 2, ct::OPERATING_MODE, &[4]), 0);
    assert_eq!(write(&mut emu, 2, ct::TORQUE_ENABLE, &[1]), 0);
    let start = read_i32(&mut emu, 2, ct::PRESENT_POSITION);
    // Ask for three turns and a bit further; while it moves, Clear is a Result Fail.
    let goal = start + 3 * 4096 + 1000;
    assert_eq!(
        write(&mut emu, 2, ct::GOAL_POSITION, &goal.to_le_bytes()),
        0
    );
    std::thread::sleep(std::time::Duration::from_millis(100));
    assert_eq!(one(&mut emu, 2, Instruction::Clear, &clear).1, 1);
    // Wait for the move (3.2 turns at 101.9 rpm ≈ 1.9 s).
    let t0 = std::time::Instant::now();
    while read(&mut emu, 2, ct::MOVING, 1) != Ok(vec![0]) {
        assert!(t0.elapsed().as_secs_f64() < 5.0, "the move ends");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let before = read_i32(&mut emu, 2, ct::PRESENT_POSITION);
    assert!((before - goal).abs() <= 2, "{before} vs {goal}");
    assert_eq!(one(&mut emu, 2, Instruction::Clear, &clear).1, 0);
    let after = read_i32(&mut emu, 2, ct::PRESENT_POSITION);
    assert!((0..4096).contains(&after), "{after}");
    assert_eq!(after, before.rem_euclid(4096));
    // The shaft does not move afterwards: the goal moved by the same turns.
    std::thread::sleep(std::time::Duration::from_millis(100));
    assert_eq!(read_i32(&mut emu, 2, ct::PRESENT_POSITION), after);
    // A Clear option these models do not have is an Instruction Error.
    assert_eq!(
        one(
            &mut emu,
            2,
            Instruction::Clear,
            &[0x02, 0x44, 0x58, 0x4C, 0x22]
        )
        .1,
        2
    );
}

#[test]
fn reg_write_waits_for_action_and_unknown_instructions_are_refused() {
    let mut emu = emulator();
    let mut p = ct::LED.to_le_bytes().to_vec();
    p.push(1);
    assert_eq!(one(&mut emu, 3, Instruction::RegWrite, &p).1, 0);
    assert_eq!(read(&mut emu, 3, ct::LED, 1), Ok(vec![0]));
    assert_eq!(
        read(&mut emu, 3, ct::REGISTERED_INSTRUCTION, 1),
        Ok(vec![1])
    );
    assert_eq!(one(&mut emu, 3, Instruction::Action, &[]).1, 0);
    assert_eq!(read(&mut emu, 3, ct::LED, 1), Ok(vec![1]));
    assert_eq!(
        read(&mut emu, 3, ct::REGISTERED_INSTRUCTION, 1),
        Ok(vec![0])
    );
    // Action without a Reg Write: Instruction Error.
    assert_eq!(one(&mut emu, 3, Instruction::Action, &[]).1, 2);
    // Control Table Backup (0x20) is not emulated: Instruction Error, not success.
    let mut pkt = Vec::new();
    packet::encode(&mut pkt, 3, 0x20, &[0x01, 0x43, 0x54, 0x52, 0x4C]).expect("encodes");
    let mut out = Vec::new();
    emu.feed(&pkt, &mut out);
    assert_eq!(out.len(), 1);
    assert_eq!(status(&out[0].bytes).1, 2);
}

/// Moves a lone servo in position mode from 0 to `goal` and returns the time it takes to come
/// within 20 ticks (the vendor examples' threshold), simulated in 1 ms steps.
fn move_time(
    model: unibidex_dynamixel::control_table::ServoModel,
    setup: &[(u16, i32)],
    goal: i32,
) -> f64 {
    let mut s = EmulatedServo::new(
        model,
        1,
        1,
        Shaft::Joint(
            0,
            unibidex_dynamixel::emulator::Mounting {
                sign: 1.0,
                offset: 0.0,
            },
        ),
    );
    let f = ArmFrame::default();
    s.refresh(0.0, &f);
    for &(a, v) in setup {
        let w = if a == ct::DRIVE_MODE {
            s.write(a, &[v as u8])
        } else {
            s.write(a, &v.to_le_bytes())
        };
        assert_eq!(w.0, 0, "write {a}");
    }
    assert_eq!(s.write(ct::GOAL_POSITION, &0i32.to_le_bytes()).0, 0);
    assert_eq!(s.write(ct::TORQUE_ENABLE, &[1]).0, 0);
    s.refresh(0.001, &f);
    assert_eq!(s.write(ct::GOAL_POSITION, &goal.to_le_bytes()).0, 0);
    let mut t = 0.0;
    loop {
        t += 0.001;
        s.refresh(0.001 + t, &f);
        let p = s.read(ct::PRESENT_POSITION, 4).expect("reads");
        let p = i32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        let v = s.read(ct::PRESENT_VELOCITY, 4).expect("reads");
        let v = i32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        let vlim = i32::try_from(model.velocity_limit).expect("fits");
        assert!(v.abs() <= vlim + 1, "speed {v} over the Velocity Limit");
        if (p - goal).abs() <= 20 {
            return t;
        }
        assert!(t < 60.0, "the move ends");
    }
}

#[test]
fn a_full_turn_takes_the_physical_time() {
    // XL330-M288 at the factory profile (0, 0): limited by the Velocity Limit 445 × 0.229 rpm
    // = 101.9 rpm, so 4095 ticks take about 0.6 s.
    let t = move_time(XL330_M288, &[], 4095);
    assert!((0.58..0.7).contains(&t), "XL330 full turn in {t:.3} s");
    // XM430-W350: no faster than its no-load speed, 46 rpm at 12 V: about 1.3 s.
    let t = move_time(XM430_W350, &[], 4095);
    assert!((1.28..1.4).contains(&t), "XM430 full turn in {t:.3} s");
    // Profile Velocity 100 (22.9 rpm) and Profile Acceleration 10 (2146 rpm/min²): the
    // trapezoid takes d/v + v/a = 2.62 s + 0.64 s to stop, less the 0.13 s of braking through
    // the last 20 ticks.
    let t = move_time(
        XL330_M288,
        &[(ct::PROFILE_ACCELERATION, 10), (ct::PROFILE_VELOCITY, 100)],
        4095,
    );
    assert!((3.05..3.2).contains(&t), "profiled turn in {t:.3} s");
    // A lower Velocity Limit caps the speed: 200 × 0.229 rpm → 4095 ticks in 1.34 s.
    let t = move_time(XL330_M288, &[(ct::VELOCITY_LIMIT, 200)], 4095);
    assert!((1.3..1.42).contains(&t), "limited turn in {t:.3} s");
    // Time-based profile (Drive Mode bit 2): Profile Velocity 1500 ms for the move.
    let t = move_time(
        XL330_M288,
        &[
            (ct::DRIVE_MODE, 4),
            (ct::PROFILE_ACCELERATION, 300),
            (ct::PROFILE_VELOCITY, 1500),
        ],
        2000,
    );
    assert!((1.4..1.55).contains(&t), "time-based move in {t:.3} s");
}

#[test]
fn velocity_and_pwm_modes_turn_the_shaft() {
    for (mode, addr, value, want_units) in [
        // Goal Velocity 100 × 0.229 rpm.
        (1u8, ct::GOAL_VELOCITY, 100i32, 100.0),
        // Goal PWM 442 of 885: half the no-load speed, 51.5 rpm = 225 units.
        (16, ct::GOAL_PWM, 442, 224.8),
    ] {
        let mut s = EmulatedServo::new(
            XL330_M288,
            1,
            1,
            Shaft::Gripper {
                open_deg: 0.0,
                closed_deg: 0.0,
            },
        );
        let f = ArmFrame::default();
        s.refresh(0.0, &f);
        assert_eq!(s.write(ct::OPERATING_MODE, &[mode]).0, 0);
        assert_eq!(s.write(ct::TORQUE_ENABLE, &[1]).0, 0);
        let w = if addr == ct::GOAL_PWM {
            s.write(addr, &(value as i16).to_le_bytes())
        } else {
            s.write(addr, &value.to_le_bytes())
        };
        assert_eq!(w.0, 0);
        s.refresh(0.5, &f);
        let p0 = s.read(ct::PRESENT_POSITION, 4).expect("reads");
        s.refresh(1.5, &f);
        let p1 = s.read(ct::PRESENT_POSITION, 4).expect("reads");
        let v = s.read(ct::PRESENT_VELOCITY, 4).expect("reads");
        let v = i32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        assert!((f64::from(v) - want_units).abs() <= 1.0, "mode {mode}: {v}");
        let moved = i32::from_le_bytes([p1[0], p1[1], p1[2], p1[3]])
            - i32::from_le_bytes([p0[0], p0[1], p0[2], p0[3]]);
        let want = ct::velocity_units_to_ticks_s(want_units);
        assert!(
            (f64::from(moved) - want).abs() < 0.01 * want,
            "mode {mode}: {moved}"
        );
    }
}
