//! GA settings: the raw, deserialisable [`GaConfigRaw`] and the validated [`GaConfig`].

use serde::{Deserialize, Serialize};

use crate::CalibrateError;

/// How a mutated gene outside `[lo, hi]` is brought back into the box. (SBX children never
/// leave it.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundRepair {
    /// Set it to the bound it crossed: optima on a bound are then hit exactly.
    #[default]
    Clamp,
    /// Mirror it at the bound it crossed (repeatedly, for far excursions): keeps the step's
    /// size and piles no genomes onto the bounds.
    Reflect,
}

/// GA settings as written by a user or read from a file; [`GaConfigRaw::check`] validates them
/// into a [`GaConfig`]. Every field and its allowed range is listed in `docs/calibrate.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaConfigRaw {
    /// Individuals per generation, ≥ 2.
    pub population: usize,
    /// Generations bred after the initial one (generation 0), ≥ 0.
    pub generations: usize,
    /// Best individuals copied unchanged (with their cost) into the next generation,
    /// `0 ≤ elitism < population`.
    pub elitism: usize,
    /// Tournament size, `1 ≤ tournament ≤ population` (1 is uniform random selection).
    pub tournament: usize,
    /// Probability that a pair of parents is recombined by SBX, in `[0, 1]`.
    pub crossover_prob: f64,
    /// SBX distribution index η, finite, ≥ 0: larger keeps children closer to their parents.
    pub sbx_eta: f64,
    /// Per-gene probability of Gaussian mutation, in `[0, 1]`; `0` means `1 / genes`.
    pub mutation_prob: f64,
    /// Standard deviation of the mutation as a fraction of the gene's bound width, in `(0, 1]`.
    pub mutation_scale: f64,
    /// Stop when the best cost has not improved for this many generations (≥ 1).
    pub stall_generations: Option<usize>,
    /// Relative improvement that resets the stall counter: a new best counts when it is below
    /// `best − stall_tolerance·|best|`. Finite, ≥ 0.
    pub stall_tolerance: f64,
    /// Stop as soon as the best cost is ≤ this (finite).
    pub target_cost: Option<f64>,
    /// Never evaluate more than this many genomes (≥ `population`).
    pub max_evaluations: Option<usize>,
    /// How a mutated gene that leaves its bounds is brought back.
    pub bound_repair: BoundRepair,
    /// Evaluate each generation's genomes in parallel (rayon). The result does not depend on it.
    pub parallel: bool,
    /// Early abort: `Some(a)` lets each bred generation's evaluations stop once a genome's cost
    /// is certain to exceed the previous generation's cost at rank `population − 1 − a` (`a =
    /// 0`: its worst), through [`crate::Problem::cost_batch_bounded`]. Exact: the result is
    /// the one without it, but for the abort counters and the history's `mean_cost` (where a
    /// genome cut short counts with the lower bound it was cut at). `0 ≤ a < population`; `None` (the default): every genome is
    /// evaluated in full.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub early_abort: Option<usize>,
    /// Genomes placed in generation 0 before the random ones (at most `population`), e.g. a
    /// previous fit or a hand-tuned guess. Each must have one finite gene per bound, inside the
    /// bounds (checked by [`crate::minimize`], which knows the problem).
    pub initial: Vec<Vec<f64>>,
}

impl Default for GaConfigRaw {
    /// 60 individuals, up to 150 generations (8 760 evaluations at most), stopping earlier after
    /// 30 generations without a relative improvement of 1e-6.
    fn default() -> Self {
        Self {
            population: 60,
            generations: 150,
            elitism: 2,
            tournament: 3,
            crossover_prob: 0.9,
            sbx_eta: 15.0,
            mutation_prob: 0.0,
            mutation_scale: 0.1,
            stall_generations: Some(30),
            stall_tolerance: 1e-6,
            target_cost: None,
            max_evaluations: None,
            bound_repair: BoundRepair::Clamp,
            parallel: true,
            early_abort: None,
            initial: Vec::new(),
        }
    }
}

fn bad(field: &'static str, value: f64, reason: &'static str) -> CalibrateError {
    CalibrateError::Config {
        field,
        value,
        reason,
    }
}

fn probability(field: &'static str, p: f64) -> Result<f64, CalibrateError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(bad(field, p, "must lie in [0, 1]"))
    }
}

