//! Fitting the EDM to one recorded run: the cost the genetic algorithm in `calibrate`
//! minimises.
//!
//! Objective: with genes `[a, b, delta, theta0, c1]` (other parameters from the base), the EDM
//! is simulated from the run's first sample `(t_0, x_0, v_0)` at the run's step `dt` for
//! `n − 1` steps, tracking the given advisory (normally the run's own); the cost is
//! `sqrt( Σ_{k=1}^{n−1} (v_sim(t_0 + k·dt) − v_rec[k])² / (n − 1) )`, m/s. Genomes outside
//! the bounds or otherwise invalid cost `+∞`.

use traces::{Advisory, Route, Run};

use crate::engine::{Engine, Sink, Start};
use crate::law::EdmLaw;
use crate::reference::{AdvisoryRef, slopes};
use crate::simulate::State;
use crate::{EdmError, EdmParams, gene_bounds};

/// The fitting problem for one run.
#[derive(Debug, Clone)]
pub struct EdmFit<'a> {
    route: &'a Route,
    advisory: &'a Advisory,
    run: &'a Run,
    base: EdmParams,
    bounds: [(f64, f64); 5],
    /// The advisory's segment slopes, computed once for every cost evaluation.
    slopes: Vec<f64>,
}

impl<'a> EdmFit<'a> {
    /// The problem of fitting `run` (driven on `route` with `advisory`), genes bounded by
    /// [`crate::PARAM_TABLE`], every non-calibrated parameter from `base`.
    pub fn new(route: &'a Route, advisory: &'a Advisory, run: &'a Run, base: EdmParams) -> Self {
        Self {
            route,
            advisory,
            run,
            base,
            bounds: gene_bounds(),
            slopes: slopes(advisory),
        }
    }

    /// Narrower gene bounds (each must lie inside the table's range to be useful; genes
    /// outside the table's range still cost `+∞`).
    #[must_use]
    pub fn with_bounds(mut self, bounds: [(f64, f64); 5]) -> Self {
        self.bounds = bounds;
        self
    }

    /// The parameters a genome stands for.
    pub fn params(&self, genome: &[f64]) -> Result<EdmParams, EdmError> {
        EdmParams::from_genome(genome, &self.base)
    }

    /// RMSE between the simulated and the recorded speed for validated parameters, m/s.
    pub fn rmse(&self, params: &EdmParams) -> f64 {
        let c = self.run.channels();
        let start = Start::from(State {
            t_s: c.t_s[0],
            x_m: c.x_m[0],
            v_mps: c.v_mps[0],
        });
        let (mut eng, v0) = Engine::new(
            self.route,
            EdmLaw::new(params),
            AdvisoryRef::with_slopes(self.advisory, &self.slopes),
            None,
            &start,
        );
        let mut sink = SqErr {
            rec: &c.v_mps,
            sum: 0.0,
        };
        eng.run(
            start.state.t_s,
            start.state.x_m,
            v0,
            self.run.dt_s(),
            &mut sink,
        );
        let n = c.v_mps.len().saturating_sub(1).max(1);
        (sink.sum / n as f64).sqrt()
    }
}

/// Accumulates squared speed errors against the recording, without storing the simulation.
struct SqErr<'r> {
    rec: &'r [f64],
    sum: f64,
}

impl Sink for SqErr<'_> {
    #[inline]
    fn sample(&mut self, k: usize, _t: f64, _x: f64, v: f64, _a: f64, _v_ref: f64) -> bool {
        if k > 0 {
            let e = v - self.rec[k];
            self.sum += e * e;
        }
        k + 1 < self.rec.len()
    }
}

impl calibrate::Problem for EdmFit<'_> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    fn cost(&self, genome: &[f64]) -> f64 {
        match self.params(genome) {
            Ok(p) => self.rmse(&p),
            Err(_) => f64::INFINITY,
        }
    }
}

/// The outcome of calibrating the EDM to one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFit {
    /// Run id.
    pub run_id: String,
    /// Driver id.
    pub driver_id: String,
    /// The best parameters found.
    pub params: EdmParams,
    /// Their fit RMSE against the recorded speed, m/s.
    pub rmse_mps: f64,
    /// Generations the GA bred.
    pub generations: usize,
    /// Cost evaluations spent.
    pub evaluations: usize,
    /// Why the GA stopped.
    pub stop: calibrate::StopReason,
}

