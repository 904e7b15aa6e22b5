//! Byte-exact checks against the exchanges captured from xarm-python-sdk 1.18.4
//! (`shared/reference/protocols.md` §1.3–1.5).

use unibidex_xarm::codec::gripper;
use unibidex_xarm::codec::message::{
    Command, SERVOJ_DEFAULT_ACC, SERVOJ_DEFAULT_SPEED, decode_err_warn, decode_f32s, decode_u8,
    decode_version,
};
use unibidex_xarm::codec::{
    CodecError, PROT_PRIVATE, PROT_PRIVATE_V3, Report, ReportKind, RichStatic, StatusByte,
    TidCounter, decode_report, decode_request, decode_response, encode_report, encode_request,
    encode_response, frame_len,
};

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| c.is_ascii_hexdigit()).collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn request(tid: u16, prot: u16, cmd: Command) -> Vec<u8> {
    let mut p = [0u8; 128];
    let n = cmd.encode_params(&mut p).unwrap();
    let mut out = [0u8; 256];
    let m = encode_request(tid, prot, cmd.reg(), &p[..n], &mut out).unwrap();
    // Round trip through the decoder too.
    let f = decode_request(&out[..m]).unwrap();
    assert_eq!((f.tid, f.prot, f.reg), (tid, prot, cmd.reg()));
    assert_eq!(Command::decode(f.reg, f.params).unwrap(), cmd);
    out[..m].to_vec()
}

#[test]
fn captured_requests_are_byte_exact() {
    let v3 = PROT_PRIVATE_V3;
    assert_eq!(
        request(1, PROT_PRIVATE, Command::GetVersion),
        hex("00 01 00 02 00 01 01")
    );
    assert_eq!(
        request(
            2,
            v3,
            Command::MotionEnable {
                servo_id: 8,
                enable: true
            }
        ),
        hex("00 02 00 03 00 03 0b 08 01")
    );
    assert_eq!(
        request(
            7,
            v3,
            Command::SetMode {
                mode: 1,
                detection: Some(0)
            }
        ),
        hex("00 07 00 03 00 03 13 01 00")
    );
    assert_eq!(
        request(0x0c, v3, Command::SetState(0)),
        hex("00 0c 00 03 00 02 0c 00")
    );
    assert_eq!(
        request(0x0e, v3, Command::CleanError),
        hex("00 0e 00 03 00 01 10")
    );
    assert_eq!(
        request(0x10, v3, Command::CleanWarn),
        hex("00 10 00 03 00 01 11")
    );
    assert_eq!(
        request(0x11, v3, Command::GetState),
        hex("00 11 00 03 00 01 0d")
    );
    assert_eq!(
        request(0x12, v3, Command::GetErrWarn),
        hex("00 12 00 03 00 01 0f")
    );
    assert_eq!(
        request(0x13, v3, Command::GetServoAngle { num: None }),
        hex("00 13 00 03 00 01 2a")
    );
    assert_eq!(
        request(0x15, v3, Command::GetServoAngle { num: Some(3) }),
        hex("00 15 00 03 00 02 2a 03")
    );
    assert_eq!(
        request(0x16, v3, Command::GetJointsTorque),
        hex("00 16 00 03 00 01 37")
    );
    assert_eq!(
        request(
            0x19,
            v3,
            Command::ServoJ {
                q: [0.1, 0.2, 0.3, 0.1, 0.5, 0.6, 0.7],
                speed: SERVOJ_DEFAULT_SPEED,
                acc: SERVOJ_DEFAULT_ACC,
                mvtime: 0.0
            }
        ),
        hex(
            "00 19 00 03 00 29 1d cdcccc3d cdcc4c3e 9a99993e cdcccc3d 0000003f 9a99193f 3333333f
             c2b8b23e 58a00b41 00000000"
        )
    );
    let dq = [0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.05];
    assert_eq!(
        request(
            0x1b,
            v3,
            Command::VcSetJointVelocity {
                dq,
                is_sync: true,
                duration: None
            }
        ),
        hex(
            "00 1b 00 03 00 1e 51 cdcccc3d cdccccbd cdcc4c3e cdcc4cbe 9a99993e 9a9999be cdcc4c3d 01"
        )
    );
    let with_duration = request(
        0x1c,
        v3,
        Command::VcSetJointVelocity {
            dq,
            is_sync: false,
            duration: Some(0.5),
        },
    );
    assert_eq!(&with_duration[4..7], &hex("00 22 51")[..]);
    assert_eq!(&with_duration[35..], &hex("00 0000003f")[..]);
    assert_eq!(
        request(0x17, v3, Command::SetReportTauOrI(1)),
        hex("00 17 00 03 00 02 46 01")
    );
    assert_eq!(
        request(0x2c, v3, Command::SetState(4)),
        hex("00 2c 00 03 00 02 0c 04")
    );
}

