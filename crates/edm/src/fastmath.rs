//! `ln(a/b)`, `exp` and `(a/b)^d` for positive finite arguments, written so that a loop over
//! lanes vectorises: no branches (selects only), no calls, no integer↔float conversions beyond
//! bit casts, and two divisions fewer per power than `exp(d·ln(a/b))` done the textbook way
//! (none in `exp`, and `ln_ratio` takes the ratio's division into its own). The lockstep
//! evaluator ([`crate::lockstep`]) takes its powers from here, and so does the scalar law it
//! is checked against, so both give the same bits.
//!
//! The reductions and the logarithm's polynomial are those of fdlibm (Sun Microsystems, 1993,
//! freely redistributable), `e_log.c` and `e_exp.c`, with the special-case branches replaced
//! by input clamps; `exp`'s rational form is replaced by a Taylor polynomial. Plain `*` and
//! `+` only (no `mul_add`): Rust never contracts them, so a lane gives the same bits on SSE2,
//! AVX2 and AVX-512.
//!
//! Accuracy, checked by the tests against the standard library: `exp` within 1 ulp on the
//! clamped range; `ln_ratio(x, 1)` within 2 ulp of `ln x` (the rounding of `ma + mb` and of
//! the division, which fdlibm avoids for one argument); `ln_ratio(a, b)` within
//! `2.5e-16 + 2ε·|ln(a/b)|` of `ln` of the rounded ratio (the 2.5e-16 is mostly that rounding,
//! which `ln_ratio` does not make); `pow_ratio(a, b, d)` within
//! `4e-16·(1 + |d·ln(a/b)|) + 1.2e-16·d` relative of `powf` of the rounded ratio.

// The constants are kept as fdlibm publishes them.
#![allow(clippy::excessive_precision)]

/// 1.5·2⁵²: adding it rounds a float of magnitude < 2⁵¹ to an integer held in the low bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// 2⁵² as the bits of a float whose low bits hold an integer (for exponent extraction).
const TWO52: f64 = 4_503_599_627_370_496.0;

const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;

/// Smallest and largest arguments of [`ln_ratio`]: a power below 1e-300 or above 1e300 is not a
/// physical ratio of speeds, so no subnormal, zero or infinite input is ever taken apart.
const LN_MIN: f64 = 1e-300;
const LN_MAX: f64 = 1e300;
/// Arguments of [`exp`] are clamped to ±`EXP_LIM`, inside the normal range of the result.
const EXP_LIM: f64 = 700.0;

/// `e^y`, with `y` clamped to `[−700, 700]` first (exact `exp(0) = 1`).
///
/// fdlibm's reduction `y = n·ln 2 + r`, `|r| ≤ ½ ln 2`, then `e^r` by its Taylor polynomial
/// to degree 13 (truncation below `(½ ln 2)¹⁴/14! < 5·10⁻¹⁸` relative) instead of fdlibm's
/// rational form, so there is no division; evaluated by Estrin's scheme (pairs of terms, then
/// powers `r²`, `r⁴`, `r⁸`), which shortens the chain of dependent operations.
#[inline(always)]
pub(crate) fn exp(y: f64) -> f64 {
    // 1/k! for k = 2..=13.
    const C2: f64 = 1.0 / 2.0;
    const C3: f64 = 1.0 / 6.0;
    const C4: f64 = 1.0 / 24.0;
    const C5: f64 = 1.0 / 120.0;
    const C6: f64 = 1.0 / 720.0;
    const C7: f64 = 1.0 / 5040.0;
    const C8: f64 = 1.0 / 40320.0;
    const C9: f64 = 1.0 / 362_880.0;
    const C10: f64 = 1.0 / 3_628_800.0;
    const C11: f64 = 1.0 / 39_916_800.0;
    const C12: f64 = 1.0 / 479_001_600.0;
    const C13: f64 = 1.0 / 6_227_020_800.0;
    let y = y.clamp(-EXP_LIM, EXP_LIM);
    // n = round(y / ln 2), held both as a float and in the low bits of `t`.
    let t = y * INV_LN2 + ROUND_MAGIC;
    let n = t - ROUND_MAGIC;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    // e^r − 1 − r = r²·q(r), q summed from the smallest terms up.
    let q = ((C10 + C11 * r) + r2 * (C12 + C13 * r)) * r8
        + ((C6 + C7 * r) + r2 * (C8 + C9 * r)) * r4
        + ((C2 + C3 * r) + r2 * (C4 + C5 * r));
    let e_r = 1.0 + (r + r2 * q);
    // 2ⁿ from the integer in the low bits of `t` (|n| ≤ 1010, so the biased exponent is valid).
    let n_int = t.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    let scale = f64::from_bits(n_int.wrapping_add(1023) << 52);
    e_r * scale
}

