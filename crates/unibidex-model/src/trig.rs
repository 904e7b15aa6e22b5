//! A fast `sin_cos` for the joint angles of the control path.
//!
//! One shared range reduction by π/2 (Cody–Waite, as in fdlibm's `__rem_pio2` medium case) and
//! fdlibm's minimax kernels on [−π/4, π/4], instead of two separate libm calls. Accurate to about
//! one ulp; arguments beyond ±1e5 rad and non-finite ones go to the standard library.

// The constants are fdlibm's, written with their published digits.
#![allow(clippy::excessive_precision)]

use crate::lanes::Real;

/// 1.5·2⁵²: adding and subtracting it rounds an |x| < 2⁵¹ to the nearest integer.
const TOINT: f64 = 6_755_399_441_055_744.0;
/// 2/π.
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// First 33 bits of π/2 (products with small integers are exact).
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
/// Next 33 bits.
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
/// π/2 − PIO2_1 − PIO2_2.
const PIO2_2T: f64 = 2.022_266_248_795_950_631_46e-21;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin(x + y) for |x| ≤ π/4, |y| ≪ |x| the tail of the reduced argument.
#[inline(always)]
fn kernel_sin<T: Real>(x: T, y: T) -> T {
    let z = x * x;
    let w = z * z;
    let r = z * (z * S4 + S3) + S2 + z * w * (z * S6 + S5);
    let v = z * x;
    x - ((z * (y * 0.5 - v * r) - y) - v * S1)
}

/// cos(x + y) for |x| ≤ π/4.
#[inline(always)]
fn kernel_cos<T: Real>(x: T, y: T) -> T {
    let z = x * x;
    let w = z * z;
    let r = z * (z * (z * C3 + C2) + C1) + w * w * (z * (z * C6 + C5) + C4);
    let hz = z * 0.5;
    let w = T::splat(1.0) - hz;
    w + (((T::splat(1.0) - w) - hz) + (z * r - x * y))
}

/// The argument reduction by π/2 of [`sin_cos`]: `(n, y0, y1)` with `x ≈ n π/2 + y0 + y1`.
/// `n` is still offset by [`TOINT`], so its low bits are the quadrant.
#[inline(always)]
fn reduce<T: Real>(x: T) -> (T, T, T) {
    // Round to nearest by adding and removing 1.5·2⁵² (fdlibm's `toint`): one add and one
    // subtract instead of a libm `round` call on targets without SSE4.1.
    let t = x * INV_PIO2 + TOINT;
    let n = t - TOINT;
    // Two Cody–Waite steps: |n| < 2^17, so n·PIO2_1 and n·PIO2_2 are exact.
    let r0 = x - n * PIO2_1;
    let w = n * PIO2_2;
    let r = r0 - w;
    let w = n * PIO2_2T - ((r0 - r) - w);
    let y0 = r - w;
    let y1 = (r - y0) - w;
    (t, y0, y1)
}

/// `(sin, cos)` of the reduced argument's kernels, placed in quadrant `q` (0..3).
#[inline(always)]
fn quadrant(q: u64, s: f64, c: f64) -> (f64, f64) {
    match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `(sin x, cos x)`, within about one ulp of the standard library.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= std::f64::consts::FRAC_PI_4 {
        return (kernel_sin(x, 0.0), kernel_cos(x, 0.0));
    }
    if x.is_nan() || x.abs() >= 1e5 {
        return x.sin_cos();
    }
    let (t, y0, y1) = reduce(x);
    quadrant(t.to_bits(), kernel_sin(y0, y1), kernel_cos(y0, y1))
}

/// [`sin_cos`] of every lane, with the same bits, in one pass: the reduction and the kernels run
/// on all lanes together (lanes within ±π/4 skip the reduction by selecting their own value).
/// If any lane is beyond ±1e5 rad or not finite, every lane goes through [`sin_cos`].
#[inline(always)]
pub(crate) fn sin_cos_lanes<T: Real>(x: T) -> (T, T) {
    if T::LANES == 1 {
        // One lane: the scalar form, whose early return for small angles is cheaper there.
        let (s, c) = sin_cos(x.lane(0));
        return (T::splat(s), T::splat(c));
    }
    if (0..T::LANES).all(|m| x.lane(m).abs() <= std::f64::consts::FRAC_PI_4) {
        // Every lane small (most half-angles of an arm's joints): no reduction at all.
        return (kernel_sin(x, T::splat(0.0)), kernel_cos(x, T::splat(0.0)));
    }
    if !(0..T::LANES).all(|m| x.lane(m).abs() < 1e5) {
        return (
            T::gather(|m| sin_cos(x.lane(m)).0),
            T::gather(|m| sin_cos(x.lane(m)).1),
        );
    }
    let (t, r0, r1) = reduce(x);
    let small = |m: usize| x.lane(m).abs() <= std::f64::consts::FRAC_PI_4;
    let y0 = T::gather(|m| if small(m) { x.lane(m) } else { r0.lane(m) });
    let y1 = T::gather(|m| if small(m) { 0.0 } else { r1.lane(m) });
    let (s, c) = (kernel_sin(y0, y1), kernel_cos(y0, y1));
    let q = |m: usize| if small(m) { 0 } else { t.lane(m).to_bits() };
    (
        T::gather(|m| quadrant(q(m), s.lane(m), c.lane(m)).0),
        T::gather(|m| quadrant(q(m), s.lane(m), c.lane(m)).1),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::X2;
    use proptest::prelude::*;

    fn check(x: f64) -> Result<(), TestCaseError> {
        let (s, c) = sin_cos(x);
        let (s0, c0) = x.sin_cos();
        prop_assert!((s - s0).abs() <= 3.4e-16, "sin({x:e}): {s:e} vs {s0:e}");
        prop_assert!((c - c0).abs() <= 3.4e-16, "cos({x:e}): {c:e} vs {c0:e}");
        Ok(())
    }

    #[test]
    fn special_values() {
        for x in [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI,
            -std::f64::consts::PI,
            2.0 * std::f64::consts::PI,
            99_999.0,
            1e5,
            1e300,
        ] {
            check(x).unwrap();
        }
        assert!(sin_cos(f64::NAN).0.is_nan());
        assert!(sin_cos(f64::INFINITY).1.is_nan());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        #[test]
        fn matches_std(x in -20.0f64..20.0) { check(x)?; }

        #[test]
        fn matches_std_near_multiples_of_half_pi(k in -40i32..40, d in -1e-6f64..1e-6) {
            check(f64::from(k) * std::f64::consts::FRAC_PI_2 + d)?;
        }

        #[test]
        fn matches_std_wide(x in -1e5f64..1e5) { check(x)?; }

        #[test]
        fn lanes_give_the_same_bits(a in -8.0f64..8.0, b in -8.0f64..8.0, k in 0usize..6) {
            // Mix in the special cases: the ±π/4 boundary, large and non-finite values.
            let special = [std::f64::consts::FRAC_PI_4, -std::f64::consts::FRAC_PI_4, 1e5, f64::NAN, 0.3, -0.0];
            for (x0, x1) in [(a, b), (special[k], b), (a, special[k])] {
                let (s, c) = sin_cos_lanes(X2::gather(|m| [x0, x1][m]));
                for (m, x) in [x0, x1].into_iter().enumerate() {
                    let (s1, c1) = sin_cos(x);
                    prop_assert_eq!(s.lane(m).to_bits(), s1.to_bits(), "sin({:e})", x);
                    prop_assert_eq!(c.lane(m).to_bits(), c1.to_bits(), "cos({:e})", x);
                }
            }
        }
    }
}
