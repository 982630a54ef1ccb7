//! `cargo xtask calibrate`: fit the EDM to every run of a trace file with the genetic algorithm.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use dataset::ReadOptions;
use edm::{EdmParams, RunFit};
use traces::{Advisory, AdvisoryBasis, Route, Run};

use crate::progress::CalibrationProgress;

/// How the displayed advisory is rebuilt from a run's `v_ref_mps` channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Basis {
    /// Advised speed over position (the toolkit's own advisories).
    Position,
    /// Advised speed over time.
    Time,
}

impl From<Basis> for AdvisoryBasis {
    fn from(b: Basis) -> Self {
        match b {
            Basis::Position => Self::Position,
            Basis::Time => Self::Time,
        }
    }
}

/// Arguments of `calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Trace file with the runs to fit (.parquet or .csv), or a directory of them (read in
    /// name order; file f of the list is fitted with GA seed `--seed` + f).
    #[arg(long)]
    data: PathBuf,
    /// Fit only shard K of N of the files (contiguous blocks; docs/scale.md), writing the part
    /// file `NAME.part-K-of-N.EXT` of `--out`; `merge` joins the parts.
    #[arg(long, value_parser = crate::shard::parse)]
    shard: Option<crate::shard::Shard>,
    /// Route file the runs were driven on.
    #[arg(long)]
    route: PathBuf,
    /// Output table, one row per run (.csv or .parquet).
    #[arg(long)]
    out: PathBuf,
    /// Seed of the genetic algorithm.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Population size, 10–100000 (at least the 10 named calibrations that seed generation 0;
    /// default: edm's default budget, 50; the reproduction's reference budget is 40). With
    /// --generations, at most 10^7 evaluations per run.
    #[arg(long, value_parser = population)]
    population: Option<usize>,
    /// Most generations, 1–100000 (default: edm's default budget, 32; the reproduction's
    /// reference budget is 80).
    #[arg(long, value_parser = crate::cmd_ranges::count::<1, 100_000>)]
    generations: Option<usize>,
    /// Stop a run's fit after this many generations without a 10⁻⁶ relative gain, 0–100000
    /// (0: never; default: edm's default budget, 20).
    #[arg(long, value_parser = crate::cmd_ranges::count::<0, 100_000>)]
    stall_generations: Option<usize>,
    /// How the advisory is rebuilt from each run.
    #[arg(long, value_enum, default_value_t = Basis::Position)]
    basis: Basis,
    /// Parameter file for the parameters that are not calibrated (default: `moderate`).
    #[arg(long)]
    base: Option<PathBuf>,
    /// What every run is fitted against: its displayed advisory, or the route's speed limit.
    #[arg(long, value_enum, default_value_t = crate::cmd_profile::Reference::Advisory)]
    reference: crate::cmd_profile::Reference,
    /// Optimiser: the paper's GA, or CMA-ES on the GA's evaluation budget (population ×
    /// (generations + 1)) from the same initial genomes, for comparison
    #[arg(long, value_enum, default_value_t = OptimizerArg::Ga)]
    optimizer: OptimizerArg,
    /// Lane arithmetic of the optimiser's costs: the laws in f32 with each run's best genome
    /// re-scored in f64 (the default, edm::CALIBRATION_PRECISION), or f64 throughout (bit for
    /// bit the scalar engine's); docs/calibrate.md.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    precision: PrecisionArg,
    /// The GA's early abort: stop a genome's evaluation once its fit RMSE must exceed the
    /// previous generation's cost at rank population − 1 − A (0: its worst). Exact: the fits
    /// are the same; docs/calibrate.md measures whether it saves time. Off by default.
    #[arg(long, value_name = "A", value_parser = crate::cmd_ranges::count::<0, 100_000>)]
    early_abort: Option<usize>,
}

/// `--precision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionArg {
    /// Every lane in f64.
    F64,
    /// The laws in f32, the state in f64; the reported fit re-scored in f64 (the default).
    F32,
}

impl From<PrecisionArg> for pipeline::plan::GaPrecision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F64 => Self::F64,
            PrecisionArg::F32 => Self::F32,
        }
    }
}

impl From<PrecisionArg> for edm::Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F64 => Self::F64,
            PrecisionArg::F32 => Self::F32,
        }
    }
}

/// `--optimizer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OptimizerArg {
    /// The genetic algorithm (the paper's; the default).
    Ga,
    /// CMA-ES with its default population, on the GA's evaluation budget.
    CmaEs,
}

/// Largest `--population`: beyond it a generation's bookkeeping and a run's fit take longer
/// than a calibration is worth, long before memory runs out.
const MAX_POPULATION: usize = 100_000;

