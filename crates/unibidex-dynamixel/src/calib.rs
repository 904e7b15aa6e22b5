//! GELLO leader calibration: offsets (multiples of π/2) and signs from two known poses, stored
//! per adapter serial number in a TOML file, and the runtime joint mapping that unwraps
//! multi-turn positions.
//!
//! # The two poses
//!
//! Angles in the xArm-7 convention (radians), gripper trigger as stated:
//!
//! * **Calibration pose** [`CALIB_POSE`] `(0, 0, 0, π/2, 0, π/2, 0)`: arm upright, elbow
//!   (joint 4) bent 90°, wrist (joint 6) bent 90° so the tool points forward and down, all roll
//!   joints (1, 3, 5, 7) at zero; gripper trigger fully **open**.
//! * **Check pose** [`CHECK_POSE`] `(π/2, π/2, π/2, π, π/2, 0, π/2)`: from the calibration pose,
//!   turn every joint by a quarter turn (joint 6 back to straight, all others forward); gripper
//!   trigger fully **closed**.
//!
//! Each joint must be within ±45° of the stated angle for the offset search to land on the right
//! quarter turn; the check tolerance is [`DEFAULT_CHECK_TOLERANCE_RAD`].

use crate::DxlError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::path::Path;
use unibidex_core::InvalidSetting;
use unibidex_core::setting::{Range, check, check_each, rule};

/// The calibration pose (rad, xArm-7 convention), gripper open.
pub const CALIB_POSE: [f64; 7] = [0.0, 0.0, 0.0, FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];
/// The check pose (rad), gripper closed.
pub const CHECK_POSE: [f64; 7] = [
    FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, PI, FRAC_PI_2, 0.0, FRAC_PI_2,
];
/// How far (rad) a joint may be from the check pose before the check fails (15°).
pub const DEFAULT_CHECK_TOLERANCE_RAD: f64 = 15.0 * PI / 180.0;

/// GELLO's joint IDs for the xArm: 1..7.
pub const JOINT_IDS: [u8; 7] = [1, 2, 3, 4, 5, 6, 7];
/// GELLO's gripper ID: the one after the joints.
pub const GRIPPER_ID: u8 = 8;
/// All eight IDs, in Sync Read order.
pub const ALL_IDS: [u8; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

/// Wraps an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return 0.0;
    }
    let mut w = a.rem_euclid(TAU);
    if w > PI {
        w -= TAU;
    }
    w
}

/// One leader arm's calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The adapter's serial number (or the port path when it has none).
    pub adapter: String,
    /// The port it was calibrated on.
    pub port: String,
    /// Baud rate.
    pub baud: u32,
    /// Joint servo IDs.
    pub joint_ids: [u8; 7],
    /// Gripper servo ID.
    pub gripper_id: u8,
    /// Offsets in quarter turns: `offset_j = k_j · π/2`.
    pub quarter_turns: [i32; 7],
    /// Signs, ±1.
    pub signs: [f64; 7],
    /// Gripper raw angle when open, rad.
    pub gripper_open_rad: f64,
    /// Gripper raw angle when closed, rad.
    pub gripper_closed_rad: f64,
    /// The pose the offsets were found in (also the reference for turn unwrapping).
    pub calib_pose: [f64; 7],
    /// The pose `check` compares against.
    pub check_pose: [f64; 7],
    /// Check tolerance, rad.
    pub check_tolerance_rad: f64,
    /// Residual of each joint in the calibration pose after the quarter-turn fit, rad.
    pub residual_rad: [f64; 7],
}

