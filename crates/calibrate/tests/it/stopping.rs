//! Each stopping rule triggers, reports its own [`StopReason`] and stops at the right moment;
//! the observer sees every generation with a best cost that never rises.

use crate::common;

use std::sync::atomic::{AtomicUsize, Ordering};

use calibrate::{FnProblem, GaConfigRaw, GenerationStats, Observer, Silent, StopReason, minimize};
use common::{rastrigin, sphere};

fn base() -> GaConfigRaw {
    GaConfigRaw {
        population: 20,
        generations: 50,
        stall_generations: None,
        target_cost: None,
        max_evaluations: None,
        parallel: false,
        ..GaConfigRaw::default()
    }
}

fn sphere3() -> FnProblem<fn(&[f64]) -> f64> {
    FnProblem::new(vec![(-5.0, 5.0); 3], sphere)
}

#[test]
fn generation_budget_stops_after_exactly_that_many_generations() {
    let c = base().check().unwrap();
    let s = minimize(&sphere3(), &c, 1, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Generations);
    assert_eq!(s.generations, 50);
    assert_eq!(s.history.len(), 51);
    assert_eq!(s.history.last().unwrap().generation, 50);
    // Generation 0 evaluates everyone; each later one at most the 18 non-elites.
    assert!(s.evaluations <= 20 + 50 * 18);
    assert_eq!(s.history[0].evaluations, 20);
}

#[test]
fn zero_generations_only_evaluates_the_initial_population() {
    let c = GaConfigRaw {
        generations: 0,
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&sphere3(), &c, 1, &mut Silent).unwrap();
    assert_eq!(
        (s.stop, s.generations, s.evaluations),
        (StopReason::Generations, 0, 20)
    );
    assert_eq!(s.history.len(), 1);
}

#[test]
fn stall_stops_a_flat_problem_after_the_stall_limit() {
    // A constant cost never improves: the run ends exactly `stall` generations after gen 0.
    let flat = FnProblem::new(vec![(0.0, 1.0); 2], |_: &[f64]| 3.0);
    let c = GaConfigRaw {
        stall_generations: Some(7),
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&flat, &c, 2, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Stall);
    assert_eq!(s.generations, 7);
    assert_eq!(s.cost, 3.0);
}

#[test]
fn stall_counts_only_improvements_beyond_the_tolerance() {
    // The cost improves in steps of relative size ~1e-9 at best, below a 1e-3 tolerance once
    // the population has converged, so the stall rule must fire long before the budget.
    let c = GaConfigRaw {
        generations: 10_000,
        stall_generations: Some(15),
        stall_tolerance: 1e-3,
        ..base()
    }
    .check()
    .unwrap();
    let p = FnProblem::new(vec![(-1.0, 1.0); 2], |x: &[f64]| 1.0 + sphere(x));
    let s = minimize(&p, &c, 4, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Stall);
    assert!(s.generations < 300, "{} generations", s.generations);
    // The last 15 generations improved on the stall reference by less than 0.1 %.
    let h = &s.history;
    let reference = h[h.len() - 16].best_cost;
    assert!(h.last().unwrap().best_cost >= reference * (1.0 - 1e-3));
    assert!((s.cost - 1.0).abs() < 2e-3);
}

#[test]
fn target_stops_at_the_first_generation_that_reaches_it() {
    let c = GaConfigRaw {
        generations: 10_000,
        target_cost: Some(1e-3),
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&sphere3(), &c, 5, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Target);
    assert!(s.cost <= 1e-3);
    let n = s.history.len();
    assert!(s.history[..n - 1].iter().all(|h| h.best_cost > 1e-3));
    assert!((sphere(&s.genome) - s.cost).abs() == 0.0);
}

#[test]
fn target_met_by_an_initial_genome_stops_at_generation_zero() {
    let c = GaConfigRaw {
        target_cost: Some(0.0),
        initial: vec![vec![0.0, 0.0, 0.0]],
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&sphere3(), &c, 5, &mut Silent).unwrap();
    assert_eq!(
        (s.stop, s.generations, s.cost),
        (StopReason::Target, 0, 0.0)
    );
    assert_eq!(s.genome, vec![0.0, 0.0, 0.0]);
}

