//! Module 4, haptic feedback.
//!
//! The follower's external joint torque is estimated by a generalised-momentum observer built on
//! the model's dynamics ([`observer`]), so that it holds in motion: the arm's own inertia,
//! Coriolis forces, gravity and joint friction ([`friction`]) are accounted for, and what remains
//! is the environment's. The motor torque the observer is given is the measured joint torque
//! (from motor currents on the real arm) with the per-joint calibration,
//! `τ_m = s ⊙ τ_meas − offset`. The payload beyond the model's own (a tool, a held object) is set
//! in the configuration or with [`Haptics::set_payload`].
//!
//! The sign follows the paper's formula `τ_ext = τ_meas − g(q)`: `τ_ext` is the torque the motors
//! spend against the environment, `−Jᵀ f_env` for a force `f_env` on the tool. The static formula
//! is still available ([`HapticsEstimator::Static`]); it is exact only at rest.
//!
//! A deadband and a light low-pass follow. For the operator to feel the environment's force on an
//! isomorphic leader, the leader renders `τ_leader = −k τ_ext = k Jᵀ f_env` (clamped), and the VR
//! controller vibrates with an intensity proportional to `|τ_ext|`.

pub mod contact;
pub mod friction;
pub mod identify;
pub mod observer;
pub mod store;

use crate::PipelineError;
use crate::config::{HapticsConfig, HapticsEstimator};
use contact::{ContactDetector, ContactEdge};
use friction::Friction;
use nalgebra::{Matrix3, Vector3};
use observer::MomentumObserver;
use unibidex_core::{HapticCue, JointVec};
use unibidex_model::{Data, Inertia, Model, fk_and_jacobian, gravity_torque, momentum_terms};

/// Name of the configured payload's link in the haptics model.
const PAYLOAD_LINK: &str = "haptics_payload";

/// The haptics stage for one arm.
#[derive(Debug, Clone)]
pub struct Haptics {
    c: HapticsConfig,
    dt: f64,
    filtered: JointVec,
    /// The follower model without the configured payload.
    base: Model,
    /// The follower model with the configured payload: what the estimate is computed with.
    model: Model,
    data: Data<7>,
    observer: MomentumObserver,
    friction: Friction,
    raw: JointVec,
    contact: ContactDetector,
    contact_edge: Option<ContactEdge>,
}

fn payload_model(base: &Model, mass: f64, com: &Vector3<f64>) -> Result<Model, PipelineError> {
    if mass == 0.0 {
        return Ok(base.clone());
    }
    let payload = Inertia {
        mass,
        com: *com,
        inertia: Matrix3::zeros(),
    };
    Ok(base.clone().with_payload(PAYLOAD_LINK, &payload)?)
}

impl Haptics {
    /// A haptics stage running at period `dt` for an arm of `model` (7 joints; the payload of the
    /// configuration is added to it).
    pub fn new(config: &HapticsConfig, dt: f64, model: &Model) -> Result<Self, PipelineError> {
        let com = Vector3::from(config.payload_com_m);
        let with_payload = payload_model(model, config.payload_mass_kg, &com)?;
        let data = Data::<7>::new(&with_payload)?;
        Ok(Self {
            c: config.clone(),
            dt,
            filtered: JointVec::zeros(),
            base: model.clone(),
            model: with_payload,
            data,
            observer: MomentumObserver::new(config.observer_gain, dt),
            friction: Friction {
                coulomb: JointVec::from(config.friction_coulomb_nm),
                viscous: JointVec::from(config.friction_viscous_nm_s),
                velocity_scale: config.friction_velocity_rad_s,
            },
            raw: JointVec::zeros(),
            contact: ContactDetector::new(config.contact_on_nm, config.contact_off_nm),
            contact_edge: None,
        })
    }

    /// Sets the payload carried beyond the model's own: `mass` kg with its centre of mass `com`
    /// in the frame of the last joint (the flange), as a point mass. Rebuilds the model (this
    /// allocates: not for the control thread) and restarts the observer.
    pub fn set_payload(&mut self, mass: f64, com: &Vector3<f64>) -> Result<(), PipelineError> {
        let model = payload_model(&self.base, mass, com)?;
        self.data = Data::<7>::new(&model)?;
        self.model = model;
        self.reset();
        Ok(())
    }

    /// Sets the joint friction model (e.g. identified from free-space sweeps).
    pub fn set_friction(&mut self, friction: Friction) {
        self.friction = friction;
    }

    /// Applies an identified friction model and adds its offsets to the torque offsets.
    pub fn apply_fit(&mut self, fit: &identify::FrictionFit) {
        self.friction = fit.friction;
        for i in 0..7 {
            self.c.torque_offset[i] += fit.offset[i];
        }
        self.reset();
    }