impl Calibration {
    /// Checks every value against its stated range: `baud` within `[9600, 4500000]`, servo IDs
    /// within `[0, 252]`, `quarter_turns` within `[-8, 8]`, `signs` ±1, the gripper angles,
    /// `calib_pose` and `check_pose` within `[-4π, 4π]` rad with distinct open and closed
    /// angles, `check_tolerance_rad` within `(0, π]`, `residual_rad` within `[0, π]`.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let angle = Range::closed(-4.0 * PI, 4.0 * PI).unit("rad");
        check(
            "baud",
            f64::from(self.baud),
            Range::closed(9600.0, 4_500_000.0),
        )?;
        let ids: Vec<f64> = self
            .joint_ids
            .iter()
            .chain([&self.gripper_id])
            .map(|&i| f64::from(i))
            .collect();
        check_each("joint_ids", &ids[..7], Range::closed(0.0, 252.0))?;
        check("gripper_id", ids[7], Range::closed(0.0, 252.0))?;
        let turns = self.quarter_turns.map(f64::from);
        check_each("quarter_turns", &turns, Range::closed(-8.0, 8.0))?;
        for (i, s) in self.signs.iter().enumerate() {
            if *s != 1.0 && *s != -1.0 {
                return Err(rule(&format!("signs[{i}]"), *s, "must be 1 or -1"));
            }
        }
        check("gripper_open_rad", self.gripper_open_rad, angle)?;
        check("gripper_closed_rad", self.gripper_closed_rad, angle)?;
        if (self.gripper_closed_rad - self.gripper_open_rad).abs() < 1e-6 {
            return Err(rule(
                "gripper_closed_rad",
                self.gripper_closed_rad,
                "must differ from gripper_open_rad",
            ));
        }
        check_each("calib_pose", &self.calib_pose, angle)?;
        check_each("check_pose", &self.check_pose, angle)?;
        check(
            "check_tolerance_rad",
            self.check_tolerance_rad,
            Range::open_closed(0.0, PI).unit("rad"),
        )?;
        check_each(
            "residual_rad",
            &self.residual_rad.map(f64::abs),
            Range::closed(0.0, PI).unit("rad"),
        )
    }

    /// Offsets in rad.
    pub fn offsets(&self) -> [f64; 7] {
        self.quarter_turns.map(|k| f64::from(k) * FRAC_PI_2)
    }

    /// A calibration from known GELLO parameters (offsets in rad, multiples of π/2).
    pub fn from_gello(
        adapter: &str,
        offsets: [f64; 7],
        signs: [f64; 7],
        gripper_deg: (f64, f64),
    ) -> Self {
        Self {
            adapter: adapter.into(),
            port: String::new(),
            baud: 57_600,
            joint_ids: JOINT_IDS,
            gripper_id: GRIPPER_ID,
            quarter_turns: offsets.map(|o| (o / FRAC_PI_2).round() as i32),
            signs,
            gripper_open_rad: gripper_deg.0.to_radians(),
            gripper_closed_rad: gripper_deg.1.to_radians(),
            calib_pose: CALIB_POSE,
            check_pose: CHECK_POSE,
            check_tolerance_rad: DEFAULT_CHECK_TOLERANCE_RAD,
            residual_rad: [0.0; 7],
        }
    }

    /// The gripper value 0 (open) .. 1 (closed) for a raw gripper angle.
    pub fn gripper(&self, raw_rad: f64) -> f64 {
        let span = self.gripper_closed_rad - self.gripper_open_rad;
        if !raw_rad.is_finite() || span.abs() < 1e-6 {
            return 0.0;
        }
        ((raw_rad - self.gripper_open_rad) / span).clamp(0.0, 1.0)
    }

    /// Checks joint angles (mapped with this calibration) against the check pose. The error says
    /// which joints are off and what to do.
    pub fn check(&self, q: &[f64; 7], gripper: f64) -> Result<(), DxlError> {
        let mut bad = Vec::new();
        for j in 0..7 {
            let d = wrap_pi(q[j] - self.check_pose[j]);
            if d.abs() > self.check_tolerance_rad || !q[j].is_finite() {
                bad.push(format!(
                    "joint {} reads {:.1}° but the check pose is {:.1}° (off by {:.1}°)",
                    j + 1,
                    q[j].to_degrees(),
                    self.check_pose[j].to_degrees(),
                    d.to_degrees()
                ));
            }
        }
        if gripper < 0.8 {
            bad.push(format!(
                "the gripper reads {gripper:.2} but should be closed (1.0)"
            ));
        }
        if bad.is_empty() {
            return Ok(());
        }
        Err(DxlError::Calibration(format!(
            "the leader on adapter {} does not match its calibration's check pose: {}. Hold the arm in the check pose (every joint a quarter turn from the calibration pose, joint 6 straight, gripper closed: see `unibidex leader calibrate --help`) and check again; if it still does not match, a servo was replaced or re-mounted: run `unibidex leader calibrate --port {}` again",
            self.adapter,
            bad.join("; "),
            if self.port.is_empty() {
                "PORT"
            } else {
                &self.port
            }
        )))
    }
}

