//! Control-table addresses, servo models and unit conversions (XL330-M288 and XM430-W350 share
//! the addresses used here).

use std::f64::consts::PI;

/// Model Number (2 bytes, read-only).
pub const MODEL_NUMBER: u16 = 0;
/// Firmware version (1 byte, read-only).
pub const FIRMWARE: u16 = 6;
/// ID (1 byte).
pub const ID: u16 = 7;
/// Baud rate index (1 byte).
pub const BAUD: u16 = 8;
/// Return Delay Time, 2 µs units (1 byte).
pub const RETURN_DELAY: u16 = 9;
/// Drive Mode (1 byte); bit 0 = reverse.
pub const DRIVE_MODE: u16 = 10;
/// Operating Mode (1 byte).
pub const OPERATING_MODE: u16 = 11;
/// Homing Offset (4 bytes).
pub const HOMING_OFFSET: u16 = 20;
/// Temperature Limit (1 byte).
pub const TEMPERATURE_LIMIT: u16 = 31;
/// PWM Limit (2 bytes).
pub const PWM_LIMIT: u16 = 36;
/// Current Limit (2 bytes).
pub const CURRENT_LIMIT: u16 = 38;
/// Velocity Limit (4 bytes).
pub const VELOCITY_LIMIT: u16 = 44;
/// Max Position Limit (4 bytes).
pub const MAX_POSITION_LIMIT: u16 = 48;
/// Min Position Limit (4 bytes).
pub const MIN_POSITION_LIMIT: u16 = 52;
/// Shutdown conditions (1 byte).
pub const SHUTDOWN: u16 = 63;
/// Torque Enable (1 byte); the first RAM address.
pub const TORQUE_ENABLE: u16 = 64;
/// LED (1 byte).
pub const LED: u16 = 65;
/// Status Return Level (1 byte).
pub const STATUS_RETURN_LEVEL: u16 = 68;
/// Hardware Error Status (1 byte, read-only).
pub const HARDWARE_ERROR: u16 = 70;
/// Bus Watchdog, 20 ms units (1 byte).
pub const BUS_WATCHDOG: u16 = 98;
/// Goal PWM (2 bytes).
pub const GOAL_PWM: u16 = 100;
/// Goal Current (2 bytes, int16).
pub const GOAL_CURRENT: u16 = 102;
/// Goal Velocity (4 bytes).
pub const GOAL_VELOCITY: u16 = 104;
/// Profile Acceleration (4 bytes).
pub const PROFILE_ACCELERATION: u16 = 108;
/// Profile Velocity (4 bytes).
pub const PROFILE_VELOCITY: u16 = 112;
/// Goal Position (4 bytes, int32).
pub const GOAL_POSITION: u16 = 116;
/// Realtime Tick, ms (2 bytes, read-only).
pub const REALTIME_TICK: u16 = 120;
/// Moving (1 byte, read-only).
pub const MOVING: u16 = 122;
/// Moving Status (1 byte, read-only).
pub const MOVING_STATUS: u16 = 123;
/// Present PWM (2 bytes, read-only).
pub const PRESENT_PWM: u16 = 124;
/// Present Current (2 bytes, int16, read-only).
pub const PRESENT_CURRENT: u16 = 126;
/// Present Velocity (4 bytes, int32, 0.229 rpm units, read-only).
pub const PRESENT_VELOCITY: u16 = 128;
/// Present Position (4 bytes, int32, 4096 per turn, read-only).
pub const PRESENT_POSITION: u16 = 132;
/// Present Input Voltage, 0.1 V (2 bytes, read-only).
pub const PRESENT_INPUT_VOLTAGE: u16 = 144;
/// Present Temperature, °C (1 byte, read-only).
pub const PRESENT_TEMPERATURE: u16 = 146;
/// Moving Threshold, 0.229 rpm units (4 bytes): the speed above which Moving (122) is 1.
pub const MOVING_THRESHOLD: u16 = 24;
/// Registered Instruction (1 byte, read-only): 1 while a Reg Write waits for Action.
pub const REGISTERED_INSTRUCTION: u16 = 69;
/// Velocity Trajectory, 0.229 rpm units (4 bytes, read-only): the profile's velocity.
pub const VELOCITY_TRAJECTORY: u16 = 136;
/// Position Trajectory, ticks (4 bytes, read-only): the profile's position.
pub const POSITION_TRAJECTORY: u16 = 140;
/// Indirect Address 1 (2 bytes each, then Indirect Address 2, 3, …) on the X series.
pub const INDIRECT_ADDRESS_1: u16 = 168;

/// Drive Mode bit 2: the profile is time-based (Profile Velocity and Acceleration in ms).
pub const DRIVE_MODE_TIME_BASED: u8 = 0x04;