/// Most genome evaluations per run, population × (generations + 1): 10^7 whole-run simulations
/// are hours of CPU per run already.
const MAX_EVALUATIONS: usize = pipeline::plan::MAX_GA_EVALUATIONS;

/// Bytes one genome of the population holds while a run is fitted: parents, offspring and
/// the evaluated batch (3 × genes `f64`), its costs and flags, and its lockstep engine's state
/// (about 512 bytes). Runs are fitted in parallel, one population per thread.
fn genome_bytes() -> f64 {
    (3 * edm::GENES.len() + 4) as f64 * 8.0 + 512.0
}

/// `--population`: a whole number in [named calibrations, [`MAX_POPULATION`]]; a larger one is
/// refused with the memory it would take.
pub(crate) fn population(s: &str) -> Result<usize, String> {
    let lo = edm::calibrations().len();
    let v = crate::cmd_ranges::count::<0, { usize::MAX }>(s)?;
    if v < lo {
        return Err(format!(
            "{v} is out of range: must be ≥ {lo} (the named calibrations seed generation 0)"
        ));
    }
    if v > MAX_POPULATION {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let bytes = v as f64 * genome_bytes() * threads as f64;
        return Err(format!(
            "{v} is out of range: must be ≤ {MAX_POPULATION} (it would hold ≈ {} of genomes on \
             {threads} threads, and evaluate {v} whole-run simulations per generation)",
            crate::cmd_ranges::human_bytes(bytes)
        ));
    }
    Ok(v)
}

/// Runs `calibrate`.
pub fn run(a: &CalibrateArgs) -> anyhow::Result<()> {
    let defaults = edm::default_ga();
    let pop = a.population.unwrap_or(defaults.population);
    let gens = a.generations.unwrap_or(defaults.generations);
    let evaluations = pop.saturating_mul(gens.saturating_add(1));
    if evaluations > MAX_EVALUATIONS {
        anyhow::bail!(
            "--population {pop} with --generations {gens} is {evaluations} evaluations per run; \
             at most {MAX_EVALUATIONS}"
        );
    }
    if a.optimizer == OptimizerArg::CmaEs && a.stall_generations.is_some() {
        anyhow::bail!(
            "--stall-generations is the GA's stall rule; CMA-ES spends its whole budget \
             (population × (generations + 1) evaluations)"
        );
    }
    if let Some(e) = a.early_abort {
        if a.optimizer == OptimizerArg::CmaEs {
            anyhow::bail!("--early-abort is the GA's; CMA-ES evaluates every genome in full");
        }
        if e >= pop {
            anyhow::bail!("--early-abort {e} must be below the population, {pop}");
        }
    }
    let route = dataset::read_route(&a.route)?;
    let base = match &a.base {
        Some(p) => crate::cmd_edm::read_params(p)?,
        None => edm::calibration("moderate")?.params,
    };
    let mut ga = edm::default_ga();
    if let Some(p) = a.population {
        ga.population = p;
    }
    if let Some(g) = a.generations {
        ga.generations = g;
    }
    if let Some(s) = a.stall_generations {
        ga.stall_generations = (s > 0).then_some(s);
    }
    ga.early_abort = a.early_abort;
    let fitter = Fitter::new(a, &route, &base, &ga)?;
    let files = crate::shard::dataset_files(std::slice::from_ref(&a.data))?;
    let started = std::time::Instant::now();
    let mut fits = Vec::new();
    for (f, file) in crate::shard::select(a.shard, &files) {
        fitter.file(&file, a.seed.wrapping_add(f as u64), &mut fits)?;
    }
    let secs = started.elapsed().as_secs_f64();
    let out = crate::shard::output(a.shard, &a.out);
    write_fits(&out, &fits)?;
    println!(
        "{}: {} runs calibrated in {:.1} s (population {}, at most {} generations)",
        out.display(),
        fits.len(),
        secs,
        ga.population,
        ga.generations
    );
    print!("{}", summary(&fits));
    if a.early_abort.is_some() {
        let total = |f: fn(&RunFit) -> usize| fits.iter().map(f).sum::<usize>();
        println!(
            "early abort: {} of {} evaluations ended above their generation's bound (at most that \
             many cut short), {} more did and were run again in full",
            total(|f| f.aborted),
            total(|f| f.evaluations),
            total(|f| f.reevaluated)
        );
    }
    Ok(())
}

/// Runs fitted at once: enough to keep every thread busy to the end of a chunk (each is
/// fitted largest first, and at least 32 leave little for a straggler), few enough that
/// memory stays a few runs (the file is read run by run; docs/scale.md).
fn chunk_runs() -> usize {
    (4 * std::thread::available_parallelism().map_or(1, |n| n.get())).max(32)
}