/// Raw readings of one arm in one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawPose {
    /// Joint servo positions, rad (Present Position · π / 2048).
    pub joints: [f64; 7],
    /// Gripper servo position, rad.
    pub gripper: f64,
}

/// Finds offsets and signs from the arm held in the calibration pose and then in the check pose,
/// and verifies the result against the check pose.
pub fn solve(
    adapter: &str,
    port: &str,
    baud: u32,
    at_calib: &RawPose,
    at_check: &RawPose,
) -> Result<Calibration, DxlError> {
    let mut signs = [1.0; 7];
    let mut quarter_turns = [0i32; 7];
    let mut residual = [0.0; 7];
    let mut problems = Vec::new();
    for j in 0..7 {
        let d_pose = CHECK_POSE[j] - CALIB_POSE[j];
        let d_raw = wrap_pi(at_check.joints[j] - at_calib.joints[j]);
        if !d_raw.is_finite() || !at_calib.joints[j].is_finite() {
            problems.push(format!("joint {} reads a non-finite position", j + 1));
            continue;
        }
        if (d_raw.abs() - d_pose.abs()).abs() > 30f64.to_radians() {
            problems.push(format!(
                "joint {} moved {:.0}° between the poses, expected {:.0}°",
                j + 1,
                d_raw.abs().to_degrees(),
                d_pose.abs().to_degrees()
            ));
            continue;
        }
        signs[j] = if d_raw * d_pose >= 0.0 { 1.0 } else { -1.0 };
        // GELLO's search: the quarter turn k in −16..16 minimising |sign·(raw − kπ/2) − pose|.
        let mut best = (f64::INFINITY, 0);
        for k in -16..=16 {
            let e =
                (signs[j] * (at_calib.joints[j] - f64::from(k) * FRAC_PI_2) - CALIB_POSE[j]).abs();
            if e < best.0 {
                best = (e, k);
            }
        }
        quarter_turns[j] = best.1;
        residual[j] =
            signs[j] * (at_calib.joints[j] - f64::from(best.1) * FRAC_PI_2) - CALIB_POSE[j];
    }
    if !problems.is_empty() {
        return Err(DxlError::Calibration(format!(
            "calibration failed: {}. Hold the calibration pose first, then the check pose (see `unibidex leader calibrate --help`)",
            problems.join("; ")
        )));
    }
    let span = at_check.gripper - at_calib.gripper;
    if !span.is_finite() || span.abs() < 10f64.to_radians() {
        return Err(DxlError::Calibration(format!(
            "the gripper moved only {:.1}° between open (calibration pose) and closed (check pose): open it fully, then close it fully",
            span.abs().to_degrees()
        )));
    }
    let cal = Calibration {
        adapter: adapter.into(),
        port: port.into(),
        baud,
        joint_ids: JOINT_IDS,
        gripper_id: GRIPPER_ID,
        quarter_turns,
        signs,
        gripper_open_rad: at_calib.gripper,
        gripper_closed_rad: at_check.gripper,
        calib_pose: CALIB_POSE,
        check_pose: CHECK_POSE,
        check_tolerance_rad: DEFAULT_CHECK_TOLERANCE_RAD,
        residual_rad: residual,
    };
    let mut map = JointMap::new(&cal);
    let q = map.map(&at_check.joints);
    cal.check(&q, cal.gripper(at_check.gripper))?;
    Ok(cal)
}

/// Maps raw servo angles to joint angles with a calibration, unwrapping turns: the first reading
/// picks, per joint, the turn that lies within ±π of the calibration pose (so a servo that reads
/// 359° after a power cycle maps next to 0° where it belongs); later readings follow continuously.
#[derive(Debug, Clone, Copy)]
pub struct JointMap {
    offsets: [f64; 7],
    signs: [f64; 7],
    reference: [f64; 7],
    turns: Option<[f64; 7]>,
    last_raw: [f64; 7],
}

