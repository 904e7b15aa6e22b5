//! A fast `sin_cos` for the joint angles of the control path.
//!
//! One shared range reduction by π/2 (Cody–Waite, as in fdlibm's `__rem_pio2` medium case) and
//! fdlibm's minimax kernels on [−π/4, π/4], instead of two separate libm calls. Accurate to about
//! one ulp; arguments beyond ±1e5 rad and non-finite ones go to the standard library.

// The constants are fdlibm's, written with their published digits.
#![allow(clippy::excessive_precision)]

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
fn kernel_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// cos(x + y) for |x| ≤ π/4.
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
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
    // Round to nearest by adding and removing 1.5·2⁵² (fdlibm's `toint`): one add and one
    // subtract instead of a libm `round` call on targets without SSE4.1.
    let n = (x * INV_PIO2 + TOINT) - TOINT;
    // Two Cody–Waite steps: |n| < 2^17, so n·PIO2_1 and n·PIO2_2 are exact.
    let r = x - n * PIO2_1;
    let t = r;
    let w = n * PIO2_2;
    let r = t - w;
    let w = n * PIO2_2T - ((t - r) - w);
    let y0 = r - w;
    let y1 = (r - y0) - w;
    let s = kernel_sin(y0, y1);
    let c = kernel_cos(y0, y1);
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
    }
}
