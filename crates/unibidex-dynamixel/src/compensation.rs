//! What a leader arm's servos render: gravity compensation of the leader itself from its own
//! model, light viscous damping, and the follower's contact torque on top, scaled, bounded by the
//! servos' current limits, and never pushing toward a joint limit.
//!
//! The reader thread of each arm runs [`Compensator::currents`] after every bus read, with the
//! joints it has just read, so the compensation follows the arm at the bus rate whatever the
//! control loop does. The control thread only publishes the contact torque.
//!
//! **The leader's mass properties** come from a URDF ([`LeaderCompensation::urdf`]); the default
//! is the built-in [`GELLO_XARM7_URDF`], an estimate (the xArm-7 joint layout at an assumed half
//! scale; each link carries the next XL330-M288, 18 g by the ROBOTIS e-Manual, at the next
//! joint and its printed part at the segment's middle). It is not a measured leader, so gravity
//! compensation is off by default ([`LeaderCompensation::gravity`]); `unibidex leader check
//! --hold` tells whether a model holds a released arm still.
//!
//! Per joint, with `q`, `q̇` in the robot's convention (N·m):
//!
//! `τ = fade(gravity_gain · g_leader(q) − damping · q̇ + contact_gain · τ_contact)`
//! (the first two terms only with [`LeaderCompensation::gravity`] on),
//!
//! where `fade` scales the torque toward a joint limit linearly from 1 at
//! [`LeaderCompensation::limit_margin_rad`] from the limit to 0 at the limit (and beyond), so
//! nothing this module commands can drive the operator's hand into a limit; then each torque
//! becomes a goal current through the servo's torque constant, clamped to
//! [`LeaderCompensation::max_current_fraction`] of the servo's Current Limit.

use crate::DxlError;
use crate::control_table::ServoModel;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use unibidex_core::{Arm, Bimanual, JointVec};
use unibidex_model::{Data, Model, gravity_torque};

/// The built-in GELLO xArm-7 leader description (`assets/urdf/gello_xarm7.urdf`): kinematics
/// and estimated mass properties.
pub const GELLO_XARM7_URDF: &str = include_str!("../../../assets/urdf/gello_xarm7.urdf");

/// The built-in GELLO xArm-7 leader model (from [`GELLO_XARM7_URDF`]).
pub fn gello_xarm7_model() -> Result<Model, DxlError> {
    Model::from_urdf_str(GELLO_XARM7_URDF, None)
        .map_err(|e| DxlError::Config(format!("built-in leader model: {e}")))
}

/// Torque rendering of one leader arm (`[leader_haptics.left]`, `[leader_haptics.right]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LeaderCompensation {
    /// Compensate the leader's own gravity (off by default: turn it on once the leader's model
    /// holds the released arm, see `unibidex leader check --hold`).
    pub gravity: bool,
    /// Scale on the model's gravity torque, 0..1.5 (1: the model as it is).
    pub gravity_gain: f64,
    /// Viscous damping rendered with the gravity compensation, N·m·s/rad, 0..0.1 (default 0.01:
    /// 0.01 N·m at 1 rad/s, light against an XL330-M288's 0.52 N·m stall torque).
    pub damping_nm_s_per_rad: f64,
    /// Scale on the follower's contact torque (the haptic cue's `leader_torque`), 0..5.
    pub contact_gain: f64,
    /// Fraction of the servos' Current Limit (address 38) the total may use, 0..1 (default 0.8:
    /// 1400 mA on an XL330-M288, 0.50 N·m, below its 1.47 A stall current).
    pub max_current_fraction: f64,
    /// Within this distance of a joint limit, torque toward the limit fades to zero, rad
    /// (0.01..1, default 0.15).
    pub limit_margin_rad: f64,
    /// The leader's URDF with its mass properties (7 movable joints in the robot's joint order
    /// and convention); absent: the built-in estimate [`GELLO_XARM7_URDF`].
    pub urdf: Option<PathBuf>,
}

