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
    /// The lockstep evaluator's lane arithmetic.
    precision: crate::Precision,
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
            precision: crate::Precision::default(),
        }
    }

    /// The lane arithmetic of [`EdmFit::rmse_many`] and of the GA's costs
    /// ([`crate::Precision::F64`] unless set).
    #[must_use]
    pub fn with_precision(mut self, precision: crate::Precision) -> Self {
        self.precision = precision;
        self
    }

    /// The lane arithmetic in use.
    pub fn precision(&self) -> crate::Precision {
        self.precision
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

/// Accumulates squared speed errors against the recording, without storing the simulation
/// (also each lane's sink in [`crate::lockstep`]).
pub(crate) struct SqErr<'r> {
    pub(crate) rec: &'r [f64],
    pub(crate) sum: f64,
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

impl EdmFit<'_> {
    /// The fit RMSE of many parameter sets at once, m/s, by the lockstep evaluator: lanes of
    /// [`EdmFit::LANES`] parameter sets advance together, free-road steps as SIMD arithmetic.
    ///
    /// Each value depends on its own parameters only (not on the others in the call). With
    /// [`crate::Precision::F64`] (the default) it equals the scalar engine's with every power
    /// taken as `exp(δ·ln r)` (see `docs/edm.md`); against [`EdmFit::rmse`], which takes exact
    /// integer powers and `f64::powf`, it differs by that rounding only. With
    /// [`crate::Precision::F32`] the kernel's laws are evaluated in `f32` (see
    /// [`crate::Precision`]).
    ///
    /// # Panics
    /// If `out` and `params` differ in length.
    pub fn rmse_many(&self, params: &[EdmParams], out: &mut [f64]) {
        self.rmse_many_bounded(params, f64::INFINITY, out);
    }

    /// [`EdmFit::rmse_many`], except that a parameter set whose RMSE is certain to exceed
    /// `bound` may stop early (the squared errors only grow): its output is then the RMSE of
    /// the samples so far, a lower bound above `bound`. Every output at or below `bound` is
    /// the one [`EdmFit::rmse_many`] gives, bit for bit. The GA's early abort uses it.
    ///
    /// # Panics
    /// If `out` and `params` differ in length.
    pub fn rmse_many_bounded(&self, params: &[EdmParams], bound: f64, out: &mut [f64]) {
        let fit = crate::lockstep::FitRun {
            route: self.route,
            advisory: self.advisory,
            slopes: &self.slopes,
            run: self.run,
        };
        crate::lockstep::rmse_many(&fit, params, self.precision, bound, out);
    }

    /// Parameter sets the lockstep evaluator advances together.
    pub const LANES: usize = crate::lockstep::LANES;
}

