//! The probabilistic scores and split-conformal intervals: values computed by hand (the arithmetic
//! in the comments), the error function against 30-digit values, invariants on random inputs
//! (proptest), coverage of conformal intervals on seeded synthetic data, and one test per refusal.

use metrics::MetricsError;
use metrics::probabilistic::{
    ConformalMode, ConformalRadii, IntervalScores, PerStep, QuantileLevels, abs_scores,
    conformal_quantile, conformal_rank, crps_gaussian, crps_gaussian_per_step, crps_quantiles,
    crps_quantiles_per_step, erf, erfc, interval_scores, interval_scores_per_step, joint_coverage,
    normal_cdf, pinball_loss, pinball_per_step, scaled_scores,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `|a − b| ≤ tol·|b|`, with a message.
fn assert_rel(a: f64, b: f64, tol: f64, what: &str) {
    let err = if b == 0.0 {
        a.abs()
    } else {
        ((a - b) / b).abs()
    };
    assert!(err <= tol, "{what}: {a:e} vs {b:e}, relative error {err:e}");
}

/// `|a − b| ≤ tol`, with a message.
fn assert_abs(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol,
        "{what}: {a} vs {b}, |Δ| = {:e}",
        (a - b).abs()
    );
}

// ---------------------------------------------------------------------------------------------
// The error function and Φ.

/// `(x, erf(x), erfc(x))`, from mpmath at 40 digits, rounded to 19 (kept as printed, so more
/// digits than an f64 holds).
#[allow(clippy::excessive_precision)]
const ERF_TABLE: [(f64, f64, f64); 27] = [
    (1e-300, 1.128379167095512574e-300, 1.0),
    (1e-20, 1.128379167095512574e-20, 1.0),
    (1e-9, 1.128379167095512574e-9, 0.9999999988716208329),
    (0.001, 1.12837879096923638e-3, 0.9988716212090307636),
    (0.1, 1.124629160182848922e-1, 0.8875370839817151078),
    (0.3, 3.286267594591274276e-1, 0.6713732405408725724),
    (0.46875, 4.926134732179379916e-1, 0.5073865267820620084),
    (0.46876, 4.926225311068465202e-1, 0.5073774688931534798),
    (0.5, 5.204998778130465377e-1, 0.4795001221869534623),
    (0.75, 7.111556336535151316e-1, 0.2888443663464848684),
    (1.0, 8.427007929497148693e-1, 0.1572992070502851307),
    (1.5, 9.661051464753107271e-1, 0.03389485352468927293),
    (2.0, 9.953222650189527342e-1, 0.004677734981047265838),
    (2.5, 9.995930479825550411e-1, 0.0004069520174449589396),
    (3.0, 9.999779095030014146e-1, 0.00002209049699858544137),
    (3.5, 9.999992569016276586e-1, 7.430983723414127455e-7),
    (3.99, 9.999999832607886355e-1, 1.673921136452084338e-8),
    (4.0, 9.999999845827420997e-1, 1.541725790028001885e-8),
    (4.01, 9.999999858030605786e-1, 1.419693942137102619e-8),
    (5.0, 9.999999999984625402e-1, 1.53745979442803485e-12),
    (6.0, 9.999999999999999785e-1, 2.151973671249891312e-17),
    (8.0, 1.0, 1.122429717298292708e-29),
    (10.0, 1.0, 2.088487583762544757e-45),
    (15.0, 1.0, 7.212994172451206667e-100),
    (20.0, 1.0, 5.395865611607900929e-176),
    (26.0, 1.0, 5.663192408856142846e-296),
    (26.5, 1.0, 2.210907664263734276e-307),
];

/// `(z, Φ(z))`, from mpmath at 40 digits, rounded to 19.
#[allow(clippy::excessive_precision)]
const PHI_TABLE: [(f64, f64); 13] = [
    (-37.0, 5.725571222524576823e-300),
    (-30.0, 4.90671392714818706e-198),
    (-20.0, 2.753624118606233695e-89),
    (-10.0, 7.619853024160526066e-24),
    (-5.0, 2.866515718791939117e-7),
    (-3.0, 0.001349898031630094527),
    (-1.96, 0.02499789514822043414),
    (-1.0, 0.1586552539314570514),
    (-0.5, 0.3085375387259868964),
    (0.5, 0.6914624612740131036),
    (1.0, 0.8413447460685429486),
    (1.96, 0.9750021048517795659),
    (3.0, 0.9986501019683699055),
];

#[test]
fn erf_and_erfc_within_1e_14_relative() {
    for &(x, e, c) in &ERF_TABLE {
        assert_rel(erf(x), e, 1e-14, &format!("erf({x})"));
        assert_rel(erf(-x), -e, 1e-14, &format!("erf(-{x})"));
        assert_rel(erfc(x), c, 1e-14, &format!("erfc({x})"));
        // erfc(−x) = 2 − erfc(x) = 1 + erf(x).
        assert_rel(erfc(-x), 1.0 + e, 1e-14, &format!("erfc(-{x})"));
    }
}

#[test]
fn normal_cdf_within_1e_14_relative_tails_included() {
    for &(z, p) in &PHI_TABLE {
        assert_rel(normal_cdf(z), p, 1e-14, &format!("Φ({z})"));
    }
}

