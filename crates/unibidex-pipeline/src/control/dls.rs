//! The per-arm least-squares step of the paper's Eq. (1), and the null-space projector.
//!
//! Eq. (1) minimises `|J dq − e|² + w_q |dq − dq_C|² + μ² |dq|²`. Its normal equations are
//! `(JᵀJ + λI) dq = Jᵀe + w_q dq_C` with `λ = w_q + μ²` (7×7). We solve the equivalent 6×6 form
//! (push-through identity, `A = JJᵀ + λI`, SPD, root-free Cholesky `LDLᵀ`):
//!
//! `dq = Jᵀ A⁻¹ (e − (w_q/λ) J dq_C) + (w_q/λ) dq_C`.
//!
//! The paper's pseudoinverse `(JᵀJ)⁻¹Jᵀ` does not exist for a 6×7 Jacobian; the null-space
//! projector uses the right pseudoinverse `J⁺ = Jᵀ (JJᵀ)⁻¹` (undamped, so `J N = 0` exactly and the
//! pull never moves the tool) and `N = I − J⁺J`. [`nullspace_apply`] also takes a damped factor
//! `JJᵀ + λ_n I`; then `J N v = λ_n (JJᵀ + λ_n I)⁻¹ J v` leaks into the task, most near
//! singularities, which is why the controller does not use one.

use nalgebra::{Matrix6, SMatrix, SVector, Vector6};

/// A 6×7 Jacobian.
pub type Jacobian = SMatrix<f64, 6, 7>;
/// A joint vector.
pub type Q = SVector<f64, 7>;

/// `K` factorisations `JJᵀ + λ_m I = L_m D_m L_mᵀ` (root-free Cholesky) of one Gram matrix with
/// different dampings: the unit lower-triangular `L_m` (packed strict lower triangle) and the
/// reciprocals of the diagonal `D_m`. Each pivot costs one division and no square root, which
/// shortens the factorisation's dependency chain; the solves only multiply.
///
/// The lanes are stored innermost (`l[index][m]`): one pass factorises all of them, and with two
/// lanes every step is one two-wide vector operation on any x86-64 (SSE2) or AArch64 (NEON).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Factors<const K: usize> {
    l: [[f64; K]; 15],
    inv_d: [[f64; K]; 6],
    det: [f64; K],
    lambda: [f64; K],
    spd: [bool; K],
}

/// One factorisation (see [`Factors`]).
pub type Factor = Factors<1>;

/// Index of element `(i, j)`, `j < i`, in a packed strict lower triangle (row by row).
const fn tri(i: usize, j: usize) -> usize {
    i * (i - 1) / 2 + j
}

impl<const K: usize> Factors<K> {
    /// Factorises `JJᵀ + λ_m I` for each `λ_m`, given the precomputed `JJᵀ` (read from its lower
    /// triangle). A lane that is not SPD (only possible for λ ≤ 0 at a singularity, or for
    /// non-finite input) is reported by [`Factors::is_spd`]; its factor is then meaningless.
    ///
    /// The factorisation is a chain of six divisions that cannot overlap; the lanes run side by
    /// side, so two factorisations cost little more than one. Each pivot row is its own instance
    /// of the private `factor_row`, so every loop bound and packed index is a constant and the
    /// whole pass compiles to straight-line code.
    #[inline]
    pub fn factor(jjt: &Matrix6<f64>, lambda: [f64; K]) -> Self {
        let a: [[f64; 6]; 6] = (*jjt).into(); // a[column][row]
        let mut f = Self {
            l: [[0.0; K]; 15],
            inv_d: [[1.0; K]; 6],
            det: [1.0; K],
            lambda,
            spd: [true; K],
        };
        // d[k][m]: pivot k of lane m.
        let mut d = [[0.0f64; K]; 6];
        factor_row::<0, K>(&a, &mut f, &mut d);
        factor_row::<1, K>(&a, &mut f, &mut d);
        factor_row::<2, K>(&a, &mut f, &mut d);
        factor_row::<3, K>(&a, &mut f, &mut d);
        factor_row::<4, K>(&a, &mut f, &mut d);
        factor_row::<5, K>(&a, &mut f, &mut d);
        // SPD exactly when every pivot is positive and finite; checked once, off the chain.
        for m in 0..K {
            f.det[m] = (d[0][m] * d[1][m]) * (d[2][m] * d[3][m]) * (d[4][m] * d[5][m]);
            f.spd[m] = d.iter().all(|p| p[m] > 0.0 && p[m] < f64::INFINITY);
        }
        f
    }

    /// Whether lane `m` is SPD (its factor valid). Panics if `m >= K`.
    pub fn is_spd(&self, m: usize) -> bool {
        self.spd[m]
    }

