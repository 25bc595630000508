//! sin and cos of one angle together, for the six shaft angles of every physics step.
//!
//! The plant needs (sin δ, cos δ) of six shaft angles per step; libm's `sincos` spends most of
//! its ~100 instructions on cases the plant never has (huge arguments, NaN paths, a call). This
//! is the fdlibm algorithm (Sun Microsystems, `k_sin.c` / `k_cos.c`, the kernels of glibc's and
//! musl's sin/cos): Cody–Waite reduction by π/2 with a two-part constant, then the minimax
//! polynomials on [−π/4, π/4], error below 1 ulp. Beyond |x| ≤ 2²⁰·π/2 (the two-part reduction
//! would lose bits; never a shaft angle) it falls back to `f64::sin_cos`.

// The polynomial and reduction constants are fdlibm's, digit for digit (so they can be checked
// against k_sin.c / k_cos.c / e_rem_pio2.c); they round to the intended doubles.
#![allow(clippy::excessive_precision)]

/// π/2, first 33 bits (so n·PIO2_1 is exact for |n| < 2²⁰).
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
/// π/2 − PIO2_1.
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
/// 2/π.
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// Largest |x| reduced here.
const MAX_REDUCED: f64 = 1.647e6;
/// 1.5·2⁵²: adding and subtracting it rounds a double below 2⁵¹ to the nearest integer (ties to
/// even) with two additions; `f64::round` is a libm call on baseline x86-64 (no SSE4.1).
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

// fdlibm k_sin.c: sin(x) ≈ x + x³ (S1 + x² S2 + … + x¹⁰ S6) on |x| ≤ π/4.
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
// fdlibm k_cos.c: cos(x) ≈ 1 − x²/2 + x⁴ (C1 + x² C2 + … + x¹⁰ C6) on |x| ≤ π/4.
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x) for the reduced argument |r| ≤ π/4 (fdlibm kernels with a zero tail).
#[inline]
fn kernel(r: f64) -> (f64, f64) {
    let z = r * r;
    let ps = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    let s = r + r * z * (S1 + z * ps);
    let pc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    // k_cos.c: 1 − z/2 rounded, then the rounding error added back (keeps cos near 1 exact).
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c = w + (((1.0 - w) - hz) + z * pc);
    (s, c)
}

/// (sin x, cos x), within 1 ulp of the exact values for shaft angles.
#[inline]
pub(super) fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() > MAX_REDUCED || x.is_nan() {
        return x.sin_cos();
    }
    let n = (x * INV_PIO2 + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - n * PIO2_1) - n * PIO2_1T;
    let (s, c) = kernel(r);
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

    #[test]
    fn agrees_with_libm_to_an_ulp_over_the_travel_and_beyond() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for k in 0..=n {
            // ±4.5π covers ±720° travel and every quadrant boundary many times.
            let x = -4.5 * std::f64::consts::PI + 9.0 * std::f64::consts::PI * k as f64 / n as f64;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            assert!((s * s + c * c - 1.0).abs() < 4.5e-16, "{x}");
        }
        // Values are ≤ 1 in magnitude: 1 ulp of 1 is 2.2e-16.
        assert!(worst <= 2.3e-16, "worst difference {worst:e}");
        for x in [0.0, -0.0, 1e-300, std::f64::consts::FRAC_PI_4, 1e3, -2.5e5] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!((s - s0).abs() < 3e-16 && (c - c0).abs() < 3e-16, "{x}");
        }
        let (s, c) = sin_cos(1e9);
        assert_eq!((s, c), 1e9f64.sin_cos(), "fallback");
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}
