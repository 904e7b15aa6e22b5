//! The task-feedback channel (`set_feedback_type`, register 254; firmware ≥ 2.0.102): the
//! controller reports on the command socket when a queued task starts and ends, when a
//! position-triggered output fires, and when a trajectory save, load or playback ends, for the
//! kinds the client asked for.
//!
//! A feedback frame is a reply to the request that queued the task (its transaction and
//! protocol id) with register 0xFF, which the SDK routes to its feedback queue:
//!
//! ```text
//! TID:u16be PROT:u16be LEN:u16be=15 0xFF STATUS:u8 TYPE:u8 FUNCODE:u8 TASK:u16be CODE:u8 US:u64be
//! ```
//!
//! TYPE is one bit of the mask (1 motion start, 2 motion finish, 4 trigger, 32 other start,
//! 64 other finish), FUNCODE the register of the request, TASK the controller's task number,
//! CODE 0 success, 1 failure, 2 discarded, US the controller's clock in µs. The mask in effect
//! when a request arrives decides which of its events are sent (the SDK raises it around a
//! request it waits for and restores it right after).

use crate::codec::{StatusByte, encode_response};
use std::collections::VecDeque;

/// Feedback type bit: a motion task starts.
pub const MOTION_START: u8 = 1;
/// Feedback type bit: a motion task ends (or is discarded).
pub const MOTION_FINISH: u8 = 2;
/// Feedback type bit: a position-triggered output fired.
pub const TRIGGER: u8 = 4;
/// Feedback type bit: another command (trajectory save, load, playback) starts.
pub const OTHER_START: u8 = 32;
/// Feedback type bit: another command ends.
pub const OTHER_FINISH: u8 = 64;

/// Feedback code: the task succeeded.
pub const CODE_SUCCESS: u8 = 0;
/// Feedback code: the task failed.
pub const CODE_FAILURE: u8 = 1;
/// Feedback code: the task was dropped from the queue before it ran to its end.
pub const CODE_DISCARD: u8 = 2;

/// Register of a feedback frame.
pub const FEEDBACK_REG: u8 = 0xFF;

/// Events kept for connections that do not read them; older ones are dropped first.
const OUTBOX_CAPACITY: usize = 4096;

/// The request a task came from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tag {
    /// The command connection that sent it.
    pub conn: u64,
    /// Its transaction id.
    pub tid: u16,
    /// Its protocol id.
    pub prot: u16,
    /// Its register.
    pub funcode: u8,
    /// The controller's task number.
    pub task: u16,
    /// The feedback mask in effect when it arrived.
    pub mask: u8,
    /// A trajectory command (other start/finish) rather than a motion task.
    pub other: bool,
}

impl Tag {
    /// The start bit of this task's kind.
    pub fn start_bit(&self) -> u8 {
        if self.other {
            OTHER_START
        } else {
            MOTION_START
        }
    }

    /// The finish bit of this task's kind.
    pub fn finish_bit(&self) -> u8 {
        if self.other {
            OTHER_FINISH
        } else {
            MOTION_FINISH
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Event {
    tag: Tag,
    kind: u8,
    code: u8,
    us: u64,
}

/// The feedback mask and the events waiting to be sent.
#[derive(Debug, Default)]
pub struct Feedback {
    /// The mask of `set_feedback_type`.
    pub mask: u8,
    next_task: u16,
    outbox: VecDeque<Event>,
}

impl Feedback {
    /// A tag for a request that starts a task, with the next task number.
    pub fn tag(&mut self, conn: u64, tid: u16, prot: u16, funcode: u8, other: bool) -> Tag {
        self.next_task = self.next_task.wrapping_add(1);
        Tag {
            conn,
            tid,
            prot,
            funcode,
            task: self.next_task,
            mask: self.mask,
            other,
        }
    }

    /// Queues the event `kind` of `tag` if its mask asked for it.
    pub fn emit(&mut self, tag: Tag, kind: u8, code: u8, time_s: f64) {
        if tag.mask & kind == 0 {
            return;
        }
        if self.outbox.len() >= OUTBOX_CAPACITY {
            self.outbox.pop_front();
        }
        let us = if time_s.is_finite() && time_s > 0.0 {
            (time_s * 1e6) as u64
        } else {
            0
        };
        self.outbox.push_back(Event {
            tag,
            kind,
            code,
            us,
        });
    }

    /// Appends the frames of connection `conn` to `out` (each after the status byte `status`)
    /// and drops them from the outbox.
    pub fn take_frames(&mut self, conn: u64, status: StatusByte, out: &mut Vec<u8>) {
        if !self.outbox.iter().any(|e| e.tag.conn == conn) {
            return;
        }
        let mut frame = [0u8; 32];
        self.outbox.retain(|e| {
            if e.tag.conn != conn {
                return true;
            }
            let mut data = [0u8; 13];
            data[0] = e.kind;
            data[1] = e.tag.funcode;
            data[2..4].copy_from_slice(&e.tag.task.to_be_bytes());
            data[4] = e.code;
            data[5..13].copy_from_slice(&e.us.to_be_bytes());
            if let Ok(n) = encode_response(
                e.tag.tid,
                e.tag.prot,
                FEEDBACK_REG,
                status,
                &data,
                &mut frame,
            ) {
                out.extend_from_slice(&frame[..n]);
            }
            false
        });
    }

    /// Drops the events of a connection that closed.
    pub fn forget(&mut self, conn: u64) {
        self.outbox.retain(|e| e.tag.conn != conn);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_has_the_sdk_layout_and_only_asked_kinds_are_sent() {
        let mut f = Feedback {
            mask: MOTION_FINISH,
            ..Feedback::default()
        };
        let tag = f.tag(1, 0x1234, 3, 21, false);
        f.emit(tag, MOTION_START, CODE_SUCCESS, 1.0);
        f.emit(tag, MOTION_FINISH, CODE_SUCCESS, 2.5);
        let mut out = Vec::new();
        f.take_frames(2, StatusByte(0), &mut out);
        assert!(out.is_empty(), "another connection's events are not sent");
        f.take_frames(1, StatusByte(0), &mut out);
        assert_eq!(out.len(), 21);
        assert_eq!(&out[0..2], &[0x12, 0x34]);
        assert_eq!(&out[2..6], &[0, 3, 0, 15]);
        assert_eq!(out[6], 0xFF);
        assert_eq!(out[8], MOTION_FINISH);
        assert_eq!(out[9], 21);
        assert_eq!(u16::from_be_bytes([out[10], out[11]]), tag.task);
        assert_eq!(out[12], CODE_SUCCESS);
        let mut us = [0u8; 8];
        us.copy_from_slice(&out[13..21]);
        assert_eq!(u64::from_be_bytes(us), 2_500_000);
        out.clear();
        f.take_frames(1, StatusByte(0), &mut out);
        assert!(out.is_empty());
    }
}
