//! The per-arm least-squares step of the paper's Eq. (1), and the null-space projector.
//!
//! Eq. (1) minimises `|J dq − e|² + w_q |dq − dq_C|² + μ² |dq|²`. Its normal equations are
//! `(JᵀJ + λI) dq = Jᵀe + w_q dq_C` with `λ = w_q + μ²` (7×7). We solve the equivalent 6×6 form
//! (push-through identity, `A = JJᵀ + λI`, SPD, Cholesky):
//!
//! `dq = Jᵀ A⁻¹ (e − (w_q/λ) J dq_C) + (w_q/λ) dq_C`.
//!
//! The paper's pseudoinverse `(JᵀJ)⁻¹Jᵀ` does not exist for a 6×7 Jacobian; we use the damped
//! right pseudoinverse `J⁺ = Jᵀ (JJᵀ + λ_n I)⁻¹` and the projector `N = I − J⁺J`.

use nalgebra::{Matrix6, SMatrix, SVector, Vector6};

/// A 6×7 Jacobian.
pub type Jacobian = SMatrix<f64, 6, 7>;
/// A joint vector.
pub type Q = SVector<f64, 7>;

/// A 6×6 lower-triangular Cholesky factor in plain arrays (row-major), so the fixed loops unroll
/// without bounds checks.
type Lower = [[f64; 6]; 6];

/// Cholesky of a 6×6 SPD matrix (`a` symmetric, read from its lower triangle); `None` if not SPD.
#[inline]
fn cholesky6(a: &Matrix6<f64>, lambda: f64) -> Option<Lower> {
    let mut l = [[0.0; 6]; 6];
    for j in 0..6 {
        let lj = l[j];
        let mut d = a[(j, j)] + lambda;
        for v in lj.iter().take(j) {
            d -= v * v;
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        l[j][j] = d;
        let inv = 1.0 / d;
        for i in (j + 1)..6 {
            let li = l[i];
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= li[k] * lj[k];
            }
            l[i][j] = s * inv;
        }
    }
    Some(l)
}

/// Solves `L Lᵀ x = b` with the factor from [`cholesky6`].
#[inline]
fn cholesky6_solve(l: &Lower, b: &Vector6<f64>) -> Vector6<f64> {
    let mut y = [0.0; 6];
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    for i in (0..6).rev() {
        let mut s = y[i];
        for k in (i + 1)..6 {
            s -= l[k][i] * y[k];
        }
        y[i] = s / l[i][i];
    }
    Vector6::from(y)
}

/// A factorised `JJᵀ + λI`.
#[derive(Debug, Clone, Copy)]
pub struct Factor {
    l: Lower,
    /// The damping λ.
    pub lambda: f64,
}

impl Factor {
    /// Factorises `JJᵀ + λI` given the precomputed `JJᵀ`. Returns `None` if it is not SPD (only
    /// possible for λ ≤ 0 at a singularity, or non-finite input).
    pub fn new(jjt: &Matrix6<f64>, lambda: f64) -> Option<Self> {
        cholesky6(jjt, lambda).map(|l| Self { l, lambda })
    }

    /// `(JJᵀ + λI)⁻¹ b`.
    pub fn solve(&self, b: &Vector6<f64>) -> Vector6<f64> {
        cholesky6_solve(&self.l, b)
    }

    /// `sqrt(det(JJᵀ + λI))`: the product of the factor's diagonal.
    pub fn sqrt_det(&self) -> f64 {
        (0..6).map(|i| self.l[i][i]).product()
    }
}

/// Yoshikawa manipulability `sqrt(det(JJᵀ))` (0 at a singularity).
pub fn manipulability(jjt: &Matrix6<f64>) -> f64 {
    Factor::new(jjt, 0.0).map_or(0.0, |f| f.sqrt_det())
}

/// Solves Eq. (1) for one arm with a factor of `JJᵀ + (w_q + μ²) I`. Returns `dq`.
pub fn solve_eq1(j: &Jacobian, e: &Vector6<f64>, dq_c: &Q, w_q: f64, f: &Factor) -> Q {
    if w_q > 0.0 {
        let r = w_q / f.lambda;
        let rhs = e - j * dq_c * r;
        j.transpose() * f.solve(&rhs) + dq_c * r
    } else {
        j.transpose() * f.solve(e)
    }
}

/// `N v` with `N = I − J⁺J`, `J⁺ = Jᵀ (JJᵀ + λ_n I)⁻¹` (the factor `f`).
pub fn nullspace_apply(j: &Jacobian, f: &Factor, v: &Q) -> Q {
    v - j.transpose() * f.solve(&(j * v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;

    fn some_j() -> Jacobian {
        Jacobian::from_fn(|r, c| ((r * 7 + c) as f64 * 0.37).sin() + if r == c { 1.0 } else { 0.0 })
    }

    #[test]
    fn six_by_six_form_equals_the_normal_equations() {
        let j = some_j();
        let e = Vector6::new(0.01, -0.02, 0.03, 0.1, -0.05, 0.02);
        let dq_c = Q::from_fn(|i, _| 0.01 * i as f64 - 0.02);
        let (w_q, mu2) = (0.3, 0.01);
        let f = Factor::new(&(j * j.transpose()), w_q + mu2).unwrap();
        let dq = solve_eq1(&j, &e, &dq_c, w_q, &f);
        let lhs: SMatrix<f64, 7, 7> =
            j.transpose() * j + SMatrix::<f64, 7, 7>::identity() * (w_q + mu2);
        let rhs = j.transpose() * e + dq_c * w_q;
        let want = lhs.cholesky().unwrap().solve(&rhs);
        assert!((dq - want).amax() < 1e-12, "{}", (dq - want).amax());
    }

    #[test]
    fn nullspace_motion_does_not_move_the_tip() {
        let j = some_j();
        let f = Factor::new(&(j * j.transpose()), 1e-10).unwrap();
        let v = Q::from_fn(|i, _| (i as f64).cos());
        let n = nullspace_apply(&j, &f, &v);
        assert!((j * n).amax() < 1e-8);
        assert!(n.norm() > 1e-3);
    }
}
