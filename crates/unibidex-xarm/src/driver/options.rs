//! Connection options and controller addresses.

use super::error::XarmError;
use crate::codec::ReportKind;
use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::str::FromStr;
use std::time::Duration;
use unibidex_core::CommandMode;

/// Options of one xArm connection.
#[derive(Debug, Clone, PartialEq)]
pub struct XarmOptions {
    /// Mode set at start-up: `JointVelocity` (xArm mode 4) or `ServoJoint` (mode 1). The driver
    /// switches modes when the commands ask for the other one.
    pub mode: CommandMode,
    /// Deadman of velocity commands: the controller stops the arm this long after the last
    /// `vc_set_joint_velocity` unless a new one arrives, s.
    pub velocity_duration_s: f32,
    /// Report stream to read joint states from.
    pub report: ReportKind,
    /// Reply timeout; a longer silence is a connection loss.
    pub reply_timeout: Duration,
    /// A reply slower than this is logged and counted as a stall.
    pub stall_threshold: Duration,
    /// TCP connect timeout.
    pub connect_timeout: Duration,
    /// First reconnection delay; doubles up to `backoff_max`.
    pub backoff_initial: Duration,
    /// Longest reconnection delay.
    pub backoff_max: Duration,
    /// Drive the xArm Gripper through the RS485 proxy.
    pub gripper: bool,
    /// Gripper speed, r/min.
    pub gripper_speed: u16,
    /// Largest gripper command rate, Hz.
    pub gripper_rate_hz: f64,
    /// Poll the error/warning codes this often while no command is flowing.
    pub poll_interval: Duration,
    /// Switch to protocol id 0x0003 after start-up (firmware ≥ 1.8.6), as the SDK does.
    pub protocol_v3: bool,
    /// The command thread's `SCHED_FIFO` priority (1–99), so a command handed over by the
    /// control thread leaves for the arm when it is handed over rather than when the scheduler
    /// gets to a normal thread; below the control loop's (50) by default. `None`, or a process
    /// that may not use the real-time class, keeps the normal class (said once in the log).
    pub command_priority: Option<i32>,
}

/// The default [`XarmOptions::command_priority`]: above the WebXR server's threads (40), below
/// the control loop (50).
pub const DEFAULT_COMMAND_PRIORITY: i32 = 45;

impl Default for XarmOptions {
    fn default() -> Self {
        Self {
            mode: CommandMode::JointVelocity,
            velocity_duration_s: 0.1,
            report: ReportKind::Real,
            reply_timeout: Duration::from_millis(500),
            stall_threshold: Duration::from_millis(50),
            connect_timeout: Duration::from_secs(2),
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            gripper: true,
            gripper_speed: 3000,
            gripper_rate_hz: 10.0,
            poll_interval: Duration::from_millis(200),
            protocol_v3: true,
            command_priority: Some(DEFAULT_COMMAND_PRIORITY),
        }
    }
}

impl XarmOptions {
    /// Checks the options: a finite, positive velocity deadman (0 would let the arm run on
    /// forever when the host dies), a start-up mode of 1 or 4, non-zero timeouts.
    pub fn validate(&self) -> Result<(), XarmError> {
        let d = self.velocity_duration_s;
        if !(d.is_finite() && d > 0.0 && d <= 5.0) {
            return Err(XarmError::BadOption(
                "velocity_duration_s must be in (0, 5] s (the deadman)",
            ));
        }
        if self.mode == CommandMode::Hold {
            return Err(XarmError::BadOption(
                "mode must be JointVelocity (4) or ServoJoint (1)",
            ));
        }
        if self.reply_timeout.is_zero() || self.connect_timeout.is_zero() {
            return Err(XarmError::BadOption("timeouts must be non-zero"));
        }
        if !(self.gripper_rate_hz.is_finite() && self.gripper_rate_hz > 0.0) {
            return Err(XarmError::BadOption("gripper_rate_hz must be positive"));
        }
        if self
            .command_priority
            .is_some_and(|p| !(1..=99).contains(&p))
        {
            return Err(XarmError::BadOption(
                "command_priority must be within [1, 99] (or None)",
            ));
        }
        Ok(())
    }
}

/// Where one controller listens: its IP and the command and report ports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct XarmEndpoint {
    /// Controller address.
    pub ip: IpAddr,
    /// Command port (502).
    pub command_port: u16,
    /// Report port; `None` = the standard port of [`XarmOptions::report`].
    pub report_port: Option<u16>,
}

impl XarmEndpoint {
    /// The controller at `ip` on the standard ports.
    pub fn new(ip: IpAddr) -> Self {
        Self {
            ip,
            command_port: 502,
            report_port: None,
        }
    }

    /// The command socket address.
    pub fn command_addr(&self) -> SocketAddr {
        SocketAddr::new(self.ip, self.command_port)
    }

    /// The report socket address for `kind`.
    pub fn report_addr(&self, kind: ReportKind) -> SocketAddr {
        SocketAddr::new(self.ip, self.report_port.unwrap_or(kind.default_port()))
    }
}

impl From<IpAddr> for XarmEndpoint {
    fn from(ip: IpAddr) -> Self {
        Self::new(ip)
    }
}

impl From<SocketAddr> for XarmEndpoint {
    /// The command socket at `addr`, reports on the standard port.
    fn from(addr: SocketAddr) -> Self {
        Self {
            ip: addr.ip(),
            command_port: addr.port(),
            report_port: None,
        }
    }
}

impl FromStr for XarmEndpoint {
    type Err = XarmError;

    /// `"192.168.1.208"`, `"192.168.1.208:502"` or a host name (resolved once).
    fn from_str(s: &str) -> Result<Self, XarmError> {
        if let Ok(ip) = s.parse::<IpAddr>() {
            return Ok(Self::new(ip));
        }
        if let Ok(a) = s.parse::<SocketAddr>() {
            return Ok(a.into());
        }
        let with_port = if s.contains(':') {
            s.to_string()
        } else {
            format!("{s}:502")
        };
        with_port
            .to_socket_addrs()
            .ok()
            .and_then(|mut it| it.next())
            .map(XarmEndpoint::from)
            .ok_or_else(|| XarmError::BadAddress(s.to_string()))
    }
}