/// `ln(a/b)` for `a, b > 0` (each clamped to `[1e-300, 1e300]` first; exact `0` for `a = b`),
/// with one division and no rounded ratio: fdlibm's `ln` of the mantissa ratio `m = ma/mb`
/// (brought into `[√2/2, √2)`), whose `s = (m − 1)/(m + 1)` is `(ma − mb)/(ma + mb)` directly,
/// and `ln m = 2s + s·R(s²)` with fdlibm's polynomial `R`.
#[inline(always)]
pub(crate) fn ln_ratio(a: f64, b: f64) -> f64 {
    const LG1: f64 = 6.666_666_666_666_735_130e-01;
    const LG2: f64 = 3.999_999_999_940_941_908e-01;
    const LG3: f64 = 2.857_142_874_366_239_149e-01;
    const LG4: f64 = 2.222_219_843_214_978_396e-01;
    const LG5: f64 = 1.818_357_216_161_805_012e-01;
    const LG6: f64 = 1.531_383_769_920_937_332e-01;
    const LG7: f64 = 1.479_819_860_511_658_591e-01;
    const SQRT2: f64 = std::f64::consts::SQRT_2;
    const MANT: u64 = 0x000f_ffff_ffff_ffff;
    const ONE: u64 = 0x3ff0_0000_0000_0000;
    let (a, b) = (a.clamp(LN_MIN, LN_MAX), b.clamp(LN_MIN, LN_MAX));
    let (ba, bb) = (a.to_bits(), b.to_bits());
    // Mantissas in [1, 2) and the biased exponents as floats, by bit casts only.
    let ma = f64::from_bits((ba & MANT) | ONE);
    let mb = f64::from_bits((bb & MANT) | ONE);
    let ea = f64::from_bits((ba >> 52) | TWO52.to_bits()) - TWO52;
    let eb = f64::from_bits((bb >> 52) | TWO52.to_bits()) - TWO52;
    // ma/mb lies in (½, 2): halve or double ma so that it lies in about [√2/2, √2].
    let big = ma > SQRT2 * mb;
    let small = SQRT2 * ma < mb;
    let ma = if big {
        0.5 * ma
    } else if small {
        2.0 * ma
    } else {
        ma
    };
    let k = (ea - eb) + if big { 1.0 } else { 0.0 } - if small { 1.0 } else { 0.0 };
    // ma − mb is exact (the two are within a factor of 2).
    let s = (ma - mb) / (ma + mb);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    k * LN2_HI + (2.0 * s + (s * r + k * LN2_LO))
}

/// `(a/b)^d` for `a, b > 0` as `exp(d·ln_ratio(a, b))` (see the module docs for its accuracy).
#[inline(always)]
pub(crate) fn pow_ratio(a: f64, b: f64, d: f64) -> f64 {
    exp(d * ln_ratio(a, b))
}

/// 1.5·2²³: adding it rounds an `f32` of magnitude < 2²² to an integer held in the low bits.
const ROUND_MAGIC_F32: f32 = 12_582_912.0;
/// 2²³ as the bits of an `f32` whose low bits hold an integer (for exponent extraction).
const TWO23: f32 = 8_388_608.0;
/// `ln 2` split so that `n·LN2_HI_F32` is exact for the `n` of [`exp_f32`] and [`ln_ratio_f32`]
/// (musl's `expf`/`logf` constants).
const LN2_HI_F32: f32 = 6.931_381_225_6e-1;
const LN2_LO_F32: f32 = 9.058_000_614_5e-6;
/// Arguments of [`ln_ratio_f32`] are clamped to `[1e-30, 1e30]`, those of [`exp_f32`] to
/// `±87`, inside the normal range of `f32`.
const LN_MIN_F32: f32 = 1e-30;
const LN_MAX_F32: f32 = 1e30;
const EXP_LIM_F32: f32 = 87.0;

