//! Validation of the config file as a whole.
//!
//! Every numeric setting has a stated range (documented on its field and in `config/sim.toml`);
//! [`FileConfig::validate`] runs the library crates' own checks with the full dotted key of each
//! table, and the checks that only make sense for the file as a whole (keys that another key or a
//! flag sets, the Q_ref joints against the follower's joint limits). It is called where the
//! config is resolved ([`FileConfig::load`]), before anything moves.

use crate::config::{FileConfig, ScriptedSettings};
use crate::error::SettingsError;
use unibidex_core::setting::{Range, check};
use unibidex_core::{Arm, InvalidSetting};

/// Valid range of `engage_threshold_rad`.
pub const ENGAGE_THRESHOLD_RAD: Range = Range::open_closed(0.0, std::f64::consts::PI).unit("rad");

impl FileConfig {
    /// Checks every numeric setting of the file against its stated range. The error is one line
    /// with the full dotted key, the value and the range, e.g.
    /// `pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let within = |t: &'static str| move |e: InvalidSetting| e.within(t);
        self.pipeline.validate().map_err(within("pipeline"))?;
        self.cell.validate().map_err(within("cell"))?;
        self.sim.validate().map_err(within("sim"))?;
        self.scripted.validate().map_err(within("scripted"))?;
        check(
            "engage_threshold_rad",
            self.engage_threshold_rad,
            ENGAGE_THRESHOLD_RAD,
        )?;
        self.leader_haptics.validate()?;
        self.check_vr()?;
        self.vr.validate().map_err(SettingsError::Vr)?;
        check(
            "pedal.debounce_ms",
            self.pedal.debounce_ms as f64,
            Range::closed(0.0, 10_000.0).unit("ms"),
        )?;
        self.check_pedal_keys()?;
        // Keys that another key sets: refused rather than silently replaced.
        let defaults = unibidex_sim::SimConfig::default();
        if self.sim.mounts != defaults.mounts {
            return Err(SettingsError::SimMounts);
        }
        if self.sim.gripper.enabled != self.gripper {
            return Err(SettingsError::GripperDisagrees {
                sim: self.sim.gripper.enabled,
                gripper: self.gripper,
            });
        }
        // The start configuration and the Q_ref joints against the follower's joint limits.
        let model = self.follower_model();
        let joints = model.joints();
        for arm in Arm::BOTH {
            let q = &self.sim.home[arm];
            for (i, j) in joints.iter().enumerate().take(q.len()) {
                check(
                    &format!("sim.home.{}[{i}]", arm.name()),
                    q[i],
                    Range::closed(j.lower, j.upper).unit("rad"),
                )?;
            }
        }
        let qref = self.qref_set()?;
        let limits = unibidex_pipeline::pipeline::arm_limits(&model, 1.0)?;
        let file = match &self.qref {
            Some(p) => format!("the Q_ref file {}", p.display()),
            None => "the shipped Q_ref set".to_string(),
        };
        qref.check_limits(&limits)
            .map_err(|source| SettingsError::QRefLimits { file, source })?;
        Ok(())
    }

    /// Each pedal key has one action: a key listed under two of `toggle`, `discard` and `next`
    /// would do whichever the recorder happens to check first.
    fn check_pedal_keys(&self) -> Result<(), SettingsError> {
        let p = &self.pedal;
        let roles = [
            ("toggle", &p.toggle),
            ("discard", &p.discard),
            ("next", &p.next),
        ];
        for (i, (a, keys_a)) in roles.iter().enumerate() {
            for (b, keys_b) in &roles[i + 1..] {
                if let Some(k) = keys_a.iter().find(|k| keys_b.contains(k)) {
                    return Err(SettingsError::PedalKeyTwice {
                        first: a,
                        second: b,
                        key: k.name().to_string(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The `[vr]` settings the server does not check itself.
    fn check_vr(&self) -> Result<(), InvalidSetting> {
        check(
            "vr.stale_ms",
            self.vr.stale_ms as f64,
            Range::closed(1.0, 10_000.0).unit("ms"),
        )?;
        let c = &self.vr.controls;
        let unit = Range::closed(0.0, 1.0);
        check(
            "vr.controls.engage_threshold",
            f64::from(c.engage_threshold),
            unit,
        )?;
        check(
            "vr.controls.release_threshold",
            f64::from(c.release_threshold),
            unit,
        )?;
        check(
            "vr.controls.trigger_deadzone",
            f64::from(c.trigger_deadzone),
            unit,
        )
    }
}

impl ScriptedSettings {
    /// Checks the rates and the noise against the scripted operator's stated ranges.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        use unibidex_runtime::scripted::{NOISE_M_RANGE, RATE_HZ_RANGE};
        check("vr_rate_hz", self.vr_rate_hz, RATE_HZ_RANGE)?;
        check("lf_rate_hz", self.lf_rate_hz, RATE_HZ_RANGE)?;
        check("noise_m", self.noise_m, NOISE_M_RANGE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_config_is_valid() {
        FileConfig::default().validate().expect("defaults");
    }
}
