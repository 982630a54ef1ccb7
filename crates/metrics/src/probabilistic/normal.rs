//! The error function and the standard normal distribution, for the Gaussian CRPS.
//!
//! `erf` and `erfc` follow W. J. Cody's rational Chebyshev approximations ("Rational Chebyshev
//! approximations for the error function", Math. Comp. 23, 1969; the SPECFUN routine CALERF,
//! 1990): three intervals, `|x| ≤ 0.46875`, `≤ 4` and beyond, each a ratio of polynomials, with
//! `exp(−x²)` split so that its rounding does not grow with `x`. The relative error is a few
//! units in the last place over the whole range (the tests hold it to 1e-14 against 30-digit
//! values). `erfc` is computed directly, never as `1 − erf`, so the normal tail `Φ(z)` for very
//! negative `z` keeps its relative accuracy down to the underflow of `f64`.

/// `1/√π`.
pub(crate) const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
/// `1/√(2π)`.
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// Below this `|x|`, `erf(x) = 2x/√π` to working precision (Cody's XSMALL for doubles).
const XSMALL: f64 = 1.11e-16;
/// Boundary between the first and second interval.
const THRESH: f64 = 0.46875;
/// Above this `x`, `erfc(x)` underflows to 0 (Cody's XBIG for doubles).
const XBIG: f64 = 26.543;

// The coefficients below are Cody's, digit for digit (one or two more than an f64 holds).

/// First interval, `erf(x) ≈ x·A(x²)/B(x²)` for `|x| ≤ 0.46875`.
#[allow(clippy::excessive_precision)]
const A: [f64; 5] = [
    3.16112374387056560e0,
    1.13864154151050156e2,
    3.77485237685302021e2,
    3.20937758913846947e3,
    1.85777706184603153e-1,
];
#[allow(clippy::excessive_precision)]
const B: [f64; 4] = [
    2.36012909523441209e1,
    2.44024637934444173e2,
    1.28261652607737228e3,
    2.84423683343917062e3,
];
/// Second interval, `erfc(x) ≈ exp(−x²)·C(x)/D(x)` for `0.46875 < x ≤ 4`.
#[allow(clippy::excessive_precision)]
const C: [f64; 9] = [
    5.64188496988670089e-1,
    8.88314979438837594e0,
    6.61191906371416295e1,
    2.98635138197400131e2,
    8.81952221241769090e2,
    1.71204761263407058e3,
    2.05107837782607147e3,
    1.23033935479799725e3,
    2.15311535474403846e-8,
];
#[allow(clippy::excessive_precision)]
const D: [f64; 8] = [
    1.57449261107098347e1,
    1.17693950891312499e2,
    5.37181101862009858e2,
    1.62138957456669019e3,
    3.29079923573345963e3,
    4.36261909014324716e3,
    3.43936767414372164e3,
    1.23033935480374942e3,
];
/// Third interval, `erfc(x) ≈ exp(−x²)/x·(1/√π − x⁻²·P(x⁻²)/Q(x⁻²))` for `x > 4`.
#[allow(clippy::excessive_precision)]
const P: [f64; 6] = [
    3.05326634961232344e-1,
    3.60344899949804439e-1,
    1.25781726111229246e-1,
    1.60837851487422766e-2,
    6.58749161529837803e-4,
    1.63153871373020978e-2,
];
#[allow(clippy::excessive_precision)]
const Q: [f64; 5] = [
    2.56852019228982242e0,
    1.87295284992346047e0,
    5.27905102951428412e-1,
    6.05183413124413191e-2,
    2.33520497626869185e-3,
];

/// `erf(x)` for `|x| ≤ 0.46875`.
fn erf_small(x: f64) -> f64 {
    let ysq = if x.abs() > XSMALL { x * x } else { 0.0 };
    let mut num = A[4] * ysq;
    let mut den = ysq;
    for (a, b) in A.iter().zip(&B).take(3) {
        num = (num + a) * ysq;
        den = (den + b) * ysq;
    }
    x * (num + A[3]) / (den + B[3])
}

/// `exp(−y²)` for `y ≥ 0`, with `y²` split into a part exact in binary (`⌊16y⌋/16` squared) and a
/// small rest, so that the large exponent carries no rounding error of the square.
fn exp_neg_sq(y: f64) -> f64 {
    let ysq = (y * 16.0).trunc() / 16.0;
    let del = (y - ysq) * (y + ysq);
    (-ysq * ysq).exp() * (-del).exp()
}

/// `erfc(y)` for `y > 0.46875`.
fn erfc_large(y: f64) -> f64 {
    if y >= XBIG {
        return 0.0;
    }
    let ratio = if y <= 4.0 {
        let mut num = C[8] * y;
        let mut den = y;
        for (c, d) in C.iter().zip(&D).take(7) {
            num = (num + c) * y;
            den = (den + d) * y;
        }
        (num + C[7]) / (den + D[7])
    } else {
        let ysq = 1.0 / (y * y);
        let mut num = P[5] * ysq;
        let mut den = ysq;
        for (p, q) in P.iter().zip(&Q).take(4) {
            num = (num + p) * ysq;
            den = (den + q) * ysq;
        }
        (FRAC_1_SQRT_PI - ysq * (num + P[4]) / (den + Q[4])) / y
    };
    exp_neg_sq(y) * ratio
}