    /// The damping of lane `m`. Panics if `m >= K`.
    pub fn lambda_of(&self, m: usize) -> f64 {
        self.lambda[m]
    }

    /// `sqrt(det(JJᵀ + λ_m I))` of lane `m`. Panics if `m >= K`.
    pub fn sqrt_det_of(&self, m: usize) -> f64 {
        self.det[m].sqrt()
    }

    /// `(JJᵀ + λ_m I)⁻¹ b_m` for every lane, in one pass (the triangular solves are latency
    /// chains, like the factorisation).
    #[inline]
    pub fn solve_each(&self, b: &[Vector6<f64>; K]) -> [Vector6<f64>; K] {
        let mut y = [[0.0f64; K]; 6];
        for (i, yi) in y.iter_mut().enumerate() {
            for m in 0..K {
                yi[m] = b[m][i];
            }
        }
        forward_row::<1, K>(self, &mut y);
        forward_row::<2, K>(self, &mut y);
        forward_row::<3, K>(self, &mut y);
        forward_row::<4, K>(self, &mut y);
        forward_row::<5, K>(self, &mut y);
        back_row::<5, K>(self, &mut y);
        back_row::<4, K>(self, &mut y);
        back_row::<3, K>(self, &mut y);
        back_row::<2, K>(self, &mut y);
        back_row::<1, K>(self, &mut y);
        back_row::<0, K>(self, &mut y);
        std::array::from_fn(|m| Vector6::from_fn(|i, _| y[i][m]))
    }
}

impl Factor {
    /// Factorises `JJᵀ + λI` given the precomputed `JJᵀ` (read from its lower triangle). Returns
    /// `None` if it is not SPD (only possible for λ ≤ 0 at a singularity, or non-finite input).
    #[inline]
    pub fn new(jjt: &Matrix6<f64>, lambda: f64) -> Option<Self> {
        let f = Self::factor(jjt, [lambda]);
        f.spd[0].then_some(f)
    }

    /// `(JJᵀ + λI)⁻¹ b`.
    #[inline]
    pub fn solve(&self, b: &Vector6<f64>) -> Vector6<f64> {
        let [x] = self.solve_each(&[*b]);
        x
    }

    /// `sqrt(det(JJᵀ + λI))`.
    pub fn sqrt_det(&self) -> f64 {
        self.sqrt_det_of(0)
    }

    /// The damping λ.
    pub fn lambda(&self) -> f64 {
        self.lambda[0]
    }
}

/// Pivot `J` of [`Factors::factor`] in every lane: `d_J = a_JJ + λ − Σ_k l_Jk² d_k`, then column
/// `J` of `L`, `l_iJ = (a_iJ − Σ_k l_ik l_Jk d_k) / d_J` for `i > J` (`k < J`).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // triangular index arithmetic reads clearer as ranges
fn factor_row<const J: usize, const K: usize>(
    a: &[[f64; 6]; 6],
    f: &mut Factors<K>,
    d: &mut [[f64; K]; 6],
) {
    // u_k = l_Jk d_k, shared by the pivot and the column below it.
    let mut u = [[0.0f64; K]; 6];
    let mut dj = [0.0f64; K];
    for m in 0..K {
        dj[m] = a[J][J] + f.lambda[m];
    }
    for k in 0..J {
        for m in 0..K {
            u[k][m] = f.l[tri(J, k)][m] * d[k][m];
            dj[m] -= f.l[tri(J, k)][m] * u[k][m];
        }
    }
    d[J] = dj;
    let mut inv = [0.0f64; K];
    for m in 0..K {
        inv[m] = 1.0 / dj[m];
    }
    f.inv_d[J] = inv;
    for i in (J + 1)..6 {
        let mut s = [a[J][i]; K];
        for k in 0..J {
            for m in 0..K {
                s[m] -= f.l[tri(i, k)][m] * u[k][m];
            }
        }
        for m in 0..K {
            f.l[tri(i, J)][m] = s[m] * inv[m];
        }
    }
}

/// Row `I` of the forward substitution `L y = b` in every lane (`y` holds `b` on entry).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn forward_row<const I: usize, const K: usize>(f: &Factors<K>, y: &mut [[f64; K]; 6]) {
    let mut s = y[I];
    for k in 0..I {
        for m in 0..K {
            s[m] -= f.l[tri(I, k)][m] * y[k][m];
        }
    }
    y[I] = s;
}

