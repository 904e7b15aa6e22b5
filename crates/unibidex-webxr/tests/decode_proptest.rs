//! The decoder against arbitrary bytes: never a panic, and whatever it accepts is a valid pose.

use proptest::prelude::*;
use unibidex_webxr::protocol::{FRAME_LEN, KIND_POSE, VERSION, decode_frame};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn arbitrary_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = decode_frame(&b);
    }

    #[test]
    fn accepted_frames_are_sane(mut b in proptest::collection::vec(any::<u8>(), FRAME_LEN..=FRAME_LEN),
                                floats in proptest::collection::vec(-2.0f32..2.0, 28)) {
        b[0] = KIND_POSE;
        b[1] = VERSION;
        b[8..16].copy_from_slice(&1.0f64.to_le_bytes());
        // Half the cases: plausible floats in every f32 slot, so that decoding often succeeds.
        if b[2] & 1 == 0 {
            for (k, f) in floats.iter().enumerate() {
                let hand = k / 14;
                let slot = k % 14;
                if slot < 11 {
                    let o = 16 + 48 * hand + 4 + 4 * slot;
                    b[o..o + 4].copy_from_slice(&f.to_le_bytes());
                }
            }
        }
        if let Ok(f) = decode_frame(&b) {
            for (_, h) in f.hands.iter() {
                if let Some(p) = h.pose {
                    prop_assert!(unibidex_core::pose_is_valid(&p));
                    prop_assert!(p.translation.vector.norm() < 40.0);
                    prop_assert!(h.present);
                }
                prop_assert!((0.0..=1.0).contains(&h.trigger));
                prop_assert!((0.0..=1.0).contains(&h.squeeze));
                prop_assert!(h.stick.iter().all(|s| (-1.0..=1.0).contains(s)));
            }
        }
    }
}