#[test]
fn evaluation_budget_is_never_exceeded() {
    let calls = AtomicUsize::new(0);
    let p = FnProblem::new(vec![(-5.12, 5.12); 3], |x: &[f64]| {
        calls.fetch_add(1, Ordering::Relaxed);
        rastrigin(x)
    });
    let c = GaConfigRaw {
        generations: 10_000,
        max_evaluations: Some(500),
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&p, &c, 6, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Evaluations);
    assert_eq!(s.evaluations, calls.load(Ordering::Relaxed));
    // Stopped because one more generation (up to 18 evaluations) could overshoot the budget.
    assert!(
        s.evaluations <= 500 && s.evaluations + 18 > 500,
        "{}",
        s.evaluations
    );
}

#[test]
fn target_wins_over_budgets_reached_in_the_same_generation() {
    // Initial genome at the optimum: target, stall-free, and a zero-generation budget all hold
    // at generation 0; the target is reported.
    let c = GaConfigRaw {
        generations: 0,
        max_evaluations: Some(20),
        target_cost: Some(0.0),
        initial: vec![vec![0.0; 3]],
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&sphere3(), &c, 0, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Target);
    // Without the target the generation limit is reported before the evaluation budget.
    let c = GaConfigRaw {
        target_cost: None,
        ..c.to_raw()
    }
    .check()
    .unwrap();
    let s = minimize(&sphere3(), &c, 0, &mut Silent).unwrap();
    assert_eq!(s.stop, StopReason::Generations);
}

/// Keeps everything it is shown.
#[derive(Default)]
struct Log(Vec<GenerationStats>);

impl Observer for Log {
    fn on_generation(&mut self, stats: &GenerationStats) {
        self.0.push(*stats);
    }
}

#[test]
fn observer_sees_every_generation_with_non_increasing_best() {
    let p = FnProblem::new(vec![(-5.12, 5.12); 4], rastrigin);
    for elitism in [0, 1, 3] {
        let c = GaConfigRaw { elitism, ..base() }.check().unwrap();
        let mut log = Log::default();
        let s = minimize(&p, &c, 9, &mut log).unwrap();
        assert_eq!(log.0, s.history);
        assert_eq!(log.0.len(), s.generations + 1);
        for (g, w) in log.0.windows(2).enumerate() {
            assert_eq!(w[0].generation, g);
            assert!(
                w[1].best_cost <= w[0].best_cost,
                "elitism {elitism}, generation {g}"
            );
            assert!(w[1].evaluations > w[0].evaluations);
        }
        for h in &log.0 {
            // The mean is over the current population, never below the best ever seen.
            assert!(h.mean_cost >= h.best_cost);
        }
        assert_eq!(s.cost, log.0.last().unwrap().best_cost);
        assert_eq!(s.cost, rastrigin(&s.genome));
    }
}

#[test]
fn closure_observers_work() {
    let mut best = Vec::new();
    let mut obs = |s: &GenerationStats| best.push(s.best_cost);
    let s = minimize(&sphere3(), &base().check().unwrap(), 3, &mut obs).unwrap();
    assert_eq!(best.len(), 51);
    assert_eq!(*best.last().unwrap(), s.cost);
}

#[test]
fn non_finite_costs_rank_last() {
    // NaN on the left half of the box, -∞ near the right edge: both count as +∞, so the search
    // settles on the finite region's minimum at x = 0.25.
    let p = FnProblem::new(vec![(-1.0, 1.0)], |x: &[f64]| match x[0] {
        v if v < 0.0 => f64::NAN,
        v if v > 0.9 => f64::NEG_INFINITY,
        v => (v - 0.25).powi(2),
    });
    let mut log = Log::default();
    let s = minimize(&p, &base().check().unwrap(), 8, &mut log).unwrap();
    assert!((s.genome[0] - 0.25).abs() < 1e-3, "{:?}", s.genome);
    assert!(
        log.0
            .iter()
            .all(|h| h.mean_cost.is_finite() && h.best_cost.is_finite())
    );
}

#[test]
fn all_non_finite_costs_give_an_infinite_solution() {
    let p = FnProblem::new(vec![(0.0, 1.0)], |_: &[f64]| f64::NAN);
    let c = GaConfigRaw {
        generations: 3,
        ..base()
    }
    .check()
    .unwrap();
    let s = minimize(&p, &c, 0, &mut Silent).unwrap();
    assert_eq!(s.cost, f64::INFINITY);
    assert!(s.history.iter().all(|h| h.mean_cost == f64::INFINITY));
    assert!((0.0..=1.0).contains(&s.genome[0]));
}
