//! Same seed, same bits: repeated runs, parallel against sequential evaluation, any thread
//! count, and batches against single runs.

use crate::common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread;

use calibrate::{
    CalibrateError, FnProblem, GaConfig, GaConfigRaw, GenerationStats, ManyObserver, Problem,
    Silent, Solution, derive_seed, minimize, minimize_many,
};
use common::rastrigin;

/// Every float compared by its bits, so `-0.0 ≠ 0.0` and a difference in the last ulp fails.
fn bits(s: &Solution) -> (Vec<u64>, u64, usize, usize, Vec<[u64; 4]>) {
    (
        s.genome.iter().map(|x| x.to_bits()).collect(),
        s.cost.to_bits(),
        s.generations,
        s.evaluations,
        s.history
            .iter()
            .map(|h| {
                [
                    h.generation as u64,
                    h.best_cost.to_bits(),
                    h.mean_cost.to_bits(),
                    h.evaluations as u64,
                ]
            })
            .collect(),
    )
}

fn problem() -> impl Problem {
    FnProblem::new(vec![(-5.12, 5.12); 4], rastrigin)
}

fn config(parallel: bool) -> GaConfig {
    GaConfigRaw {
        population: 30,
        generations: 40,
        // Odd offspring count: exercises the discarded second child of the last pair.
        elitism: 1,
        parallel,
        ..GaConfigRaw::default()
    }
    .check()
    .unwrap()
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn same_seed_gives_bit_identical_solutions() {
    let p = problem();
    let a = minimize(&p, &config(false), 7, &mut Silent).unwrap();
    let b = minimize(&p, &config(false), 7, &mut Silent).unwrap();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.stop, b.stop);
}

#[test]
fn different_seeds_give_different_searches() {
    let p = problem();
    let a = minimize(&p, &config(false), 7, &mut Silent).unwrap();
    let b = minimize(&p, &config(false), 8, &mut Silent).unwrap();
    // Generation 0 alone differs: the draws come from unrelated streams.
    assert_ne!(
        a.history[0].mean_cost.to_bits(),
        b.history[0].mean_cost.to_bits()
    );
}

#[test]
fn parallel_and_sequential_evaluation_agree_bit_for_bit() {
    let p = problem();
    let seq = minimize(&p, &config(false), 11, &mut Silent).unwrap();
    for threads in [1, 2, 3, 8] {
        let par = in_pool(threads, || {
            minimize(&p, &config(true), 11, &mut Silent).unwrap()
        });
        assert_eq!(bits(&seq), bits(&par), "{threads} threads");
    }
}

#[test]
fn each_genome_is_evaluated_once_and_counted() {
    // The reported count equals the calls actually made: elites and exact clones of a parent
    // inherit their cost instead of being evaluated again.
    let calls = AtomicUsize::new(0);
    let p = FnProblem::new(vec![(-5.12, 5.12); 4], |x: &[f64]| {
        calls.fetch_add(1, Ordering::Relaxed);
        rastrigin(x)
    });
    let c = GaConfigRaw {
        // Few crossovers and mutations: many children are clones.
        crossover_prob: 0.2,
        mutation_prob: 0.05,
        ..config(true).to_raw()
    }
    .check()
    .unwrap();
    let s = minimize(&p, &c, 3, &mut Silent).unwrap();
    let (n, e) = (c.population(), c.elitism());
    let bred = s.generations * (n - e);
    assert_eq!(s.evaluations, calls.load(Ordering::Relaxed));
    // About 65 % of the children are clones here (no crossover, no mutation): P ≈ 0.8 · 0.95⁴.
    let fresh = (s.evaluations - n) as f64 / bred as f64;
    assert!((0.2..0.5).contains(&fresh), "fresh fraction {fresh}");
}

fn batch() -> Vec<impl Problem> {
    (0..6)
        .map(|k| {
            let shift = k as f64 * 0.3;
            FnProblem::new(vec![(-5.12, 5.12); 3], move |x: &[f64]| {
                let y: Vec<f64> = x.iter().map(|v| v - shift).collect();
                rastrigin(&y)
            })
        })
        .collect()
}

#[test]
fn batch_results_match_single_runs_with_derived_seeds() {
    let problems = batch();
    let c = config(true);
    let many = minimize_many(&problems, &c, 99, &mut Silent);
    assert_eq!(many.len(), problems.len());
    for (i, (p, r)) in problems.iter().zip(&many).enumerate() {
        let one = minimize(p, &c, derive_seed(99, i), &mut Silent).unwrap();
        assert_eq!(bits(r.as_ref().unwrap()), bits(&one), "problem {i}");
    }
}