/// One block of indirect addressing: `count` Indirect Address fields (2 bytes each) from
/// `address`, and the `count` one-byte Indirect Data fields they redirect, from `data`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndirectBlock {
    /// Address of the block's first Indirect Address.
    pub address: u16,
    /// Address of the block's first Indirect Data.
    pub data: u16,
    /// Number of entries.
    pub count: u16,
}

impl IndirectBlock {
    /// The entry whose Indirect Data byte is at `addr`.
    pub fn data_index(&self, addr: u16) -> Option<u16> {
        (addr >= self.data && addr < self.data + self.count).then(|| addr - self.data)
    }

    /// The entry whose Indirect Address field contains `addr`.
    pub fn address_index(&self, addr: u16) -> Option<u16> {
        (addr >= self.address && addr < self.address + 2 * self.count)
            .then(|| (addr - self.address) / 2)
    }
}

/// Operating modes (address 11).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum OperatingMode {
    /// 0: current (torque) control.
    Current = 0,
    /// 1: velocity control.
    Velocity = 1,
    /// 3: position control (default).
    Position = 3,
    /// 4: extended (multi-turn) position control.
    ExtendedPosition = 4,
    /// 5: current-based position control (Goal Current limits the torque).
    CurrentBasedPosition = 5,
    /// 16: PWM control.
    Pwm = 16,
}

impl OperatingMode {
    /// The mode for a register value.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Current,
            1 => Self::Velocity,
            3 => Self::Position,
            4 => Self::ExtendedPosition,
            5 => Self::CurrentBasedPosition,
            16 => Self::Pwm,
            _ => return None,
        })
    }
}

/// Largest Profile Velocity (address 112) of the X series, and of Profile Acceleration (108)
/// in the velocity-based profile (e-Manual range 0–32 767).
pub const PROFILE_MAX: u32 = 32_767;
/// The e-Manual's range of Homing Offset (20): ±1 044 479 pulses (about ±255 turns).
pub const HOMING_OFFSET_MAX: i32 = 1_044_479;
/// Largest Profile Acceleration in the time-based profile (Drive Mode bit 2), ms (e-Manual
/// range 0–32 737).
pub const PROFILE_ACCELERATION_MAX_TIME_BASED: u32 = 32_737;

/// A servo model's fixed facts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoModel {
    /// Name, e.g. `"XL330-M288"`.
    pub name: &'static str,
    /// Model Number at address 0.
    pub number: u16,
    /// Firmware version the emulator reports.
    pub firmware: u8,
    /// mA per Goal/Present Current unit.
    pub current_unit_ma: f64,
    /// Factory Current Limit (address 38), in current units.
    pub current_limit: u16,
    /// Torque constant, N·m per A (stall torque / stall current from the e-manual at the rated
    /// voltage: XL330-M288 0.52 N·m / 1.47 A at 5 V; XM430-W350 4.1 N·m / 2.3 A at 12 V).
    pub torque_constant_nm_per_a: f64,
    /// Input voltage the emulator reports, 0.1 V units.
    pub voltage_dv: u16,
    /// Highest valid Baud index (6 = 4 Mbps; 7 = 4.5 Mbps on XM430).
    pub max_baud_index: u8,
    /// Factory Velocity Limit (address 44), 0.229 rpm units.
    pub velocity_limit: u32,
    /// Largest Velocity Limit a write may set (the e-Manual's range), 0.229 rpm units.
    pub velocity_limit_max: u32,
    /// No-load speed at the rated voltage, rpm: the top speed whatever the profile asks.
    pub top_speed_rpm: f64,
    /// Acceleration of the motor when no profile limits it (Profile Acceleration 0), rpm/s.
    pub max_accel_rpm_s: f64,
    /// The indirect-addressing blocks of the control table (e-Manual).
    pub indirect: &'static [IndirectBlock],
    /// One past the last address of the control table; reads and writes beyond are refused.
    pub table_end: u16,
}

/// XL330-M288-T (GELLO joints).
pub const XL330_M288: ServoModel = ServoModel {
    name: "XL330-M288",
    number: 1200,
    firmware: 46,
    current_unit_ma: 1.0,
    current_limit: 1750,
    torque_constant_nm_per_a: 0.52 / 1.47,
    voltage_dv: 50,
    max_baud_index: 6,
    velocity_limit: 445,
    velocity_limit_max: 2047,
    top_speed_rpm: 103.0,
    // Top speed in about 50 ms (an assumption: the e-Manual gives no figure).
    max_accel_rpm_s: 2060.0,
    // XL330-M288 e-Manual: Indirect Address 1–20 at 168–206, Indirect Data 1–20 at 208–227.
    indirect: &[IndirectBlock {
        address: 168,
        data: 208,
        count: 20,
    }],
    table_end: 228,
};