impl JointMap {
    /// A map for a calibration.
    pub fn new(cal: &Calibration) -> Self {
        Self {
            offsets: cal.offsets(),
            signs: cal.signs,
            reference: cal.calib_pose,
            turns: None,
            last_raw: [0.0; 7],
        }
    }

    /// Forgets the turn history (after a power cycle or reconnect).
    pub fn reset(&mut self) {
        self.turns = None;
    }

    /// Joint angles for raw servo angles (rad). Allocation-free.
    pub fn map(&mut self, raw: &[f64; 7]) -> [f64; 7] {
        let mut q = [0.0; 7];
        match &mut self.turns {
            None => {
                let mut turns = [0.0; 7];
                for j in 0..7 {
                    let base = self.signs[j] * (raw[j] - self.offsets[j]);
                    turns[j] = ((base - self.reference[j]) / TAU).round();
                    q[j] = base - TAU * turns[j];
                }
                self.turns = Some(turns);
            }
            Some(turns) => {
                for j in 0..7 {
                    // A jump of more than half a turn between two reads is a wrap of the reading.
                    // (A power cycle also shifts a reading by whole turns.)
                    let d = raw[j] - self.last_raw[j];
                    if d.abs() > PI {
                        turns[j] += self.signs[j] * (d / TAU).round();
                    }
                    q[j] = self.signs[j] * (raw[j] - self.offsets[j]) - TAU * turns[j];
                }
            }
        }
        self.last_raw = *raw;
        q
    }
}

/// A calibration file: one calibration per adapter serial number.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// Calibrations keyed by adapter serial number.
    #[serde(default)]
    pub adapters: BTreeMap<String, Calibration>,
}

impl CalibrationFile {
    /// Loads a file; a missing file is an empty one.
    pub fn load(path: &Path) -> Result<Self, DxlError> {
        match std::fs::read_to_string(path) {
            Ok(text) => {
                let file: Self = toml::from_str(&text).map_err(|e| {
                    DxlError::Config(format!(
                        "calibration file {}: {}",
                        path.display(),
                        e.message().trim()
                    ))
                })?;
                for (serial, c) in &file.adapters {
                    c.validate().map_err(|e| {
                        DxlError::Config(format!(
                            "calibration file {}: {}",
                            path.display(),
                            e.within(&format!("adapters.{serial}"))
                        ))
                    })?;
                }
                Ok(file)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self::default()),
            Err(source) => Err(DxlError::Io {
                port: path.display().to_string(),
                source,
            }),
        }
    }

