//! The genetic algorithm: generation 0, then tournament selection, bounded SBX, Gaussian
//! mutation with reflection, elitism, and the stopping rules (see `docs/calibrate.md`).
//!
//! Determinism: every random number is drawn on the calling thread, in a fixed order, from one
//! ChaCha8 stream; only the cost evaluations run in parallel, and each writes its own slot.
//! Ranking uses a total order (cost, then slot), so the result does not depend on threads.
//!
//! Early abort is lazy, which keeps it exact: a genome cut short is known only to cost more
//! than the generation's bound, so it ranks after every genome below the bound, in an order
//! not yet known. Only a tournament whose winner falls among those ranks needs that order; it
//! then has them evaluated in full first. Elites and the best are made exact the same way.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

use crate::problem::{check_bounds, check_initial};
use crate::{BoundRepair, CalibrateError, GaConfig, GenerationStats, Observer, Problem};

/// Why a run ended. When several rules hold after the same generation the first in this
/// order is reported: target, stall, generations, evaluations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StopReason {
    /// The configured number of generations was bred.
    Generations,
    /// The best cost did not improve for `stall_generations` generations.
    Stall,
    /// The best cost reached `target_cost`.
    Target,
    /// Another generation would have exceeded `max_evaluations`.
    Evaluations,
}

/// The outcome of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Best genome found (inside the bounds).
    pub genome: Vec<f64>,
    /// Its cost (`+∞` if no evaluated genome had a finite cost).
    pub cost: f64,
    /// Generations bred after generation 0.
    pub generations: usize,
    /// Cost evaluations spent (each genome once, as without early abort).
    pub evaluations: usize,
    /// Of those, the evaluations that early abort left above their generation's bound, so
    /// that only a lower bound of their cost was known, and that stayed so (0 without it). An
    /// upper bound of the evaluations cut short: one computed in full that lies above the
    /// bound counts too.
    pub aborted: usize,
    /// Evaluations left above the bound that were then run again in full, because a
    /// tournament, the elites or the best reached their ranks (0 without early abort).
    pub reevaluated: usize,
    /// Why the run ended.
    pub stop: StopReason,
    /// Statistics of every generation, generation 0 first (`generations + 1` entries).
    pub history: Vec<GenerationStats>,
}

/// Minimises `problem` with the GA set by `config`, seeded by `seed`.
///
/// The same problem, config and seed give a bit-identical [`Solution`], whether
/// `config.parallel()` is on or off and whatever the number of threads. `observer` is called
/// once per generation (generation 0 included), on the calling thread.
///
/// # Errors
/// [`CalibrateError::NoGenes`], [`CalibrateError::Bound`] for unusable bounds;
/// [`CalibrateError::InitialLength`], [`CalibrateError::InitialOutOfBounds`] for initial genomes
/// that do not fit the problem; [`CalibrateError::TooLarge`] if the population cannot be stored.
pub fn minimize<P: Problem + ?Sized>(
    problem: &P,
    config: &GaConfig,
    seed: u64,
    observer: &mut impl Observer,
) -> Result<Solution, CalibrateError> {
    let bounds = problem.bounds();
    check_bounds(bounds)?;
    check_initial(config.initial(), bounds)?;
    let dim = bounds.len();
    let n = config.population();
    let len = n
        .checked_mul(dim)
        .ok_or(CalibrateError::TooLarge { population: n, dim })?;
    let mut ga = Ga {
        problem,
        bounds,
        dim,
        n,
        elites: config.elitism(),
        tournament: config.tournament(),
        crossover_prob: config.crossover_prob(),
        sbx_exp: 1.0 / (config.sbx_eta() + 1.0),
        sbx_eta1: config.sbx_eta() + 1.0,
        sbx_eta1_int: integer_exponent(config.sbx_eta() + 1.0),
        mutation_prob: config.mutation_prob_for(dim),
        mutation_scale: config.mutation_scale(),
        repair: config.bound_repair(),
        parallel: config.parallel(),
        early_abort: config.early_abort(),
        rng: ChaCha8Rng::seed_from_u64(seed),
        pop: vec![0.0; len],
        cost: vec![0.0; n],
        next: vec![0.0; len],
        next_cost: vec![0.0; n],
        fresh: vec![true; n],
        known: vec![true; n],
        known_rank: vec![true; n],
        exact: n,
        aborted: 0,
        reevaluated: 0,
        moved: Vec::with_capacity(n),
        order: (0..n).collect(),
        spare: vec![0.0; dim],
        rows: Vec::with_capacity(n),
        batch: Vec::with_capacity(len),
        batch_cost: Vec::with_capacity(n),
    };
    Ok(ga.run(config, observer))
}

