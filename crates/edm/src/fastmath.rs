//! `ln`, `exp` and `powf` for positive finite arguments, written so that a loop over lanes
//! vectorises: no branches (selects only), no calls, no integer↔float conversions beyond bit
//! casts. The lockstep evaluator ([`crate::lockstep`]) takes its powers from here, and so does
//! the scalar law it is checked against, so both give the same bits.
//!
//! The reductions and polynomials are those of fdlibm (Sun Microsystems, 1993, freely
//! redistributable), `e_log.c` and `e_exp.c`, with the special-case branches replaced by input
//! clamps. Plain `*` and `+` only (no `mul_add`): Rust never contracts them, so a lane gives
//! the same bits on SSE2, AVX2 and AVX-512.
//!
//! Accuracy, checked by the tests against the standard library: `ln` and `exp` within 1 ulp on
//! the clamped ranges; `powf(r, d)` within `4e-16·(1 + |d·ln r|)` relative, the error of
//! `exp` at an argument carrying `ln`'s rounding.

// The constants are kept as fdlibm publishes them.
#![allow(clippy::excessive_precision)]

/// 1.5·2⁵²: adding it rounds a float of magnitude < 2⁵¹ to an integer held in the low bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// 2⁵² as the bits of a float whose low bits hold an integer (for exponent extraction).
const TWO52: f64 = 4_503_599_627_370_496.0;

const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;

/// Smallest and largest arguments of [`ln`]: a power below 1e-300 or above 1e300 is not a
/// physical ratio of speeds, so no subnormal, zero or infinite input is ever taken apart.
const LN_MIN: f64 = 1e-300;
const LN_MAX: f64 = 1e300;
/// Arguments of [`exp`] are clamped to ±`EXP_LIM`, inside the normal range of the result.
const EXP_LIM: f64 = 700.0;

/// Natural logarithm of `x`, clamped to `[1e-300, 1e300]` first (exact `ln(1) = 0`).
#[inline(always)]
pub(crate) fn ln(x: f64) -> f64 {
    const LG1: f64 = 6.666_666_666_666_735_130e-01;
    const LG2: f64 = 3.999_999_999_940_941_908e-01;
    const LG3: f64 = 2.857_142_874_366_239_149e-01;
    const LG4: f64 = 2.222_219_843_214_978_396e-01;
    const LG5: f64 = 1.818_357_216_161_805_012e-01;
    const LG6: f64 = 1.531_383_769_920_937_332e-01;
    const LG7: f64 = 1.479_819_860_511_658_591e-01;
    const SQRT2: f64 = std::f64::consts::SQRT_2;
    let x = x.clamp(LN_MIN, LN_MAX);
    let bits = x.to_bits();
    // Mantissa in [1, 2) and the biased exponent as a float, by bit casts only.
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let e_biased = f64::from_bits((bits >> 52) | TWO52.to_bits()) - TWO52;
    // Keep the mantissa in [√2/2, √2) so that f = m − 1 is small on both sides.
    let big = m > SQRT2;
    let m = if big { 0.5 * m } else { m };
    let k = e_biased - 1023.0 + if big { 1.0 } else { 0.0 };
    let f = m - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    let hfsq = 0.5 * f * f;
    k * LN2_HI - ((hfsq - (s * (hfsq + r) + k * LN2_LO)) - f)
}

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

/// `r^d` for `r > 0` as `exp(d·ln r)` (see the module docs for its accuracy).
#[inline(always)]
pub(crate) fn powf(r: f64, d: f64) -> f64 {
    exp(d * ln(r))
}

#[cfg(test)]
mod tests {
    //! Accuracy against the standard library on random and edge arguments.
    use super::{exp, ln, powf};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn exact_points() {
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(powf(1.0, 7.3), 1.0);
        assert_eq!(powf(2.0, 0.0), 1.0);
        assert!((ln(2.0) - std::f64::consts::LN_2).abs() <= f64::EPSILON);
    }

    #[test]
    fn ln_within_one_ulp() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200_000 {
            // Log-uniform over 1e-30 .. 1e30, and a dense band around 1.
            let x = if rng.random::<bool>() {
                10f64.powf(rng.random_range(-30.0..30.0))
            } else {
                rng.random_range(0.5..2.0)
            };
            let (got, want) = (ln(x), x.ln());
            assert!(ulps(got, want) <= 1, "ln({x}) = {got}, std {want}");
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
    fn powf_within_its_stated_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..200_000 {
            // Speed ratios near and far from 1, exponents over the EDM's δ range and beyond.
            let r = 10f64.powf(rng.random_range(-4.0..1.0));
            let d = rng.random_range(0.5..12.0);
            let (got, want) = (powf(r, d), r.powf(d));
            let bound = 4e-16 * (1.0 + (d * r.ln()).abs());
            assert!(
                ((got - want) / want).abs() <= bound,
                "powf({r}, {d}) = {got}, std {want}"
            );
        }
    }
}
