//! CMA-ES, the covariance matrix adaptation evolution strategy, as the alternative the GA is
//! measured against (`docs/calibrate.md`): the (μ/μ_w, λ) strategy with cumulative step-size
//! adaptation and rank-one plus rank-μ covariance updates, with the default constants of
//! Hansen's tutorial ("The CMA Evolution Strategy: A Tutorial", 2016, table 1).
//!
//! It works in the box scaled to the unit cube. A sampled point outside the cube is clamped
//! onto it, and the clamped point is both the one evaluated and the one the update learns from
//! (Lamarckian repair), so every evaluated genome is inside the bounds. Generation 0 evaluates
//! the configured initial genomes (if any) and starts the mean at the best of them, else at the
//! centre of the box. Offspring are evaluated through [`Problem::cost_batch`].
//!
//! Determinism: one ChaCha8 stream drawn in a fixed order; the eigendecomposition is
//! nalgebra's, deterministic for the same input.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::ga::Stall;
use crate::problem::{check_bounds, check_initial};
use crate::{CalibrateError, GenerationStats, Observer, Problem, Solution, StopReason};

/// CMA-ES settings as written by a user; [`CmaesConfigRaw::check`] validates them.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaesConfigRaw {
    /// Offspring per generation λ, ≥ 4; `None`: `4 + ⌊3 ln D⌋` for `D` genes.
    pub population: Option<usize>,
    /// Initial step size as a fraction of each gene's bound width, in `(0, 1]`.
    pub sigma0: f64,
    /// Never evaluate more than this many genomes (initial ones included), ≥ 1.
    pub max_evaluations: usize,
    /// Stop when the best cost has not improved by `stall_tolerance` (relative) for this many
    /// generations (≥ 1).
    pub stall_generations: Option<usize>,
    /// Relative improvement that resets the stall counter; finite, ≥ 0.
    pub stall_tolerance: f64,
    /// Genomes evaluated first; the best becomes the initial mean.
    pub initial: Vec<Vec<f64>>,
}

impl Default for CmaesConfigRaw {
    /// λ from the dimension, σ0 = 0.3, 3 000 evaluations, stall after 20 generations without a
    /// 1e-6 relative gain, no initial genomes.
    fn default() -> Self {
        Self {
            population: None,
            sigma0: 0.3,
            max_evaluations: 3000,
            stall_generations: Some(20),
            stall_tolerance: 1e-6,
            initial: Vec::new(),
        }
    }
}

/// Validated CMA-ES settings, made by [`CmaesConfigRaw::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct CmaesConfig {
    raw: CmaesConfigRaw,
}

impl CmaesConfigRaw {
    /// Validates every field (see the field docs for the ranges).
    pub fn check(&self) -> Result<CmaesConfig, CalibrateError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(CalibrateError::Config {
                field,
                value,
                reason,
            })
        };
        if let Some(l) = self.population
            && l < 4
        {
            return bad("population", l as f64, "must be ≥ 4");
        }
        if !(self.sigma0 > 0.0 && self.sigma0 <= 1.0) {
            return bad("sigma0", self.sigma0, "must be in (0, 1]");
        }
        if self.max_evaluations == 0 {
            return bad("max_evaluations", 0.0, "must be ≥ 1");
        }
        if self.stall_generations == Some(0) {
            return bad("stall_generations", 0.0, "must be ≥ 1");
        }
        if !(self.stall_tolerance.is_finite() && self.stall_tolerance >= 0.0) {
            return bad(
                "stall_tolerance",
                self.stall_tolerance,
                "must be finite and ≥ 0",
            );
        }
        for (index, g) in self.initial.iter().enumerate() {
            if let Some(gene) = g.iter().position(|x| !x.is_finite()) {
                return Err(CalibrateError::InitialNotFinite {
                    index,
                    gene,
                    value: g[gene],
                });
            }
        }
        Ok(CmaesConfig { raw: self.clone() })
    }
}

impl CmaesConfig {
    /// Offspring per generation λ for a problem with `dim` genes: the configured one, or the
    /// default `4 + ⌊3 ln dim⌋`.
    pub fn population_for(&self, dim: usize) -> usize {
        self.raw
            .population
            .unwrap_or(4 + (3.0 * (dim.max(1) as f64).ln()).floor() as usize)
    }

    /// The settings as validated.
    pub fn to_raw(&self) -> CmaesConfigRaw {
        self.raw.clone()
    }
}