impl Default for LeaderCompensation {
    fn default() -> Self {
        Self {
            gravity: false,
            gravity_gain: 1.0,
            damping_nm_s_per_rad: 0.01,
            contact_gain: 1.0,
            max_current_fraction: 0.8,
            limit_margin_rad: 0.15,
            urdf: None,
        }
    }
}

impl LeaderCompensation {
    /// Checks every number's range; the error names the key.
    pub fn validate(&self) -> Result<(), DxlError> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(DxlError::Config(format!(
                    "leader haptics: {name} = {v} is out of range ({lo}..{hi})"
                )))
            }
        };
        check("gravity_gain", self.gravity_gain, 0.0, 1.5)?;
        check("damping_nm_s_per_rad", self.damping_nm_s_per_rad, 0.0, 0.1)?;
        check("contact_gain", self.contact_gain, 0.0, 5.0)?;
        check("max_current_fraction", self.max_current_fraction, 0.0, 1.0)?;
        check("limit_margin_rad", self.limit_margin_rad, 0.01, 1.0)
    }

    /// The leader model this configuration names.
    pub fn model(&self) -> Result<Model, DxlError> {
        match &self.urdf {
            Some(p) => Model::from_urdf_file(p, None)
                .map_err(|e| DxlError::Config(format!("leader model {}: {e}", p.display()))),
            None => gello_xarm7_model(),
        }
    }
}

/// The leader-haptics tables of a config file, one per arm.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LeaderHapticsFile {
    /// The left leader.
    pub left: LeaderCompensation,
    /// The right leader.
    pub right: LeaderCompensation,
}

impl LeaderHapticsFile {
    /// Per arm.
    pub fn arms(&self) -> Bimanual<LeaderCompensation> {
        Bimanual::new(self.left.clone(), self.right.clone())
    }

    /// Checks both arms.
    pub fn validate(&self) -> Result<(), DxlError> {
        for arm in Arm::BOTH {
            self.arms()[arm]
                .validate()
                .map_err(|e| DxlError::Config(format!("[leader_haptics.{}] {e}", arm.name())))?;
        }
        Ok(())
    }
}

/// One tick's rendered torques (robot convention, N·m), by part, before the current clamp.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rendered {
    /// Gravity compensation (zero when off).
    pub gravity: [f64; 7],
    /// Damping.
    pub damping: [f64; 7],
    /// The contact torque, scaled.
    pub contact: [f64; 7],
    /// The sum after the joint-limit fade.
    pub total: [f64; 7],
    /// The goal currents, current units (IDs 1..8; the gripper's is 0).
    pub currents: [i16; 8],
    /// Which contact command this rendering used: the version of the arm's haptic slot (0: none
    /// yet; set by the reader thread).
    pub cue: u64,
}

/// The torque rendering of one leader arm; allocation-free after construction.
#[derive(Debug, Clone)]
pub struct Compensator {
    cfg: LeaderCompensation,
    model: Model,
    data: Data<7>,
    lower: [f64; 7],
    upper: [f64; 7],
    joint_model: ServoModel,
    signs: [f64; 7],
    current_limit: u16,
}

impl Compensator {
    /// Rendering with `cfg` on a leader `model` (7 movable joints) whose joint servos are
    /// `joint_model` with the Current Limit `current_limit` (current units), mounted with the
    /// calibration's `signs` (robot joint direction → servo direction).
    pub fn new(
        cfg: &LeaderCompensation,
        model: Model,
        joint_model: ServoModel,
        signs: [f64; 7],
        current_limit: u16,
    ) -> Result<Self, DxlError> {
        cfg.validate()?;
        if model.dof() != 7 {
            return Err(DxlError::Config(format!(
                "leader model {} has {} movable joints, not 7",
                model.name(),
                model.dof()
            )));
        }
        let data =
            Data::<7>::new(&model).map_err(|e| DxlError::Config(format!("leader model: {e}")))?;
        let mut lower = [0.0; 7];
        let mut upper = [0.0; 7];
        for (j, info) in model.joints().iter().enumerate() {
            lower[j] = info.lower;
            upper[j] = info.upper;
        }
        Ok(Self {
            cfg: cfg.clone(),
            model,
            data,
            lower,
            upper,
            joint_model,
            signs,
            current_limit,
        })
    }

