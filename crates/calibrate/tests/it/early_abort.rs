//! Early abort is exact: with `early_abort` on, the GA returns the solution it returns without
//! it (every field but the abort counters, and the history but its mean cost), on a cost
//! accumulated term by term that stops once it must exceed the bound; and it saves work.

use std::sync::atomic::{AtomicUsize, Ordering};

use calibrate::{CalibrateError, GaConfigRaw, Problem, Silent, Solution, minimize};
use proptest::prelude::*;

/// A root-mean-square cost of `TERMS` non-negative terms per genome (a rugged bowl), the shape
/// of a fit RMSE; counts the terms it computes. With `quantum > 0` every value is rounded down
/// to a multiple of it (ties, which the slot order must break as without early abort), and
/// genomes with a first gene above 4 cost `+∞` (invalid).
struct Terms {
    bounds: Vec<(f64, f64)>,
    quantum: f64,
    computed: AtomicUsize,
}

const TERMS: usize = 64;

impl Terms {
    fn new(dim: usize, quantum: f64) -> Self {
        Self {
            bounds: vec![(-5.0, 5.0); dim],
            quantum,
            computed: AtomicUsize::new(0),
        }
    }

    /// The value reported for a root mean square `r`: monotone, so a partial one stays a
    /// lower bound.
    fn report(&self, r: f64) -> f64 {
        if self.quantum > 0.0 {
            (r / self.quantum).floor() * self.quantum
        } else {
            r
        }
    }

    fn term(g: &[f64], k: usize) -> f64 {
        let x = g[k % g.len()];
        let c = (k as f64 * 0.37).sin();
        let d = x - c;
        d * d + 0.5 * (1.0 - (3.0 * d).cos())
    }

    /// The cost, or the partial cost at the first term where it exceeds `bound`.
    fn cost_bounded(&self, g: &[f64], bound: f64) -> f64 {
        if self.quantum > 0.0 && g[0] > 4.0 {
            return f64::INFINITY;
        }
        let mut sum = 0.0;
        for k in 0..TERMS {
            sum += Self::term(g, k);
            let partial = self.report((sum / TERMS as f64).sqrt());
            if partial > bound {
                self.computed.fetch_add(k + 1, Ordering::Relaxed);
                return partial;
            }
        }
        self.computed.fetch_add(TERMS, Ordering::Relaxed);
        self.report((sum / TERMS as f64).sqrt())
    }
}

impl Problem for Terms {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn cost(&self, genome: &[f64]) -> f64 {
        self.cost_bounded(genome, f64::INFINITY)
    }
    fn cost_batch_bounded(&self, genomes: &[f64], bound: f64, costs: &mut [f64]) {
        for (g, c) in genomes.chunks_exact(self.bounds.len()).zip(costs) {
            *c = self.cost_bounded(g, bound);
        }
    }
}

/// What early abort must leave unchanged, floats by their bits.
type Kept = (Vec<u64>, u64, usize, usize, Vec<(u64, usize)>);

fn kept(s: &Solution) -> Kept {
    (
        s.genome.iter().map(|x| x.to_bits()).collect(),
        s.cost.to_bits(),
        s.generations,
        s.evaluations,
        s.history
            .iter()
            .map(|h| (h.best_cost.to_bits(), h.evaluations))
            .collect(),
    )
}

fn run(raw: &GaConfigRaw, seed: u64, quantum: f64) -> Result<(Solution, usize), CalibrateError> {
    let p = Terms::new(5, quantum);
    let s = minimize(&p, &raw.check()?, seed, &mut Silent)?;
    Ok((s, p.computed.load(Ordering::Relaxed)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn early_abort_changes_nothing_but_the_work(
        seed in any::<u64>(),
        population in 2usize..40,
        elitism in 0usize..4,
        tournament in 1usize..5,
        offset in 0.0f64..1.0,
        parallel in any::<bool>(),
        stall in prop::option::of(1usize..8),
        quantum in prop::sample::select(vec![0.0, 0.05, 0.5]),
    ) {
        let base = GaConfigRaw {
            population,
            generations: 25,
            elitism: elitism.min(population - 1),
            tournament: tournament.min(population),
            stall_generations: stall,
            parallel,
            ..GaConfigRaw::default()
        };
        let a = ((population as f64 * offset) as usize).min(population - 1);
        let (full, _) = run(&base, seed, quantum).unwrap();
        let cut = GaConfigRaw { early_abort: Some(a), ..base };
        let (lazy, _) = run(&cut, seed, quantum).unwrap();
        prop_assert_eq!(kept(&full), kept(&lazy));
        prop_assert_eq!(full.stop, lazy.stop);
        prop_assert_eq!((full.aborted, full.reevaluated), (0, 0));
        prop_assert!(lazy.aborted + lazy.reevaluated <= lazy.evaluations);
        // Evaluated in parallel or not, early abort does the same work: counters and the
        // history's lower-bound means too.
        let other = GaConfigRaw { parallel: !parallel, ..cut };
        let (again, _) = run(&other, seed, quantum).unwrap();
        prop_assert_eq!(&lazy, &again);
    }
}

/// The default tournament, the offset 2: genomes are cut short and, net of the ones run again,
/// fewer terms are computed (larger offsets re-run more than they save).
#[test]
fn early_abort_saves_terms_on_a_typical_budget() {
    let base = GaConfigRaw {
        population: 40,
        generations: 40,
        stall_generations: None,
        parallel: false,
        ..GaConfigRaw::default()
    };
    let (full, full_terms) = run(&base, 11, 0.0).unwrap();
    let (lazy, lazy_terms) = run(
        &GaConfigRaw {
            early_abort: Some(2),
            ..base
        },
        11,
        0.0,
    )
    .unwrap();
    assert_eq!(kept(&full), kept(&lazy));
    assert_eq!(full_terms, full.evaluations * TERMS);
    assert!(lazy.aborted > 0, "nothing was cut short");
    assert!(
        lazy_terms < full_terms,
        "{lazy_terms} terms with early abort against {full_terms} without"
    );
}

#[test]
fn an_offset_beyond_the_population_is_refused() {
    let raw = GaConfigRaw {
        population: 10,
        early_abort: Some(10),
        ..GaConfigRaw::default()
    };
    match raw.check() {
        Err(CalibrateError::Config { field, value, .. }) => {
            assert_eq!(field, "early_abort");
            assert_eq!(value, 10.0);
        }
        other => panic!("expected a config error, got {other:?}"),
    }
}