#[test]
fn captured_gripper_frames_are_byte_exact() {
    let v3 = PROT_PRIVATE_V3;
    assert_eq!(
        request(
            0x20,
            v3,
            Command::Rs485(gripper::write_u16(gripper::REG_ENABLE, 1).unwrap())
        ),
        hex("00 20 00 03 00 0b 7c 09 08 10 0100 0001 02 0001")
    );
    assert_eq!(
        request(
            0x21,
            v3,
            Command::Rs485(gripper::write_u16(gripper::REG_SPEED, 5000).unwrap())
        )[6..],
        hex("7c 09 08 10 0303 0001 02 1388")[..]
    );
    assert_eq!(
        request(
            0x27,
            v3,
            Command::Rs485(gripper::write_i32(gripper::REG_TARGET_POS, 500).unwrap())
        ),
        hex("00 27 00 03 00 0d 7c 09 08 10 0700 0002 04 000001f4")
    );
    assert_eq!(
        request(
            0x29,
            v3,
            Command::Rs485(gripper::read(gripper::REG_CURRENT_POS, 2).unwrap())
        ),
        hex("00 29 00 03 00 08 7c 09 08 03 0702 0002")
    );
    let reply = hex("00 29 00 03 00 0a 7c 00 09 08 03 04 000001a4");
    let r = decode_response(&reply).unwrap();
    assert_eq!(gripper::decode_read_i32(r.data), Ok(420));
}

#[test]
fn captured_replies_decode() {
    let mut v = hex("00 01 00 02 00 2a 01 00");
    v.extend_from_slice(b"7,3,XI1304000001,AC1304000001,v2.6.0");
    v.resize(6 + 0x2a, 0);
    let r = decode_response(&v).unwrap();
    assert_eq!(r.check(1, PROT_PRIVATE, 1), Ok(()));
    assert_eq!(
        decode_version(r.data),
        Ok("7,3,XI1304000001,AC1304000001,v2.6.0")
    );

    let r_bytes = hex(
        "00 13 00 03 00 1e 2a 00 cdcccc3d cdcc4cbe 9a99993e cdcccc3e 000000bf 9a99193f 333333bf",
    );
    let r = decode_response(&r_bytes).unwrap();
    assert_eq!(
        decode_f32s::<7>(r.data),
        Ok([0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7])
    );
    let r_bytes = hex(
        "00 16 00 03 00 1e 37 00 0000c03f 000010c0 00004040 000090c0 0000403f 000000be 0000803d",
    );
    let r = decode_response(&r_bytes).unwrap();
    assert_eq!(
        decode_f32s::<7>(r.data),
        Ok([1.5, -2.25, 3.0, -4.5, 0.75, -0.125, 0.0625])
    );
    let r_bytes = hex("00 11 00 03 00 03 0d 00 00");
    let r = decode_response(&r_bytes).unwrap();
    assert_eq!(decode_u8(r.data), Ok(0));
    let r_bytes = hex("00 12 00 03 00 04 0f 00 00 00");
    let r = decode_response(&r_bytes).unwrap();
    assert_eq!(decode_err_warn(r.data), Ok((0, 0)));
    // Short replies re-encode exactly.
    let mut out = [0u8; 16];
    let n = encode_response(2, PROT_PRIVATE_V3, 0x0b, StatusByte(0), &[], &mut out).unwrap();
    assert_eq!(&out[..n], &hex("00 02 00 03 00 02 0b 00")[..]);
}

#[test]
fn status_byte_semantics_match_the_sdk() {
    assert_eq!(StatusByte(0x00).sdk_code(), 0);
    assert_eq!(StatusByte(0x40).sdk_code(), 1);
    assert_eq!(StatusByte(0x20).sdk_code(), 2);
    assert_eq!(StatusByte(0x60).sdk_code(), 1);
    assert_eq!(StatusByte(0x10).sdk_code(), 0);
    assert!(StatusByte(0x10).not_ready());
    assert_eq!(StatusByte(0x08).sdk_code(), 10);
    assert_eq!(StatusByte(0x48).sdk_code(), 10);
}

#[test]
fn tid_wraps_like_the_sdk() {
    let mut t = TidCounter::starting_at(65534);
    assert_eq!(t.next_tid(), 65534);
    assert_eq!(t.next_tid(), 65535);
    assert_eq!(t.next_tid(), 1);
    assert_eq!(t.next_tid(), 2);
    assert_eq!(TidCounter::default().peek(), 1);
}