/// The error function `erf(x) = 2/√π ∫₀ˣ e^(−t²) dt`, odd, in (−1, 1).
///
/// NaN gives NaN; `±∞` gives `±1`.
pub fn erf(x: f64) -> f64 {
    let y = x.abs();
    if y.is_nan() || y <= THRESH {
        return erf_small(x);
    }
    // Cody's `(½ − erfc) + ½` keeps the last bit of erf close to 1.
    let r = (0.5 - erfc_large(y)) + 0.5;
    r.copysign(x)
}

/// The complementary error function `erfc(x) = 1 − erf(x)`, in (0, 2), computed directly so that
/// it keeps its relative accuracy for large `x` (down to about `erfc(26.5) ≈ 1e-308`, where it
/// underflows to 0).
///
/// NaN gives NaN; `+∞` gives 0, `−∞` gives 2.
pub fn erfc(x: f64) -> f64 {
    let y = x.abs();
    if y.is_nan() || y <= THRESH {
        return 1.0 - erf_small(x);
    }
    let r = erfc_large(y);
    if x < 0.0 { 2.0 - r } else { r }
}

/// `1/√2` as the sum of two doubles: `FRAC_1_SQRT_2` and this rest.
const FRAC_1_SQRT_2_LO: f64 = -4.833_646_656_726_457e-17;

/// The standard normal distribution function `Φ(z) = ½·erfc(−z/√2)`.
///
/// Accurate to a few units in the last place relative, tails included: `Φ(z)` for `z ≪ 0` is
/// so steep (relative slope ≈ `z²`) that the rounding of `−z/√2` alone would cost
/// `z²·1e-16` (1e-13 at `z = −37`), so that rounding error is computed exactly (a fused
/// multiply-add and the rest of `1/√2`) and corrected to first order,
/// `erfc(x + δ) ≈ erfc(x) − δ·(2/√π)·e^(−x²)`.
pub fn normal_cdf(z: f64) -> f64 {
    use std::f64::consts::{FRAC_1_SQRT_2, FRAC_2_SQRT_PI};
    let x = -z * FRAC_1_SQRT_2;
    if !x.is_finite() {
        return 0.5 * erfc(x);
    }
    let delta = (-z).mul_add(FRAC_1_SQRT_2, -x) - z * FRAC_1_SQRT_2_LO;
    0.5 * (erfc(x) - delta * FRAC_2_SQRT_PI * exp_neg_sq(x.abs()))
}

/// The standard normal density `φ(z) = e^(−z²/2)/√(2π)`.
pub fn normal_pdf(z: f64) -> f64 {
    FRAC_1_SQRT_2PI * (-0.5 * z * z).exp()
}

#[cfg(test)]
mod tests {
    //! Symmetries and special points; the accuracy table is in `tests/it/probabilistic.rs`.

    use super::*;

    #[test]
    fn special_points() {
        assert_eq!(erf(0.0), 0.0);
        assert_eq!(erfc(0.0), 1.0);
        assert_eq!(erf(f64::INFINITY), 1.0);
        assert_eq!(erf(f64::NEG_INFINITY), -1.0);
        assert_eq!(erfc(f64::INFINITY), 0.0);
        assert_eq!(erfc(f64::NEG_INFINITY), 2.0);
        assert!(erf(f64::NAN).is_nan() && erfc(f64::NAN).is_nan());
        assert_eq!(normal_cdf(0.0), 0.5);
        assert!((normal_pdf(0.0) - FRAC_1_SQRT_2PI).abs() < 1e-17);
    }

    #[test]
    fn odd_and_complementary() {
        for i in 0..200 {
            let x = -6.0 + 0.06 * f64::from(i);
            assert_eq!(erf(-x), -erf(x), "x = {x}");
            assert!((erf(x) + erfc(x) - 1.0).abs() < 1e-15, "x = {x}");
            assert!(
                (normal_cdf(x) + normal_cdf(-x) - 1.0).abs() < 1e-15,
                "x = {x}"
            );
        }
    }

    #[test]
    fn constants_are_exact() {
        assert!((FRAC_1_SQRT_PI - 1.0 / std::f64::consts::PI.sqrt()).abs() < 1e-16);
        assert!((FRAC_1_SQRT_2PI - 1.0 / (2.0 * std::f64::consts::PI).sqrt()).abs() < 1e-16);
        // The rest is below half an ulp of the leading part.
        assert!(FRAC_1_SQRT_2_LO.abs() < 0.5 * std::f64::consts::FRAC_1_SQRT_2 * f64::EPSILON);
    }
}