/// Row `I` of the back substitution `Lᵀ x = D⁻¹ y` in every lane (rows above `I` already done).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn back_row<const I: usize, const K: usize>(f: &Factors<K>, y: &mut [[f64; K]; 6]) {
    let mut s = [0.0f64; K];
    for m in 0..K {
        s[m] = y[I][m] * f.inv_d[I][m];
    }
    for k in (I + 1)..6 {
        for m in 0..K {
            s[m] -= f.l[tri(k, I)][m] * y[k][m];
        }
    }
    y[I] = s;
}

/// `J Jᵀ` of a 6×7 Jacobian (see [`gram_lower`]), mirrored into a full symmetric matrix.
#[inline]
pub fn gram(j: &Jacobian) -> Matrix6<f64> {
    let a: [[f64; 6]; 6] = gram_lower(j).into();
    Matrix6::from_fn(|r, c| if r >= c { a[c][r] } else { a[r][c] })
}

/// The lower triangle (diagonal included) of `J Jᵀ`, zeros above: all that
/// [`Factors::factor`] reads. Summed column by column, `Σ_k j_k j_kᵀ`, in straight-line code
/// (the symmetric half of the general product's work).
#[inline]
pub fn gram_lower(j: &Jacobian) -> Matrix6<f64> {
    let cols: [[f64; 6]; 7] = (*j).into();
    let mut a = [[0.0f64; 6]; 6];
    for c in &cols {
        gram_column::<0>(c, &mut a);
        gram_column::<1>(c, &mut a);
        gram_column::<2>(c, &mut a);
        gram_column::<3>(c, &mut a);
        gram_column::<4>(c, &mut a);
        gram_column::<5>(c, &mut a);
    }
    Matrix6::from(a)
}

/// Adds `c_C · c[C..]` to column `C` of the lower triangle (`a[column][row]`).
#[inline(always)]
fn gram_column<const C: usize>(c: &[f64; 6], a: &mut [[f64; 6]; 6]) {
    for (x, v) in a[C][C..].iter_mut().zip(&c[C..]) {
        *x += c[C] * v;
    }
}

/// Yoshikawa manipulability `sqrt(det(JJᵀ))` (0 at a singularity).
pub fn manipulability(jjt: &Matrix6<f64>) -> f64 {
    Factor::new(jjt, 0.0).map_or(0.0, |f| f.sqrt_det())
}

/// Solves Eq. (1) for one arm with a factor of `JJᵀ + (w_q + μ²) I`. Returns `dq`.
pub fn solve_eq1(j: &Jacobian, e: &Vector6<f64>, dq_c: &Q, w_q: f64, f: &Factor) -> Q {
    if w_q > 0.0 {
        let r = w_q / f.lambda();
        let rhs = e - j * dq_c * r;
        j.transpose() * f.solve(&rhs) + dq_c * r
    } else {
        j.transpose() * f.solve(e)
    }
}

/// The lane of [`eq1_with_pull`]'s factors that gives the null-space projector (`JJᵀ` itself,
/// λ = 0, for the exact one).
pub const PROJECTOR: usize = 0;
/// The lane of [`eq1_with_pull`]'s factors with the task damping `w_q + μ²`.
pub const TASK: usize = 1;

/// Eq. (1) and the null-space pull in one pass: `Δq = Δq_task + N · pull` with `Δq_task` from
/// [`solve_eq1`] (lane [`TASK`] of `fs`, `JJᵀ + (w_q + μ²) I`) and `N` from [`nullspace_apply`]
/// (lane [`PROJECTOR`]). Both solves run side by side, and the task residual comes for free:
/// with `A y = e − r J dq_C` the task step is `Jᵀ y + r dq_C`, so `J Δq_task − e = −λ y` and the
/// residual is `λ |y|`. Without a pull the projector lane is not read (it may be singular).
/// Returns `(Δq, |J Δq_task − e|)`.
pub fn eq1_with_pull(
    j: &Jacobian,
    e: &Vector6<f64>,
    dq_c: &Q,
    w_q: f64,
    fs: &Factors<2>,
    pull: Option<&Q>,
) -> (Q, f64) {
    let lambda = fs.lambda_of(TASK);
    let r = if w_q > 0.0 { w_q / lambda } else { 0.0 };
    let rhs = if w_q > 0.0 { e - j * dq_c * r } else { *e };
    let (mut dq, y) = match pull {
        Some(p) => {
            let [z, y] = fs.solve_each(&[j * p, rhs]);
            (j.transpose() * (y - z) + p, y)
        }
        None => {
            let [_, y] = fs.solve_each(&[Vector6::zeros(), rhs]);
            (j.transpose() * y, y)
        }
    };
    if w_q > 0.0 {
        dq += dq_c * r;
    }
    (dq, lambda * y.norm())
}

