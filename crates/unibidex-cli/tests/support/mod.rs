//! What several CLI test files need: FIFOs and the key events a foot pedal sends.
#![allow(dead_code)] // each test binary uses a part

use std::path::Path;
use std::process::Command;
use unibidex_record::pedal::InputEvent;
use unibidex_record::pedal::event::{KEY_PRESS, KEY_RELEASE};

/// Makes a FIFO at `path`; `false` (and a note on stderr) where `mkfifo` is not available, so
/// the caller skips.
pub fn mkfifo(path: &Path) -> bool {
    let made = Command::new("mkfifo").arg(path).status();
    if made.is_ok_and(|s| s.success()) {
        true
    } else {
        eprintln!("mkfifo is not available: skipped");
        false
    }
}

/// Press and release of `code` at `t_ms` (event time), as a keyboard-class device reports them.
pub fn press(t_ms: i64, code: u16) -> Vec<u8> {
    let us = 1_700_000_000_000_000 + t_ms * 1000;
    [
        InputEvent::key(us, code, KEY_PRESS),
        InputEvent::syn(us),
        InputEvent::key(us + 90_000, code, KEY_RELEASE),
        InputEvent::syn(us + 90_000),
    ]
    .iter()
    .flat_map(|e| e.encode())
    .collect()
}