#[test]
fn batch_results_do_not_depend_on_thread_count() {
    let problems = batch();
    let one: Vec<_> = in_pool(1, || {
        minimize_many(&problems, &config(true), 5, &mut Silent)
    });
    let two: Vec<_> = in_pool(2, || {
        minimize_many(&problems, &config(false), 5, &mut Silent)
    });
    let four: Vec<_> = in_pool(4, || {
        minimize_many(&problems, &config(true), 5, &mut Silent)
    });
    for i in 0..problems.len() {
        let b1 = bits(one[i].as_ref().unwrap());
        assert_eq!(b1, bits(two[i].as_ref().unwrap()), "problem {i}");
        assert_eq!(b1, bits(four[i].as_ref().unwrap()), "problem {i}");
    }
}

#[test]
fn derived_seeds_are_distinct() {
    let seeds: Vec<u64> = (0..1000).map(|i| derive_seed(42, i)).collect();
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), seeds.len());
    assert_ne!(derive_seed(1, 0), derive_seed(2, 0));
}

/// Records which thread called and what it received.
struct Recorder {
    thread: Option<thread::ThreadId>,
    generations: Vec<Vec<GenerationStats>>,
    finished: Vec<usize>,
}

impl ManyObserver for Recorder {
    fn on_generation(&mut self, problem: usize, stats: &GenerationStats) {
        assert_eq!(
            *self.thread.get_or_insert(thread::current().id()),
            thread::current().id()
        );
        self.generations[problem].push(*stats);
    }
    fn on_finish(&mut self, problem: usize, result: &Result<Solution, CalibrateError>) {
        assert_eq!(
            *self.thread.get_or_insert(thread::current().id()),
            thread::current().id()
        );
        // The finish comes after every generation of that problem.
        let r = result.as_ref().unwrap();
        assert_eq!(self.generations[problem], r.history);
        self.finished.push(problem);
    }
}

#[test]
fn batch_observer_runs_on_one_thread_in_generation_order() {
    let problems = batch();
    let mut rec = Recorder {
        thread: None,
        generations: vec![Vec::new(); problems.len()],
        finished: Vec::new(),
    };
    let results = in_pool(3, || minimize_many(&problems, &config(true), 1, &mut rec));
    let mut finished = rec.finished.clone();
    finished.sort_unstable();
    assert_eq!(finished, (0..problems.len()).collect::<Vec<_>>());
    for (i, r) in results.iter().enumerate() {
        assert_eq!(rec.generations[i], r.as_ref().unwrap().history);
    }
}

#[test]
fn batch_reports_each_invalid_problem_without_stopping_the_others() {
    fn first(x: &[f64]) -> f64 {
        x.first().copied().unwrap_or(0.0)
    }
    let problems = vec![
        FnProblem::new(vec![(0.0, 1.0)], first),
        FnProblem::new(vec![(1.0, 0.0)], first),
        FnProblem::new(vec![], first),
    ];
    let mut count = 0usize;
    let mut obs = |_: usize, _: &GenerationStats| count += 1;
    let r = minimize_many(&problems, &config(false), 0, &mut obs);
    let ok = r[0].as_ref().unwrap();
    assert!(ok.cost < 1e-3 && ok.genome[0] >= 0.0);
    assert!(matches!(r[1], Err(CalibrateError::Bound { gene: 0, .. })));
    assert_eq!(r[2], Err(CalibrateError::NoGenes));
    assert_eq!(count, ok.history.len());
}

/// A problem with a scheduling hint, so that a batch starts it out of input order.
struct Weighted<P>(P, f64);

impl<P: Problem> Problem for Weighted<P> {
    fn bounds(&self) -> &[(f64, f64)] {
        self.0.bounds()
    }
    fn cost(&self, genome: &[f64]) -> f64 {
        self.0.cost(genome)
    }
    fn work(&self) -> f64 {
        self.1
    }
}

#[test]
fn work_hints_change_the_order_taken_not_the_results() {
    // Hints rising with the index: the last problem is started first.
    let problems: Vec<_> = batch()
        .into_iter()
        .enumerate()
        .map(|(i, p)| Weighted(p, i as f64))
        .collect();
    let c = config(false);
    for threads in [1, 2, 3] {
        let many = in_pool(threads, || minimize_many(&problems, &c, 7, &mut Silent));
        for (i, (p, r)) in problems.iter().zip(&many).enumerate() {
            let one = minimize(p, &c, derive_seed(7, i), &mut Silent).unwrap();
            assert_eq!(
                bits(r.as_ref().unwrap()),
                bits(&one),
                "{threads} threads, problem {i}"
            );
        }
    }
}