#[test]
fn reply_checks_and_truncation_give_typed_errors() {
    let r_bytes = hex("00 07 00 03 00 02 13 00");
    let r = decode_response(&r_bytes).unwrap();
    assert_eq!(
        r.check(8, 3, 0x13),
        Err(CodecError::TidMismatch {
            expected: 8,
            got: 7
        })
    );
    assert_eq!(
        r.check(7, 2, 0x13),
        Err(CodecError::ProtMismatch {
            expected: 2,
            got: 3
        })
    );
    assert_eq!(
        r.check(7, 3, 0x0c),
        Err(CodecError::RegMismatch {
            expected: 0x0c,
            got: 0x13
        })
    );
    assert!(matches!(
        decode_response(&hex("00 13 00 03 00 1e 2a 00 cdcc")),
        Err(CodecError::Truncated { need: 36, have: 10 })
    ));
    assert!(matches!(
        decode_response(&hex("00 13 00 03 00 01 2a")),
        Err(CodecError::BadLength { len: 1, min: 2 })
    ));
    let short_bytes = hex("00 13 00 03 00 04 2a 00 cdcc");
    let short = decode_response(&short_bytes).unwrap();
    assert!(matches!(
        decode_f32s::<7>(short.data),
        Err(CodecError::Truncated { .. })
    ));
    assert_eq!(frame_len(&hex("00 13 00 03 00")), Ok(None));
    // The heartbeat frame frames on LEN + 6 too.
    assert_eq!(frame_len(&hex("00 00 00 01 00 02 00 00")), Ok(Some(8)));
    assert!(matches!(
        Command::decode(0x1d, &[0u8; 12]),
        Err(CodecError::Truncated { .. })
    ));
    assert_eq!(
        Command::decode(0xee, &[]),
        Err(CodecError::UnknownRegister(0xee))
    );
}

const WORKED_30001: &str = "00000091 11 0003 | 00000000 000000bf 00000000 3333333f 00000000 9a99993f 666646c0 |
0080 4e43 00000000 0000f142 f90f4940 00000000 00000000 | cdcccc3d 000048c1 cdcc4c3e 0000c840 9a9999be 0000803f cdcc4c3d |
7f 7f 1f 00 | 00000000 00000000 00004842 000000000000000000000000 | 85eb513f 00000000 00000000 00004042 | 03 03 | 00000000 00000000 000080bf";

#[test]
fn report_30001_worked_example() {
    let b = hex(WORKED_30001);
    assert_eq!(b.len(), 145);
    let r = decode_report(ReportKind::Normal, &b).unwrap();
    assert_eq!((r.state, r.mode, r.cmdnum), (1, 1, 3));
    assert_eq!(r.q, [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, -3.1]);
    assert_eq!(r.tau, [0.1, -12.5, 0.2, 6.25, -0.3, 1.0, 0.05]);
    assert_eq!((r.brake_bits, r.enable_bits), (0x7f, 0x7f));
    assert_eq!(r.error_code, Some(31));
    assert_eq!(r.warn_code, Some(0));
    assert_eq!(r.tcp_offset[2], 50.0);
    assert_eq!((r.collision_sens, r.teach_sens), (3, 3));
}

#[test]
fn report_frames_round_trip_for_every_kind() {
    let r = Report {
        state: 1,
        mode: 4,
        cmdnum: 2,
        q: [0.1, -0.5, 0.2, 0.7, -0.1, 1.2, 0.3],
        dq: Some([0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07]),
        tau: [0.0, -7.39, 0.0, 4.298, 0.0, -0.968, 0.0],
        current: Some([0.1; 7]),
        tcp_pose: [206.0, 0.0, 120.5, 3.0, 0.0, 0.0],
        error_code: Some(23),
        warn_code: Some(12),
        brake_bits: 0x7f,
        enable_bits: 0x7f,
        collision_sens: 3,
        teach_sens: 3,
        temperatures: Some([30, 31, 32, 33, 34, 35, 36]),
        voltages: Some([48.0; 7]),
        timestamp_us: Some(123_456_789),
        reports_current: Some(false),
        ..Report::default()
    };
    let rich = RichStatic {
        device_type: 7,
        axis: 7,
        version: "v2.6.0",
        joint_max_speed: 3.0,
        joint_max_acc: 20.0,
        tcp_limits: [1000.0, 1.0, 50000.0, 0.1, 1000.0],
        joint_min: [20.0, 0.01, 0.0001],
        rot_limits: [2.3, 2.7],
        simulated: true,
    };
    for kind in ReportKind::ALL {
        let mut buf = [0u8; 1024];
        let n = encode_report(kind, &r, &rich, &mut buf).unwrap();
        assert_eq!(n, kind.size());
        let d = decode_report(kind, &buf[..n]).unwrap();
        assert_eq!(
            (d.state, d.mode, d.cmdnum, d.q, d.tau),
            (1, 4, 2, r.q, r.tau)
        );
        match kind {
            ReportKind::Realtime => {
                assert_eq!(d.dq, r.dq);
                assert_eq!(d.timestamp_us, r.timestamp_us);
                assert_eq!(d.error_code, None);
            }
            ReportKind::Normal => assert_eq!((d.error_code, d.warn_code), (Some(23), Some(12))),
            ReportKind::Rich => {
                assert_eq!(d.error_code, Some(23));
                assert_eq!(d.temperatures, r.temperatures);
                assert_eq!(d.current, r.current);
                assert_eq!(d.voltages, r.voltages);
            }
            ReportKind::Real => assert_eq!(d.error_code, None),
        }
        // Truncated and mislabelled frames are typed errors.
        assert!(matches!(
            decode_report(kind, &buf[..n - 1]),
            Err(CodecError::Truncated { .. })
        ));
        buf[3] ^= 1;
        assert!(matches!(
            decode_report(kind, &buf[..n]),
            Err(CodecError::BadReportSize { .. })
        ));
    }
}