/// Minimises `problem` with CMA-ES, seeded by `seed`; the same inputs give a bit-identical
/// [`Solution`]. `observer` is called once per generation (generation 0 is the initial
/// genomes and the first mean). `Solution::generations` counts sampled generations.
///
/// # Errors
/// As [`crate::minimize`]: unusable bounds or initial genomes that do not fit the problem.
pub fn minimize_cmaes<P: Problem + ?Sized>(
    problem: &P,
    config: &CmaesConfig,
    seed: u64,
    observer: &mut impl Observer,
) -> Result<Solution, CalibrateError> {
    let bounds = problem.bounds();
    check_bounds(bounds)?;
    let cfg = &config.raw;
    check_initial(&cfg.initial, bounds)?;
    let n = bounds.len();
    let nf = n as f64;
    let lambda = config.population_for(n);
    let mu = lambda / 2;
    let raw_w: Vec<f64> = (0..mu)
        .map(|i| (mu as f64 + 0.5).ln() - ((i + 1) as f64).ln())
        .collect();
    let wsum: f64 = raw_w.iter().sum();
    let w: Vec<f64> = raw_w.iter().map(|x| x / wsum).collect();
    let mu_eff = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
    let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
    let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
    let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
    let c_mu = (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
    let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

    let to_genome = |u: &DVector<f64>, out: &mut [f64]| {
        for ((o, &ui), &(lo, hi)) in out.iter_mut().zip(u.iter()).zip(bounds) {
            *o = (lo + ui * (hi - lo)).clamp(lo, hi);
        }
    };
    let finite = |c: f64| if c.is_finite() { c } else { f64::INFINITY };

    // Generation 0: the initial genomes, or the centre of the box.
    let mut evaluations = 0usize;
    let mut best = vec![0.0; n];
    let mut best_cost = f64::INFINITY;
    let mut mean = DVector::from_element(n, 0.5);
    let starts: Vec<Vec<f64>> = if cfg.initial.is_empty() {
        let mut g = vec![0.0; n];
        to_genome(&mean, &mut g);
        vec![g]
    } else {
        cfg.initial
            .iter()
            .take(cfg.max_evaluations)
            .cloned()
            .collect()
    };
    let flat: Vec<f64> = starts.iter().flatten().copied().collect();
    let mut costs = vec![f64::INFINITY; starts.len()];
    problem.cost_batch(&flat, &mut costs);
    evaluations += starts.len();
    let mut sum0 = (0.0, 0usize);
    for (g, &c) in starts.iter().zip(&costs) {
        let c = finite(c);
        if c.is_finite() {
            sum0 = (sum0.0 + c, sum0.1 + 1);
        }
        if c < best_cost {
            best_cost = c;
            best.copy_from_slice(g);
        }
    }
    if best_cost.is_finite() {
        for (i, (&b, &(lo, hi))) in best.iter().zip(bounds).enumerate() {
            mean[i] = (b - lo) / (hi - lo);
        }
    }
    let mean_of = |s: (f64, usize)| {
        if s.1 == 0 {
            f64::INFINITY
        } else {
            s.0 / s.1 as f64
        }
    };
    let mut history = vec![GenerationStats {
        generation: 0,
        best_cost,
        mean_cost: mean_of(sum0),
        evaluations,
    }];
    observer.on_generation(&history[0]);

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sigma = cfg.sigma0;
    let mut cov = DMatrix::<f64>::identity(n, n);
    let mut p_sigma = DVector::<f64>::zeros(n);
    let mut p_c = DVector::<f64>::zeros(n);
    let mut generation = 0usize;
    let mut stall = Stall::new(best_cost);
    let mut genomes = vec![0.0; lambda * n];
    let mut offspring_cost = vec![0.0; lambda];
    let stop = loop {
        if cfg.stall_generations.is_some_and(|s| stall.count >= s) {
            break StopReason::Stall;
        }
        if evaluations + lambda > cfg.max_evaluations {
            break StopReason::Evaluations;
        }
        generation += 1;
        let eig = SymmetricEigen::new(cov.clone());
        let d: DVector<f64> = eig.eigenvalues.map(|x| x.max(1e-300).sqrt());
        let b = eig.eigenvectors;
        // Sample, repair onto the cube, and remember the step each repaired point stands for.
        let mut ys = Vec::with_capacity(lambda);
        for k in 0..lambda {
            let z = DVector::<f64>::from_fn(n, |_, _| StandardNormal.sample(&mut rng));
            let y = &b * d.component_mul(&z);
            let u = (&mean + sigma * &y).map(|x| x.clamp(0.0, 1.0));
            to_genome(&u, &mut genomes[k * n..(k + 1) * n]);
            ys.push((&u - &mean) / sigma);
        }
        problem.cost_batch(&genomes, &mut offspring_cost);
        evaluations += lambda;
        let mut order: Vec<usize> = (0..lambda).collect();
        let oc: Vec<f64> = offspring_cost.iter().map(|&c| finite(c)).collect();
        order.sort_by(|&i, &j| oc[i].total_cmp(&oc[j]).then(i.cmp(&j)));
        if oc[order[0]] < best_cost {
            best_cost = oc[order[0]];
            best.copy_from_slice(&genomes[order[0] * n..(order[0] + 1) * n]);
        }
        // Recombination and the evolution paths.
        let mut y_w = DVector::<f64>::zeros(n);
        for (wi, &i) in w.iter().zip(&order) {
            y_w += *wi * &ys[i];
        }
        mean = (&mean + sigma * &y_w).map(|x| x.clamp(0.0, 1.0));
        let inv_sqrt = &b * DMatrix::from_diagonal(&d.map(|x| 1.0 / x)) * b.transpose();
        p_sigma = (1.0 - c_sigma) * &p_sigma
            + (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt() * (&inv_sqrt * &y_w);
        let norm_ps = p_sigma.norm();
        let decay = 1.0 - (1.0 - c_sigma).powi(2 * generation as i32);
        let h_sigma = norm_ps / decay.sqrt() < (1.4 + 2.0 / (nf + 1.0)) * chi_n;
        let hs = if h_sigma { 1.0 } else { 0.0 };
        p_c = (1.0 - c_c) * &p_c + hs * (c_c * (2.0 - c_c) * mu_eff).sqrt() * &y_w;
        let mut rank_mu = DMatrix::<f64>::zeros(n, n);
        for (wi, &i) in w.iter().zip(&order) {
            rank_mu += *wi * &ys[i] * ys[i].transpose();
        }
        cov = (1.0 - c_1 - c_mu) * &cov
            + c_1 * (&p_c * p_c.transpose() + (1.0 - hs) * c_c * (2.0 - c_c) * &cov)
            + c_mu * rank_mu;
        // Keep it exactly symmetric against rounding.
        cov = 0.5 * (&cov + cov.transpose());
        sigma *= ((c_sigma / d_sigma) * (norm_ps / chi_n - 1.0)).exp();
        sigma = sigma.min(1.0);

        stall.update(best_cost, cfg.stall_tolerance);
        let s = oc
            .iter()
            .filter(|c| c.is_finite())
            .fold((0.0, 0usize), |(s, k), &c| (s + c, k + 1));
        let stats = GenerationStats {
            generation,
            best_cost,
            mean_cost: mean_of(s),
            evaluations,
        };
        observer.on_generation(&stats);
        history.push(stats);
    };
    Ok(Solution {
        genome: best,
        cost: best_cost,
        generations: generation,
        evaluations,
        aborted: 0,
        reevaluated: 0,
        stop,
        history,
    })
}

#[cfg(test)]
mod tests {
    //! Convergence on standard functions, bounds, budget and determinism.
    use super::{CmaesConfigRaw, minimize_cmaes};
    use crate::{FnProblem, Silent, StopReason};

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    #[test]
    fn solves_sphere_and_rosenbrock() {
        let sphere = FnProblem::new(vec![(-5.0, 5.0); 5], |x: &[f64]| {
            x.iter().map(|v| (v - 1.0) * (v - 1.0)).sum()
        });
        let cfg = CmaesConfigRaw {
            max_evaluations: 4000,
            stall_generations: Some(60),
            ..CmaesConfigRaw::default()
        }
        .check()
        .expect("valid");
        let s = minimize_cmaes(&sphere, &cfg, 3, &mut Silent).expect("runs");
        assert!(s.cost < 1e-10, "sphere cost {}", s.cost);
        let rb = FnProblem::new(vec![(-2.0, 2.0); 5], rosenbrock);
        let cfg = CmaesConfigRaw {
            max_evaluations: 20_000,
            stall_generations: Some(200),
            ..CmaesConfigRaw::default()
        }
        .check()
        .expect("valid");
        let s = minimize_cmaes(&rb, &cfg, 3, &mut Silent).expect("runs");
        assert!(s.cost < 1e-8, "rosenbrock cost {}", s.cost);
        assert!(s.genome.iter().all(|g| (g - 1.0).abs() < 1e-3));
    }

    #[test]
    fn stays_in_bounds_on_the_budget_and_is_deterministic() {
        // The optimum lies outside the box: the answer is its corner.
        let p = FnProblem::new(vec![(0.0, 1.0), (2.0, 3.0)], |x: &[f64]| {
            (x[0] + 1.0).powi(2) + (x[1] - 9.0).powi(2)
        });
        let cfg = CmaesConfigRaw {
            max_evaluations: 500,
            stall_generations: None,
            initial: vec![vec![0.5, 2.5]],
            ..CmaesConfigRaw::default()
        }
        .check()
        .expect("valid");
        let a = minimize_cmaes(&p, &cfg, 9, &mut Silent).expect("runs");
        let b = minimize_cmaes(&p, &cfg, 9, &mut Silent).expect("runs");
        assert_eq!(a, b);
        assert_eq!(a.stop, StopReason::Evaluations);
        assert!(a.evaluations <= 500);
        assert!((a.genome[0] - 0.0).abs() < 1e-9 && (a.genome[1] - 3.0).abs() < 1e-9);
        assert_eq!(a.history.len(), a.generations + 1);
    }

    #[test]
    fn refuses_bad_settings() {
        for raw in [
            CmaesConfigRaw {
                population: Some(3),
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                sigma0: 0.0,
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                sigma0: f64::NAN,
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                max_evaluations: 0,
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                stall_generations: Some(0),
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                stall_tolerance: -1.0,
                ..CmaesConfigRaw::default()
            },
            CmaesConfigRaw {
                initial: vec![vec![f64::NAN]],
                ..CmaesConfigRaw::default()
            },
        ] {
            assert!(raw.check().is_err(), "{raw:?}");
        }
    }
}