    /// The leader model's name.
    pub fn model_name(&self) -> &str {
        self.model.name()
    }

    /// The configuration.
    pub fn config(&self) -> &LeaderCompensation {
        &self.cfg
    }

    /// The current bound of each joint servo, current units.
    pub fn current_bound(&self) -> u16 {
        let frac = self.cfg.max_current_fraction.clamp(0.0, 1.0);
        (f64::from(self.current_limit) * frac) as u16
    }

    /// The model's gravity torque at `q` (robot convention, N·m), whether or not compensation is
    /// on.
    pub fn model_gravity(&mut self, q: &[f64; 7]) -> [f64; 7] {
        let qv = JointVec::from_column_slice(q);
        let g = gravity_torque(&self.model, &mut self.data, &qv);
        let mut out = [0.0; 7];
        for j in 0..7 {
            out[j] = g[j];
        }
        out
    }

    /// The fade of a torque `tau` on joint `j` at `q`: 1 away from the limits, down to 0 at the
    /// limit the torque pushes toward.
    fn fade(&self, j: usize, q: f64, tau: f64) -> f64 {
        let m = self.cfg.limit_margin_rad.max(1e-3);
        let room = if tau > 0.0 {
            self.upper[j] - q
        } else if tau < 0.0 {
            q - self.lower[j]
        } else {
            return 1.0;
        };
        if room.is_nan() {
            return 0.0;
        }
        (room / m).clamp(0.0, 1.0)
    }

