//! Module 2, relative motion retargeting.
//!
//! On engage (and on every re-anchor) the stage stores the controller pose `T_C0` (in the virtual
//! base frame) and the measured tool pose `T_E0` (in the arm's base frame). While engaged, the
//! paper's relative motion `ΔT = T_C0⁻¹ · T_C(t)` gives the desired tool pose `T_des = ΔT · T_E0`.
//!
//! # Convention
//! `ΔT` is computed exactly as written, in the frame of `T_C0`. It is applied to the tool *about the
//! tool point, in robot-aligned axes*: with `ΔT = (Δp_body, ΔR_body)`,
//!
//! - `p_des = p_E0 + s · B⁻¹ (R_C0 Δp_body)` (= `p_E0 + s · B⁻¹ (p_C − p_C0)`),
//! - `R_des = (B⁻¹ R_C0 ΔR_body R_C0ᵀ B) · R_E0` (= the controller's world-frame rotation since
//!   engage, applied to the engage-time tool orientation),
//!
//! where `B` is the rotation of the arm's base in the world (identity for the default cell) and `s`
//! the translation scale. So a pure translation of the controller by `d` (after the
//! device-to-robot rotation) moves the tool by `s·d` in the robot base frame, and rotating the
//! controller rotates the tool in place by the same rotation — whatever the orientation in which
//! the operator holds the controller. Re-engaging re-anchors both `T_C0` and `T_E0`, so the arm
//! never jumps.

use crate::config::RetargetConfig;
use crate::preprocess::Preprocessed;
use nalgebra::{Translation3, UnitQuaternion};
use unibidex_core::{Arm, Bimanual, Pose};

#[derive(Debug, Clone, Copy)]
struct Anchor {
    t_c0: Pose,
    t_e0: Pose,
    anchored: bool,
}

/// The retargeting stage.
#[derive(Debug, Clone)]
pub struct Retargeter {
    config: RetargetConfig,
    base_rot: Bimanual<UnitQuaternion<f64>>,
    anchors: Bimanual<Anchor>,
    targets: Bimanual<Pose>,
    force_reanchor: bool,
}

impl Retargeter {
    /// A retargeter for arms whose bases have the given world poses.
    pub fn new(config: &RetargetConfig, bases: &Bimanual<Pose>) -> Self {
        let a = Anchor {
            t_c0: Pose::identity(),
            t_e0: Pose::identity(),
            anchored: false,
        };
        Self {
            config: config.clone(),
            base_rot: bases.map(|b| b.rotation),
            anchors: Bimanual::splat(a),
            targets: Bimanual::splat(Pose::identity()),
            force_reanchor: false,
        }
    }

    /// Makes both arms re-anchor at the next engaged tick (after a watchdog hold, say).
    pub fn request_reanchor(&mut self) {
        self.force_reanchor = true;
    }

    /// The current targets (arm base frames).
    pub fn targets(&self) -> &Bimanual<Pose> {
        &self.targets
    }

    /// Computes the desired tool pose of each arm from the preprocessed input and the measured
    /// tool poses (arm base frames). A disengaged arm's target is its measured tool pose.
    pub fn step(&mut self, input: &Preprocessed, tool: &Bimanual<Pose>) -> &Bimanual<Pose> {
        let force = std::mem::take(&mut self.force_reanchor);
        for arm in Arm::BOTH {
            let pa = &input.arms[arm];
            let anchor = &mut self.anchors[arm];
            if !pa.engaged {
                anchor.anchored = false;
                self.targets[arm] = tool[arm];
                continue;
            }
            if pa.reanchor || force || !anchor.anchored {
                anchor.t_c0 = pa.pose;
                anchor.t_e0 = tool[arm];
                anchor.anchored = true;
            }
            self.targets[arm] = relative_target(
                &anchor.t_c0,
                &pa.pose,
                &anchor.t_e0,
                &self.base_rot[arm],
                &self.config,
            );
        }
        &self.targets
    }
}