    /// Applies a stored identification (`unibidex haptics identify`): its friction model, its
    /// torque offsets in place of the configured ones, and its payload in place of the
    /// configured one (rebuilding the model: not for the control thread).
    pub fn apply_identification(
        &mut self,
        id: &store::ArmIdentification,
    ) -> Result<(), PipelineError> {
        self.set_payload(id.payload_mass_kg, &Vector3::from(id.payload_com_m))?;
        self.friction = id.friction();
        self.c.torque_offset = id.torque_offset;
        self.reset();
        Ok(())
    }

    /// The per-joint torque offsets in use (`torque_offset` plus identified offsets), N·m.
    pub fn torque_offset(&self) -> [f64; 7] {
        self.c.torque_offset
    }

    /// The joint friction model in use.
    pub fn friction(&self) -> &Friction {
        &self.friction
    }

    /// The model the estimate uses (the follower model with the payload).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Forgets the estimator's and the filter's history (e.g. after the follower was offline).
    pub fn reset(&mut self) {
        self.observer.reset();
        self.filtered = JointVec::zeros();
        self.raw = JointVec::zeros();
        self.contact.reset();
        self.contact_edge = None;
    }

    /// Whether the arm is in contact (see [`contact`]).
    pub fn in_contact(&self) -> bool {
        self.contact.in_contact()
    }

    /// The contact change of the last [`Haptics::step`], if any.
    pub fn contact_edge(&self) -> Option<ContactEdge> {
        self.contact_edge
    }

    /// The force at the tool tip (the model's tip frame origin, arm base frame, N) that explains
    /// the last estimate best in the least-squares sense: the environment's force `f_env` with
    /// `τ_ext = −J_vᵀ f_env`, the torques a pure force at the tip would give. Allocates nothing.
    pub fn tool_force(&mut self, q: &JointVec) -> Vector3<f64> {
        fk_and_jacobian(&self.model, &mut self.data, q);
        let jv = self.data.jacobian.fixed_rows::<3>(0).into_owned();
        let a = jv * jv.transpose();
        let b = -(jv * self.raw);
        a.cholesky()
            .map(|c| c.solve(&b))
            .filter(|f| f.iter().all(|v| v.is_finite()))
            .unwrap_or_else(Vector3::zeros)
    }

    /// The last external-torque estimate before the deadband and the low-pass, N·m.
    pub fn raw_estimate(&self) -> &JointVec {
        &self.raw
    }

    /// The external-torque estimate before the deadband and the low-pass, from the measured
    /// joint positions, velocities and torques. Non-finite inputs give zero (and restart the
    /// observer). Allocates nothing.
    pub fn estimate(&mut self, q: &JointVec, dq: &JointVec, tau_measured: &JointVec) -> JointVec {
        let c = &self.c;
        let motor =
            JointVec::from_fn(|i, _| tau_measured[i] * c.torque_scale[i] - c.torque_offset[i]);
        let finite = |v: &JointVec| v.iter().all(|x| x.is_finite());
        self.raw = match c.estimator {
            HapticsEstimator::Static => {
                let g = *gravity_torque(&self.model, &mut self.data, q);
                (motor - g).map(|t| if t.is_finite() { t } else { 0.0 })
            }
            HapticsEstimator::Momentum => {
                if !(finite(q) && finite(dq) && finite(&motor)) {
                    self.observer.reset();
                    JointVec::zeros()
                } else {
                    momentum_terms(&self.model, &mut self.data, q, dq);
                    let p = self.data.momentum;
                    let ctv = self.data.coriolis_t_v;
                    let g = *gravity_torque(&self.model, &mut self.data, q);
                    let input = motor + ctv - g - self.friction.torque(dq);
                    -*self.observer.update(&p, &input)
                }
            }
        };
        self.raw
    }

    /// Computes one tick's cue from the measured joint positions, velocities and torques.
    pub fn step(&mut self, q: &JointVec, dq: &JointVec, tau_measured: &JointVec) -> HapticCue {
        let raw = self.estimate(q, dq, tau_measured);
        let c = &self.c;
        let a = if c.smoothing_s > 0.0 {
            self.dt / (c.smoothing_s + self.dt)
        } else {
            1.0
        };
        let mut ext = JointVec::zeros();
        for i in 0..7 {
            let t = raw[i];
            // Deadband without a step at its edge.
            let t = if t.abs() <= c.deadband_nm {
                0.0
            } else {
                t - c.deadband_nm * t.signum()
            };
            self.filtered[i] += a * (t - self.filtered[i]);
            ext[i] = self.filtered[i];
        }
        self.contact_edge = self.contact.update(raw.amax());
        let contact = self.contact.in_contact();
        // Rendered from the contact estimate only: nothing in free motion, whatever the
        // estimate's residue there.
        let leader = if contact {
            ext.map(|t| (-c.leader_gain * t).clamp(-c.leader_max_nm, c.leader_max_nm))
        } else {
            JointVec::zeros()
        };
        let vibration = if contact {
            vibration_intensity(raw.amax(), c)
        } else {
            0.0
        };
        HapticCue {
            tau_ext: ext,
            leader_torque: leader,
            vibration,
            vibration_s: if vibration > 0.0 { 2.0 * self.dt } else { 0.0 },
            contact,
        }
    }
}