    /// The torques and goal currents for the joints `q` (rad) and velocities `dq` (rad/s) just
    /// read, with the contact torque `contact` (N·m, the cue's `leader_torque`). Non-finite input
    /// renders nothing on that joint (all joints when `q` is not finite).
    pub fn currents(&mut self, q: &[f64; 7], dq: &[f64; 7], contact: &[f64; 7]) -> Rendered {
        let mut r = Rendered::default();
        if !q.iter().all(|v| v.is_finite()) {
            return r;
        }
        if self.cfg.gravity {
            let g = self.model_gravity(q);
            for j in 0..7 {
                r.gravity[j] = self.cfg.gravity_gain * g[j];
            }
        }
        let bound = self.current_bound();
        let damping = if self.cfg.gravity {
            self.cfg.damping_nm_s_per_rad
        } else {
            0.0
        };
        for j in 0..7 {
            let d = -damping * dq[j];
            r.damping[j] = if d.is_finite() { d } else { 0.0 };
            let c = self.cfg.contact_gain * contact[j];
            r.contact[j] = if c.is_finite() { c } else { 0.0 };
            let sum = r.gravity[j] + r.damping[j] + r.contact[j];
            let tau = sum * self.fade(j, q[j], sum);
            r.total[j] = tau;
            r.currents[j] = self
                .joint_model
                .torque_to_current_units(tau * self.signs[j], bound);
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control_table::XL330_M288;

    fn comp(cfg: LeaderCompensation) -> Compensator {
        let model = gello_xarm7_model().expect("built-in model");
        Compensator::new(&cfg, model, XL330_M288, [1.0; 7], 1750).expect("valid")
    }

    #[test]
    fn built_in_model_is_light_and_within_the_servos() {
        let m = gello_xarm7_model().expect("parses");
        assert_eq!(m.dof(), 7);
        let mass = m.moving_mass();
        assert!((0.15..0.4).contains(&mass), "{mass} kg");
        // Over the range of joints 2, 4 and 6 (the others do not change gravity's lever), the
        // largest gravity torque (joint 2, the arm stretched out) stays within the XL330-M288's
        // full Current Limit (0.62 N·m); around the working pose within the default bound (0.8 of
        // it, 0.50 N·m). Stretched out, the default bound saturates.
        let mut c = comp(LeaderCompensation {
            gravity: true,
            ..LeaderCompensation::default()
        });
        let mut worst = 0.0f64;
        for a in 0..=20 {
            for b in 0..=20 {
                for d in 0..=10 {
                    let q = [
                        0.0,
                        -2.0 + 0.2 * f64::from(a),
                        0.0,
                        -0.19 + 0.2 * f64::from(b),
                        0.0,
                        -1.6 + 0.3 * f64::from(d),
                        0.0,
                    ];
                    let g = c.model_gravity(&q);
                    worst = g.iter().fold(worst, |m, v| m.max(v.abs()));
                }
            }
        }
        let full = XL330_M288.current_units_to_torque(1750);
        assert!(worst > 0.3 && worst < full, "{worst} vs {full}");
        let bound = XL330_M288.current_units_to_torque(c.current_bound() as i16);
        for q in [
            [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0],
            [0.3, 0.5, 0.0, 1.2, 0.0, 0.8, 0.0],
        ] {
            let g = c.model_gravity(&q);
            let m = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(m > 0.02 && m < bound, "{g:?} vs {bound}");
        }
    }

    #[test]
    fn parts_add_up_and_stay_within_the_current_bound() {
        let mut c = comp(LeaderCompensation {
            gravity: true,
            ..LeaderCompensation::default()
        });
        let q = [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0];
        let dq = [0.5; 7];
        let contact = [0.05, -0.05, 0.0, 0.1, 0.0, 0.0, 0.0];
        let r = c.currents(&q, &dq, &contact);
        let g = c.model_gravity(&q);
        for j in 0..7 {
            assert!((r.gravity[j] - g[j]).abs() < 1e-12);
            assert!((r.damping[j] + 0.005).abs() < 1e-12);
            let want = g[j] - 0.005 + contact[j];
            assert!((r.total[j] - want).abs() < 1e-12, "joint {j}");
            assert_eq!(
                r.currents[j],
                XL330_M288.torque_to_current_units(want, 1400)
            );
        }
        assert_eq!(r.currents[7], 0);
        // A huge contact torque is bounded by the current limit.
        let r = c.currents(&q, &[0.0; 7], &[100.0; 7]);
        assert!(
            r.currents[..7].iter().all(|c| *c == 1400),
            "{:?}",
            r.currents
        );
        // Off: gravity is not rendered.
        let mut off = comp(LeaderCompensation::default());
        let r = off.currents(&q, &[0.0; 7], &[0.0; 7]);
        assert_eq!(r.currents, [0; 8]);
        // Non-finite joints render nothing.
        let r = c.currents(&[f64::NAN; 7], &dq, &contact);
        assert_eq!(r.currents, [0; 8]);
    }

    #[test]
    fn never_pushes_into_a_joint_limit() {
        let mut c = comp(LeaderCompensation::default());
        // Joint 4's upper limit is 3.927 rad: a contact torque toward it fades out within
        // 0.15 rad and is zero at and past the limit; a torque away from it is untouched.
        let mut q = [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0];
        let push = [0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0];
        let mut last = f64::INFINITY;
        for k in 0..=40 {
            q[3] = 3.927 - 0.3 + 0.01 * f64::from(k);
            let r = c.currents(&q, &[0.0; 7], &push);
            if r.total[3] > 0.0 {
                assert!(r.total[3] <= last + 1e-12);
                last = r.total[3];
            }
            if q[3] >= 3.927 {
                assert!(r.total[3] <= 0.0, "at {} it pushes {}", q[3], r.total[3]);
            }
        }
        q[3] = 3.927;
        let r = c.currents(&q, &[0.0; 7], &[0.0, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0]);
        assert!(r.total[3] < -0.1);
    }

    #[test]
    fn validation_names_the_key() {
        let bad = LeaderCompensation {
            max_current_fraction: 1.5,
            ..LeaderCompensation::default()
        };
        let e = bad.validate().expect_err("out of range").to_string();
        assert!(e.contains("max_current_fraction"), "{e}");
        let f: LeaderHapticsFile = toml::from_str("[left]\ngravity = true\n").expect("parses");
        assert!(f.left.gravity && !f.right.gravity);
    }
}