/// `e^y` in `f32` (the f32 lanes of [`crate::lockstep`]), `y` clamped to `[−87, 87]`: the
/// reduction of [`exp`] with an `f32` split of `ln 2`, then `e^r` by its Taylor polynomial to
/// degree 7 (truncation below `(½ ln 2)⁸/8! < 6·10⁻⁹` relative, a twentieth of an `f32` ulp).
#[inline(always)]
pub(crate) fn exp_f32(y: f32) -> f32 {
    const C2: f32 = 1.0 / 2.0;
    const C3: f32 = 1.0 / 6.0;
    const C4: f32 = 1.0 / 24.0;
    const C5: f32 = 1.0 / 120.0;
    const C6: f32 = 1.0 / 720.0;
    const C7: f32 = 1.0 / 5040.0;
    let y = y.clamp(-EXP_LIM_F32, EXP_LIM_F32);
    let t = y * std::f32::consts::LOG2_E + ROUND_MAGIC_F32;
    let n = t - ROUND_MAGIC_F32;
    let r = (y - n * LN2_HI_F32) - n * LN2_LO_F32;
    let r2 = r * r;
    let r4 = r2 * r2;
    let q = ((C6 + C7 * r) * r4 + (C2 + C3 * r)) + r2 * (C4 + C5 * r);
    let e_r = 1.0 + (r + r2 * q);
    // |n| ≤ 126, so the biased exponent stays in 1..=253.
    let n_int = t.to_bits().wrapping_sub(ROUND_MAGIC_F32.to_bits());
    let scale = f32::from_bits(n_int.wrapping_add(127) << 23);
    e_r * scale
}

/// `ln(a/b)` in `f32` for `a, b > 0` (each clamped to `[1e-30, 1e30]`; exact `0` for `a = b`):
/// [`ln_ratio`]'s mantissa-ratio scheme with the `f32` polynomial of fdlibm's `logf` (musl's
/// four-term minimax `R`).
#[inline(always)]
pub(crate) fn ln_ratio_f32(a: f32, b: f32) -> f32 {
    const LG1: f32 = 0.666_666_626_93;
    const LG2: f32 = 0.400_009_721_52;
    const LG3: f32 = 0.284_987_866_88;
    const LG4: f32 = 0.242_790_788_41;
    const SQRT2: f32 = std::f32::consts::SQRT_2;
    const MANT: u32 = 0x007f_ffff;
    const ONE: u32 = 0x3f80_0000;
    let (a, b) = (
        a.clamp(LN_MIN_F32, LN_MAX_F32),
        b.clamp(LN_MIN_F32, LN_MAX_F32),
    );
    let (ba, bb) = (a.to_bits(), b.to_bits());
    let ma = f32::from_bits((ba & MANT) | ONE);
    let mb = f32::from_bits((bb & MANT) | ONE);
    let ea = f32::from_bits((ba >> 23) | TWO23.to_bits()) - TWO23;
    let eb = f32::from_bits((bb >> 23) | TWO23.to_bits()) - TWO23;
    let big = ma > SQRT2 * mb;
    let small = SQRT2 * ma < mb;
    let ma = if big {
        0.5 * ma
    } else if small {
        2.0 * ma
    } else {
        ma
    };
    let k = (ea - eb) + if big { 1.0 } else { 0.0 } - if small { 1.0 } else { 0.0 };
    let s = (ma - mb) / (ma + mb);
    let z = s * s;
    let w = z * z;
    let r = z * (LG1 + w * LG3) + w * (LG2 + w * LG4);
    k * LN2_HI_F32 + (2.0 * s + (s * r + k * LN2_LO_F32))
}

/// `(a/b)^d` in `f32` as `exp_f32(d·ln_ratio_f32(a, b))`: within `2·10⁻⁷·(1 + |d·ln(a/b)|)`
/// relative of `f64`'s `powf` (tested).
#[inline(always)]
pub(crate) fn pow_ratio_f32(a: f32, b: f32, d: f32) -> f32 {
    exp_f32(d * ln_ratio_f32(a, b))
}

#[cfg(test)]
mod tests {
    //! Accuracy against the standard library on random and edge arguments.
    use super::{exp, ln_ratio, pow_ratio};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn exact_points() {
        assert_eq!(ln_ratio(1.0, 1.0), 0.0);
        assert_eq!(ln_ratio(3.7, 3.7), 0.0);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(pow_ratio(1.0, 1.0, 7.3), 1.0);
        assert_eq!(pow_ratio(12.5, 12.5, 7.3), 1.0);
        assert_eq!(pow_ratio(2.0, 1.0, 0.0), 1.0);
        assert!((ln_ratio(2.0, 1.0) - std::f64::consts::LN_2).abs() <= f64::EPSILON);
    }