/// How every run is fitted: the optimiser, and what it is fitted against.
struct Fitter<'a> {
    route: &'a Route,
    base: &'a EdmParams,
    optimizer: calibrate::Optimizer,
    /// Generations per run, for the progress display.
    generations: usize,
    /// `None`: each run against its own advisory, rebuilt with `basis`.
    limit: Option<Advisory>,
    basis: AdvisoryBasis,
    precision: edm::Precision,
}

impl<'a> Fitter<'a> {
    fn new(
        a: &CalibrateArgs,
        route: &'a Route,
        base: &'a EdmParams,
        ga: &calibrate::GaConfigRaw,
    ) -> anyhow::Result<Self> {
        let (optimizer, generations) = if a.optimizer == OptimizerArg::CmaEs {
            // CMA-ES on the GA's budget and initial genomes.
            let budget = ga.population * (ga.generations + 1);
            let cma = calibrate::CmaesConfigRaw {
                max_evaluations: budget,
                stall_generations: None,
                initial: ga.initial.clone(),
                ..calibrate::CmaesConfigRaw::default()
            }
            .check()?;
            let generations = budget / cma.population_for(edm::GENES.len());
            (calibrate::Optimizer::Cmaes(cma), generations)
        } else {
            let ga = ga.check()?;
            let generations = ga.generations();
            (calibrate::Optimizer::Ga(ga), generations)
        };
        let limit = match a.reference {
            crate::cmd_profile::Reference::Advisory => None,
            crate::cmd_profile::Reference::Limit => Some(edm::advisory_from_speed_limit(route)?),
        };
        Ok(Self {
            route,
            base,
            optimizer,
            generations,
            limit,
            basis: a.basis.into(),
            precision: a.precision.into(),
        })
    }

    /// Fits every run of `file`, read run by run and fitted [`chunk_runs`] at a time; run `j`
    /// of the file gets the GA seed `calibrate::derive_seed(seed, j)` as if all were fitted
    /// together. Any run that fails is an error naming it.
    fn file(&self, file: &Path, seed: u64, fits: &mut Vec<RunFit>) -> anyhow::Result<()> {
        let opts = ReadOptions {
            route: Some(self.route),
            ..ReadOptions::default()
        };
        let mut stream = dataset::RunStream::open(file, &opts)?;
        let mut first = 0;
        loop {
            let mut runs: Vec<Run> = Vec::with_capacity(chunk_runs());
            for c in stream.by_ref() {
                runs.push(c?.result?);
                if runs.len() == chunk_runs() {
                    break;
                }
            }
            if runs.is_empty() {
                return Ok(());
            }
            let advisories: Vec<Advisory> = match &self.limit {
                Some(limit) => vec![limit.clone(); runs.len()],
                None => runs
                    .iter()
                    .map(|r| {
                        edm::advisory_from_run(r, self.basis).with_context(|| {
                            format!("rebuilding the advisory of run {}", r.run_id())
                        })
                    })
                    .collect::<anyhow::Result<_>>()?,
            };
            let pairs: Vec<_> = runs.iter().zip(&advisories).collect();
            let mut progress = CalibrationProgress::new(runs.len(), self.generations);
            let done = edm::calibrate_pairs_from(
                self.route,
                &pairs,
                self.base,
                &self.optimizer,
                seed,
                first,
                self.precision,
                &mut progress,
            );
            progress.finish();
            for (f, r) in done.into_iter().zip(&runs) {
                fits.push(f.with_context(|| format!("calibrating run {}", r.run_id()))?);
            }
            first += runs.len();
        }
    }
}

/// Writes one row per run: ids, every calibrated parameter, fit RMSE, GA effort.
pub fn write_fits(path: &Path, fits: &[RunFit]) -> anyhow::Result<()> {
    let table = pipeline::calibration::RunFits::from_fits(fits.to_vec())?.table();
    dataset::write_table(path, &table)?;
    Ok(())
}

/// Mean, standard deviation and range of each parameter and of the fit RMSE.
pub fn summary(fits: &[RunFit]) -> String {
    let mut s = format!(
        "{:<8} {:>9} {:>9} {:>9} {:>9}\n",
        "", "mean", "std", "min", "max"
    );
    let mut row = |name: &str, v: Vec<f64>| {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        s += &format!("{name:<8} {mean:>9.3} {std:>9.3} {lo:>9.3} {hi:>9.3}\n");
    };
    for (g, name) in edm::GENES.iter().enumerate() {
        row(name, fits.iter().map(|f| f.params.to_genome()[g]).collect());
    }
    row("rmse_mps", fits.iter().map(|f| f.rmse_mps).collect());
    s
}