impl calibrate::Problem for EdmFit<'_> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    /// The run's samples: an evaluation simulates every one of them.
    fn work(&self) -> f64 {
        self.run.len() as f64
    }

    /// [`EdmFit::rmse_many`] of one genome (`+∞` for an invalid one), so that a cost does not
    /// depend on whether it was evaluated alone or in a batch.
    fn cost(&self, genome: &[f64]) -> f64 {
        let mut out = [f64::INFINITY];
        if let Ok(p) = self.params(genome) {
            self.rmse_many(&[p], &mut out);
        }
        out[0]
    }

    fn cost_batch(&self, genomes: &[f64], costs: &mut [f64]) {
        self.cost_batch_bounded(genomes, f64::INFINITY, costs);
    }

    /// [`EdmFit::rmse_many_bounded`] of the valid genomes (`+∞` for the others).
    fn cost_batch_bounded(&self, genomes: &[f64], bound: f64, costs: &mut [f64]) {
        let dim = self.bounds.len();
        let mut params = Vec::with_capacity(costs.len());
        let mut slots = Vec::with_capacity(costs.len());
        for (i, g) in genomes.chunks_exact(dim).enumerate() {
            costs[i] = f64::INFINITY;
            if let Ok(p) = self.params(g) {
                params.push(p);
                slots.push(i);
            }
        }
        let mut out = vec![f64::INFINITY; params.len()];
        self.rmse_many_bounded(&params, bound, &mut out);
        for (&i, c) in slots.iter().zip(out) {
            costs[i] = c;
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
    /// Of those, the ones the GA's early abort left above their generation's bound for good
    /// (at most that many were cut short), and the ones it then ran again in full (both 0
    /// without early abort; [`calibrate::Solution::aborted`]).
    pub aborted: usize,
    /// See [`RunFit::aborted`].
    pub reevaluated: usize,
    /// Why the GA stopped.
    pub stop: calibrate::StopReason,
}

/// Calibrates the EDM to every run, in parallel (rayon; the caller's pool sets the threads),
/// each against its own displayed advisory rebuilt from its channels with `basis`.
///
/// Run `i` uses the GA seed `calibrate::derive_seed(seed, i)`, so results do not depend on the
/// thread count. A run whose advisory cannot be rebuilt, or whose GA fails, gives its error in
/// its slot; the others still finish. [`calibrate_pairs`] takes the advisories as given. The
/// GA's costs use [`CALIBRATION_PRECISION`] lanes (`f32`); each fit's RMSE is the `f64` cost.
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
/// A pair whose GA fails gives its error in its slot; the others still finish. The GA's costs
/// use [`CALIBRATION_PRECISION`] lanes (`f32`); each fit's RMSE is the `f64` cost
/// ([`calibrate_pairs_from`] takes the precision as an argument).
pub fn calibrate_pairs(
    route: &Route,
    pairs: &[(&Run, &Advisory)],
    base: &EdmParams,
    ga: &calibrate::GaConfig,
    seed: u64,
    observer: &mut (impl calibrate::ManyObserver + Send),
) -> Vec<Result<RunFit, EdmError>> {
    let optimizer = calibrate::Optimizer::Ga(ga.clone());
    calibrate_pairs_with(route, pairs, base, &optimizer, seed, observer)
}

/// The lane arithmetic of the optimiser's costs in [`calibrate_runs`], [`calibrate_pairs`] and
/// [`calibrate_pairs_with`]: the laws in `f32` ([`crate::Precision::F32`]), each run's best
/// genome re-scored in `f64`, so a reported RMSE is always the `f64` cost of the reported
/// parameters. [`calibrate_pairs_from`] takes the precision as an argument.
pub const CALIBRATION_PRECISION: crate::Precision = crate::Precision::F32;

/// [`calibrate_pairs`] with any optimiser of `calibrate` (CMA-ES, say); the same seeds.
pub fn calibrate_pairs_with(
    route: &Route,
    pairs: &[(&Run, &Advisory)],
    base: &EdmParams,
    optimizer: &calibrate::Optimizer,
    seed: u64,
    observer: &mut (impl calibrate::ManyObserver + Send),
) -> Vec<Result<RunFit, EdmError>> {
    calibrate_pairs_from(
        route,
        pairs,
        base,
        optimizer,
        seed,
        0,
        CALIBRATION_PRECISION,
        observer,
    )
}

/// [`calibrate_pairs_with`] for pairs `first..` of a longer list given in batches (runs read
/// from a file as it goes): pair `i` here uses the GA seed `calibrate::derive_seed(seed,
/// first + i)`, so the batches together give the fits of the whole list.
///
/// `precision` is the lane arithmetic of the optimiser's costs. With
/// [`crate::Precision::F32`] the best genome of each run is re-scored in `f64`, so
/// [`RunFit::rmse_mps`] is always the `f64` cost of the parameters reported.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_pairs_from(
    route: &Route,
    pairs: &[(&Run, &Advisory)],
    base: &EdmParams,
    optimizer: &calibrate::Optimizer,
    seed: u64,
    first: usize,
    precision: crate::Precision,
    observer: &mut (impl calibrate::ManyObserver + Send),
) -> Vec<Result<RunFit, EdmError>> {
    let problems: Vec<EdmFit<'_>> = pairs
        .iter()
        .map(|(run, adv)| EdmFit::new(route, adv, run, *base).with_precision(precision))
        .collect();
    let solutions = calibrate::minimize_many_from(&problems, optimizer, seed, first, observer);
    solutions
        .into_iter()
        .zip(&problems)
        .zip(pairs)
        .map(|((sol, problem), (run, _))| {
            let s = sol?;
            let rmse_mps = match precision {
                crate::Precision::F64 => s.cost,
                crate::Precision::F32 => {
                    use calibrate::Problem;
                    problem
                        .clone()
                        .with_precision(crate::Precision::F64)
                        .cost(&s.genome)
                }
            };
            Ok(RunFit {
                run_id: run.run_id().to_owned(),
                driver_id: run.driver_id().to_owned(),
                params: problem.params(&s.genome)?,
                rmse_mps,
                generations: s.generations,
                evaluations: s.evaluations,
                aborted: s.aborted,
                reevaluated: s.reevaluated,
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

/// The GA budget used to calibrate the EDM to a run unless told otherwise: population 50, up
/// to 32 generations, stopping after 20 without a 10⁻⁶ relative gain, the ten named
/// calibrations' genomes injected into generation 0; with [`CALIBRATION_PRECISION`] lanes. Each
/// run is evaluated sequentially (`parallel: false`): runs are spread over the threads instead.
///
/// On the 71-run virtual study and a second one (five GA seeds in all, `docs/calibrate.md`,
/// "Measured, fifth round") it spends 54 % of the evaluations of [`reference_ga`] for a mean
/// fit RMSE within 0.7 % of it and gene distributions a two-sample KS test does not tell apart
/// at the 5 % level; 48 offspring a generation fill three vectors of sixteen `f32` lanes
/// exactly.
pub fn default_ga() -> calibrate::GaConfigRaw {
    calibrate::GaConfigRaw {
        population: 50,
        generations: 32,
        ..reference_ga()
    }
}

/// The budget the reproduction's reference plans calibrate with, in [`crate::Precision::F64`]
/// lanes: the one `fixtures/reproduce/expected-*.json` and the EDM figures of the docs were
/// measured with, kept so that they can be measured again. Population 40, up to 80
/// generations, stopping after 20 without a 10⁻⁶ relative gain, the ten named calibrations'
/// genomes injected into generation 0; runs evaluated sequentially (`parallel: false`).
pub fn reference_ga() -> calibrate::GaConfigRaw {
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

/// Length of the ramp that stands for each step of the posted limit in
/// [`advisory_from_speed_limit`], m. An [`Advisory`] is piecewise linear with strictly
/// increasing knots, so a step needs a ramp; 1 cm is far below one sample's travel.
pub const LIMIT_STEP_RAMP_M: f64 = 0.01;

/// The route's posted speed limits as a position advisory: each zone's limit from its start to
/// [`LIMIT_STEP_RAMP_M`] before its end, then a ramp to the next zone's limit at the boundary,
/// and the last zone's limit to the route's end.
///
/// This is the reference the paper calibrates the EDM against (its advisory is swapped in only
/// for prediction). Zones shorter than the ramp keep only their start knot.
pub fn advisory_from_speed_limit(route: &Route) -> Result<Advisory, EdmError> {
    let zones = route.zones();
    let (mut knots, mut speeds) = (Vec::new(), Vec::new());
    for (i, z) in zones.iter().enumerate() {
        knots.push(z.start_m);
        speeds.push(z.limit_mps);
        let last = i + 1 == zones.len();
        // The last zone is held to the route's end; the others ramp just before it.
        let end = if last {
            z.end_m
        } else {
            z.end_m - LIMIT_STEP_RAMP_M
        };
        if end > z.start_m {
            knots.push(end);
            speeds.push(z.limit_mps);
        }
    }
    Ok(Advisory::new(
        traces::AdvisoryBasis::Position,
        knots,
        speeds,
    )?)
}

/// One point of a cost profile: a gene's value and the fit cost there, m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePoint {
    /// The profiled gene's value.
    pub value: f64,
    /// The cost at that value with every other gene held (`+∞` outside the parameter table).
    pub rmse_mps: f64,
}

/// `points` evenly spaced values over `[lo, hi]`, both ends included (one point: `lo`).
pub fn gene_grid((lo, hi): (f64, f64), points: usize) -> Vec<f64> {
    match points {
        0 => Vec::new(),
        1 => vec![lo],
        // Ends set exactly, so the bounds themselves are always on the grid.
        n => (0..n)
            .map(|i| {
                if i + 1 == n {
                    hi
                } else {
                    lo + (hi - lo) * i as f64 / (n - 1) as f64
                }
            })
            .collect(),
    }
}

fn check_gene(gene: usize) -> Result<(), EdmError> {
    if gene < crate::GENES.len() {
        Ok(())
    } else {
        Err(EdmError::Option {
            field: "gene",
            value: gene as f64,
            reason: "no such gene (0 = a … 4 = c1, the order of GENES)",
        })
    }
}

/// A one-gene slice through `cost`: gene `gene` (index into [`crate::GENES`]) set to each of
/// `values`, every other parameter as in `at` (normally the calibrated parameters).
///
/// A flat profile means the data do not pin that gene down given the others.
fn profile_with(
    at: &EdmParams,
    gene: usize,
    values: &[f64],
    cost: impl Fn(&EdmParams) -> f64,
) -> Result<Vec<ProfilePoint>, EdmError> {
    check_gene(gene)?;
    let mut genome = at.to_genome();
    Ok(values
        .iter()
        .map(|&value| {
            genome[gene] = value;
            let rmse_mps = EdmParams::from_genome(&genome, at).map_or(f64::INFINITY, |p| cost(&p));
            ProfilePoint { value, rmse_mps }
        })
        .collect())
}

/// The fit cost [`EdmFit::rmse`] (speed error by time) along gene `gene` at `values`, every
/// other parameter as in `at`. Errors only for a gene index outside [`crate::GENES`].
pub fn cost_profile(
    fit: &EdmFit<'_>,
    at: &EdmParams,
    gene: usize,
    values: &[f64],
) -> Result<Vec<ProfilePoint>, EdmError> {
    profile_with(at, gene, values, |p| fit.rmse(p))
}

/// As [`cost_profile`], with the speed error by position, [`position_rmse`].
pub fn position_cost_profile(
    fit: &EdmFit<'_>,
    at: &EdmParams,
    gene: usize,
    values: &[f64],
) -> Result<Vec<ProfilePoint>, EdmError> {
    profile_with(at, gene, values, |p| position_rmse(fit, p))
}

/// Records the simulated `(x, v)` where the position advances, until the recording's end.
struct Track {
    x: Vec<f64>,
    v: Vec<f64>,
    x_end: f64,
    max_steps: usize,
}

impl Sink for Track {
    fn sample(&mut self, k: usize, _t: f64, x: f64, v: f64, _a: f64, _v_ref: f64) -> bool {
        // Keep the first sample at each position: rest is one point in the distance domain.
        if self.x.last().is_none_or(|&last| x > last) {
            self.x.push(x);
            self.v.push(v);
        }
        x < self.x_end && k < self.max_steps
    }
}

/// RMSE between simulated and recorded speed compared at the same *position* rather than the
/// same time, m/s: the EDM is simulated as for [`EdmFit::rmse`] (same start, step, advisory and
/// route) until it passes the recording's last position, and each recorded sample after the
/// first at a new position is compared with the simulated speed interpolated there.
///
/// Unlike the time objective, this one does not charge a model for running early or late, only
/// for the speed it has where it is. A simulation that stalls before the recording's end (at
/// most 4× the recording's samples are simulated) is compared with its last speed beyond.
pub fn position_rmse(fit: &EdmFit<'_>, params: &EdmParams) -> f64 {
    let c = fit.run.channels();
    let n = c.v_mps.len();
    let x_end = c.x_m[n - 1];
    let start = Start::from(State {
        t_s: c.t_s[0],
        x_m: c.x_m[0],
        v_mps: c.v_mps[0],
    });
    let (mut eng, v0) = Engine::new(
        fit.route,
        EdmLaw::new(params),
        AdvisoryRef::with_slopes(fit.advisory, &fit.slopes),
        None,
        &start,
    );
    let mut track = Track {
        x: Vec::with_capacity(n),
        v: Vec::with_capacity(n),
        x_end,
        max_steps: 4 * n,
    };
    eng.run(
        start.state.t_s,
        start.state.x_m,
        v0,
        fit.run.dt_s(),
        &mut track,
    );
    let (xs, vs) = (&track.x, &track.v);
    let (mut sum, mut count) = (0.0, 0usize);
    let mut last_x = c.x_m[0];
    for k in 1..n {
        let x = c.x_m[k];
        if x <= last_x {
            continue;
        }
        last_x = x;
        let j = xs.partition_point(|&s| s <= x);
        let v_sim = if j == 0 {
            vs[0]
        } else if j == xs.len() {
            vs[j - 1]
        } else {
            let (x0, x1) = (xs[j - 1], xs[j]);
            vs[j - 1] + (vs[j] - vs[j - 1]) * (x - x0) / (x1 - x0)
        };
        let e = v_sim - c.v_mps[k];
        sum += e * e;
        count += 1;
    }
    (sum / count.max(1) as f64).sqrt()
}

/// [`EdmFit`] with the speed error by position ([`position_rmse`]) as its cost: the same
/// bounds, genes and `+∞` for invalid genomes.
#[derive(Debug, Clone)]
pub struct EdmFitByPosition<'a>(pub EdmFit<'a>);

impl calibrate::Problem for EdmFitByPosition<'_> {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.0.bounds
    }

    fn cost(&self, genome: &[f64]) -> f64 {
        match self.0.params(genome) {
            Ok(p) => position_rmse(&self.0, &p),
            Err(_) => f64::INFINITY,
        }
    }
}