/// The desired tool pose for controller pose `t_c` given the anchors (see the module docs).
pub fn relative_target(
    t_c0: &Pose,
    t_c: &Pose,
    t_e0: &Pose,
    base_rot: &UnitQuaternion<f64>,
    config: &RetargetConfig,
) -> Pose {
    // The paper's relative motion ΔT = T_C0⁻¹ T_C lives in the frame of T_C0; re-expressed in
    // robot-aligned axes (world) it is R_C0 Δp = p_C − p_C0 and R_C0 ΔR R_C0ᵀ = R_C R_C0ᵀ, which
    // is what is computed (the same quantities with fewer products). Then into the arm's base axes.
    let dp_world = t_c.translation.vector - t_c0.translation.vector;
    let dr_world = t_c.rotation * t_c0.rotation.inverse();
    let b = base_rot.quaternion();
    let (dp, dr) = if b.w == 1.0 && b.i == 0.0 && b.j == 0.0 && b.k == 0.0 {
        // A base aligned with the world (the default cell): nothing to re-express.
        (dp_world * config.translation_scale, dr_world)
    } else {
        let binv = base_rot.inverse();
        (
            binv * dp_world * config.translation_scale,
            binv * dr_world * base_rot,
        )
    };
    let rot = if config.follow_rotation {
        dr * t_e0.rotation
    } else {
        t_e0.rotation
    };
    Pose::from_parts(Translation3::from(t_e0.translation.vector + dp), rot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn pose(p: [f64; 3], axis: Vector3<f64>, angle: f64) -> Pose {
        Pose::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_scaled_axis(axis * angle),
        )
    }

    #[test]
    fn pure_translation_moves_the_tool_by_the_same_vector() {
        let c = RetargetConfig::default();
        // The operator holds the controller at an arbitrary orientation.
        let c0 = pose(
            [0.1, -0.2, 0.3],
            Vector3::new(0.3, 0.5, -0.2).normalize(),
            1.1,
        );
        let d = Vector3::new(0.05, -0.02, 0.07);
        let c1 = Pose::from_parts(Translation3::from(c0.translation.vector + d), c0.rotation);
        let e0 = pose([0.4, 0.0, 0.2], Vector3::x(), std::f64::consts::PI);
        let t = relative_target(&c0, &c1, &e0, &UnitQuaternion::identity(), &c);
        assert!((t.translation.vector - (e0.translation.vector + d)).norm() < 1e-12);
        assert!(t.rotation.angle_to(&e0.rotation) < 1e-12);
    }

    #[test]
    fn rotation_rotates_the_tool_in_place_by_the_same_world_rotation() {
        let c = RetargetConfig::default();
        let c0 = pose(
            [0.0, 0.0, 1.0],
            Vector3::new(1.0, 2.0, 3.0).normalize(),
            0.7,
        );
        let r = UnitQuaternion::from_scaled_axis(Vector3::z() * 0.4);
        let c1 = Pose::from_parts(c0.translation, r * c0.rotation);
        let e0 = pose([0.4, 0.1, 0.2], Vector3::x(), 3.0);
        let t = relative_target(&c0, &c1, &e0, &UnitQuaternion::identity(), &c);
        assert!((t.translation.vector - e0.translation.vector).norm() < 1e-12);
        assert!(t.rotation.angle_to(&(r * e0.rotation)) < 1e-12);
    }

    #[test]
    fn rotated_base_sees_the_motion_in_its_own_axes() {
        let c = RetargetConfig::default();
        let base = UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2);
        let c0 = Pose::identity();
        let c1 = Pose::translation(0.1, 0.0, 0.0);
        let e0 = Pose::translation(0.3, 0.0, 0.3);
        let t = relative_target(&c0, &c1, &e0, &base, &c);
        // World +x is the base's −y.
        assert!((t.translation.vector - Vector3::new(0.3, -0.1, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn reengaging_reanchors_without_a_jump() {
        use crate::preprocess::{Preprocessed, PreprocessedArm};
        let mut r = Retargeter::new(
            &RetargetConfig::default(),
            &Bimanual::splat(Pose::identity()),
        );
        let tool = Bimanual::splat(Pose::translation(0.3, 0.0, 0.3));
        let mut input = Preprocessed {
            arms: Bimanual::splat(PreprocessedArm {
                engaged: true,
                reanchor: true,
                dropout: false,
                ..PreprocessedArm::default()
            }),
            ..Preprocessed::default()
        };
        r.step(&input, &tool);
        input.arms.left.reanchor = false;
        input.arms.left.pose = Pose::translation(0.1, 0.0, 0.0);
        let t = r.step(&input, &tool).left;
        assert!((t.translation.x - 0.4).abs() < 1e-12);
        // Release the clutch, move the controller far away, engage again: no jump.
        input.arms.left.engaged = false;
        r.step(&input, &tool);
        input.arms.left.engaged = true;
        input.arms.left.reanchor = true;
        input.arms.left.pose = Pose::translation(5.0, 3.0, 1.0);
        let t = r.step(&input, &tool).left;
        assert!((t.translation.vector - tool.left.translation.vector).norm() < 1e-12);
    }
}