// ---------------------------------------------------------------------------------------------
// CRPS of a Gaussian forecast.

#[test]
fn crps_gaussian_by_hand() {
    // N(0, 1) at y = 0: z = 0, so σ·[0 + 2φ(0) − 1/√π] = 2/√(2π) − 1/√π
    //   = 0.797884560802865356 − 0.564189583547756287 = 0.233694977255109069.
    assert_abs(
        crps_gaussian(0.0, 1.0, 0.0).unwrap(),
        0.233_694_977_255_109_07,
        1e-15,
        "N(0,1), y = 0",
    );
    // N(0, 1) at y = 1: z = 1: (2Φ(1) − 1) + 2φ(1) − 1/√π
    //   = 0.682689492137085897 + 0.483941449038286698 − 0.564189583547756287
    //   = 0.602441357627616308.
    assert_abs(
        crps_gaussian(0.0, 1.0, 1.0).unwrap(),
        0.602_441_357_627_616_3,
        1e-15,
        "N(0,1), y = 1",
    );
    // N(1, 2²) at y = −2: z = −1.5: 2·[−1.5·(2Φ(−1.5) − 1) + 2φ(−1.5) − 1/√π]
    //   = 2·[1.5·0.866385597462284 + 2·0.129517595665892 − 0.564189583547756]
    //   = 2·[1.299578396193426 + 0.259035191331784 − 0.564189583547756] = 1.988848007954906.
    assert_abs(
        crps_gaussian(1.0, 2.0, -2.0).unwrap(),
        1.988_848_007_954_906,
        1e-14,
        "N(1,4), y = −2",
    );
    // Scale equivariance: CRPS(N(cμ, c²σ²), cy) = c·CRPS(N(μ, σ²), y).
    assert_abs(
        crps_gaussian(10.0, 20.0, -20.0).unwrap(),
        10.0 * 1.988_848_007_954_906,
        1e-13,
        "scaled by 10",
    );
}

#[test]
fn crps_gaussian_with_zero_sigma_is_the_absolute_error() {
    assert_eq!(crps_gaussian(1.5, 0.0, -2.0).unwrap(), 3.5);
    assert_eq!(crps_gaussian(1.5, 0.0, 1.5).unwrap(), 0.0);
    // A σ so small that (y − μ)/σ overflows to ∞ still gives |y − μ| (less σ/√π, nothing).
    assert_eq!(crps_gaussian(0.0, 1e-320, 3.0).unwrap(), 3.0);
}

#[test]
fn crps_gaussian_per_step_by_hand() {
    // Two windows of two steps, σ = 1 everywhere. Step 1: y − μ = 0 and 1; step 2: y − μ = 0, 0.
    let mu = [0.0, 5.0, 2.0, -1.0];
    let sigma = [1.0; 4];
    let y = [0.0, 5.0, 3.0, -1.0];
    let s = crps_gaussian_per_step(&mu, &sigma, &y, 2).unwrap();
    let (c0, c1) = (0.233_694_977_255_109_07, 0.602_441_357_627_616_3);
    assert_eq!(s.steps.len(), 2);
    assert_abs(s.steps[0].mean, (c0 + c1) / 2.0, 1e-15, "step 1");
    assert_abs(s.steps[1].mean, c0, 1e-15, "step 2");
    assert_abs(s.pooled.mean, (3.0 * c0 + c1) / 4.0, 1e-15, "pooled");
    assert_eq!((s.steps[0].n, s.steps[1].n, s.pooled.n), (2, 2, 4));
}

/// `∫ (Φ((x − μ)/σ) − 1{x ≥ y})² dx` by the midpoint rule on a fine grid, split at the jump
/// `y` so that the integrand is smooth on each part.
fn crps_gaussian_numeric(mu: f64, sigma: f64, y: f64) -> f64 {
    let midpoint = |a: f64, b: f64, step: f64| {
        let n = 100_000;
        let h = (b - a) / n as f64;
        (0..n)
            .map(|i| {
                let x = a + (i as f64 + 0.5) * h;
                (normal_cdf((x - mu) / sigma) - step).powi(2) * h
            })
            .sum::<f64>()
    };
    let (a, b) = (mu.min(y) - 12.0 * sigma, mu.max(y) + 12.0 * sigma);
    midpoint(a, y, 0.0) + midpoint(y, b, 1.0)
}

// ---------------------------------------------------------------------------------------------
// Pinball loss and quantile CRPS.

#[test]
fn pinball_by_hand() {
    // τ = 0.9, y − q = +1: τ·1 = 0.9 (under-forecast, expensive at a high level).
    assert_abs(
        pinball_loss(0.9, 0.0, 1.0).unwrap(),
        0.9,
        1e-15,
        "y − q = +1",
    );
    // τ = 0.9, y − q = −1: (1 − τ)·1 = 0.1.
    assert_abs(
        pinball_loss(0.9, 1.0, 0.0).unwrap(),
        0.1,
        1e-15,
        "y − q = −1",
    );
    // τ = ½ is half the absolute error: ½·|3 − (−1)| = 2.
    assert_abs(pinball_loss(0.5, -1.0, 3.0).unwrap(), 2.0, 1e-15, "median");
    assert_eq!(pinball_loss(0.3, 2.0, 2.0).unwrap(), 0.0);
}

