//! Exponential and logarithm maps of SO(3) and SE(3).
//!
//! Twists are `Vector6` `[v; ω]` (linear part first). Near angle 0 the coefficients use Taylor
//! expansions; near π the rotation axis comes from the unit quaternion's vector part, which stays
//! well conditioned there.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// Below this angle (rad) the series expansions are used.
const SMALL_ANGLE: f64 = 1e-4;

fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rotation `exp([w]×)` of the rotation vector `w` (axis × angle, rad).
pub fn so3_exp(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta2 = w.norm_squared();
    let theta = theta2.sqrt();
    // sin(θ/2)/θ and cos(θ/2).
    let (k, c) = if theta < SMALL_ANGLE {
        (
            0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0,
            1.0 - theta2 / 8.0 + theta2 * theta2 / 384.0,
        )
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (s / theta, c)
    };
    let v = w * k;
    UnitQuaternion::new_normalize(Quaternion::new(c, v.x, v.y, v.z))
}

/// Rotation vector of `r` with angle in `[0, π]`.
pub fn so3_log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = half_angle_parts(r);
    let s = v.norm();
    // θ = 2·atan2(s, w); the factor θ / s.
    let k = if s < 0.5 * SMALL_ANGLE {
        // w ≈ 1 here: 2 atan(s/w)/s = (2/w)(1 − s²/(3w²) + s⁴/(5w⁴)).
        let t = s * s / (w * w);
        2.0 / w * (1.0 - t / 3.0 + t * t / 5.0)
    } else {
        2.0 * s.atan2(w) / s
    };
    v * k
}

/// `(cos(θ/2), sin(θ/2)·axis)` with `cos(θ/2) ≥ 0`.
fn half_angle_parts(r: &UnitQuaternion<f64>) -> (f64, Vector3<f64>) {
    let q = r.quaternion();
    if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    }
}

/// The rigid transform `exp(ξ)` of the twist `ξ = [v; ω]`.
pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(xi[0], xi[1], xi[2]);
    let w = Vector3::new(xi[3], xi[4], xi[5]);
    let theta2 = w.norm_squared();
    let theta = theta2.sqrt();
    // V = I + a [w]× + b [w]×², a = (1 − cos θ)/θ², b = (θ − sin θ)/θ³.
    let (a, b) = if theta < SMALL_ANGLE {
        (
            0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0,
            1.0 / 6.0 - theta2 / 120.0 + theta2 * theta2 / 5040.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        ((1.0 - c) / theta2, (theta - s) / (theta2 * theta))
    };
    let wv = w.cross(&v);
    let t = v + wv * a + w.cross(&wv) * b;
    Isometry3::from_parts(Translation3::from(t), so3_exp(&w))
}