/// Working state of one run; every buffer is allocated once, up front.
struct Ga<'a, P: ?Sized> {
    problem: &'a P,
    bounds: &'a [(f64, f64)],
    dim: usize,
    n: usize,
    elites: usize,
    tournament: usize,
    crossover_prob: f64,
    /// `1 / (η + 1)`.
    sbx_exp: f64,
    /// `η + 1`.
    sbx_eta1: f64,
    /// `η + 1` when it is a small integer (the usual case): `powi` is much cheaper than `powf`.
    sbx_eta1_int: Option<i32>,
    mutation_prob: f64,
    mutation_scale: f64,
    repair: BoundRepair,
    parallel: bool,
    rng: ChaCha8Rng,
    /// Current population, row-major `n × dim`, ranked best first.
    pop: Vec<f64>,
    /// Costs of `pop`, ascending.
    cost: Vec<f64>,
    /// The generation being built, in slot order (elites first, then offspring).
    next: Vec<f64>,
    next_cost: Vec<f64>,
    /// Whether a slot of `next` still needs evaluating (elites and exact clones do not).
    fresh: Vec<bool>,
    /// Early abort: the previous generation's rank whose cost bounds the next evaluations is
    /// `n − 1 − early_abort`.
    early_abort: Option<usize>,
    /// Whether the cost of a slot of `next` is exact (not a lower bound from an early abort).
    known: Vec<bool>,
    /// The same for each rank of `pop`.
    known_rank: Vec<bool>,
    /// Ranks `0..exact` of `pop` are final: exact costs, in the order a full evaluation gives.
    exact: usize,
    /// Evaluations left above the bound, and those of them run again in full.
    aborted: usize,
    reevaluated: usize,
    /// The slots and exactness of the ranks [`Ga::sort_tail`] moves, reused.
    moved: Vec<(usize, bool)>,
    /// Ranking permutation, reused.
    order: Vec<usize>,
    /// Second child of the last pair when the offspring count is odd; discarded.
    spare: Vec<f64>,
    /// Slots being evaluated, their genomes gathered row-major, and their costs.
    rows: Vec<usize>,
    batch: Vec<f64>,
    batch_cost: Vec<f64>,
}

/// Genomes per [`Problem::cost_batch`] call when a generation is evaluated in parallel: enough
/// to fill a batch-evaluating problem's lanes, small enough to spread over the threads.
const PAR_BATCH: usize = 8;

