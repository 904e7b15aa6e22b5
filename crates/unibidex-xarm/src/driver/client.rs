//! A blocking request/response client of the command socket. Used by the driver's command
//! thread, by `unibidex xarm status` and `estop`; never by the control loop itself.
//!
//! After [`XarmClient::connect`] nothing allocates: frames are encoded on the stack and replies
//! are read into a buffer sized once.

use super::error::XarmError;
use crate::codec::command::MAX_FRAME_LEN;
use crate::codec::message::{decode_err_warn, decode_f32s, decode_u8, decode_version};
use crate::codec::{
    Command, PROT_PRIVATE, StatusByte, TidCounter, decode_response, encode_request, frame_len,
};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// Joint positions (rad), velocities (rad/s) and efforts (N·m or A) of `get_joint_states`.
pub type JointStates = ([f32; 7], [f32; 7], [f32; 7]);

/// A reply: its status byte and its data (borrowed from the client's buffer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply<'a> {
    /// The status byte.
    pub status: StatusByte,
    /// Data after the status byte.
    pub data: &'a [u8],
}

/// A connection to the command socket.
#[derive(Debug)]
pub struct XarmClient {
    stream: TcpStream,
    addr: SocketAddr,
    tid: TidCounter,
    prot: u16,
    rx: Vec<u8>,
    have: usize,
    frame: usize,
    timeout: Duration,
    stale_replies: u64,
    /// When the last request's bytes were written ([`unibidex_core::monotonic_now`]).
    written: unibidex_core::Nanos,
}

