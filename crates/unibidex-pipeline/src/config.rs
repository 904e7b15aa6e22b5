//! Typed configuration of every pipeline stage (one TOML table per stage).
//!
//! Every table uses `deny_unknown_fields` and defaults, so a config file only names what it changes
//! and a typo is an error, not a silently ignored setting.

use serde::{Deserialize, Serialize};

/// Which control law turns targets into joint commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// The paper's method: Eq. (1) with joint matching and damping, plus the null-space pull toward
    /// the nearest Q_ref pair.
    #[default]
    Unibidex,
    /// Baseline: damped least-squares IK to the target pose; no joint matching, no null space, no
    /// Q_ref.
    NaiveVr,
    /// Baseline: 1:1 leader-to-follower joint copy with light smoothing; no IK.
    NaiveLf,
}

impl ControllerKind {
    /// All controllers, in report order.
    pub const ALL: [ControllerKind; 3] = [
        ControllerKind::Unibidex,
        ControllerKind::NaiveVr,
        ControllerKind::NaiveLf,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Unibidex => "unibidex",
            ControllerKind::NaiveVr => "naive-vr",
            ControllerKind::NaiveLf => "naive-lf",
        }
    }

    /// Parses a command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The whole pipeline's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The control law.
    pub controller: ControllerKind,
    /// Module 1: input preprocessing.
    pub preprocess: PreprocessConfig,
    /// Module 2: relative motion retargeting.
    pub retarget: RetargetConfig,
    /// Module 3: bimanual motion control.
    pub control: ControlConfig,
    /// Safety limits (applied to every controller alike).
    pub safety: SafetyConfig,
    /// Watchdog on abrupt motion.
    pub watchdog: WatchdogConfig,
    /// Module 4: haptic feedback.
    pub haptics: HapticsConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            rate_hz: 250.0,
            controller: ControllerKind::Unibidex,
            preprocess: PreprocessConfig::default(),
            retarget: RetargetConfig::default(),
            control: ControlConfig::default(),
            safety: SafetyConfig::default(),
            watchdog: WatchdogConfig::default(),
            haptics: HapticsConfig::default(),
        }
    }
}

impl PipelineConfig {
    /// The control period, seconds.
    pub fn dt(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Checks values that would make the pipeline misbehave. (The checks are written as
    /// `!(x > 0)` on purpose: a NaN must fail them.)
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    pub fn validate(&self) -> Result<(), crate::PipelineError> {
        let bad = |what: &'static str| Err(crate::PipelineError::Config(what));
        if !(self.rate_hz.is_finite() && self.rate_hz >= 10.0 && self.rate_hz <= 5000.0) {
            return bad("rate_hz must be within 10..=5000");
        }
        let p = &self.preprocess;
        if !(p.spike_position_m > 0.0 && p.spike_rotation_deg > 0.0) {
            return bad("preprocess spike thresholds must be > 0");
        }
        if !(p.stale_timeout_s > 0.0) {
            return bad("preprocess.stale_timeout_s must be > 0");
        }
        let c = &self.control;
        if !(c.damping >= 0.0 && c.joint_matching_weight >= 0.0 && c.nullspace_gain >= 0.0) {
            return bad("control weights and gains must be >= 0");
        }
        if !(c.rotation_weight > 0.0 && c.rotation_weight.is_finite()) {
            return bad("control.rotation_weight must be > 0");
        }
        if !(c.kp > 0.0 && c.kd >= 0.0) {
            return bad("control.kp must be > 0 and control.kd >= 0");
        }
        let s = &self.safety;
        if !(s.velocity_scale > 0.0 && s.velocity_scale <= 1.0) {
            return bad("safety.velocity_scale must be within (0, 1]");
        }
        if !(s.inter_arm_stop_m >= 0.0 && s.inter_arm_slow_m > s.inter_arm_stop_m) {
            return bad("safety.inter_arm_slow_m must exceed safety.inter_arm_stop_m >= 0");
        }
        Ok(())
    }
}

/// Module 1: input preprocessing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreprocessConfig {
    /// Rotation from a VR device frame to the robot base frame, as roll-pitch-yaw in degrees
    /// (applied as `Rz(yaw) Ry(pitch) Rx(roll)`). The default maps WebXR's y-up, −z-forward,
    /// x-right frame to the robot's z-up, x-forward, y-left frame (operator facing the way the
    /// robots face).
    pub vr_to_robot_rpy_deg: [f64; 3],
    /// Rotation from a leader arm's base frame to the follower's base frame (identity for a
    /// leader mounted like the follower).
    pub leader_to_robot_rpy_deg: [f64; 3],
    /// Position jump per tick above which a sample is held instead of followed, m.
    pub spike_position_m: f64,
    /// Rotation jump per tick above which a sample is held instead of followed, degrees.
    pub spike_rotation_deg: f64,
    /// Leader joint jump per tick above which a sample is held, rad.
    pub spike_joint_rad: f64,
    /// A jump that persists this many consecutive samples is accepted (and re-anchored, so the arm
    /// does not jump).
    pub spike_persist_samples: u32,
    /// A sample older than this is a dropout, seconds.
    pub stale_timeout_s: f64,
    /// One-Euro filter: minimum cutoff, Hz (0 disables smoothing).
    pub one_euro_min_cutoff_hz: f64,
    /// One-Euro filter: speed coefficient.
    pub one_euro_beta: f64,
    /// One-Euro filter: derivative cutoff, Hz.
    pub one_euro_d_cutoff_hz: f64,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        Self {
            vr_to_robot_rpy_deg: [90.0, 0.0, -90.0],
            leader_to_robot_rpy_deg: [0.0, 0.0, 0.0],
            spike_position_m: 0.05,
            spike_rotation_deg: 20.0,
            spike_joint_rad: 0.35,
            spike_persist_samples: 25,
            stale_timeout_s: 0.1,
            one_euro_min_cutoff_hz: 3.0,
            one_euro_beta: 0.5,
            one_euro_d_cutoff_hz: 1.0,
        }
    }
}