impl GaConfigRaw {
    /// Validates every field (see the field docs for the ranges).
    pub fn check(&self) -> Result<GaConfig, CalibrateError> {
        // `as f64` only feeds error messages; counts this large are reported approximately.
        let n = self.population;
        if n < 2 {
            return Err(bad("population", n as f64, "must be ≥ 2"));
        }
        if self.elitism >= n {
            return Err(bad("elitism", self.elitism as f64, "must be < population"));
        }
        if self.tournament == 0 || self.tournament > n {
            return Err(bad(
                "tournament",
                self.tournament as f64,
                "must lie in 1..=population",
            ));
        }
        probability("crossover_prob", self.crossover_prob)?;
        if !(self.sbx_eta.is_finite() && self.sbx_eta >= 0.0) {
            return Err(bad("sbx_eta", self.sbx_eta, "must be finite and ≥ 0"));
        }
        probability("mutation_prob", self.mutation_prob)?;
        if !(self.mutation_scale > 0.0 && self.mutation_scale <= 1.0) {
            return Err(bad(
                "mutation_scale",
                self.mutation_scale,
                "must lie in (0, 1]",
            ));
        }
        if self.stall_generations == Some(0) {
            return Err(bad("stall_generations", 0.0, "must be ≥ 1 when set"));
        }
        if !(self.stall_tolerance.is_finite() && self.stall_tolerance >= 0.0) {
            return Err(bad(
                "stall_tolerance",
                self.stall_tolerance,
                "must be finite and ≥ 0",
            ));
        }
        if let Some(t) = self.target_cost
            && !t.is_finite()
        {
            return Err(bad("target_cost", t, "must be finite when set"));
        }
        if let Some(m) = self.max_evaluations
            && m < n
        {
            return Err(bad(
                "max_evaluations",
                m as f64,
                "must be ≥ population (generation 0 evaluates every individual)",
            ));
        }
        if let Some(a) = self.early_abort
            && a >= n
        {
            return Err(bad("early_abort", a as f64, "must be < population"));
        }
        if self.initial.len() > n {
            return Err(bad(
                "initial",
                self.initial.len() as f64,
                "holds more genomes than the population",
            ));
        }
        for (index, g) in self.initial.iter().enumerate() {
            if let Some((gene, &value)) = g.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(CalibrateError::InitialNotFinite { index, gene, value });
            }
        }
        Ok(GaConfig { raw: self.clone() })
    }
}

/// Validated GA settings, made by [`GaConfigRaw::check`]; read them back with the getters or
/// [`GaConfig::to_raw`]. `GaConfig::default()` is the checked [`GaConfigRaw::default`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GaConfig {
    /// Settings that passed [`GaConfigRaw::check`]; private so that they stay valid.
    raw: GaConfigRaw,
}

impl GaConfig {
    /// Individuals per generation.
    pub fn population(&self) -> usize {
        self.raw.population
    }
    /// Generations bred after generation 0.
    pub fn generations(&self) -> usize {
        self.raw.generations
    }
    /// Elites carried over per generation.
    pub fn elitism(&self) -> usize {
        self.raw.elitism
    }
    /// Tournament size.
    pub fn tournament(&self) -> usize {
        self.raw.tournament
    }
    /// Probability of SBX per pair of parents.
    pub fn crossover_prob(&self) -> f64 {
        self.raw.crossover_prob
    }
    /// SBX distribution index η.
    pub fn sbx_eta(&self) -> f64 {
        self.raw.sbx_eta
    }
    /// Per-gene mutation probability as configured (`0` stands for `1 / genes`).
    pub fn mutation_prob(&self) -> f64 {
        self.raw.mutation_prob
    }
    /// Per-gene mutation probability used for a problem with `dim` genes.
    pub fn mutation_prob_for(&self, dim: usize) -> f64 {
        if self.raw.mutation_prob > 0.0 || dim == 0 {
            self.raw.mutation_prob
        } else {
            1.0 / dim as f64
        }
    }
    /// Mutation standard deviation as a fraction of the bound width.
    pub fn mutation_scale(&self) -> f64 {
        self.raw.mutation_scale
    }
    /// Stall limit in generations, if any.
    pub fn stall_generations(&self) -> Option<usize> {
        self.raw.stall_generations
    }
    /// Relative improvement that resets the stall counter.
    pub fn stall_tolerance(&self) -> f64 {
        self.raw.stall_tolerance
    }
    /// Target cost, if any.
    pub fn target_cost(&self) -> Option<f64> {
        self.raw.target_cost
    }
    /// Evaluation budget, if any.
    pub fn max_evaluations(&self) -> Option<usize> {
        self.raw.max_evaluations
    }
    /// Whether each generation is evaluated in parallel.
    pub fn parallel(&self) -> bool {
        self.raw.parallel
    }
    /// The early-abort rank offset, if early abort is on (see [`GaConfigRaw::early_abort`]).
    pub fn early_abort(&self) -> Option<usize> {
        self.raw.early_abort
    }
    /// Genomes injected into generation 0.
    pub fn initial(&self) -> &[Vec<f64>] {
        &self.raw.initial
    }
    /// How mutated genes are brought back into the box.
    pub fn bound_repair(&self) -> BoundRepair {
        self.raw.bound_repair
    }
    /// The raw settings back, e.g. to change one field and check again.
    pub fn to_raw(&self) -> GaConfigRaw {
        self.raw.clone()
    }
}