impl XarmClient {
    /// Connects with `timeout` for the connection and for every reply. Starts with protocol id
    /// 0x0002, as the SDK does.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, XarmError> {
        let stream = TcpStream::connect_timeout(&addr, timeout)
            .map_err(|source| XarmError::Connect { addr, source })?;
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            addr,
            tid: TidCounter::default(),
            prot: PROT_PRIVATE,
            rx: vec![0u8; MAX_FRAME_LEN],
            have: 0,
            frame: 0,
            timeout,
            stale_replies: 0,
            written: unibidex_core::Nanos::ZERO,
        })
    }

    /// The controller's address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Switches the protocol id of the following requests (0x0002 → 0x0003).
    pub fn set_protocol(&mut self, prot: u16) {
        self.prot = prot;
    }

    /// The protocol id in use.
    pub fn protocol(&self) -> u16 {
        self.prot
    }

    /// Replies discarded because their transaction id did not match (late replies).
    pub fn stale_replies(&self) -> u64 {
        self.stale_replies
    }

    /// When the last request's bytes were written to the socket.
    pub fn last_written(&self) -> unibidex_core::Nanos {
        self.written
    }

    /// Sets the reply timeout.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// Sends `cmd` and waits for its reply (discarding replies with other transaction ids, as
    /// the SDK does).
    pub fn request(&mut self, cmd: &Command) -> Result<Reply<'_>, XarmError> {
        let mut params = [0u8; 128];
        let n = cmd.encode_params(&mut params)?;
        let mut out = [0u8; 160];
        let tid = self.tid.next_tid();
        let reg = cmd.reg();
        let m = encode_request(tid, self.prot, reg, &params[..n], &mut out)?;
        // Drop the previous reply from the buffer.
        self.consume();
        self.stream.write_all(&out[..m])?;
        self.written = unibidex_core::monotonic_now();
        let deadline = Instant::now() + self.timeout;
        loop {
            while let Some(len) = frame_len(&self.rx[..self.have])? {
                let rtid = decode_response(&self.rx[..len])?.tid;
                if rtid != tid {
                    self.stale_replies += 1;
                    self.rx.copy_within(len..self.have, 0);
                    self.have -= len;
                    continue;
                }
                self.frame = len;
                let r = decode_response(&self.rx[..len])?;
                r.check(tid, self.prot, reg)?;
                return Ok(Reply {
                    status: r.status,
                    data: r.data,
                });
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(XarmError::Timeout {
                    reg,
                    after: self.timeout,
                });
            }
            self.stream.set_read_timeout(Some(deadline - now))?;
            match self.stream.read(&mut self.rx[self.have..]) {
                Ok(0) => return Err(XarmError::Closed),
                Ok(k) => self.have += k,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Err(XarmError::Timeout {
                        reg,
                        after: self.timeout,
                    });
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn consume(&mut self) {
        if self.frame > 0 {
            self.rx.copy_within(self.frame..self.have, 0);
            self.have -= self.frame;
            self.frame = 0;
        }
    }

    /// Sends `cmd`; fails on a status with the invalid bit. Returns the status byte.
    pub fn send(&mut self, cmd: &Command) -> Result<StatusByte, XarmError> {
        let reg = cmd.reg();
        let r = self.request(cmd)?;
        if r.status.invalid() {
            return Err(XarmError::Invalid { reg });
        }
        Ok(r.status)
    }

    /// `get_version`.
    pub fn version(&mut self) -> Result<String, XarmError> {
        let r = self.request(&Command::GetVersion)?;
        Ok(decode_version(r.data)?.to_string())
    }

    /// `get_state`.
    pub fn state(&mut self) -> Result<u8, XarmError> {
        let r = self.request(&Command::GetState)?;
        Ok(decode_u8(r.data)?)
    }

    /// `get_err_warn_code`: `(error, warning)`.
    pub fn err_warn(&mut self) -> Result<(u8, u8), XarmError> {
        let r = self.request(&Command::GetErrWarn)?;
        Ok(decode_err_warn(r.data)?)
    }

    /// `get_servo_angle` with positions, velocities and efforts (`num = 3`).
    pub fn joint_states(&mut self) -> Result<JointStates, XarmError> {
        let r = self.request(&Command::GetServoAngle { num: Some(3) })?;
        let all = decode_f32s::<21>(r.data)?;
        let mut q = [0.0; 7];
        let mut dq = [0.0; 7];
        let mut tau = [0.0; 7];
        q.copy_from_slice(&all[0..7]);
        dq.copy_from_slice(&all[7..14]);
        tau.copy_from_slice(&all[14..21]);
        Ok((q, dq, tau))
    }

    /// `get_servo_angle` (positions only).
    pub fn joint_angles(&mut self) -> Result<[f32; 7], XarmError> {
        let r = self.request(&Command::GetServoAngle { num: None })?;
        Ok(decode_f32s::<7>(r.data)?)
    }

    /// `get_joints_torque`.
    pub fn joint_torques(&mut self) -> Result<[f32; 7], XarmError> {
        let r = self.request(&Command::GetJointsTorque)?;
        Ok(decode_f32s::<7>(r.data)?)
    }

    /// `get_position`: x, y, z mm; roll, pitch, yaw rad.
    pub fn tcp_pose(&mut self) -> Result<[f32; 6], XarmError> {
        let r = self.request(&Command::GetPosition)?;
        Ok(decode_f32s::<6>(r.data)?)
    }

    /// `get_report_tau_or_i`: what the effort fields carry (0 torque, 1 current).
    pub fn report_tau_or_i(&mut self) -> Result<u8, XarmError> {
        let r = self.request(&Command::GetReportTauOrI)?;
        Ok(decode_u8(r.data)?)
    }

    /// `emergency_stop()`: `set_state(4)` repeated until `get_state` returns 4 (at most
    /// `tries` times). State 5 (motors disabled, not ready) also counts as stopped.
    pub fn emergency_stop(&mut self, tries: u32) -> Result<(), XarmError> {
        for _ in 0..tries.max(1) {
            self.send(&Command::SetState(4))?;
            if matches!(self.state()?, 4 | 5) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Err(XarmError::NotReady(
            "the arm did not reach state 4 after set_state(4)",
        ))
    }
}