/// XM430-W350 (heavier leader joints).
pub const XM430_W350: ServoModel = ServoModel {
    name: "XM430-W350",
    number: 1020,
    firmware: 45,
    current_unit_ma: 2.69,
    current_limit: 1193,
    torque_constant_nm_per_a: 4.1 / 2.3,
    voltage_dv: 120,
    max_baud_index: 7,
    velocity_limit: 350,
    velocity_limit_max: 1023,
    top_speed_rpm: 46.0,
    // Top speed in about 50 ms (an assumption: the e-Manual gives no figure).
    max_accel_rpm_s: 920.0,
    // XM430-W350 e-Manual: Indirect Address 1–28 at 168–222, Indirect Data 1–28 at 224–251;
    // Indirect Address 29–56 at 578–632, Indirect Data 29–56 at 634–661.
    indirect: &[
        IndirectBlock {
            address: 168,
            data: 224,
            count: 28,
        },
        IndirectBlock {
            address: 578,
            data: 634,
            count: 28,
        },
    ],
    table_end: 662,
};

/// The known models.
pub const MODELS: [ServoModel; 2] = [XL330_M288, XM430_W350];

impl ServoModel {
    /// The model with this Model Number.
    pub fn from_number(n: u16) -> Option<ServoModel> {
        MODELS.iter().copied().find(|m| m.number == n)
    }

    /// Goal-current units for a joint torque in N·m, clamped to ±`limit` units (non-finite → 0).
    pub fn torque_to_current_units(&self, torque_nm: f64, limit: u16) -> i16 {
        if !torque_nm.is_finite() || self.current_unit_ma <= 0.0 {
            return 0;
        }
        let amps = torque_nm / self.torque_constant_nm_per_a;
        let units = amps * 1000.0 / self.current_unit_ma;
        let lim = f64::from(limit.min(i16::MAX as u16));
        units.round().clamp(-lim, lim) as i16
    }

    /// Torque in N·m for current units.
    pub fn current_units_to_torque(&self, units: i16) -> f64 {
        f64::from(units) * self.current_unit_ma / 1000.0 * self.torque_constant_nm_per_a
    }
}

/// Baud rates by Baud register index.
pub const BAUD_RATES: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// The register index of a baud rate.
pub fn baud_index(baud: u32) -> Option<u8> {
    BAUD_RATES.iter().position(|&b| b == baud).map(|i| i as u8)
}

/// Position ticks per turn.
pub const TICKS_PER_TURN: f64 = 4096.0;

/// Ticks → radians, GELLO convention (`ticks / 2048 · π`).
pub fn ticks_to_rad(ticks: i32) -> f64 {
    f64::from(ticks) / 2048.0 * PI
}

/// Radians → ticks (`rad · 2048 / π`, rounded; non-finite → 0).
pub fn rad_to_ticks(rad: f64) -> i32 {
    if !rad.is_finite() {
        return 0;
    }
    (rad * 2048.0 / PI)
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// Velocity register units (0.229 rpm) → ticks per second.
pub fn velocity_units_to_ticks_s(units: f64) -> f64 {
    units * 0.229 / 60.0 * TICKS_PER_TURN
}

/// Profile Acceleration units (214.577 rev/min²) → ticks per second².
pub fn accel_units_to_ticks_s2(units: f64) -> f64 {
    units * 214.577 / 3600.0 * TICKS_PER_TURN
}

/// Present Velocity units → rad/s (0.229 rpm per unit).
pub fn velocity_to_rad_s(v: i32) -> f64 {
    f64::from(v) * 0.229 * 2.0 * PI / 60.0
}

/// rad/s → Present Velocity units.
pub fn rad_s_to_velocity(w: f64) -> i32 {
    if !w.is_finite() {
        return 0;
    }
    (w * 60.0 / (0.229 * 2.0 * PI))
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_conversion_is_limited_and_signed() {
        let m = XL330_M288;
        // 0.1 N·m / 0.3537 N·m/A = 0.2827 A = 283 units of 1 mA.
        assert_eq!(m.torque_to_current_units(0.1, 1750), 283);
        assert_eq!(m.torque_to_current_units(-0.1, 1750), -283);
        assert_eq!(m.torque_to_current_units(10.0, 1750), 1750);
        assert_eq!(m.torque_to_current_units(f64::NAN, 1750), 0);
        let x = XM430_W350;
        // 1 N·m / 1.7826 N·m/A = 0.561 A = 208.5 units of 2.69 mA.
        assert_eq!(x.torque_to_current_units(1.0, 1193), 209);
    }

    #[test]
    fn units_round_trip() {
        assert_eq!(rad_to_ticks(ticks_to_rad(2048)), 2048);
        assert!((ticks_to_rad(4096) - 2.0 * PI).abs() < 1e-12);
        assert_eq!(rad_s_to_velocity(velocity_to_rad_s(-37)), -37);
        assert_eq!(baud_index(4_000_000), Some(6));
    }
}