    #[test]
    fn ln_of_one_argument_within_two_ulp() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200_000 {
            // Log-uniform over 1e-30 .. 1e30, and a dense band around 1.
            let x = if rng.random::<bool>() {
                10f64.powf(rng.random_range(-30.0..30.0))
            } else {
                rng.random_range(0.5..2.0)
            };
            let (got, want) = (ln_ratio(x, 1.0), x.ln());
            assert!(ulps(got, want) <= 2, "ln({x}) = {got}, std {want}");
        }
    }

    #[test]
    fn ln_ratio_within_its_stated_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        for _ in 0..200_000 {
            // Pairs of speeds (m/s) near and far from each other.
            let b = rng.random_range(0.01..40.0);
            let a = if rng.random::<bool>() {
                b * rng.random_range(0.9..1.1)
            } else {
                rng.random_range(0.01..40.0)
            };
            // The reference carries the rounding of a/b (≤ 1.2e-16 in the logarithm).
            let (got, want) = (ln_ratio(a, b), (a / b).ln());
            assert!(
                (got - want).abs() <= 2.5e-16 + 2.0 * f64::EPSILON * want.abs(),
                "ln({a}/{b}) = {got}, std {want}"
            );
        }
    }

    #[test]
    fn exp_within_one_ulp() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..200_000 {
            let y = rng.random_range(-700.0..700.0);
            let (got, want) = (exp(y), y.exp());
            assert!(ulps(got, want) <= 1, "exp({y}) = {got}, std {want}");
        }
        // Beyond the clamp the result saturates instead of overflowing.
        assert_eq!(exp(-1e9), (-700f64).exp());
        assert!(exp(1e9).is_finite());
    }

    #[test]
    fn pow_ratio_within_its_stated_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..200_000 {
            // Speed ratios near and far from 1, exponents over the EDM's δ range and beyond.
            let b = rng.random_range(0.5..40.0);
            let a = b * 10f64.powf(rng.random_range(-4.0..1.0));
            let d = rng.random_range(0.5..12.0);
            let (got, want) = (pow_ratio(a, b, d), (a / b).powf(d));
            // Plus the rounding of a/b in the reference, times d.
            let bound = 4e-16 * (1.0 + (d * (a / b).ln()).abs()) + 1.2e-16 * d;
            assert!(
                ((got - want) / want).abs() <= bound,
                "pow_ratio({a}, {b}, {d}) = {got}, std {want}"
            );
        }
    }
    #[test]
    fn f32_functions_within_their_stated_bounds() {
        use super::{exp_f32, ln_ratio_f32, pow_ratio_f32};
        assert_eq!(exp_f32(0.0), 1.0);
        assert_eq!(ln_ratio_f32(3.7, 3.7), 0.0);
        assert_eq!(pow_ratio_f32(12.5, 12.5, 7.3), 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for _ in 0..200_000 {
            let y: f32 = rng.random_range(-87.0..87.0);
            let (got, want) = (f64::from(exp_f32(y)), f64::from(y).exp());
            assert!(
                ((got - want) / want).abs() <= 2.5e-7,
                "exp_f32({y}) = {got}, {want}"
            );
            let b: f32 = rng.random_range(0.5..40.0);
            let a = b * 10f32.powf(rng.random_range(-4.0..1.0));
            let want = (f64::from(a) / f64::from(b)).ln();
            let got = f64::from(ln_ratio_f32(a, b));
            assert!(
                (got - want).abs() <= 1.5e-7 * (1.0 + want.abs()),
                "ln_ratio_f32({a}, {b}) = {got}, {want}"
            );
            let d: f32 = rng.random_range(0.5..12.0);
            let want = (f64::from(a) / f64::from(b)).powf(f64::from(d));
            let got = f64::from(pow_ratio_f32(a, b, d));
            let bound = 2e-7 * (1.0 + (f64::from(d) * (f64::from(a) / f64::from(b)).ln()).abs());
            if want > 1e-37 {
                assert!(
                    ((got - want) / want).abs() <= bound,
                    "pow_ratio_f32({a}, {b}, {d}) = {got}, {want}"
                );
            }
        }
        assert!(exp_f32(1e9).is_finite());
        assert_eq!(exp_f32(-1e9), exp_f32(-87.0));
    }
}