    /// Saves the file (atomically: write a temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), DxlError> {
        let text = toml::to_string_pretty(self)
            .map_err(|e| DxlError::Config(format!("calibration file: {e}")))?;
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(|source| DxlError::Io {
                port: dir.display().to_string(),
                source,
            })?;
        }
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, path))
            .map_err(|source| DxlError::Io {
                port: path.display().to_string(),
                source,
            })
    }

    /// The calibration of an adapter, or an error saying how to make one.
    pub fn get(&self, adapter: &str, port: &str, path: &Path) -> Result<&Calibration, DxlError> {
        self.adapters.get(adapter).ok_or_else(|| {
            DxlError::Calibration(format!(
                "no calibration for adapter {adapter} in {}: run `unibidex leader calibrate --port {port} --calib {}`",
                path.display(),
                path.display()
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Raw angles a GELLO with the given mounting reads in a pose, reduced to one turn as after
    /// a power cycle.
    fn raw_for(pose: &[f64; 7], offsets: &[f64; 7], signs: &[f64; 7]) -> [f64; 7] {
        let mut r = [0.0; 7];
        for j in 0..7 {
            r[j] = (signs[j] * pose[j] + offsets[j]).rem_euclid(TAU);
        }
        r
    }

    #[test]
    fn recovers_gello_offsets_and_signs_modulo_turns() {
        let offsets = [
            3.0 * FRAC_PI_2,
            PI,
            FRAC_PI_2,
            TAU,
            PI,
            3.0 * FRAC_PI_2,
            TAU - 1f64.to_radians(),
        ];
        let signs = [1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0];
        let a = RawPose {
            joints: raw_for(&CALIB_POSE, &offsets, &signs),
            gripper: 195f64.to_radians(),
        };
        let b = RawPose {
            joints: raw_for(&CHECK_POSE, &offsets, &signs),
            gripper: 152f64.to_radians(),
        };
        // Joint 7 reads 359° in the calibration pose.
        assert!((a.joints[6].to_degrees() - 359.0).abs() < 1e-9);
        let cal = solve("X", "/dev/x", 57_600, &a, &b).expect("solves");
        assert_eq!(cal.signs, signs);
        for j in 0..7 {
            let d = wrap_pi(cal.offsets()[j] - offsets[j]);
            assert!(d.abs() < 2f64.to_radians(), "joint {j}: {d}");
        }
        // After a power cycle with joint 7 moved to +2°, the servo reads 1°: still maps to +2°.
        let mut pose = CALIB_POSE;
        pose[6] = 2f64.to_radians();
        let raw = raw_for(&pose, &offsets, &signs);
        assert!(raw[6].to_degrees() < 2.0);
        let mut m = JointMap::new(&cal);
        let q = m.map(&raw);
        for j in 0..7 {
            assert!(
                (q[j] - pose[j]).abs() < 2f64.to_radians(),
                "joint {j}: {} vs {}",
                q[j],
                pose[j]
            );
        }
        // Continuing across the wrap back to 359°.
        pose[6] = -3f64.to_radians();
        let q = m.map(&raw_for(&pose, &offsets, &signs));
        assert!((q[6] - pose[6]).abs() < 2f64.to_radians(), "{}", q[6]);
        assert!((cal.gripper(173.5f64.to_radians()) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn check_rejects_wrong_pose_with_a_helpful_message() {
        let cal = Calibration::from_gello("A1", [0.0; 7], [1.0; 7], (195.0, 152.0));
        assert!(cal.check(&CHECK_POSE, 1.0).is_ok());
        let mut q = CHECK_POSE;
        q[2] += 0.5;
        let e = cal.check(&q, 1.0).expect_err("joint 3 is off").to_string();
        assert!(e.contains("joint 3") && e.contains("calibrate"), "{e}");
    }

    #[test]
    fn solve_rejects_a_joint_that_did_not_move() {
        let a = RawPose {
            joints: [1.0; 7],
            gripper: 3.4,
        };
        let b = RawPose {
            joints: [1.0; 7],
            gripper: 2.6,
        };
        assert!(solve("X", "p", 57_600, &a, &b).is_err());
    }

    #[test]
    fn file_round_trips() {
        let dir = std::env::temp_dir().join(format!("dxl-cal-{}", std::process::id()));
        let path = dir.join("leader.toml");
        let mut f = CalibrationFile::default();
        f.adapters.insert(
            "FT123".into(),
            Calibration::from_gello("FT123", [0.0; 7], [1.0; 7], (195.0, 152.0)),
        );
        f.save(&path).expect("saves");
        let g = CalibrationFile::load(&path).expect("loads");
        assert_eq!(f, g);
        assert!(g.get("nope", "/dev/x", &path).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_calibration_with_values_out_of_range_is_refused_with_its_key() {
        let dir = std::env::temp_dir().join(format!("unibidex-calib-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("c.toml");
        let mut c = Calibration::from_gello("FT1", [0.0; 7], [1.0; 7], (200.0, 150.0));
        c.signs[2] = 0.5;
        let mut f = CalibrationFile::default();
        f.adapters.insert("FT1".into(), c.clone());
        f.save(&path).expect("save");
        let e = CalibrationFile::load(&path)
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("adapters.FT1.signs[2] = 0.5: must be 1 or -1"),
            "{e}"
        );
        c.signs[2] = 1.0;
        c.check_tolerance_rad = f64::NAN;
        assert!(c.validate().is_err());
        c.check_tolerance_rad = 0.2;
        assert!(c.validate().is_ok());
        let _ = std::fs::remove_dir_all(dir);
    }
}