#[test]
fn pinball_per_step_by_hand() {
    // τ = 0.9; two windows of two steps; y − q = (+1, −1), (+2, 0).
    let q = [0.0, 1.0, 0.0, 5.0];
    let y = [1.0, 0.0, 2.0, 5.0];
    let s = pinball_per_step(0.9, &q, &y, 2).unwrap();
    // Step 1: (0.9 + 1.8)/2 = 1.35; step 2: (0.1 + 0)/2 = 0.05; pooled (0.9+0.1+1.8+0)/4 = 0.7.
    assert_abs(s.steps[0].mean, 1.35, 1e-15, "step 1");
    assert_abs(s.steps[1].mean, 0.05, 1e-15, "step 2");
    assert_abs(s.pooled.mean, 0.7, 1e-15, "pooled");
}

#[test]
fn crps_quantiles_by_hand() {
    let levels = QuantileLevels::new(&[0.25, 0.75]).unwrap();
    // F: atom ¼ at −1, linear from ¼ to ¾ on [−1, 1], atom ¼ at 1. With y = 0:
    //   on [−1, 0): F runs ¼ → ½, ∫F² = 1·(¹⁄₁₆ + ⅛ + ¼)/3 = 7/48;
    //   on [0, 1):  F − 1 runs −½ → −¼, ∫ = (¼ + ⅛ + ¹⁄₁₆)/3 = 7/48;  total 7/24.
    // (The quantile form 2∫₀¹ ρ_τ(y − F⁻¹(τ)) dτ gives 2·(2·¹⁄₃₂ + 2·¹⁄₂₄) = 7/24 too.)
    assert_abs(
        crps_quantiles(&levels, &[-1.0, 1.0], 0.0).unwrap(),
        7.0 / 24.0,
        1e-15,
        "y = 0",
    );
    // y = 3 beyond the top quantile: (3 − 1) + ∫_{−1}^{1} F² = 2 + 2·(¹⁄₁₆ + ³⁄₁₆ + ⁹⁄₁₆)/3
    //   = 2 + 13/24 = 61/24.
    assert_abs(
        crps_quantiles(&levels, &[-1.0, 1.0], 3.0).unwrap(),
        61.0 / 24.0,
        1e-15,
        "y = 3",
    );
    // One level: a point mass, CRPS = |y − q|.
    let median = QuantileLevels::new(&[0.5]).unwrap();
    assert_abs(
        crps_quantiles(&median, &[2.0], -1.5).unwrap(),
        3.5,
        1e-15,
        "K = 1",
    );
    // Tied quantiles are allowed (an atom): all three at 0 is a point mass at 0.
    let three = QuantileLevels::even(3).unwrap();
    assert_eq!(three.levels(), &[0.25, 0.5, 0.75]);
    assert_abs(
        crps_quantiles(&three, &[0.0; 3], 2.0).unwrap(),
        2.0,
        1e-15,
        "ties",
    );
}

#[test]
fn crps_quantiles_per_step_by_hand() {
    let levels = QuantileLevels::new(&[0.25, 0.75]).unwrap();
    // One window, two steps: quantiles (−1, 1) at both; y = 0 and 3 → 7/24 and 61/24.
    let q = [-1.0, 1.0, -1.0, 1.0];
    let s = crps_quantiles_per_step(&levels, &q, &[0.0, 3.0], 2).unwrap();
    assert_abs(s.steps[0].mean, 7.0 / 24.0, 1e-15, "step 1");
    assert_abs(s.steps[1].mean, 61.0 / 24.0, 1e-15, "step 2");
    assert_abs(s.pooled.mean, 68.0 / 48.0, 1e-15, "pooled");
}

/// `Φ⁻¹(p)` by bisection on [`normal_cdf`].
fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-40.0, 40.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn crps_of_many_gaussian_quantiles_tends_to_the_gaussian_crps() {
    // 999 levels k/1000: the piecewise-linear F differs from Φ only between knots and in the
    // two 0.1 % tails, so the CRPS agrees to about 1e-3.
    let levels = QuantileLevels::even(999).unwrap();
    let q: Vec<f64> = levels
        .levels()
        .iter()
        .map(|&p| normal_quantile(p))
        .collect();
    for &y in &[0.0, 0.7, -2.0, 4.0] {
        let exact = crps_gaussian(0.0, 1.0, y).unwrap();
        let approx = crps_quantiles(&levels, &q, y).unwrap();
        assert_abs(approx, exact, 2e-3, &format!("y = {y}"));
    }
}

/// `2∫₀¹ ρ_τ(y − F⁻¹(τ)) dτ` for the piecewise-linear quantile function through `(τ_k, q_k)`,
/// constant outside `[τ₁, τ_K]`, by the midpoint rule: the quantile form of the same CRPS.
fn crps_quantile_form_numeric(levels: &[f64], q: &[f64], y: f64) -> f64 {
    let n = 100_000;
    let inv = |t: f64| {
        if t <= levels[0] {
            return q[0];
        }
        for k in 1..levels.len() {
            if t <= levels[k] {
                let w = (t - levels[k - 1]) / (levels[k] - levels[k - 1]);
                return q[k - 1] + w * (q[k] - q[k - 1]);
            }
        }
        q[q.len() - 1]
    };
    (0..n)
        .map(|i| {
            let t = (i as f64 + 0.5) / n as f64;
            let u = y - inv(t);
            2.0 * if u >= 0.0 { t * u } else { (t - 1.0) * u } / n as f64
        })
        .sum()
}

