//! Typed configuration of every pipeline stage (one TOML table per stage).
//!
//! Every table uses `deny_unknown_fields` and defaults, so a config file only names what it changes
//! and a typo is an error, not a silently ignored setting.

use serde::{Deserialize, Serialize};
use unibidex_core::InvalidSetting;
use unibidex_core::setting::{Range, check, check_each, rule};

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
    ///
    /// Valid: `[10, 5000]` Hz.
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

    /// Checks every setting against its stated range (a NaN or an infinity is never valid).
    /// Keys in the error are relative to the `[pipeline]` table, e.g.
    /// `safety.max_tool_speed_m_s`.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check(
            "rate_hz",
            self.rate_hz,
            Range::closed(10.0, 5000.0).unit("Hz"),
        )?;
        self.preprocess
            .validate()
            .map_err(|e| e.within("preprocess"))?;
        self.retarget.validate().map_err(|e| e.within("retarget"))?;
        self.control.validate().map_err(|e| e.within("control"))?;
        self.safety.validate().map_err(|e| e.within("safety"))?;
        self.watchdog.validate().map_err(|e| e.within("watchdog"))?;
        self.haptics.validate().map_err(|e| e.within("haptics"))?;
        // The discrete momentum observer settles without ringing only for K_O · dt ≤ 1.
        if self.haptics.observer_gain > self.rate_hz {
            return Err(rule(
                "haptics.observer_gain",
                self.haptics.observer_gain,
                format!("must be at most rate_hz = {} (K_O · dt ≤ 1)", self.rate_hz),
            ));
        }
        Ok(())
    }
}

impl PreprocessConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let angle = Range::closed(-360.0, 360.0).unit("degrees");
        check_each("vr_to_robot_rpy_deg", &self.vr_to_robot_rpy_deg, angle)?;
        check_each(
            "leader_to_robot_rpy_deg",
            &self.leader_to_robot_rpy_deg,
            angle,
        )?;
        check(
            "spike_position_m",
            self.spike_position_m,
            Range::open_closed(0.0, 10.0).unit("m"),
        )?;
        check(
            "spike_rotation_deg",
            self.spike_rotation_deg,
            Range::open_closed(0.0, 360.0).unit("degrees"),
        )?;
        check(
            "spike_joint_rad",
            self.spike_joint_rad,
            Range::open_closed(0.0, 10.0).unit("rad"),
        )?;
        check(
            "spike_persist_samples",
            f64::from(self.spike_persist_samples),
            Range::closed(0.0, 100_000.0),
        )?;
        check(
            "stale_timeout_s",
            self.stale_timeout_s,
            Range::open_closed(0.0, 10.0).unit("s"),
        )?;
        check(
            "one_euro_min_cutoff_hz",
            self.one_euro_min_cutoff_hz,
            Range::closed(0.0, 1000.0).unit("Hz"),
        )?;
        check(
            "one_euro_beta",
            self.one_euro_beta,
            Range::closed(0.0, 1000.0),
        )?;
        check(
            "one_euro_d_cutoff_hz",
            self.one_euro_d_cutoff_hz,
            Range::open_closed(0.0, 1000.0).unit("Hz"),
        )
    }
}

impl RetargetConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check(
            "translation_scale",
            self.translation_scale,
            Range::open_closed(0.0, 10.0),
        )
    }
}