/// Module 2: relative motion retargeting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetargetConfig {
    /// Scale of the operator's translation (1 = same distance).
    pub translation_scale: f64,
    /// Follow the operator's rotation (false = keep the tool orientation of the engage instant).
    pub follow_rotation: bool,
}

impl Default for RetargetConfig {
    fn default() -> Self {
        Self {
            translation_scale: 1.0,
            follow_rotation: true,
        }
    }
}

/// How the joint-matching term's `dq_C` is formed from the leader joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointMatching {
    /// `dq_C` = the leader's joint increment since the previous tick.
    #[default]
    Increment,
    /// `dq_C` = leader joints minus follower joints (pulls the follower onto the leader's posture).
    Absolute,
}

/// Module 3: bimanual motion control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// μ in Eq. (1): damping of the least-squares step.
    pub damping: f64,
    /// Extra damping added near singularities, scaled by how far the manipulability drops below
    /// `manipulability_threshold` (0 disables).
    pub singular_damping: f64,
    /// Manipulability below which the extra damping ramps in.
    pub manipulability_threshold: f64,
    /// w_q in Eq. (1): weight of the joint-matching term (leader modality only).
    pub joint_matching_weight: f64,
    /// How `dq_C` is formed.
    pub joint_matching: JointMatching,
    /// Weight of the rotation rows of the Cartesian error, relative to the position rows (m/rad).
    pub rotation_weight: f64,
    /// Largest Cartesian position error the P term acts on, m (larger errors are shortened).
    pub max_position_error_m: f64,
    /// Largest Cartesian rotation error the P term acts on, rad.
    pub max_rotation_error_rad: f64,
    /// k_n: gain of the null-space pull toward the nearest Q_ref pair (fraction of the posture
    /// error removed per tick, within the null space).
    pub nullspace_gain: f64,
    /// Proportional gain of the PD law on the pose (or joint) error, 1/s.
    pub kp: f64,
    /// Derivative gain of the PD law (on the low-passed rate of change of the joint velocity
    /// command), s.
    pub kd: f64,
    /// Time constant of the low-pass on the PD law's derivative, s.
    pub kd_smoothing_s: f64,
    /// Feed the target's own velocity forward (CLIK: `q̇ = J⁺(ẋ_des + k_p e)`), so the tool does
    /// not lag a moving target by `v/k_p`.
    pub feedforward: bool,
    /// Time constant of the low-pass on the target velocity, s (device samples arrive at their own
    /// rate, so the raw target velocity is a pulse train).
    pub feedforward_smoothing_s: f64,
    /// Time constant of the leader-joint smoothing of the naive-lf baseline, s.
    pub naive_lf_smoothing_s: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            damping: 0.02,
            singular_damping: 0.05,
            manipulability_threshold: 0.04,
            joint_matching_weight: 0.1,
            joint_matching: JointMatching::Increment,
            rotation_weight: 0.5,
            max_position_error_m: 0.05,
            max_rotation_error_rad: 0.35,
            nullspace_gain: 0.004,
            kp: 15.0,
            kd: 0.005,
            kd_smoothing_s: 0.02,
            feedforward: true,
            feedforward_smoothing_s: 0.04,
            naive_lf_smoothing_s: 0.03,
        }
    }
}