// ---------------------------------------------------------------------------------------------
// Intervals.

#[test]
fn interval_scores_by_hand() {
    let lo = [0.0, 0.0, 0.0, 0.0];
    let hi = [1.0, 2.0, 1.0, 3.0];
    let y = [0.5, 3.0, 1.0, -1.0];
    // Inside, above, on the (closed) upper end, below: coverage 2/4; widths 1, 2, 1, 3 → 7/4.
    let s = interval_scores(&lo, &hi, &y).unwrap();
    assert_eq!(
        s,
        IntervalScores {
            coverage: 0.5,
            mean_width: 1.75,
            n: 4
        }
    );
    // As two windows of two steps: step 1 is indices 0 and 2 (both covered, width 1), step 2
    // indices 1 and 3 (neither, widths 2 and 3).
    let p = interval_scores_per_step(&lo, &hi, &y, 2).unwrap();
    assert_eq!(p.steps[0].coverage, 1.0);
    assert_eq!(p.steps[0].mean_width, 1.0);
    assert_eq!(p.steps[1].coverage, 0.0);
    assert_eq!(p.steps[1].mean_width, 2.5);
    assert_eq!(p.pooled, s);
    // Joint: no window is covered at both steps.
    assert_eq!(joint_coverage(&lo, &hi, &y, 2).unwrap(), 0.0);
    assert_eq!(
        joint_coverage(&lo, &hi, &[0.5, 1.0, 1.0, 2.0], 2).unwrap(),
        1.0
    );
}

// ---------------------------------------------------------------------------------------------
// Split-conformal radii.

#[test]
fn conformal_quantile_of_19_residuals() {
    // Residuals 0.1·k, k = 1…19, shuffled. n = 19, α = 0.1: rank ⌈(19 + 1)·0.9⌉ = ⌈18⌉ = 18,
    // the 18th smallest, 1.8 (the empirical quantile at level 18/19 ≈ 0.947, not 0.9).
    let mut r: Vec<f64> = (1..=19).map(|k| 0.1 * f64::from(k)).collect();
    r.reverse();
    r.swap(0, 7);
    assert_eq!(conformal_rank(19, 0.1).unwrap(), 18);
    assert_abs(conformal_quantile(&r, 0.1).unwrap(), 1.8, 1e-15, "α = 0.1");
    // α = 0.05: ⌈20·0.95⌉ = 19, the largest.
    assert_abs(
        conformal_quantile(&r, 0.05).unwrap(),
        1.9,
        1e-15,
        "α = 0.05",
    );
    // α = 0.3: ⌈20·0.7⌉ = 14.
    assert_abs(conformal_quantile(&r, 0.3).unwrap(), 1.4, 1e-15, "α = 0.3");
    // α = 0.04: ⌈20·0.96⌉ = ⌈19.2⌉ = 20 > 19: refused; n ≥ 1/0.04 − 1 = 24 is needed.
    assert_eq!(
        conformal_quantile(&r, 0.04),
        Err(MetricsError::TooFewCalibration {
            n: 19,
            level: 0.04,
            needed: 24
        })
    );
}

#[test]
fn conformal_radii_marginal_and_joint_by_hand() {
    // 19 windows, 2 steps: step 1 residuals k, step 2 residuals 10·k (k = 1…19).
    let predicted = vec![0.0; 38];
    let actual: Vec<f64> = (1..=19)
        .flat_map(|k| [f64::from(k), -10.0 * f64::from(k)])
        .collect();
    let scores = abs_scores(&predicted, &actual).unwrap();
    // Marginal, α = 0.1: rank 18 at each step.
    let m = ConformalRadii::calibrate(&scores, 2, 0.1, ConformalMode::Marginal).unwrap();
    assert_eq!((m.rank, m.n_cal, m.step_alpha), (18, 19, 0.1));
    assert_eq!(m.radii, vec![18.0, 180.0]);
    // Joint, α = 0.1 over H = 2: each step at 0.05, rank ⌈20·0.95⌉ = 19.
    let j = ConformalRadii::calibrate(&scores, 2, 0.1, ConformalMode::Joint).unwrap();
    assert_eq!((j.rank, j.step_alpha), (19, 0.05));
    assert_eq!(j.radii, vec![19.0, 190.0]);
    // Applied to one window's point forecast (1, 2): ŷ ± r.
    let iv = m.intervals(&[1.0, 2.0]).unwrap();
    assert_eq!(iv.lo, vec![-17.0, -178.0]);
    assert_eq!(iv.hi, vec![19.0, 182.0]);
    assert_eq!(iv.horizon, 2);
    // Scaled: ŷ ± r·s with s = (0.5, 2).
    let sv = m.intervals_scaled(&[1.0, 2.0], &[0.5, 2.0]).unwrap();
    assert_eq!(sv.lo, vec![-8.0, -358.0]);
    assert_eq!(sv.hi, vec![10.0, 362.0]);
    let sc = iv.scores(&[0.0, 200.0]).unwrap();
    assert_eq!(sc.steps[0].coverage, 1.0);
    assert_eq!(sc.steps[1].coverage, 0.0);
    assert_eq!(iv.joint_coverage(&[0.0, 0.0]).unwrap(), 1.0);
}

