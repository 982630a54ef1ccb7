//! Property: whatever the bounds, seed and operator settings, no genome outside the box is ever
//! evaluated or returned, and the returned cost is the cost of the returned genome.

use std::sync::atomic::{AtomicUsize, Ordering};

use calibrate::{BoundRepair, FnProblem, GaConfigRaw, Silent, minimize};
use proptest::prelude::*;

/// Box, weights and settings of one case.
#[derive(Debug, Clone)]
struct Case {
    bounds: Vec<(f64, f64)>,
    /// A linear cost pulls every gene onto one of its bounds: the hardest case for repair.
    weights: Vec<f64>,
    seed: u64,
    eta: f64,
    scale: f64,
    mutation_prob: f64,
    reflect: bool,
    population: usize,
}

fn case() -> impl Strategy<Value = Case> {
    (1usize..6)
        .prop_flat_map(|dim| {
            (
                prop::collection::vec((-1e3..1e3f64, -6.0..3.0f64), dim),
                prop::collection::vec(-1.0..1.0f64, dim),
                any::<u64>(),
                0.0..40.0f64,
                1e-3..=1.0f64,
                0.0..=1.0f64,
                any::<bool>(),
                2usize..16,
            )
        })
        .prop_map(
            |(b, weights, seed, eta, scale, mutation_prob, reflect, population)| Case {
                // Widths from 1e-6 to 1e3.
                bounds: b
                    .into_iter()
                    .map(|(lo, lw)| (lo, lo + 10f64.powf(lw)))
                    .collect(),
                weights,
                seed,
                eta,
                scale,
                mutation_prob,
                reflect,
                population,
            },
        )
}

fn inside(x: &[f64], bounds: &[(f64, f64)]) -> bool {
    x.iter()
        .zip(bounds)
        .all(|(v, &(lo, hi))| lo <= *v && *v <= hi)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn genomes_never_leave_the_box(c in case()) {
        let outside = AtomicUsize::new(0);
        let (bounds, w) = (c.bounds.clone(), c.weights.clone());
        let p = FnProblem::new(c.bounds.clone(), |x: &[f64]| {
            if !inside(x, &bounds) {
                outside.fetch_add(1, Ordering::Relaxed);
            }
            x.iter().zip(&w).map(|(a, b)| a * b).sum()
        });
        let config = GaConfigRaw {
            population: c.population,
            generations: 15,
            elitism: 1,
            tournament: 2,
            sbx_eta: c.eta,
            mutation_scale: c.scale,
            mutation_prob: c.mutation_prob,
            bound_repair: if c.reflect { BoundRepair::Reflect } else { BoundRepair::Clamp },
            stall_generations: None,
            parallel: c.seed % 2 == 0,
            ..GaConfigRaw::default()
        }
        .check()
        .unwrap();
        let s = minimize(&p, &config, c.seed, &mut Silent).unwrap();
        prop_assert_eq!(outside.load(Ordering::Relaxed), 0);
        prop_assert!(inside(&s.genome, &c.bounds), "{:?} outside {:?}", s.genome, c.bounds);
        let direct: f64 = s.genome.iter().zip(&c.weights).map(|(a, b)| a * b).sum();
        prop_assert_eq!(direct.to_bits(), s.cost.to_bits());
        for h in s.history.windows(2) {
            prop_assert!(h[1].best_cost <= h[0].best_cost);
        }
    }
}
