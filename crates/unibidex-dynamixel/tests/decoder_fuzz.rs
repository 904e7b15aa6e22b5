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