/// Safety limits, the same for every controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Margin kept from every joint position limit, rad.
    pub joint_margin_rad: f64,
    /// Fraction of the model's joint velocity limit that commands may use.
    pub velocity_scale: f64,
    /// Joint acceleration limit, rad/s².
    pub acceleration_limit: f64,
    /// Largest tool (flange or TCP) linear speed, m/s (the xArm's own Cartesian limit is 1 m/s).
    pub max_tool_speed_m_s: f64,
    /// Capsule radius of the arm links for the inter-arm distance, m.
    pub link_radius_m: f64,
    /// Below this capsule distance, motion that brings the arms closer is slowed, m.
    pub inter_arm_slow_m: f64,
    /// At this capsule distance, motion that brings the arms closer is stopped, m.
    pub inter_arm_stop_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            joint_margin_rad: 0.05,
            velocity_scale: 1.0,
            acceleration_limit: 10.0,
            max_tool_speed_m_s: 1.0,
            link_radius_m: 0.05,
            inter_arm_slow_m: 0.10,
            inter_arm_stop_m: 0.02,
        }
    }
}

/// Watchdog on abrupt motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Whether the watchdog runs (on by default).
    pub enabled: bool,
    /// Trip when a measured joint moves more than this in one tick, rad.
    pub max_measured_jump_rad: f64,
    /// Trip when a control law asks for a joint increment larger than this in one tick, rad
    /// (0.05 rad per tick is 12.5 rad/s at 250 Hz, four times the joint speed limit).
    pub max_ik_step_rad: f64,
    /// Trip when a final velocity command exceeds the limit by this factor.
    pub command_tolerance: f64,
    /// How long the arms are held after a trip before control resumes (re-anchored), s.
    pub hold_s: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_measured_jump_rad: 0.1,
            max_ik_step_rad: 0.05,
            command_tolerance: 1.001,
            hold_s: 0.5,
        }
    }
}

/// Module 4: haptic feedback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HapticsConfig {
    /// Per-joint offset subtracted from the external torque estimate (calibration), N·m.
    pub torque_offset: [f64; 7],
    /// Per-joint scale applied to the measured torque before subtracting gravity.
    pub torque_scale: [f64; 7],
    /// Deadband on each joint's external torque, N·m.
    pub deadband_nm: f64,
    /// Low-pass time constant of the external torque, s.
    pub smoothing_s: f64,
    /// Gain from follower external torque to leader joint torque.
    pub leader_gain: f64,
    /// Largest leader joint torque rendered, N·m.
    pub leader_max_nm: f64,
    /// External-torque norm that maps to full VR vibration, N·m.
    pub vibration_full_scale_nm: f64,
}

impl Default for HapticsConfig {
    fn default() -> Self {
        Self {
            torque_offset: [0.0; 7],
            torque_scale: [1.0; 7],
            deadband_nm: 0.3,
            smoothing_s: 0.02,
            leader_gain: 0.05,
            leader_max_nm: 0.4,
            vibration_full_scale_nm: 8.0,
        }
    }
}
