//! Stored friction identifications, one per follower arm (`unibidex haptics identify`).
//!
//! A TOML file keyed by the arm's name (`sim/left`, `sim/right` for the simulated cell,
//! `xarm/IP` for an xArm controller), like the leader calibration file is keyed by adapter serial
//! number. Each entry holds what [`super::identify::FrictionFit`] found and the torque offsets
//! that go with it (the configured offsets plus the fitted ones), so that a session's estimator
//! can load it with [`super::Haptics::apply_identification`].

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use unibidex_core::JointVec;

use super::friction::Friction;
use super::identify::FrictionFit;

/// One arm's identified friction and torque offsets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmIdentification {
    /// Coulomb friction of each joint (smooth sign), N·m.
    pub friction_coulomb_nm: [f64; 7],
    /// Viscous friction of each joint, N·m·s/rad.
    pub friction_viscous_nm_s: [f64; 7],
    /// Velocity scale of the Coulomb term's smooth sign, rad/s.
    pub friction_velocity_rad_s: f64,
    /// Torque offset of each joint to use (replaces `haptics.torque_offset`), N·m.
    pub torque_offset: [f64; 7],
    /// RMS of the free-space estimate before the fit, per joint, N·m.
    pub rms_before_nm: [f64; 7],
    /// RMS of the fit residual, per joint, N·m.
    pub rms_after_nm: [f64; 7],
    /// Samples the fit used.
    pub samples: u64,
    /// What the sweeps ran on (e.g. `simulated cell`, `xArm at 192.168.1.10`).
    pub source: String,
    /// Payload beyond the follower model's own, kg: the configured one and the identified one
    /// together (replaces `haptics.payload_mass_kg`; 0: none).
    #[serde(default)]
    pub payload_mass_kg: f64,
    /// The payload's centre of mass in the flange frame, m.
    #[serde(default)]
    pub payload_com_m: [f64; 3],
}

impl ArmIdentification {
    /// The entry for a fit made with the configured torque offsets `base_offset`.
    pub fn from_fit(fit: &FrictionFit, base_offset: &[f64; 7], source: &str) -> Self {
        let arr = |v: &JointVec| -> [f64; 7] { std::array::from_fn(|i| v[i]) };
        Self {
            friction_coulomb_nm: arr(&fit.friction.coulomb),
            friction_viscous_nm_s: arr(&fit.friction.viscous),
            friction_velocity_rad_s: fit.friction.velocity_scale,
            torque_offset: std::array::from_fn(|i| base_offset[i] + fit.offset[i]),
            rms_before_nm: arr(&fit.rms_before),
            rms_after_nm: arr(&fit.rms_after),
            samples: fit.samples,
            source: source.to_string(),
            payload_mass_kg: 0.0,
            payload_com_m: [0.0; 3],
        }
    }

    /// The entry for a fit with a payload, made with the configured torque offsets
    /// `base_offset` and payload (`base_mass` kg at `base_com` m): the payloads add.
    pub fn from_payload_fit(
        fit: &super::identify::PayloadFit,
        base_offset: &[f64; 7],
        base_mass: f64,
        base_com: &[f64; 3],
        source: &str,
    ) -> Self {
        let mut e = Self::from_fit(&fit.friction, base_offset, source);
        let m = base_mass + fit.mass_kg;
        if m > 0.0 {
            e.payload_mass_kg = m;
            e.payload_com_m =
                std::array::from_fn(|i| (base_mass * base_com[i] + fit.mass_kg * fit.com_m[i]) / m);
        }
        e
    }

    /// The friction model of the entry.
    pub fn friction(&self) -> Friction {
        Friction {
            coulomb: JointVec::from(self.friction_coulomb_nm),
            viscous: JointVec::from(self.friction_viscous_nm_s),
            velocity_scale: self.friction_velocity_rad_s,
        }
    }

