//! What the optimizer minimises: the [`Problem`] trait, a closure adapter ([`FnProblem`]) and
//! the bound checks every run starts with.

use crate::CalibrateError;

/// A minimisation problem over a box.
///
/// `Sync` because a population is evaluated from several threads at once: the cost must be a
/// pure function of the genome (no interior state that changes the answer), or the
/// determinism guarantee of [`crate::minimize`] is lost.
pub trait Problem: Sync {
    /// Box bounds, one `(lo, hi)` pair per gene, `lo < hi`, finite.
    fn bounds(&self) -> &[(f64, f64)];
    /// Cost to minimise. Non-finite costs are treated as `+∞` (worst).
    fn cost(&self, genome: &[f64]) -> f64;

    /// Costs of several genomes at once: `genomes` holds `costs.len()` rows of
    /// `bounds().len()` genes, row-major. The optimiser evaluates through this; the default
    /// calls [`Problem::cost`] row by row. Override it when genomes are cheaper together (SIMD
    /// lanes over a shared input, say); each cost must still depend on its own row only, and
    /// equal [`Problem::cost`] of that row, or results would depend on how rows are batched.
    fn cost_batch(&self, genomes: &[f64], costs: &mut [f64]) {
        let dim = self.bounds().len();
        for (g, c) in genomes.chunks_exact(dim).zip(costs.iter_mut()) {
            *c = self.cost(g);
        }
    }

    /// [`Problem::cost_batch`] with leave to stop an evaluation once its cost is certain to
    /// exceed `bound`: the GA's early abort ([`crate::GaConfigRaw::early_abort`]) calls it.
    ///
    /// The contract, per row, where `c` is what [`Problem::cost_batch`] gives: if `c ≤ bound`
    /// the row gets `c` bit for bit; otherwise any `v` with `bound < v ≤ c` (the lower bound
    /// reached when the evaluation stopped, say; any `v > bound` if `c` is NaN), depending on
    /// that row and `bound` only, so that results do not depend on batching. A cost accumulated from non-negative terms
    /// (a sum of squared errors) allows it: stop when the partial cost, computed as the final
    /// one would be, exceeds `bound`. The default evaluates every row in full, which keeps the
    /// contract trivially.
    fn cost_batch_bounded(&self, genomes: &[f64], bound: f64, costs: &mut [f64]) {
        let _ = bound;
        self.cost_batch(genomes, costs);
    }

    /// The relative cost of one evaluation (for a fit, the samples of its data): a scheduling
    /// hint only. A batch ([`crate::minimize_many`]) starts the largest problems first, so
    /// that no large one is left to run alone at the end; results never depend on it.
    fn work(&self) -> f64 {
        1.0
    }
}

/// A [`Problem`] made of bounds and a closure, for quick use and tests.
#[derive(Debug, Clone)]
pub struct FnProblem<F> {
    bounds: Vec<(f64, f64)>,
    cost: F,
}

impl<F: Fn(&[f64]) -> f64 + Sync> FnProblem<F> {
    /// Wraps `cost` over `bounds` (validated when a run starts, like any problem's).
    pub fn new(bounds: Vec<(f64, f64)>, cost: F) -> Self {
        Self { bounds, cost }
    }
}

impl<F: Fn(&[f64]) -> f64 + Sync> Problem for FnProblem<F> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn cost(&self, genome: &[f64]) -> f64 {
        (self.cost)(genome)
    }
}

/// Checks that there is at least one gene and that each pair is finite with `lo < hi` and a
/// finite width (the operators scale by `hi − lo`).
pub(crate) fn check_bounds(bounds: &[(f64, f64)]) -> Result<(), CalibrateError> {
    if bounds.is_empty() {
        return Err(CalibrateError::NoGenes);
    }
    for (gene, &(lo, hi)) in bounds.iter().enumerate() {
        let reason = if !(lo.is_finite() && hi.is_finite()) {
            "both bounds must be finite"
        } else if lo >= hi {
            "lo must be < hi"
        } else if !(hi - lo).is_finite() {
            "the width hi − lo overflows"
        } else {
            continue;
        };
        return Err(CalibrateError::Bound {
            gene,
            lo,
            hi,
            reason,
        });
    }
    Ok(())
}

/// Checks the configured initial genomes against the problem's box.
pub(crate) fn check_initial(
    initial: &[Vec<f64>],
    bounds: &[(f64, f64)],
) -> Result<(), CalibrateError> {
    for (index, g) in initial.iter().enumerate() {
        if g.len() != bounds.len() {
            return Err(CalibrateError::InitialLength {
                index,
                len: g.len(),
                dim: bounds.len(),
            });
        }
        for (gene, (&value, &(lo, hi))) in g.iter().zip(bounds).enumerate() {
            // `!(..)` also refuses NaN, which `check` already excludes.
            if !(lo <= value && value <= hi) {
                return Err(CalibrateError::InitialOutOfBounds {
                    index,
                    gene,
                    value,
                    lo,
                    hi,
                });
            }
        }
    }
    Ok(())
}
