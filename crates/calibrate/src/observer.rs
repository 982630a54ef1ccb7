//! Progress hooks: per-generation statistics handed to an [`Observer`] (one problem) or a
//! [`ManyObserver`] (a batch of problems); [`Silent`] ignores them.

use crate::{CalibrateError, Solution};

/// Where a run stands after one generation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GenerationStats {
    /// Generation index: 0 is the initial population, then 1, 2, … for each bred generation.
    pub generation: usize,
    /// Best cost found so far (never increases; `+∞` while every cost was non-finite).
    pub best_cost: f64,
    /// Mean over the current population's finite costs (`+∞` if none is finite). With the
    /// GA's early abort, a genome cut short counts with the lower bound it was cut at.
    pub mean_cost: f64,
    /// Cost evaluations so far, this generation included.
    pub evaluations: usize,
}

/// Receives the statistics of every generation of one [`crate::minimize`] call, in order,
/// generation 0 included. Closures `|s: &GenerationStats| …` are observers.
pub trait Observer {
    /// Called once per generation, after the generation is evaluated and ranked.
    fn on_generation(&mut self, stats: &GenerationStats);
}

/// An observer that ignores everything: the choice for library use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Silent;

impl Observer for Silent {
    fn on_generation(&mut self, _stats: &GenerationStats) {}
}

impl<F: FnMut(&GenerationStats)> Observer for F {
    fn on_generation(&mut self, stats: &GenerationStats) {
        self(stats);
    }
}

/// Receives progress from [`crate::minimize_many`], always on the calling thread. Calls for one
/// problem come in generation order; calls for different problems interleave in whatever order
/// the workers reach them. Closures `|problem: usize, s: &GenerationStats| …` are observers.
pub trait ManyObserver {
    /// Called once per generation of problem `problem` (its index in the slice).
    fn on_generation(&mut self, problem: usize, stats: &GenerationStats);
    /// Called once when problem `problem` is finished, with its result. Does nothing by default.
    fn on_finish(&mut self, problem: usize, result: &Result<Solution, CalibrateError>) {
        let _ = (problem, result);
    }
}

impl ManyObserver for Silent {
    fn on_generation(&mut self, _problem: usize, _stats: &GenerationStats) {}
}

impl<F: FnMut(usize, &GenerationStats)> ManyObserver for F {
    fn on_generation(&mut self, problem: usize, stats: &GenerationStats) {
        self(problem, stats);
    }
}