/// The VR vibration intensity (0..1) of a contact whose estimate's largest joint is `m` N·m: a
/// power law on the contact's size above the detection threshold,
///
/// `I = I_min + (1 − I_min) · x^γ`, `x = clamp((m − on) / (full − on), 0, 1)`,
///
/// with `on` = [`HapticsConfig::contact_on_nm`], `full` =
/// [`HapticsConfig::vibration_full_scale_nm`], `γ` = [`HapticsConfig::vibration_gamma`] (default
/// 0.5: compressive, as perceived vibrotactile magnitude grows slower than linearly with
/// amplitude, so light contacts stay perceptible and hard ones do not saturate at once) and
/// `I_min` = [`HapticsConfig::vibration_min`] (default 0.15, the weakest contact's intensity). The
/// caller renders it only in contact. Non-finite `m` gives 0.
pub fn vibration_intensity(m: f64, c: &HapticsConfig) -> f64 {
    if !m.is_finite() {
        return 0.0;
    }
    let on = c.contact_on_nm.max(0.0);
    let span = c.vibration_full_scale_nm - on;
    let x = if span > 0.0 {
        ((m - on) / span).clamp(0.0, 1.0)
    } else if m >= on {
        1.0
    } else {
        0.0
    };
    let floor = c.vibration_min.clamp(0.0, 1.0);
    let g = if c.vibration_gamma > 0.0 {
        c.vibration_gamma
    } else {
        1.0
    };
    (floor + (1.0 - floor) * x.powf(g)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_model::{Xarm7Options, rnea};

    #[test]
    fn vibration_curve_is_a_power_law_above_the_threshold() {
        let c = HapticsConfig::default();
        // At the threshold the weakest intensity; at full scale and beyond, full.
        assert!((vibration_intensity(1.0, &c) - 0.15).abs() < 1e-12);
        assert_eq!(vibration_intensity(8.0, &c), 1.0);
        assert_eq!(vibration_intensity(80.0, &c), 1.0);
        // Halfway: 0.15 + 0.85 · 0.5^0.5.
        let half = vibration_intensity(4.5, &c);
        assert!(
            (half - (0.15 + 0.85 * 0.5f64.sqrt())).abs() < 1e-12,
            "{half}"
        );
        // Monotonic, never above 1.
        let mut last = 0.0;
        for k in 0..200 {
            let v = vibration_intensity(f64::from(k) * 0.05, &c);
            assert!(v >= last && v <= 1.0);
            last = v;
        }
        assert_eq!(vibration_intensity(f64::NAN, &c), 0.0);
    }

    #[test]
    fn nothing_is_rendered_below_the_contact_threshold() {
        // An estimate of 0.8 N·m (above the deadband, below contact_on_nm): a cue of zero
        // vibration and zero leader torque, though tau_ext shows it.
        let m = Model::xarm7(&Xarm7Options::default());
        let mut h = Haptics::new(&config(HapticsEstimator::Static), 0.004, &m).unwrap();
        let q = JointVec::zeros();
        let dq = JointVec::zeros();
        let mut tau = JointVec::from([0.0, -7.39, 0.0, 4.298, 0.0, -0.968, 0.0]);
        tau[1] += 0.8;
        let mut cue = HapticCue::default();
        for _ in 0..200 {
            cue = h.step(&q, &dq, &tau);
        }
        assert!(cue.tau_ext[1] > 0.3 && !cue.contact);
        assert_eq!(cue.vibration, 0.0);
        assert_eq!(cue.leader_torque, JointVec::zeros());
    }

    fn model() -> Model {
        Model::xarm7(&Xarm7Options::default())
    }

    fn config(estimator: HapticsEstimator) -> HapticsConfig {
        HapticsConfig {
            estimator,
            ..HapticsConfig::default()
        }
    }

    #[test]
    fn gravity_alone_gives_no_cue_and_contact_gives_an_opposing_leader_torque() {
        for estimator in [HapticsEstimator::Static, HapticsEstimator::Momentum] {
            let m = model();
            let mut h = Haptics::new(&config(estimator), 0.004, &m).unwrap();
            let q = JointVec::zeros();
            let dq = JointVec::zeros();
            let g = JointVec::from([0.0, -7.39, 0.0, 4.298, 0.0, -0.968, 0.0]);
            let mut cue = HapticCue::default();
            for _ in 0..100 {
                cue = h.step(&q, &dq, &g);
            }
            assert_eq!(cue.tau_ext, JointVec::zeros(), "{estimator:?}");
            assert_eq!(cue.vibration, 0.0);
            let mut push = g;
            push[1] += 5.0;
            for _ in 0..400 {
                cue = h.step(&q, &dq, &push);
            }
            assert!(
                (cue.tau_ext[1] - (5.0 - 0.3)).abs() < 1e-2,
                "{estimator:?}: {}",
                cue.tau_ext[1]
            );
            assert!(cue.leader_torque[1] < 0.0);
            assert!(cue.vibration > 0.0);
            let nan = JointVec::repeat(f64::NAN);
            let cue = h.step(&q, &dq, &nan);
            assert!(cue.tau_ext.iter().all(|v| v.is_finite()));
            let cue = h.step(&nan, &nan, &g);
            assert!(cue.tau_ext.iter().all(|v| v.is_finite()));
        }
    }

    /// An exactly integrated free motion of the model: the observer sees nothing, the static
    /// formula sees the inertia.
    #[test]
    fn the_observer_ignores_the_arms_own_dynamics_and_the_static_formula_does_not() {
        let m = model();
        let mut data = Data::<7>::new(&m).unwrap();
        let dt = 0.004;
        let mut obs = Haptics::new(&config(HapticsEstimator::Momentum), dt, &m).unwrap();
        let mut stat = Haptics::new(&config(HapticsEstimator::Static), dt, &m).unwrap();
        let (mut worst_obs, mut worst_static) = (0.0f64, 0.0f64);
        // q(t) = A sin(ωt) per joint: the inverse dynamics give the torque that moves the arm.
        let amp = JointVec::from([0.8, 0.5, 0.7, 0.6, 0.9, 0.7, 1.0]);
        let w = 3.0;
        for k in 0..1000 {
            let t = k as f64 * dt;
            let q = amp * (w * t).sin() + JointVec::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.5, 0.0]);
            let dq = amp * (w * (w * t).cos());
            let ddq = amp * (-w * w * (w * t).sin());
            let tau = *rnea(&m, &mut data, &q, &dq, &ddq);
            let a = obs.estimate(&q, &dq, &tau);
            let b = stat.estimate(&q, &dq, &tau);
            if k > 10 {
                worst_obs = worst_obs.max(a.amax());
                worst_static = worst_static.max(b.amax());
            }
        }
        assert!(worst_obs < 0.05, "observer {worst_obs}");
        assert!(worst_static > 1.0, "static {worst_static}");
    }

    #[test]
    fn the_new_settings_are_validated() {
        use crate::config::PipelineConfig;
        let ok = PipelineConfig::default();
        assert!(ok.validate().is_ok());
        let mut c = ok.clone();
        c.haptics.observer_gain = 300.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("haptics.observer_gain") && e.contains("rate_hz"),
            "{e}"
        );
        for bad in [f64::NAN, 0.5, 2000.0] {
            let mut c = ok.clone();
            c.haptics.observer_gain = bad;
            assert!(c.validate().is_err(), "{bad}");
        }
        let mut c = ok.clone();
        c.haptics.friction_velocity_rad_s = 0.0;
        assert!(c.validate().is_err());
        let mut c = ok.clone();
        c.haptics.payload_mass_kg = -1.0;
        assert!(c.validate().is_err());
        let mut c = ok.clone();
        c.haptics.friction_coulomb_nm[2] = f64::INFINITY;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("haptics.friction_coulomb_nm"), "{e}");
    }

    #[test]
    fn a_payload_is_absorbed_once_it_is_set() {
        let m = model();
        let mut h = Haptics::new(&config(HapticsEstimator::Momentum), 0.004, &m).unwrap();
        let mut loaded_model = m.clone();
        let com = Vector3::new(0.0, 0.0, 0.08);
        loaded_model = loaded_model
            .with_payload(
                "box",
                &Inertia {
                    mass: 1.2,
                    com,
                    inertia: Matrix3::zeros(),
                },
            )
            .unwrap();
        let mut data = Data::<7>::new(&loaded_model).unwrap();
        let q = JointVec::from([0.3, 0.4, -0.2, 1.1, 0.3, 0.8, 0.0]);
        let dq = JointVec::zeros();
        let tau = *gravity_torque(&loaded_model, &mut data, &q);
        let mut raw = JointVec::zeros();
        for _ in 0..500 {
            raw = h.estimate(&q, &dq, &tau);
        }
        assert!(
            raw.amax() > 1.0,
            "the unknown payload shows as contact: {raw}"
        );
        h.set_payload(1.2, &com).unwrap();
        for _ in 0..500 {
            raw = h.estimate(&q, &dq, &tau);
        }
        assert!(raw.amax() < 1e-6, "{raw}");
        assert!(h.set_payload(f64::NAN, &com).is_err());
    }
}