/// `N v` with `N = I − J⁺J`, `J⁺ = Jᵀ (JJᵀ + λ_n I)⁻¹` (the factor `f`; exact for `λ_n = 0`).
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
    fn the_fused_step_equals_eq1_plus_the_nullspace_pull() {
        let j = some_j();
        let e = Vector6::new(0.01, -0.02, 0.03, 0.1, -0.05, 0.02);
        let dq_c = Q::from_fn(|i, _| 0.01 * i as f64 - 0.02);
        let pull = Q::from_fn(|i, _| 0.003 * (i as f64).sin());
        let jjt = gram(&j);
        for (w_q, mu2) in [(0.3, 0.01), (0.0, 4e-4)] {
            let (f_n, f_t) = (
                Factor::new(&jjt, mu2).unwrap(),
                Factor::new(&jjt, mu2 + w_q).unwrap(),
            );
            let fs = Factors::factor(&jjt, [mu2, mu2 + w_q]);
            let task = solve_eq1(&j, &e, &dq_c, w_q, &f_t);
            let want = task + nullspace_apply(&j, &f_n, &pull);
            let (got, residual) = eq1_with_pull(&j, &e, &dq_c, w_q, &fs, Some(&pull));
            assert!((got - want).amax() < 1e-13, "{}", (got - want).amax());
            let want_res = (j * task - e).norm();
            assert!(
                (residual - want_res).abs() < 1e-13,
                "{residual} vs {want_res}"
            );
            let (alone, _) = eq1_with_pull(&j, &e, &dq_c, w_q, &fs, None);
            assert!((alone - task).amax() < 1e-13);
        }
    }

    #[test]
    fn factorising_several_dampings_at_once_equals_one_at_a_time() {
        let j = some_j();
        let jjt = gram(&j);
        let b = Vector6::new(1.0, -2.0, 0.5, 0.3, 0.0, -0.7);
        let many = Factors::factor(&jjt, [0.0, 4e-4, 0.1]);
        let solved = many.solve_each(&[b; 3]);
        for (m, lambda) in [0.0, 4e-4, 0.1].into_iter().enumerate() {
            assert!(many.is_spd(m));
            assert_eq!(many.lambda_of(m), lambda);
            let f = Factor::new(&jjt, lambda).unwrap();
            assert_eq!(f.sqrt_det(), many.sqrt_det_of(m));
            assert_eq!(f.solve(&b), solved[m]);
            let a = jjt + Matrix6::identity() * lambda;
            let want = a.cholesky().unwrap();
            assert!((f.sqrt_det() - want.determinant().sqrt()).abs() < 1e-12);
            assert!((a * f.solve(&b) - b).amax() < 1e-9);
        }
        // A singular Gram matrix fails only the undamped lane.
        let mut js = j;
        js.set_column(1, &(js.column(0) * 2.0));
        js.set_column(2, &(js.column(0) * 3.0));
        let js = Jacobian::from_fn(|r, c| if c < 5 { js[(r, c)] } else { 0.0 });
        let two = Factors::factor(&gram(&js), [0.0, 1e-3]);
        assert!(!two.is_spd(0) && two.is_spd(1));
        assert!(Factor::new(&gram(&js), 0.0).is_none());
        // Non-finite input fails every lane.
        let mut bad = jjt;
        bad[(3, 3)] = f64::NAN;
        let nan = Factors::factor(&bad, [0.0, 1e-3]);
        assert!(!nan.is_spd(0) && !nan.is_spd(1));
    }

    #[test]
    fn the_exact_projector_keeps_the_tool_still_near_a_singularity() {
        // A Jacobian with one nearly singular direction (σ_min ≈ 0.01).
        let mut j = some_j();
        let c0 = j.column(0).into_owned();
        j.set_column(1, &(c0 * 0.7 + j.column(1) * 0.01));
        let jjt = gram(&j);
        let pull = Q::from_fn(|i, _| 0.004 * ((i as f64) + 1.0).cos());
        let exact = Factor::new(&jjt, 0.0).unwrap();
        let moved = (j * nullspace_apply(&j, &exact, &pull)).norm();
        assert!(
            moved < 1e-12 * pull.norm().max(1.0),
            "exact projector moved the tool {moved}"
        );
        // A damped projector leaks into the task there.
        let damped = Factor::new(&jjt, 0.01).unwrap();
        let leak = (j * nullspace_apply(&j, &damped, &pull)).norm();
        assert!(leak > 1e-5, "{leak}");
    }

    #[test]
    fn gram_equals_the_general_product() {
        let j = some_j();
        assert!((gram(&j) - j * j.transpose()).amax() < 1e-14);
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