#[test]
fn scaled_scores_by_hand() {
    // |y − ŷ| / s: |3 − 1|/4 = 0.5, |−2 − 0|/0.5 = 4.
    let s = scaled_scores(&[1.0, 0.0], &[4.0, 0.5], &[3.0, -2.0]).unwrap();
    assert_eq!(s, vec![0.5, 4.0]);
}

#[test]
fn score_tables_round_trip_through_json() {
    let t = PerStep {
        steps: vec![
            IntervalScores {
                coverage: 0.9,
                mean_width: 1.25,
                n: 10,
            };
            2
        ],
        pooled: IntervalScores {
            coverage: 0.9,
            mean_width: 1.25,
            n: 20,
        },
    };
    let json = serde_json::to_string(&t).unwrap();
    assert!(json.contains("\"coverage\":0.9") && json.contains("\"mean_width\":1.25"));
    let back: PerStep<IntervalScores> = serde_json::from_str(&json).unwrap();
    assert_eq!(back, t);

    let scores = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let r = ConformalRadii::calibrate(&scores, 1, 0.1, ConformalMode::Joint).unwrap();
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"mode\":\"joint\""), "{json}");
    assert_eq!(serde_json::from_str::<ConformalRadii>(&json).unwrap(), r);

    let levels = QuantileLevels::new(&[0.1, 0.5, 0.9]).unwrap();
    let json = serde_json::to_string(&levels).unwrap();
    assert_eq!(json, "[0.1,0.5,0.9]");
    assert_eq!(
        serde_json::from_str::<QuantileLevels>(&json).unwrap(),
        levels
    );
    // Deserialising checks the levels again.
    assert!(serde_json::from_str::<QuantileLevels>("[0.5,0.1]").is_err());
}

// ---------------------------------------------------------------------------------------------
// Coverage on exchangeable synthetic data (seeded, many draws).

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `n` independent windows of `horizon` steps: a point forecast, a scale the forecaster
/// predicts, and an outcome whose error is a random walk (correlated over the steps) times a
/// per-window scale (heavy-tailed mixture). Returns `(point, scale, actual)`, each
/// `[n, horizon]`.
fn windows(rng: &mut ChaCha8Rng, n: usize, horizon: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut point, mut scale, mut actual) = (vec![], vec![], vec![]);
    for _ in 0..n {
        let s = 0.5 + 1.5 * rng.random::<f64>();
        let level = 10.0 * rng.random::<f64>();
        let mut walk = 0.0;
        for k in 0..horizon {
            walk += normal(rng);
            point.push(level + 0.1 * k as f64);
            scale.push(s * ((k + 1) as f64).sqrt());
            actual.push(level + 0.1 * k as f64 + s * walk);
        }
    }
    (point, scale, actual)
}

/// Mean and standard error of the mean.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

const DRAWS: usize = 400;
const N_CAL: usize = 50;
const N_TEST: usize = 100;
const H: usize = 5;
const ALPHA: f64 = 0.1;

#[test]
fn marginal_conformal_covers_each_step_at_least_1_minus_alpha_on_average() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let mut per_step: Vec<Vec<f64>> = vec![vec![]; H];
    for _ in 0..DRAWS {
        let (p, _, a) = windows(&mut rng, N_CAL, H);
        let radii = ConformalRadii::calibrate(
            &abs_scores(&p, &a).unwrap(),
            H,
            ALPHA,
            ConformalMode::Marginal,
        )
        .unwrap();
        let (p, _, a) = windows(&mut rng, N_TEST, H);
        let s = radii.intervals(&p).unwrap().scores(&a).unwrap();
        for (k, step) in s.steps.iter().enumerate() {
            per_step[k].push(step.coverage);
        }
    }
    // With continuous scores the expected coverage is exactly rank/(n + 1) = ⌈51·0.9⌉/51
    // = 46/51 ≈ 0.902 ≥ 0.9. Allow three standard errors of the mean over the draws.
    let expected = 46.0 / 51.0;
    for (k, c) in per_step.iter().enumerate() {
        let (m, se) = mean_se(c);
        assert!(
            m >= 1.0 - ALPHA - 3.0 * se,
            "step {}: mean coverage {m} (se {se})",
            k + 1
        );
        assert!(
            (m - expected).abs() <= 4.0 * se,
            "step {}: {m} vs {expected} (se {se})",
            k + 1
        );
    }
}

