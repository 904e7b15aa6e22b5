//! The four modules of the UniBiDex method: input preprocessing, motion retargeting, bimanual motion control, haptic feedback.