impl<P: Problem + ?Sized> Ga<'_, P> {
    fn run(&mut self, config: &GaConfig, observer: &mut impl Observer) -> Solution {
        let (dim, n) = (self.dim, self.n);
        // Generation 0: the configured genomes, then uniform draws in the box.
        let initial = config.initial();
        for (i, row) in self.next.chunks_exact_mut(dim).enumerate() {
            match initial.get(i) {
                Some(g) => row.copy_from_slice(g),
                None => {
                    for (x, &(lo, hi)) in row.iter_mut().zip(self.bounds) {
                        let u: f64 = self.rng.random();
                        *x = (lo + u * (hi - lo)).clamp(lo, hi);
                    }
                }
            }
        }
        self.fresh.fill(true);
        let mut evaluations = self.evaluate(f64::INFINITY);
        self.rank();

        let mut best = self.pop[..dim].to_vec();
        let mut best_cost = self.cost[0];
        let mut stall = Stall::new(best_cost);
        let mut generation = 0usize;
        let mut history = Vec::with_capacity(config.generations().min(4096) + 1);
        let stats = self.stats(generation, best_cost, evaluations);
        observer.on_generation(&stats);
        history.push(stats);

        let offspring = n - self.elites;
        let stop = loop {
            if config.target_cost().is_some_and(|t| best_cost <= t) {
                break StopReason::Target;
            }
            if config.stall_generations().is_some_and(|s| stall.count >= s) {
                break StopReason::Stall;
            }
            if generation >= config.generations() {
                break StopReason::Generations;
            }
            if config
                .max_evaluations()
                .is_some_and(|m| evaluations.saturating_add(offspring) > m)
            {
                break StopReason::Evaluations;
            }
            generation += 1;
            let bound = self.bound();
            self.breed();
            evaluations += self.evaluate(bound);
            self.rank();
            // The elites to carry and the best must be final.
            self.resolve_to(self.elites.max(1) - 1);
            if self.cost[0] < best_cost {
                best_cost = self.cost[0];
                best.copy_from_slice(&self.pop[..dim]);
            }
            stall.update(best_cost, config.stall_tolerance());
            let stats = self.stats(generation, best_cost, evaluations);
            observer.on_generation(&stats);
            history.push(stats);
        };
        Solution {
            genome: best,
            cost: best_cost,
            generations: generation,
            evaluations,
            aborted: self.aborted - self.reevaluated,
            reevaluated: self.reevaluated,
            stop,
            history,
        }
    }

    /// The bound of the next generation's evaluations: the current cost at rank
    /// `n − 1 − early_abort` (`+∞` without early abort). A lower bound there is as good a
    /// bound as any; exactness does not depend on its value.
    fn bound(&self) -> f64 {
        match self.early_abort {
            Some(a) => self.cost[self.n - 1 - a],
            None => f64::INFINITY,
        }
    }

    fn stats(&self, generation: usize, best_cost: f64, evaluations: usize) -> GenerationStats {
        let (sum, count) = self
            .cost
            .iter()
            .filter(|c| c.is_finite())
            .fold((0.0, 0usize), |(s, k), &c| (s + c, k + 1));
        GenerationStats {
            generation,
            best_cost,
            mean_cost: if count == 0 {
                f64::INFINITY
            } else {
                sum / count as f64
            },
            evaluations,
        }
    }

    /// Evaluates the fresh slots of `next` through [`Problem::cost_batch`], or with a finite
    /// `bound` through [`Problem::cost_batch_bounded`] (in parallel batches if configured);
    /// returns how many.
    fn evaluate(&mut self, bound: f64) -> usize {
        let dim = self.dim;
        self.rows.clear();
        self.batch.clear();
        for (i, &f) in self.fresh.iter().enumerate() {
            if f {
                self.rows.push(i);
                self.batch
                    .extend_from_slice(&self.next[i * dim..(i + 1) * dim]);
            }
        }
        self.batch_cost.clear();
        self.batch_cost.resize(self.rows.len(), f64::INFINITY);
        self.costs_of_batch(bound);
        for (&i, &c) in self.rows.iter().zip(&self.batch_cost) {
            self.next_cost[i] = worst_if_not_finite(c);
            // Costs above the bound may be lower bounds; the others (NaN too) are exact.
            let cut = c > bound;
            self.known[i] = !cut;
            self.aborted += usize::from(cut);
        }
        for (k, &f) in self.known.iter_mut().zip(&self.fresh) {
            *k |= !f;
        }
        self.rows.len()
    }

    /// Fills `batch_cost` with the costs of the genomes in `batch`.
    fn costs_of_batch(&mut self, bound: f64) {
        let dim = self.dim;
        let problem = self.problem;
        let eval = |g: &[f64], c: &mut [f64]| {
            if bound == f64::INFINITY {
                problem.cost_batch(g, c);
            } else {
                problem.cost_batch_bounded(g, bound, c);
            }
        };
        if self.parallel {
            self.batch
                .par_chunks(PAR_BATCH * dim)
                .zip(self.batch_cost.par_chunks_mut(PAR_BATCH))
                .for_each(|(g, c)| eval(g, c));
        } else {
            eval(&self.batch, &mut self.batch_cost);
        }
    }

    /// Makes ranks `0..=w` final: evaluates in full the genomes cut short among ranks
    /// `exact..n`, smallest lower bound first, as many at a time as rank `w` still needs (no
    /// more: each is a whole evaluation), re-sorting those ranks after each batch, until
    /// [`Ga::settle`] reaches past `w`.
    fn resolve_to(&mut self, w: usize) {
        let (dim, n) = (self.dim, self.n);
        while self.exact <= w {
            let want = w + 1 - self.exact;
            self.rows.clear();
            self.batch.clear();
            // The ranks are sorted by value, so these are the smallest lower bounds.
            for r in (self.exact..n).filter(|&r| !self.known_rank[r]).take(want) {
                self.rows.push(r);
                self.batch
                    .extend_from_slice(&self.pop[r * dim..(r + 1) * dim]);
            }
            self.batch_cost.clear();
            self.batch_cost.resize(self.rows.len(), f64::INFINITY);
            self.costs_of_batch(f64::INFINITY);
            for (&r, &c) in self.rows.iter().zip(&self.batch_cost) {
                self.cost[r] = worst_if_not_finite(c);
                self.known_rank[r] = true;
            }
            self.reevaluated += self.rows.len();
            self.sort_tail();
            self.settle();
        }
    }

    /// Sorts ranks `exact..n` by (value, slot), values exact or lower bounds alike: the rows of
    /// `pop`, their costs, slots and exactness move together.
    fn sort_tail(&mut self) {
        let (dim, n, tail) = (self.dim, self.n, self.exact);
        let (cost, order) = (&self.cost, &self.order);
        self.rows.clear();
        self.rows.extend(tail..n);
        self.rows
            .sort_unstable_by(|&a, &b| cost[a].total_cmp(&cost[b]).then(order[a].cmp(&order[b])));
        self.batch.clear();
        self.batch_cost.clear();
        self.moved.clear();
        for &r in &self.rows {
            self.batch
                .extend_from_slice(&self.pop[r * dim..(r + 1) * dim]);
            self.batch_cost.push(self.cost[r]);
            self.moved.push((self.order[r], self.known_rank[r]));
        }
        self.pop[tail * dim..].copy_from_slice(&self.batch);
        self.cost[tail..].copy_from_slice(&self.batch_cost);
        for (r, &(slot, known)) in (tail..n).zip(&self.moved) {
            self.order[r] = slot;
            self.known_rank[r] = known;
        }
    }

    /// Extends the final ranks `0..exact` over the exact costs that lie below every lower
    /// bound still open (each genome cut short costs at least its bound, and an equal one
    /// might tie): their order can no longer change. All of them once none is open. The
    /// ranks are sorted by value, so the first open one holds the smallest bound.
    fn settle(&mut self) {
        let n = self.n;
        let open = (self.exact..n)
            .find(|&r| !self.known_rank[r])
            .map(|r| self.cost[r]);
        match open {
            None => self.exact = n,
            Some(lb) => {
                while self.exact < n && self.known_rank[self.exact] && self.cost[self.exact] < lb {
                    self.exact += 1;
                }
            }
        }
    }

    /// Sorts `next` by (cost, slot) into `pop`/`cost`. The slot tie-break makes the order total,
    /// so equal costs rank the same on every run, and elites (the first slots) win ties.
    ///
    /// Genomes cut short hold lower bounds; [`Ga::settle`] finds the ranks that are final.
    fn rank(&mut self) {
        let c = &self.next_cost;
        self.order
            .sort_unstable_by(|&a, &b| c[a].total_cmp(&c[b]).then(a.cmp(&b)));
        let dim = self.dim;
        for (r, &i) in self.order.iter().enumerate() {
            self.pop[r * dim..(r + 1) * dim].copy_from_slice(&self.next[i * dim..(i + 1) * dim]);
            self.cost[r] = c[i];
            self.known_rank[r] = self.known[i];
        }
        self.exact = 0;
        self.settle();
    }

    /// Tournament with replacement: `pop` is ranked, so the winner is the smallest index drawn
    /// (made final first if early abort left its rank open).
    fn select(&mut self) -> usize {
        let mut w = self.rng.random_range(0..self.n);
        for _ in 1..self.tournament {
            w = w.min(self.rng.random_range(0..self.n));
        }
        self.resolve_to(w);
        w
    }

    /// Fills `next` with the elites and `n − elites` children (pairs of selected parents,
    /// SBX with probability `crossover_prob`, then mutation).
    fn breed(&mut self) {
        let (dim, e) = (self.dim, self.elites);
        self.next[..e * dim].copy_from_slice(&self.pop[..e * dim]);
        self.next_cost[..e].copy_from_slice(&self.cost[..e]);
        self.fresh[..e].fill(false);
        let mut j = e;
        while j < self.n {
            let a = self.select();
            let b = self.select();
            let pair = j + 1 < self.n;
            // Two disjoint child rows: `next[j]` and `next[j + 1]` (or the spare row).
            let mut next = std::mem::take(&mut self.next);
            let mut spare = std::mem::take(&mut self.spare);
            {
                let (head, tail) = next.split_at_mut((j + 1) * dim);
                let c1 = &mut head[j * dim..];
                let c2 = if pair {
                    &mut tail[..dim]
                } else {
                    &mut spare[..]
                };
                c1.copy_from_slice(&self.pop[a * dim..(a + 1) * dim]);
                c2.copy_from_slice(&self.pop[b * dim..(b + 1) * dim]);
                if self.rng.random::<f64>() < self.crossover_prob {
                    self.sbx(c1, c2);
                }
                self.mutate(c1);
                self.carry(j, c1, a);
                if pair {
                    self.mutate(c2);
                    self.carry(j + 1, c2, b);
                }
            }
            self.next = next;
            self.spare = spare;
            j += 2;
        }
    }

    /// Marks slot `j` for evaluation unless its child is bit-identical to parent `p`, in which
    /// case it inherits the parent's cost (each genome is evaluated once).
    fn carry(&mut self, j: usize, child: &[f64], p: usize) {
        let parent = &self.pop[p * self.dim..(p + 1) * self.dim];
        let clone = child
            .iter()
            .zip(parent)
            .all(|(x, y)| x.to_bits() == y.to_bits());
        self.fresh[j] = !clone;
        if clone {
            self.next_cost[j] = self.cost[p];
        }
    }

    /// Bounded simulated binary crossover (Deb & Agrawal 1995, with the bound-aware spread of
    /// Deb's NSGA-II code): each gene is recombined with probability ½; children stay in the box.
    fn sbx(&mut self, c1: &mut [f64], c2: &mut [f64]) {
        for (i, &(lo, hi)) in self.bounds.iter().enumerate() {
            if self.rng.random::<f64>() >= 0.5 {
                continue;
            }
            let (x1, x2) = (c1[i], c2[i]);
            if x1 == x2 {
                continue;
            }
            let (y1, y2) = if x1 < x2 { (x1, x2) } else { (x2, x1) };
            let d = y2 - y1;
            let u: f64 = self.rng.random();
            let lower = 0.5 * ((y1 + y2) - self.spread(u, 1.0 + 2.0 * (y1 - lo) / d) * d);
            let upper = 0.5 * ((y1 + y2) + self.spread(u, 1.0 + 2.0 * (hi - y2) / d) * d);
            let (lower, upper) = (lower.clamp(lo, hi), upper.clamp(lo, hi));
            // Without the swap the first child would always take the lower value.
            if self.rng.random::<bool>() {
                (c1[i], c2[i]) = (upper, lower);
            } else {
                (c1[i], c2[i]) = (lower, upper);
            }
        }
    }

    /// SBX spread factor β_q for uniform draw `u`, truncated so that the child stays on the
    /// side of the bound at normalised distance `beta`.
    fn spread(&self, u: f64, beta: f64) -> f64 {
        let decay = match self.sbx_eta1_int {
            Some(m) => beta.powi(m).recip(),
            None => beta.powf(-self.sbx_eta1),
        };
        let alpha = 2.0 - decay;
        if u <= 1.0 / alpha {
            (u * alpha).powf(self.sbx_exp)
        } else {
            (1.0 / (2.0 - u * alpha)).powf(self.sbx_exp)
        }
    }

    /// Gaussian mutation, σ = `mutation_scale` × bound width, repaired back into the box.
    fn mutate(&mut self, c: &mut [f64]) {
        for (x, &(lo, hi)) in c.iter_mut().zip(self.bounds) {
            if self.rng.random::<f64>() < self.mutation_prob {
                let z: f64 = self.rng.sample(StandardNormal);
                let y = *x + self.mutation_scale * (hi - lo) * z;
                *x = match self.repair {
                    // `max`/`min` rather than `clamp`: an overflowed ±∞ lands on its bound.
                    BoundRepair::Clamp => y.max(lo).min(hi),
                    BoundRepair::Reflect => reflect(y, lo, hi),
                };
            }
        }
    }
}

