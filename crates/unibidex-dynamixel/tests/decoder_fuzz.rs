//! Decoders never panic, whatever the bytes.

use proptest::prelude::*;
use unibidex_dynamixel::packet::{self, Scan};

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn scan_and_decode_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut scratch = Vec::new();
        let mut rest: &[u8] = &bytes;
        loop {
            match packet::scan(rest) {
                Scan::Incomplete => break,
                Scan::Skip(n) => { prop_assert!(n > 0 && n <= rest.len()); rest = &rest[n..]; }
                Scan::Packet { len, .. } => {
                    prop_assert!(len <= rest.len());
                    let _ = packet::decode(&rest[..len], &mut scratch);
                    let _ = packet::decode_status(&rest[..len], &mut scratch);
                    for k in 0..10 { let _ = packet::fast_sync_entry(&rest[..len], 4, k); }
                    rest = &rest[len..];
                }
            }
        }
        let _ = packet::decode(&bytes, &mut scratch);
        let _ = packet::decode_status(&bytes, &mut scratch);
    }

    #[test]
    fn header_prefixed_noise_never_panics(tail in proptest::collection::vec(any::<u8>(), 0..64)) {
        let mut bytes = packet::HEADER.to_vec();
        bytes.extend_from_slice(&tail);
        let mut scratch = Vec::new();
        let _ = packet::scan(&bytes);
        let _ = packet::decode_status(&bytes, &mut scratch);
    }

    #[test]
    fn encode_then_decode_round_trips(id in 0u8..=252, params in proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFDu8), Just(0u8), any::<u8>()], 5..80)) {
        // (The C++ SDK does not stuff packets with fewer than 5 parameters; every instruction that
        // carries data starts with a 2-byte address below 0x300, so those never hold FF FF FD.)
        let mut out = Vec::new();
        packet::encode(&mut out, id, 0x03, &params).expect("fits");
        let mut scratch = Vec::new();
        let d = packet::decode(&out, &mut scratch).expect("own packets decode");
        prop_assert_eq!(d.id, id);
        prop_assert_eq!(d.params, &params[..]);
    }
}

mod emulator_input {
    use proptest::prelude::*;
    use unibidex_dynamixel::emulator::{ArmBuild, BusEmulator, Motion, Reply};
    use unibidex_dynamixel::packet;

    fn emu() -> BusEmulator {
        BusEmulator::gello(
            &ArmBuild::gello_xarm7(1),
            1_000_000,
            0,
            Motion::Script { seed: 1 },
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

        /// Arbitrary bytes from the host never panic the emulated servos.
        #[test]
        fn arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let mut e = emu();
            let mut out: Vec<Reply> = Vec::new();
            e.feed(&bytes, &mut out);
        }

        /// Well-formed packets with arbitrary instructions and parameters never panic either, and
        /// every reply the servos send is a valid packet.
        #[test]
        fn arbitrary_instructions(
            id in prop_oneof![Just(0xFEu8), 0u8..=9],
            code in prop_oneof![Just(0x01u8), Just(0x02), Just(0x03), Just(0x08), Just(0x82), Just(0x83), Just(0x8A), Just(0x92), Just(0x93), any::<u8>()],
            params in proptest::collection::vec(any::<u8>(), 0..64),
        ) {
            let mut e = emu();
            let mut pkt = Vec::new();
            packet::encode(&mut pkt, id, code, &params).expect("fits");
            let mut out: Vec<Reply> = Vec::new();
            e.feed(&pkt, &mut out);
            let mut scratch = Vec::new();
            for r in &out {
                if code == 0x8A {
                    let ok = matches!(packet::scan(&r.bytes), packet::Scan::Packet { crc_ok: true, .. });
                    prop_assert!(ok, "fast sync reply is not a valid packet");
                } else {
                    let ok = packet::decode_status(&r.bytes, &mut scratch).is_ok();
                    prop_assert!(ok, "reply is not a valid status packet");
                }
            }
        }
    }
}
