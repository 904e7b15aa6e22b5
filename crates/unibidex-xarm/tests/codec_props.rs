//! Property tests: the decoders never panic on arbitrary bytes, and encode/decode round-trip.

use proptest::prelude::*;
use unibidex_xarm::codec::gripper;
use unibidex_xarm::codec::message::{Command, VersionInfo, decode_version};
use unibidex_xarm::codec::{
    ReportKind, decode_report, decode_request, decode_response, encode_request, frame_len,
    report_frame_len,
};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn decoders_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..900)) {
        let _ = frame_len(&bytes);
        let _ = report_frame_len(&bytes);
        if let Ok(f) = decode_request(&bytes) {
            let _ = Command::decode(f.reg, f.params);
        }
        if let Ok(r) = decode_response(&bytes) {
            let _ = gripper::decode_read_i32(r.data);
            if let Ok(s) = decode_version(r.data) {
                let _ = VersionInfo::parse(s);
            }
        }
        for kind in ReportKind::ALL {
            let _ = decode_report(kind, &bytes);
        }
    }

    #[test]
    fn report_decoders_never_panic_on_correctly_sized_garbage(
        seed in proptest::collection::vec(any::<u8>(), 804..=804),
    ) {
        for kind in ReportKind::ALL {
            let mut b = seed[..kind.size()].to_vec();
            b[0..4].copy_from_slice(&(kind.size() as u32).to_be_bytes());
            let _ = decode_report(kind, &b);
        }
    }

    #[test]
    fn any_command_register_params_decode_without_panic(
        reg in any::<u8>(),
        params in proptest::collection::vec(any::<u8>(), 0..80),
    ) {
        if let Ok(cmd) = Command::decode(reg, &params) {
            // Whatever decodes re-encodes to a prefix-compatible frame.
            let mut p = [0u8; 128];
            let n = cmd.encode_params(&mut p).unwrap();
            prop_assert_eq!(cmd.reg(), reg);
            let mut out = [0u8; 200];
            let m = encode_request(1, 3, reg, &p[..n], &mut out).unwrap();
            let f = decode_request(&out[..m]).unwrap();
            // Compare bytes, not values: NaN params must survive bit-exactly.
            let again = Command::decode(f.reg, f.params).unwrap();
            let mut p2 = [0u8; 128];
            let n2 = again.encode_params(&mut p2).unwrap();
            prop_assert_eq!(&p[..n], &p2[..n2]);
        }
    }

    #[test]
    fn servo_and_velocity_round_trip(q in proptest::array::uniform7(-7.0f32..7.0), d in 0.0f32..10.0) {
        for cmd in [
            Command::ServoJ { q, speed: 0.3, acc: 8.7, mvtime: 0.0 },
            Command::VcSetJointVelocity { dq: q, is_sync: false, duration: Some(d) },
        ] {
            let mut p = [0u8; 64];
            let n = cmd.encode_params(&mut p).unwrap();
            prop_assert_eq!(Command::decode(cmd.reg(), &p[..n]).unwrap(), cmd);
        }
    }
}