#[test]
fn joint_conformal_covers_all_steps_together_at_least_1_minus_alpha_on_average() {
    let mut rng = ChaCha8Rng::seed_from_u64(2021);
    let (mut joint, mut marginal_joint, mut scaled_joint) = (vec![], vec![], vec![]);
    for _ in 0..DRAWS {
        let (p, s, a) = windows(&mut rng, N_CAL, H);
        let abs = abs_scores(&p, &a).unwrap();
        let j = ConformalRadii::calibrate(&abs, H, ALPHA, ConformalMode::Joint).unwrap();
        let m = ConformalRadii::calibrate(&abs, H, ALPHA, ConformalMode::Marginal).unwrap();
        let scaled = scaled_scores(&p, &s, &a).unwrap();
        let js = ConformalRadii::calibrate(&scaled, H, ALPHA, ConformalMode::Joint).unwrap();
        assert!(j.radii.iter().zip(&m.radii).all(|(a, b)| a >= b));
        let (p, s, a) = windows(&mut rng, N_TEST, H);
        joint.push(j.intervals(&p).unwrap().joint_coverage(&a).unwrap());
        marginal_joint.push(m.intervals(&p).unwrap().joint_coverage(&a).unwrap());
        scaled_joint.push(
            js.intervals_scaled(&p, &s)
                .unwrap()
                .joint_coverage(&a)
                .unwrap(),
        );
    }
    // Bonferroni: P(all H covered) ≥ 1 − Σ α/H = 1 − α, here with α/H = 0.02 and rank
    // ⌈51·0.98⌉ = 50 per step.
    let (m, se) = mean_se(&joint);
    assert!(m >= 1.0 - ALPHA - 3.0 * se, "joint coverage {m} (se {se})");
    let (ms, ses) = mean_se(&scaled_joint);
    assert!(
        ms >= 1.0 - ALPHA - 3.0 * ses,
        "scaled joint coverage {ms} (se {ses})"
    );
    // Marginal radii do not protect all steps at once: their joint coverage is lower.
    let (mm, _) = mean_se(&marginal_joint);
    assert!(
        mm < m,
        "marginal-mode joint coverage {mm} vs joint mode {m}"
    );
}

