//! Wire formats of the xArm controller. No I/O, no allocation: everything works on caller-owned
//! buffers and returns typed errors on truncated or garbled input.

pub mod codes;
pub mod command;
pub mod gripper;
pub mod message;
pub mod report;

pub use command::{
    PROT_PRIVATE, PROT_PRIVATE_V3, PROT_STANDARD, RequestFrame, ResponseFrame, StatusByte,
    TidCounter, decode_request, decode_response, encode_request, encode_response, frame_len, reg,
};
pub use message::{Command, RtuFrame, VersionInfo};
pub use report::{Report, ReportKind, RichStatic, decode_report, encode_report, report_frame_len};

/// A frame that could not be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// Fewer bytes than the frame needs.
    #[error("truncated frame: need {need} bytes, have {have}")]
    Truncated {
        /// Bytes needed.
        need: usize,
        /// Bytes present.
        have: usize,
    },
    /// The LEN field is too small for a frame of this kind.
    #[error("bad length field {len} (minimum {min})")]
    BadLength {
        /// The LEN field.
        len: usize,
        /// The smallest valid value.
        min: usize,
    },
    /// The output buffer is too small.
    #[error("output buffer too small: need {need} bytes, have {have}")]
    BufferTooSmall {
        /// Bytes needed.
        need: usize,
        /// Bytes available.
        have: usize,
    },
    /// A payload longer than the format allows.
    #[error("payload too long ({len} bytes)")]
    TooLong {
        /// Payload length.
        len: usize,
    },
    /// A reply whose transaction id does not match the request (SDK code 5).
    #[error("transaction id mismatch: expected {expected}, got {got}")]
    TidMismatch {
        /// Request TID.
        expected: u16,
        /// Reply TID.
        got: u16,
    },
    /// A reply whose protocol id does not match the request (SDK code 6).
    #[error("protocol id mismatch: expected {expected:#06x}, got {got:#06x}")]
    ProtMismatch {
        /// Request PROT.
        expected: u16,
        /// Reply PROT.
        got: u16,
    },
    /// A reply for another register (SDK code 7).
    #[error("register mismatch: expected {expected}, got {got}")]
    RegMismatch {
        /// Request register.
        expected: u8,
        /// Reply register.
        got: u8,
    },
    /// A register this codec does not know.
    #[error("unknown register {0}")]
    UnknownRegister(u8),
    /// A report frame whose length field is not the size of its kind.
    #[error("report length field {declared} is not the expected {expected}")]
    BadReportSize {
        /// The kind's size.
        expected: usize,
        /// The length field.
        declared: usize,
    },
    /// A field with an impossible value.
    #[error("malformed frame: {0}")]
    Malformed(&'static str),
}