    /// Checks that every value is finite and within the ranges the configuration allows.
    pub fn validate(&self) -> Result<(), String> {
        let each = |name: &str, v: &[f64], lim: f64| -> Result<(), String> {
            match v.iter().position(|x| !(x.is_finite() && x.abs() <= lim)) {
                Some(i) => Err(format!(
                    "{name}[{i}] = {} is not a finite value within ±{lim}",
                    v[i]
                )),
                None => Ok(()),
            }
        };
        each("friction_coulomb_nm", &self.friction_coulomb_nm, 50.0)?;
        each("friction_viscous_nm_s", &self.friction_viscous_nm_s, 100.0)?;
        each("torque_offset", &self.torque_offset, 100.0)?;
        let m = self.payload_mass_kg;
        if !(m.is_finite() && (0.0..=20.0).contains(&m)) {
            return Err(format!("payload_mass_kg = {m} is outside [0, 20] kg"));
        }
        each("payload_com_m", &self.payload_com_m, 1.0)?;
        let v = self.friction_velocity_rad_s;
        if !(v.is_finite() && v > 0.0 && v <= 1.0) {
            return Err(format!(
                "friction_velocity_rad_s = {v} is outside (0, 1] rad/s"
            ));
        }
        Ok(())
    }
}

/// Why an identification file could not be read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The file could not be read or written.
    #[error("haptics identification file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a valid identification file.
    #[error("haptics identification file {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file has no entry for an arm.
    #[error(
        "haptics identification file {path} has no entry for arm `{arm}`: run `unibidex haptics identify` first"
    )]
    Missing {
        /// The file.
        path: PathBuf,
        /// The arm's name.
        arm: String,
    },
}

/// An identification file: one entry per arm name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentificationFile {
    /// Entries keyed by arm name.
    #[serde(default)]
    pub arms: BTreeMap<String, ArmIdentification>,
}

impl IdentificationFile {
    /// Loads a file; a missing file is an empty one.
    pub fn load(path: &Path) -> Result<Self, StoreError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(source) => {
                return Err(StoreError::Io {
                    path: path.to_path_buf(),
                    source,
                });
            }
        };
        let file: Self = toml::from_str(&text).map_err(|e| StoreError::Invalid {
            path: path.to_path_buf(),
            message: e.message().trim().to_string(),
        })?;
        for (name, entry) in &file.arms {
            entry.validate().map_err(|m| StoreError::Invalid {
                path: path.to_path_buf(),
                message: format!("arms.\"{name}\": {m}"),
            })?;
        }
        Ok(file)
    }

    /// Saves the file atomically (a temporary file, then a rename), creating its directory.
    pub fn save(&self, path: &Path) -> Result<(), StoreError> {
        let io = |source| StoreError::Io {
            path: path.to_path_buf(),
            source,
        };
        let text = toml::to_string_pretty(self).map_err(|e| StoreError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, path))
            .map_err(io)
    }

    /// The entry of `arm`, or an error saying how to make one.
    pub fn get(&self, arm: &str, path: &Path) -> Result<&ArmIdentification, StoreError> {
        self.arms.get(arm).ok_or_else(|| StoreError::Missing {
            path: path.to_path_buf(),
            arm: arm.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry() -> ArmIdentification {
        ArmIdentification {
            friction_coulomb_nm: [-1.0, -2.0, 0.5, 0.3, 0.1, 0.0, 0.0],
            friction_viscous_nm_s: [0.1; 7],
            friction_velocity_rad_s: 0.02,
            torque_offset: [0.01; 7],
            rms_before_nm: [1.0; 7],
            rms_after_nm: [0.1; 7],
            samples: 4750,
            source: "simulated cell".into(),
            payload_mass_kg: 0.5,
            payload_com_m: [0.0, 0.0, 0.05],
        }
    }

    #[test]
    fn round_trips_and_refuses_bad_entries() {
        let dir = std::env::temp_dir().join(format!("unibidex-hid-{}", std::process::id()));
        let path = dir.join("haptics.toml");
        assert_eq!(
            IdentificationFile::load(&path).unwrap(),
            IdentificationFile::default()
        );
        let mut f = IdentificationFile::default();
        f.arms.insert("sim/left".into(), entry());
        f.save(&path).unwrap();
        let back = IdentificationFile::load(&path).unwrap();
        assert_eq!(back, f);
        assert!(back.get("sim/left", &path).is_ok());
        let e = back.get("sim/right", &path).unwrap_err().to_string();
        assert!(
            e.contains("sim/right") && e.contains("haptics identify"),
            "{e}"
        );
        let text = std::fs::read_to_string(&path).unwrap().replace(
            "friction_velocity_rad_s = 0.02",
            "friction_velocity_rad_s = -1.0",
        );
        std::fs::write(&path, text).unwrap();
        let e = IdentificationFile::load(&path).unwrap_err().to_string();
        assert!(e.contains("friction_velocity_rad_s"), "{e}");
        std::fs::write(&path, "arms = 3").unwrap();
        assert!(IdentificationFile::load(&path).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