/// Calibrates the EDM to every run, in parallel (rayon; the caller's pool sets the threads),
/// each against its own displayed advisory rebuilt from its channels with `basis`.
///
/// Run `i` uses the GA seed `calibrate::derive_seed(seed, i)`, so results do not depend on the
/// thread count. A run whose advisory cannot be rebuilt, or whose GA fails, gives its error in
/// its slot; the others still finish. [`calibrate_pairs`] takes the advisories as given.
pub fn calibrate_runs(
    route: &Route,
    runs: &[Run],
    basis: traces::AdvisoryBasis,
    base: &EdmParams,
    ga: &calibrate::GaConfig,
    seed: u64,
    observer: &mut (impl calibrate::ManyObserver + Send),
) -> Vec<Result<RunFit, EdmError>> {
    let advisories: Vec<Result<Advisory, EdmError>> = runs
        .iter()
        .map(|r| crate::advisory_from_run(r, basis))
        .collect();
    // Pairs only for runs with an advisory; `slot[k]` maps pair k back to its run.
    let mut slot = Vec::with_capacity(runs.len());
    let mut pairs = Vec::with_capacity(runs.len());
    for (i, (run, adv)) in runs.iter().zip(&advisories).enumerate() {
        if let Ok(adv) = adv {
            slot.push(i);
            pairs.push((run, adv));
        }
    }
    let mut remap = RemapObserver {
        inner: observer,
        slot: &slot,
    };
    let mut solved = calibrate_pairs(route, &pairs, base, ga, seed, &mut remap).into_iter();
    // Pairs were made in run order for exactly the runs with an advisory; the GA seeds follow
    // the pair index, which equals the run index whenever every advisory could be rebuilt.
    advisories
        .iter()
        .map(|adv| {
            adv.as_ref().map_err(Clone::clone)?;
            solved.next().expect("one fit per pair")
        })
        .collect()
}

/// Calibrates the EDM to every `(run, advisory)` pair, in parallel, each against the advisory
/// it was shown (for example the study's own profile, carried with the run).
///
/// Pair `i` uses the GA seed `calibrate::derive_seed(seed, i)`; the observer sees pair indices.
/// A pair whose GA fails gives its error in its slot; the others still finish.
pub fn calibrate_pairs(
    route: &Route,
    pairs: &[(&Run, &Advisory)],
    base: &EdmParams,
    ga: &calibrate::GaConfig,
    seed: u64,
    observer: &mut (impl calibrate::ManyObserver + Send),
) -> Vec<Result<RunFit, EdmError>> {
    let problems: Vec<EdmFit<'_>> = pairs
        .iter()
        .map(|(run, adv)| EdmFit::new(route, adv, run, *base))
        .collect();
    let solutions = calibrate::minimize_many(&problems, ga, seed, observer);
    solutions
        .into_iter()
        .zip(&problems)
        .zip(pairs)
        .map(|((sol, problem), (run, _))| {
            let s = sol?;
            Ok(RunFit {
                run_id: run.run_id().to_owned(),
                driver_id: run.driver_id().to_owned(),
                params: problem.params(&s.genome)?,
                rmse_mps: s.cost,
                generations: s.generations,
                evaluations: s.evaluations,
                stop: s.stop,
            })
        })
        .collect()
}

/// Reports problem indices as run indices.
struct RemapObserver<'o, O> {
    inner: &'o mut O,
    slot: &'o [usize],
}

impl<O: calibrate::ManyObserver> calibrate::ManyObserver for RemapObserver<'_, O> {
    fn on_generation(&mut self, problem: usize, stats: &calibrate::GenerationStats) {
        self.inner.on_generation(self.slot[problem], stats);
    }

    fn on_finish(
        &mut self,
        problem: usize,
        result: &Result<calibrate::Solution, calibrate::CalibrateError>,
    ) {
        self.inner.on_finish(self.slot[problem], result);
    }
}

/// The GA budget used to calibrate the EDM to a run unless told otherwise: population 40,
/// up to 80 generations, stopping after 20 without a 10⁻⁶ relative gain, the ten named
/// calibrations' genomes injected into generation 0. Each run is evaluated sequentially
/// (`parallel: false`): runs are spread over the threads instead.
pub fn default_ga() -> calibrate::GaConfigRaw {
    calibrate::GaConfigRaw {
        population: 40,
        generations: 80,
        stall_generations: Some(20),
        parallel: false,
        initial: crate::calibrations()
            .iter()
            .map(|c| c.params.to_genome().to_vec())
            .collect(),
        ..calibrate::GaConfigRaw::default()
    }
}