impl ControlConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let smoothing = Range::closed(0.0, 10.0).unit("s");
        check("damping", self.damping, Range::closed(0.0, 10.0))?;
        check(
            "singular_damping",
            self.singular_damping,
            Range::closed(0.0, 10.0),
        )?;
        check(
            "manipulability_threshold",
            self.manipulability_threshold,
            Range::closed(0.0, 1.0),
        )?;
        check(
            "joint_matching_weight",
            self.joint_matching_weight,
            Range::closed(0.0, 100.0),
        )?;
        check(
            "rotation_weight",
            self.rotation_weight,
            Range::open_closed(0.0, 100.0).unit("m/rad"),
        )?;
        check(
            "max_position_error_m",
            self.max_position_error_m,
            Range::open_closed(0.0, 10.0).unit("m"),
        )?;
        check(
            "max_rotation_error_rad",
            self.max_rotation_error_rad,
            Range::open_closed(0.0, std::f64::consts::PI).unit("rad"),
        )?;
        check(
            "nullspace_gain",
            self.nullspace_gain,
            Range::closed(0.0, 1.0),
        )?;
        check("kp", self.kp, Range::open_closed(0.0, 1000.0).unit("1/s"))?;
        check("kd", self.kd, Range::closed(0.0, 1.0).unit("s"))?;
        check("kd_smoothing_s", self.kd_smoothing_s, smoothing)?;
        check(
            "feedforward_smoothing_s",
            self.feedforward_smoothing_s,
            smoothing,
        )?;
        check("naive_lf_smoothing_s", self.naive_lf_smoothing_s, smoothing)
    }
}

impl SafetyConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check(
            "joint_margin_rad",
            self.joint_margin_rad,
            Range::closed(0.0, 0.5).unit("rad"),
        )?;
        check(
            "velocity_scale",
            self.velocity_scale,
            Range::open_closed(0.0, 1.0),
        )?;
        check(
            "acceleration_limit",
            self.acceleration_limit,
            Range::open_closed(0.0, 1000.0).unit("rad/s²"),
        )?;
        check(
            "max_tool_speed_m_s",
            self.max_tool_speed_m_s,
            Range::open_closed(0.0, 10.0).unit("m/s"),
        )?;
        check(
            "link_radius_m",
            self.link_radius_m,
            Range::closed(0.0, 0.5).unit("m"),
        )?;
        check(
            "inter_arm_stop_m",
            self.inter_arm_stop_m,
            Range::closed(0.0, 1.0).unit("m"),
        )?;
        check(
            "inter_arm_slow_m",
            self.inter_arm_slow_m,
            Range::open_closed(0.0, 2.0).unit("m"),
        )?;
        if self.inter_arm_slow_m <= self.inter_arm_stop_m {
            return Err(rule(
                "inter_arm_slow_m",
                self.inter_arm_slow_m,
                format!("must exceed inter_arm_stop_m ({} m)", self.inter_arm_stop_m),
            ));
        }
        Ok(())
    }
}

impl WatchdogConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check(
            "max_measured_jump_rad",
            self.max_measured_jump_rad,
            Range::open_closed(0.0, 10.0).unit("rad"),
        )?;
        check(
            "max_ik_step_rad",
            self.max_ik_step_rad,
            Range::open_closed(0.0, 10.0).unit("rad"),
        )?;
        check(
            "command_tolerance",
            self.command_tolerance,
            Range::closed(1.0, 10.0),
        )?;
        check("hold_s", self.hold_s, Range::closed(0.0, 60.0).unit("s"))
    }
}