/// A cost as the GA ranks it: a non-finite one (NaN, ±∞) is the worst, `+∞`.
fn worst_if_not_finite(c: f64) -> f64 {
    if c.is_finite() { c } else { f64::INFINITY }
}

/// Generations since the best cost last improved by more than a relative tolerance (the stall
/// rule of the GA and of CMA-ES).
pub(crate) struct Stall {
    reference: f64,
    /// Generations without such an improvement.
    pub(crate) count: usize,
}

impl Stall {
    pub(crate) fn new(best: f64) -> Self {
        Self {
            reference: best,
            count: 0,
        }
    }

    /// Counts one generation that ended with `best`.
    pub(crate) fn update(&mut self, best: f64, tolerance: f64) {
        // An infinite reference has no relative margin: any finite cost improves on it.
        let margin = if self.reference.is_finite() {
            tolerance * self.reference.abs()
        } else {
            0.0
        };
        if best < self.reference - margin {
            self.reference = best;
            self.count = 0;
        } else {
            self.count += 1;
        }
    }
}

/// `x` as an `i32` if it is a whole number in `1..=64`.
fn integer_exponent(x: f64) -> Option<i32> {
    (x.fract() == 0.0 && (1.0..=64.0).contains(&x)).then_some(x as i32)
}

/// Folds `x` back into `[lo, hi]` by mirroring at the bounds (repeatedly, for far excursions).
pub(crate) fn reflect(x: f64, lo: f64, hi: f64) -> f64 {
    if (lo..=hi).contains(&x) {
        return x;
    }
    let w = hi - lo;
    let t = (x - lo).rem_euclid(2.0 * w);
    let y = if t > w { hi - (t - w) } else { lo + t };
    if y.is_finite() {
        y.clamp(lo, hi)
    } else if x > hi {
        // Overflow in the arithmetic above (huge widths): fall back to clamping.
        hi
    } else {
        lo
    }
}

#[cfg(test)]
mod tests {
    //! Unit tests of the private operators.
    use super::reflect;

    #[test]
    fn reflect_mirrors_at_the_bounds() {
        let tol = 1e-12;
        assert!((reflect(1.2, 0.0, 1.0) - 0.8).abs() < tol);
        assert!((reflect(-0.3, 0.0, 1.0) - 0.3).abs() < tol);
        // Two widths out: mirrored twice.
        assert!((reflect(2.25, 0.0, 1.0) - 0.25).abs() < tol);
        assert!((reflect(-1.25, 0.0, 1.0) - 0.75).abs() < tol);
        assert_eq!(reflect(0.5, 0.0, 1.0), 0.5);
        assert_eq!(reflect(f64::INFINITY, -1.0, 1.0), 1.0);
        assert_eq!(reflect(f64::NEG_INFINITY, -1.0, 1.0), -1.0);
    }
}