/// The twist `ξ = [v; ω]` with `exp(ξ) = t`, rotation angle in `[0, π]`.
pub fn log(t: &Isometry3<f64>) -> Vector6<f64> {
    let (hw, hv) = half_angle_parts(&t.rotation);
    let w = so3_log(&t.rotation);
    let theta2 = w.norm_squared();
    let theta = theta2.sqrt();
    // V⁻¹ = I − ½[w]× + c [w]×², c = 1/θ² − cot(θ/2)/(2θ).
    let c = if theta < SMALL_ANGLE {
        1.0 / 12.0 + theta2 / 720.0 + theta2 * theta2 / 30240.0
    } else {
        // cot(θ/2) = cos(θ/2)/sin(θ/2), both read from the quaternion (sin(θ/2) ≈ 1 near π).
        1.0 / theta2 - hw / (hv.norm() * 2.0 * theta)
    };
    let p = t.translation.vector;
    let s = skew(&w);
    let v = p - s * p * 0.5 + s * s * p * c;
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close_iso(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
        let dr =
            a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix();
        let dt = a.translation.vector - b.translation.vector;
        dr.amax() <= tol && dt.amax() <= tol
    }

    #[test]
    fn identity_maps_to_zero() {
        assert_eq!(log(&Isometry3::identity()), Vector6::zeros());
        assert!(close_iso(
            &exp(&Vector6::zeros()),
            &Isometry3::identity(),
            0.0
        ));
    }

    #[test]
    fn exp_matches_closed_forms() {
        // Rotation by π/2 about z, with translation along x: screw motion.
        let xi = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let t = exp(&xi);
        let pi2 = std::f64::consts::FRAC_PI_2;
        // t = V v with V = I + (1-cos)/θ² [w]× + (θ - sin)/θ³ [w]×² and v = (1,0,0).
        let expected = Vector3::new(pi2.sin() / pi2, (1.0 - pi2.cos()) / pi2, 0.0);
        assert!((t.translation.vector - expected).amax() < 1e-15);
        let r = t.rotation * Vector3::x();
        assert!((r - Vector3::y()).amax() < 1e-15);
    }

    #[test]
    fn log_at_pi_has_correct_axis() {
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, -2.0, 0.5).normalize(),
        ] {
            let r = UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                std::f64::consts::PI,
            );
            let w = so3_log(&r);
            assert!((w.norm() - std::f64::consts::PI).abs() < 1e-12);
            assert!(w.normalize().cross(&axis).norm() < 1e-12);
            let t = Isometry3::from_parts(Translation3::new(0.3, -0.2, 0.1), r);
            assert!(close_iso(&exp(&log(&t)), &t, 1e-12));
        }
    }

    fn unit_axis() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
            .prop_filter("non-zero", |(x, y, z)| x * x + y * y + z * z > 1e-3)
            .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize())
    }

    fn angle() -> impl Strategy<Value = f64> {
        prop_oneof![
            0.0f64..std::f64::consts::PI,
            (0.0f64..1e-3).prop_map(|a| a * a * a),
            (0.0f64..1e-3).prop_map(|a| std::f64::consts::PI - a * a * a),
            Just(std::f64::consts::PI),
            Just(0.0),
        ]
    }

    fn translation() -> impl Strategy<Value = Vector3<f64>> {
        (-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(axis in unit_axis(), theta in angle(), p in translation()) {
            let r = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), theta);
            let t = Isometry3::from_parts(Translation3::from(p), r);
            let back = exp(&log(&t));
            prop_assert!(close_iso(&back, &t, 1e-12), "{t:?} vs {back:?}");
        }

        #[test]
        fn so3_log_inverts_exp(axis in unit_axis(), theta in angle()) {
            let w = axis * theta;
            let back = so3_log(&so3_exp(&w));
            // At exactly π, ±w are the same rotation.
            let ok = (back - w).amax() < 1e-12 || (theta > 3.1 && (back + w).amax() < 1e-9);
            prop_assert!(ok, "{w:?} vs {back:?}");
        }

        #[test]
        fn log_exp_round_trip(v in translation(), axis in unit_axis(), theta in 0.0f64..3.1) {
            let w = axis * theta;
            let xi = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
            let back = log(&exp(&xi));
            prop_assert!((back - xi).amax() < 1e-10, "{xi:?} vs {back:?}");
        }

        #[test]
        fn exp_matches_integrated_twist(v in translation(), axis in unit_axis(), theta in angle()) {
            // Compare with composing many small steps (first-order integration of the screw).
            let w = axis * theta;
            let xi = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
            let n = 4096;
            let step = exp_first_order(&(xi / n as f64));
            let mut t = Isometry3::identity();
            for _ in 0..n { t *= step; }
            prop_assert!(close_iso(&t, &exp(&xi), 1e-6));
        }
    }

    /// Independent small-step approximation: rotation by `so3` of nalgebra, translation `v`.
    fn exp_first_order(xi: &Vector6<f64>) -> Isometry3<f64> {
        let v = Vector3::new(xi[0], xi[1], xi[2]);
        let w = Vector3::new(xi[3], xi[4], xi[5]);
        let r = UnitQuaternion::from_scaled_axis(w);
        // Midpoint rule for the translation of a constant twist over the step.
        let half = UnitQuaternion::from_scaled_axis(w * 0.5);
        Isometry3::from_parts(Translation3::from(half * v), r)
    }
}