impl HapticsConfig {
    /// Checks every setting against its stated range.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check_each(
            "torque_offset",
            &self.torque_offset,
            Range::closed(-100.0, 100.0).unit("N·m"),
        )?;
        check_each("torque_scale", &self.torque_scale, Range::closed(0.0, 10.0))?;
        check(
            "contact_on_nm",
            self.contact_on_nm,
            Range::closed(0.0, 100.0).unit("N·m"),
        )?;
        check(
            "contact_off_nm",
            self.contact_off_nm,
            Range::closed(0.0, self.contact_on_nm).unit("N·m"),
        )?;
        check(
            "deadband_nm",
            self.deadband_nm,
            Range::closed(0.0, 100.0).unit("N·m"),
        )?;
        check(
            "smoothing_s",
            self.smoothing_s,
            Range::closed(0.0, 10.0).unit("s"),
        )?;
        check("leader_gain", self.leader_gain, Range::closed(0.0, 10.0))?;
        check(
            "leader_max_nm",
            self.leader_max_nm,
            Range::closed(0.0, 10.0).unit("N·m"),
        )?;
        check(
            "vibration_full_scale_nm",
            self.vibration_full_scale_nm,
            Range::open_closed(0.0, 1000.0).unit("N·m"),
        )?;
        check(
            "vibration_gamma",
            self.vibration_gamma,
            Range::open_closed(0.0, 3.0),
        )?;
        check("vibration_min", self.vibration_min, Range::closed(0.0, 1.0))?;
        check(
            "observer_gain",
            self.observer_gain,
            Range::closed(1.0, 1000.0).unit("1/s"),
        )?;
        check_each(
            "friction_coulomb_nm",
            &self.friction_coulomb_nm,
            Range::closed(-50.0, 50.0).unit("N·m"),
        )?;
        check_each(
            "friction_viscous_nm_s",
            &self.friction_viscous_nm_s,
            Range::closed(-100.0, 100.0).unit("N·m·s/rad"),
        )?;
        check(
            "friction_velocity_rad_s",
            self.friction_velocity_rad_s,
            Range::open_closed(0.0, 1.0).unit("rad/s"),
        )?;
        check(
            "payload_mass_kg",
            self.payload_mass_kg,
            Range::closed(0.0, 20.0).unit("kg"),
        )?;
        check_each(
            "payload_com_m",
            &self.payload_com_m,
            Range::closed(-1.0, 1.0).unit("m"),
        )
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
    ///
    /// Valid: each angle within `[-360, 360]` degrees.
    pub vr_to_robot_rpy_deg: [f64; 3],
    /// Rotation from a leader arm's base frame to the follower's base frame (identity for a
    /// leader mounted like the follower).
    ///
    /// Valid: each angle within `[-360, 360]` degrees.
    pub leader_to_robot_rpy_deg: [f64; 3],
    /// Position jump per tick above which a sample is held instead of followed, m.
    ///
    /// Valid: `(0, 10]` m.
    pub spike_position_m: f64,
    /// Rotation jump per tick above which a sample is held instead of followed, degrees.
    ///
    /// Valid: `(0, 360]` degrees.
    pub spike_rotation_deg: f64,
    /// Leader joint jump per tick above which a sample is held, rad.
    ///
    /// Valid: `(0, 10]` rad.
    pub spike_joint_rad: f64,
    /// A jump that persists this many consecutive samples is accepted (and re-anchored, so the arm
    /// does not jump).
    ///
    /// Valid: `[0, 100000]` (0 accepts every jump at once).
    pub spike_persist_samples: u32,
    /// A sample older than this is a dropout, seconds.
    ///
    /// Valid: `(0, 10]` s.
    pub stale_timeout_s: f64,
    /// One-Euro filter: minimum cutoff, Hz (0 disables smoothing).
    ///
    /// Valid: `[0, 1000]` Hz.
    pub one_euro_min_cutoff_hz: f64,
    /// One-Euro filter: speed coefficient.
    ///
    /// Valid: `[0, 1000]`.
    pub one_euro_beta: f64,
    /// One-Euro filter: derivative cutoff, Hz.
    ///
    /// Valid: `(0, 1000]` Hz.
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
    ///
    /// Valid: `(0, 10]`.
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
    ///
    /// Valid: `[0, 10]`.
    pub damping: f64,
    /// Extra damping added near singularities, scaled by how far the manipulability drops below
    /// `manipulability_threshold` (0 disables).
    ///
    /// Valid: `[0, 10]`.
    pub singular_damping: f64,
    /// Manipulability below which the extra damping ramps in.
    ///
    /// Valid: `[0, 1]`.
    pub manipulability_threshold: f64,
    /// w_q in Eq. (1): weight of the joint-matching term (leader modality only).
    ///
    /// Valid: `[0, 100]`.
    pub joint_matching_weight: f64,
    /// How `dq_C` is formed.
    pub joint_matching: JointMatching,
    /// Weight of the rotation rows of the Cartesian error, relative to the position rows (m/rad).
    ///
    /// Valid: `(0, 100]` m/rad.
    pub rotation_weight: f64,
    /// Largest Cartesian position error the P term acts on, m (larger errors are shortened).
    ///
    /// Valid: `(0, 10]` m.
    pub max_position_error_m: f64,
    /// Largest Cartesian rotation error the P term acts on, rad.
    ///
    /// Valid: `(0, π]` rad.
    pub max_rotation_error_rad: f64,
    /// k_n: gain of the null-space pull toward the nearest Q_ref pair (fraction of the posture
    /// error removed per tick, within the null space).
    ///
    /// Valid: `[0, 1]`.
    pub nullspace_gain: f64,
    /// Proportional gain of the PD law on the pose (or joint) error, 1/s.
    ///
    /// Valid: `(0, 1000]` 1/s.
    pub kp: f64,
    /// Derivative gain of the PD law (on the low-passed rate of change of the joint velocity
    /// command), s.
    ///
    /// Valid: `[0, 1]` s.
    pub kd: f64,
    /// Time constant of the low-pass on the PD law's derivative, s.
    ///
    /// Valid: `[0, 10]` s.
    pub kd_smoothing_s: f64,
    /// Feed the target's own velocity forward (CLIK: `q̇ = J⁺(ẋ_des + k_p e)`), so the tool does
    /// not lag a moving target by `v/k_p`.
    pub feedforward: bool,
    /// Time constant of the low-pass on the target velocity, s (device samples arrive at their own
    /// rate, so the raw target velocity is a pulse train).
    ///
    /// Valid: `[0, 10]` s.
    pub feedforward_smoothing_s: f64,
    /// Time constant of the leader-joint smoothing of the naive-lf baseline, s.
    ///
    /// Valid: `[0, 10]` s.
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
    ///
    /// Valid: `[0, 0.5]` rad.
    pub joint_margin_rad: f64,
    /// Fraction of the model's joint velocity limit that commands may use.
    ///
    /// Valid: `(0, 1]`.
    pub velocity_scale: f64,
    /// Joint acceleration limit, rad/s².
    ///
    /// Valid: `(0, 1000]` rad/s².
    pub acceleration_limit: f64,
    /// Largest tool (flange or TCP) linear speed, m/s (the xArm's own Cartesian limit is 1 m/s).
    ///
    /// Valid: `(0, 10]` m/s.
    pub max_tool_speed_m_s: f64,
    /// Capsule radius of the arm links for the inter-arm distance, m.
    ///
    /// Valid: `[0, 0.5]` m.
    pub link_radius_m: f64,
    /// Below this capsule distance, motion that brings the arms closer is slowed, m.
    ///
    /// Valid: `(0, 2]` m, and above `inter_arm_stop_m`.
    pub inter_arm_slow_m: f64,
    /// At this capsule distance, motion that brings the arms closer is stopped, m.
    ///
    /// Valid: `[0, 1]` m.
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
    ///
    /// Valid: `(0, 10]` rad.
    pub max_measured_jump_rad: f64,
    /// Trip when a control law asks for a joint increment larger than this in one tick, rad
    /// (0.05 rad per tick is 12.5 rad/s at 250 Hz, four times the joint speed limit).
    ///
    /// Valid: `(0, 10]` rad.
    pub max_ik_step_rad: f64,
    /// Trip when a final velocity command exceeds the limit by this factor.
    ///
    /// Valid: `[1, 10]`.
    pub command_tolerance: f64,
    /// How long the arms are held after a trip before control resumes (re-anchored), s.
    ///
    /// Valid: `[0, 60]` s.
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
    ///
    /// Valid: each within `[-100, 100]` N·m.
    pub torque_offset: [f64; 7],
    /// Per-joint scale applied to the measured torque before subtracting gravity.
    ///
    /// Valid: each within `[0, 10]`.
    pub torque_scale: [f64; 7],
    /// Deadband on each joint's external torque, N·m.
    ///
    /// Valid: `[0, 100]` N·m.
    pub deadband_nm: f64,
    /// Low-pass time constant of the external torque, s.
    ///
    /// Valid: `[0, 10]` s.
    pub smoothing_s: f64,
    /// Gain from follower external torque to leader joint torque.
    ///
    /// Valid: `[0, 10]`.
    pub leader_gain: f64,
    /// Largest leader joint torque rendered, N·m.
    ///
    /// Valid: `[0, 10]` N·m.
    pub leader_max_nm: f64,
    /// The estimate's largest joint (before the deadband) at which VR vibration is full, N·m.
    /// Vibration plays only in contact (see `contact_on_nm`), with the intensity curve of
    /// [`crate::haptics::vibration_intensity`].
    ///
    /// Valid: `(0, 1000]` N·m.
    pub vibration_full_scale_nm: f64,
    /// Exponent `γ` of the vibration's power law on the contact's size above the detection
    /// threshold (below 1: compressive, so light contacts stay perceptible).
    ///
    /// Valid: `(0, 3]`.
    pub vibration_gamma: f64,
    /// Vibration intensity at the detection threshold (the weakest contact), 0..1.
    ///
    /// Valid: `[0, 1]`.
    pub vibration_min: f64,
    /// How the external torque is estimated: `"momentum"` (the generalised-momentum observer on
    /// the model's dynamics, the default) or `"static"` (the paper's `τ_meas − g(q)`, exact only at
    /// rest).
    pub estimator: HapticsEstimator,
    /// Gain `K_O` of the momentum observer, 1/s: the estimate follows the external torque as a
    /// first-order filter with time constant `1/K_O`. A higher gain reacts faster but passes more
    /// of the timing mismatch between the measured torques and velocities as false torque in fast
    /// motion. Default 30/s (33 ms).
    ///
    /// Valid: `[1, 1000]` 1/s, and at most the control rate (`K_O · dt ≤ 1`).
    pub observer_gain: f64,
    /// Coulomb friction of each follower joint (smooth sign), N·m, as identified. A negative value
    /// is not friction but a measurement bias of the same form, which it absorbs (the simulated
    /// cell's servo-joint mode has one, of about −0.6 to −2 N·m on joints 1–4).
    ///
    /// Valid: each within `[-50, 50]` N·m.
    pub friction_coulomb_nm: [f64; 7],
    /// Viscous friction of each follower joint, N·m·s/rad, as identified (signed like
    /// `friction_coulomb_nm`).
    ///
    /// Valid: each within `[-100, 100]` N·m·s/rad.
    pub friction_viscous_nm_s: [f64; 7],
    /// Velocity scale `v_s` of the Coulomb term's smooth sign `tanh(q̇ / v_s)`, rad/s.
    ///
    /// Valid: `(0, 1]` rad/s.
    pub friction_velocity_rad_s: f64,
    /// Payload carried beyond the follower model's own (the model includes the gripper when one
    /// is mounted), kg; a point mass at `payload_com_m`.
    ///
    /// Valid: `[0, 20]` kg.
    pub payload_mass_kg: f64,
    /// The payload's centre of mass in the flange frame, m.
    ///
    /// Valid: each within `[-1, 1]` m.
    pub payload_com_m: [f64; 3],
    /// Contact is reported when the largest joint of the external-torque estimate (before the
    /// deadband) reaches this, N·m (see [`crate::haptics::contact`]); 0 turns detection off.
    ///
    /// Valid: `[0, 100]` N·m.
    pub contact_on_nm: f64,
    /// Contact ends when every joint of the estimate is below this, N·m (hysteresis).
    ///
    /// Valid: `[0, 100]` N·m, and at most `contact_on_nm`.
    pub contact_off_nm: f64,
}

/// How [`HapticsConfig`] estimates the external joint torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HapticsEstimator {
    /// Generalised-momentum observer on the model's dynamics and the friction model.
    #[default]
    Momentum,
    /// `τ_meas − g(q)`: reports the arm's own inertia, Coriolis forces and friction in motion.
    Static,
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
            vibration_gamma: 0.5,
            vibration_min: 0.15,
            estimator: HapticsEstimator::Momentum,
            observer_gain: 30.0,
            friction_coulomb_nm: [0.0; 7],
            friction_viscous_nm_s: [0.0; 7],
            friction_velocity_rad_s: 0.02,
            payload_mass_kg: 0.0,
            payload_com_m: [0.0; 3],
            contact_on_nm: 1.0,
            contact_off_nm: 0.5,
        }
    }
}