// ---------------------------------------------------------------------------------------------
// Invariants on random inputs.

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn crps_gaussian_is_at_least_its_minimum(
        mu in -100.0f64..100.0, sigma in 0.0f64..50.0, y in -100.0f64..100.0
    ) {
        let c = crps_gaussian(mu, sigma, y).unwrap();
        prop_assert!(c >= 0.0);
        // Minimum over y at y = μ: σ·(√2 − 1)/√π.
        let floor = sigma * (2f64.sqrt() - 1.0) / std::f64::consts::PI.sqrt();
        prop_assert!(c >= floor * (1.0 - 1e-12), "{c} < {floor}");
    }

    #[test]
    fn crps_gaussian_tends_to_the_absolute_error(
        mu in -100.0f64..100.0, y in -100.0f64..100.0, e in 1i32..15
    ) {
        // |CRPS − |y − μ|| ≤ σ/√π: E|X − y| − ½E|X − X'| lies within that of |y − μ|.
        let sigma = 10f64.powi(-e);
        let c = crps_gaussian(mu, sigma, y).unwrap();
        let bound = sigma / std::f64::consts::PI.sqrt();
        prop_assert!((c - (y - mu).abs()).abs() <= bound + 1e-13, "σ = {sigma}: {c}");
    }

    #[test]
    fn crps_gaussian_matches_the_integral_of_its_definition(
        mu in -5.0f64..5.0, sigma in 0.1f64..3.0, y in -8.0f64..8.0
    ) {
        let exact = crps_gaussian(mu, sigma, y).unwrap();
        let numeric = crps_gaussian_numeric(mu, sigma, y);
        prop_assert!((exact - numeric).abs() <= 1e-6, "{exact} vs {numeric}");
    }

    #[test]
    fn crps_quantiles_is_non_negative_and_matches_the_quantile_form(
        raw in prop::collection::vec((0.01f64..0.99, -10.0f64..10.0), 1..8),
        y in -15.0f64..15.0,
    ) {
        let mut taus: Vec<f64> = raw.iter().map(|r| r.0).collect();
        taus.sort_by(f64::total_cmp);
        taus.dedup_by(|a, b| *a - *b < 1e-3);
        let mut q: Vec<f64> = raw.iter().take(taus.len()).map(|r| r.1).collect();
        q.sort_by(f64::total_cmp);
        let levels = QuantileLevels::new(&taus).unwrap();
        let c = crps_quantiles(&levels, &q, y).unwrap();
        prop_assert!(c >= 0.0);
        let numeric = crps_quantile_form_numeric(&taus, &q, y);
        prop_assert!((c - numeric).abs() <= 1e-6 * (1.0 + c), "{c} vs {numeric}");
    }

    #[test]
    fn pinball_is_non_negative_and_half_the_absolute_error_at_the_median(
        tau in 0.001f64..0.999, q in -100.0f64..100.0, y in -100.0f64..100.0
    ) {
        prop_assert!(pinball_loss(tau, q, y).unwrap() >= 0.0);
        let half = pinball_loss(0.5, q, y).unwrap();
        prop_assert!((2.0 * half - (y - q).abs()).abs() <= 1e-12);
    }

    #[test]
    fn coverage_is_a_share_and_widths_are_non_negative(
        rows in prop::collection::vec((-10.0f64..10.0, 0.0f64..5.0, -15.0f64..15.0), 1..50)
    ) {
        let lo: Vec<f64> = rows.iter().map(|r| r.0).collect();
        let hi: Vec<f64> = rows.iter().map(|r| r.0 + r.1).collect();
        let y: Vec<f64> = rows.iter().map(|r| r.2).collect();
        let s = interval_scores(&lo, &hi, &y).unwrap();
        prop_assert!((0.0..=1.0).contains(&s.coverage));
        prop_assert!(s.mean_width >= 0.0);
        prop_assert_eq!(s.n, rows.len());
    }

    #[test]
    fn conformal_radii_cover_the_calibration_scores_and_grow_as_alpha_falls(
        scores in prop::collection::vec(0.0f64..10.0, 100..200),
        alpha in 0.05f64..0.5,
    ) {
        let h = 2;
        let scores = &scores[..scores.len() / h * h];
        let n = scores.len() / h;
        let m = ConformalRadii::calibrate(scores, h, alpha, ConformalMode::Marginal).unwrap();
        let j = ConformalRadii::calibrate(scores, h, alpha, ConformalMode::Joint).unwrap();
        let tighter = ConformalRadii::calibrate(scores, h, alpha / 2.0, ConformalMode::Marginal)
            .unwrap();
        for k in 0..h {
            prop_assert!(j.radii[k] >= m.radii[k]);
            prop_assert!(tighter.radii[k] >= m.radii[k]);
            // At least `rank` of the n calibration scores lie within the radius, and
            // rank ≥ (n + 1)(1 − α).
            let within = scores.iter().skip(k).step_by(h).filter(|&&s| s <= m.radii[k]).count();
            prop_assert!(within >= m.rank);
            prop_assert!(m.rank as f64 >= (n as f64 + 1.0) * (1.0 - alpha) - 1e-9);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Refusals, one per bad input.

#[test]
fn refuses_negative_sigma() {
    assert!(matches!(
        crps_gaussian(0.0, -1.0, 0.0),
        Err(MetricsError::Scale {
            requirement: "≥ 0",
            ..
        })
    ));
    assert!(matches!(
        crps_gaussian_per_step(&[0.0, 0.0], &[1.0, -0.5], &[0.0, 0.0], 1),
        Err(MetricsError::Scale { index: 1, .. })
    ));
}

#[test]
fn refuses_non_finite_forecasts() {
    assert!(matches!(
        crps_gaussian(f64::NAN, 1.0, 0.0),
        Err(MetricsError::NotFinite { ref what, .. }) if what == "mu"
    ));
    assert!(matches!(
        crps_gaussian_per_step(&[0.0, 0.0], &[1.0, 1.0], &[0.0, f64::INFINITY], 2),
        Err(MetricsError::NotFinite { index: 1, ref what, .. }) if what == "y"
    ));
}

#[test]
fn refuses_unequal_lengths() {
    assert!(matches!(
        crps_gaussian_per_step(&[0.0, 0.0], &[1.0], &[0.0, 0.0], 1),
        Err(MetricsError::LengthMismatch {
            left: 1,
            right: 2,
            ..
        })
    ));
    assert!(matches!(
        interval_scores(&[0.0], &[1.0], &[0.0, 1.0]),
        Err(MetricsError::LengthMismatch { .. })
    ));
}

#[test]
fn refuses_empty_input() {
    assert!(matches!(
        crps_gaussian_per_step(&[], &[], &[], 1),
        Err(MetricsError::Empty { .. })
    ));
    assert!(matches!(
        interval_scores(&[], &[], &[]),
        Err(MetricsError::Empty { .. })
    ));
    assert!(matches!(
        conformal_quantile(&[], 0.1),
        Err(MetricsError::Empty { .. })
    ));
}

#[test]
fn refuses_a_length_not_a_multiple_of_the_horizon() {
    assert_eq!(
        pinball_per_step(0.5, &[0.0; 5], &[0.0; 5], 2),
        Err(MetricsError::Layout { len: 5, horizon: 2 })
    );
}

#[test]
fn refuses_horizon_zero() {
    assert!(matches!(
        ConformalRadii::calibrate(&[1.0, 2.0], 0, 0.1, ConformalMode::Marginal),
        Err(MetricsError::Invalid {
            field: "horizon",
            ..
        })
    ));
}

#[test]
fn refuses_alpha_outside_the_open_unit_interval() {
    for alpha in [0.0, 1.0, -0.1, 1.5, f64::NAN] {
        let r = ConformalRadii::calibrate(&[1.0; 30], 1, alpha, ConformalMode::Joint);
        assert!(
            matches!(r, Err(MetricsError::Alpha { .. })),
            "α = {alpha}: {r:?}"
        );
    }
    assert!(matches!(
        conformal_rank(30, 0.0),
        Err(MetricsError::Alpha { .. })
    ));
}

#[test]
fn refuses_too_few_calibration_windows_for_the_joint_level() {
    // 20 windows, H = 5, α = 0.1: each step at 0.02 needs n ≥ 1/0.02 − 1 = 49.
    let r = ConformalRadii::calibrate(&[1.0; 100], 5, 0.1, ConformalMode::Joint);
    assert_eq!(
        r,
        Err(MetricsError::TooFewCalibration {
            n: 20,
            level: 0.02,
            needed: 49
        })
    );
    // The same windows suffice for the marginal mode (needs 9).
    assert!(ConformalRadii::calibrate(&[1.0; 100], 5, 0.1, ConformalMode::Marginal).is_ok());
}

#[test]
fn refuses_negative_scores() {
    assert_eq!(
        ConformalRadii::calibrate(&[1.0, -0.5, 2.0], 1, 0.5, ConformalMode::Marginal),
        Err(MetricsError::NegativeScore {
            index: 1,
            value: -0.5
        })
    );
}

#[test]
fn refuses_non_finite_scores() {
    assert!(matches!(
        conformal_quantile(&[1.0, f64::NAN], 0.5),
        Err(MetricsError::NotFinite { index: 1, .. })
    ));
}

#[test]
fn refuses_a_non_positive_predicted_scale() {
    assert!(matches!(
        scaled_scores(&[0.0, 0.0], &[1.0, 0.0], &[1.0, 1.0]),
        Err(MetricsError::Scale {
            index: 1,
            requirement: "> 0",
            ..
        })
    ));
    let r = ConformalRadii::calibrate(&[1.0; 9], 1, 0.1, ConformalMode::Marginal).unwrap();
    assert!(matches!(
        r.intervals_scaled(&[0.0], &[-1.0]),
        Err(MetricsError::Scale { .. })
    ));
}

#[test]
fn refuses_point_forecasts_of_the_wrong_layout() {
    let r = ConformalRadii::calibrate(&[1.0; 20], 2, 0.1, ConformalMode::Marginal).unwrap();
    assert_eq!(
        r.intervals(&[0.0; 3]),
        Err(MetricsError::Layout { len: 3, horizon: 2 })
    );
    assert!(matches!(
        r.intervals_scaled(&[0.0; 2], &[1.0]),
        Err(MetricsError::LengthMismatch { .. })
    ));
}

#[test]
fn refuses_bad_radii_after_deserialising() {
    let mut r = ConformalRadii::calibrate(&[1.0; 20], 2, 0.1, ConformalMode::Marginal).unwrap();
    r.radii[1] = -1.0;
    assert!(matches!(
        r.intervals(&[0.0; 2]),
        Err(MetricsError::NegativeScore { index: 1, .. })
    ));
}

#[test]
fn refuses_quantile_levels_outside_the_open_unit_interval() {
    for bad in [0.0, 1.0, -0.2, 1.2, f64::NAN] {
        assert!(
            matches!(
                QuantileLevels::new(&[bad]),
                Err(MetricsError::QuantileLevel { index: 0, .. })
            ),
            "τ = {bad}"
        );
        assert!(matches!(
            pinball_loss(bad, 0.0, 1.0),
            Err(MetricsError::QuantileLevel { .. })
        ));
    }
}

#[test]
fn refuses_quantile_levels_not_increasing() {
    assert_eq!(
        QuantileLevels::new(&[0.1, 0.5, 0.5]),
        Err(MetricsError::QuantileLevel {
            index: 2,
            value: 0.5
        })
    );
    assert!(matches!(
        QuantileLevels::new(&[0.6, 0.4]),
        Err(MetricsError::QuantileLevel { index: 1, .. })
    ));
}

#[test]
fn refuses_no_quantile_levels() {
    assert!(matches!(
        QuantileLevels::new(&[]),
        Err(MetricsError::Empty { .. })
    ));
    assert!(matches!(
        QuantileLevels::even(0),
        Err(MetricsError::Empty { .. })
    ));
}

#[test]
fn refuses_crossing_quantiles() {
    let levels = QuantileLevels::new(&[0.1, 0.5, 0.9]).unwrap();
    assert_eq!(
        crps_quantiles(&levels, &[0.0, 2.0, 1.0], 0.0),
        Err(MetricsError::CrossingQuantiles {
            what: "q".into(),
            forecast: 0,
            index: 2,
            value: 1.0,
            previous: 2.0
        })
    );
    // Per step the forecast index is window · horizon + step: the second forecast here.
    let q = [0.0, 1.0, 2.0, 5.0, 4.0, 6.0];
    assert!(matches!(
        crps_quantiles_per_step(&levels, &q, &[0.0, 0.0], 2),
        Err(MetricsError::CrossingQuantiles {
            forecast: 1,
            index: 1,
            ..
        })
    ));
}

#[test]
fn refuses_the_wrong_number_of_quantiles() {
    let levels = QuantileLevels::new(&[0.1, 0.9]).unwrap();
    assert!(matches!(
        crps_quantiles(&levels, &[0.0, 1.0, 2.0], 0.0),
        Err(MetricsError::LengthMismatch {
            left: 3,
            right: 2,
            ..
        })
    ));
    assert!(matches!(
        crps_quantiles_per_step(&levels, &[0.0; 5], &[0.0; 2], 1),
        Err(MetricsError::LengthMismatch { .. })
    ));
}

#[test]
fn refuses_inverted_intervals() {
    assert_eq!(
        interval_scores(&[0.0, 2.0], &[1.0, 1.5], &[0.0, 0.0]),
        Err(MetricsError::InvertedInterval {
            index: 1,
            lo: 2.0,
            hi: 1.5
        })
    );
}

#[test]
fn refuses_non_finite_interval_ends() {
    assert!(matches!(
        interval_scores(&[0.0], &[f64::INFINITY], &[0.0]),
        Err(MetricsError::NotFinite { ref what, .. }) if what == "hi"
    ));
}

#[test]
fn refuses_results_that_overflow() {
    assert!(matches!(
        crps_gaussian(-1e308, 0.0, 1e308),
        Err(MetricsError::Invalid { .. })
    ));
    assert!(matches!(
        abs_scores(&[-1e308], &[1e308]),
        Err(MetricsError::Invalid { .. })
    ));
}
