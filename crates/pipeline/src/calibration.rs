//! Stage 3, calibration: the EDM fitted to every run by the genetic algorithm, twice: with the
//! route's speed limit as its reference (the paper's reading: the calibrated model is shown
//! the advisory only to predict) and against the advisory the run carries. Same GA budget and
//! seed for both.

use std::collections::BTreeMap;

use dataset::TableColumn;
use edm::RunFit;
use serde::{Deserialize, Serialize};

use crate::data::StudyData;
use crate::progress::{Progress, Stage};
use crate::{PipelineError, Plan, Result};

/// What the EDM is fitted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitReference {
    /// The route's speed limit over position (the paper's calibration).
    SpeedLimit,
    /// The advisory the run was driven against.
    Advisory,
}

impl FitReference {
    /// Both, in report order.
    pub const ALL: [FitReference; 2] = [FitReference::SpeedLimit, FitReference::Advisory];

    /// Lower-case name, as in `calibration.csv`.
    pub fn name(self) -> &'static str {
        match self {
            FitReference::SpeedLimit => "speed_limit",
            FitReference::Advisory => "advisory",
        }
    }
}

/// The output of the calibration stage: every run fitted against each reference.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Fitted with the speed limit as the reference.
    pub speed_limit: RunFits,
    /// Fitted against the run's advisory.
    pub advisory: RunFits,
}

impl Calibration {
    /// The fits against `reference`.
    pub fn fits(&self, reference: FitReference) -> &RunFits {
        match reference {
            FitReference::SpeedLimit => &self.speed_limit,
            FitReference::Advisory => &self.advisory,
        }
    }

    /// Both summaries, as they appear in the results.
    pub fn summary(&self) -> CalibrationResults {
        CalibrationResults {
            speed_limit: self.speed_limit.summary(),
            advisory: self.advisory.summary(),
        }
    }

    /// `calibration.csv`: one row per run and reference (column `reference`), ids, every
    /// calibrated parameter, fit RMSE and the GA's effort.
    pub fn table(&self) -> Vec<(&'static str, TableColumn)> {
        let mut reference = Vec::new();
        let mut fits = Vec::new();
        for r in FitReference::ALL {
            for f in self.fits(r).all() {
                reference.push(r.name().to_owned());
                fits.push(f.clone());
            }
        }
        let mut cols = vec![("reference", TableColumn::Text(reference))];
        cols.extend(fits_table(&fits));
        cols
    }
}

/// The calibration as it appears in the results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResults {
    /// Fitted with the speed limit as the reference.
    pub speed_limit: CalibrationSummary,
    /// Fitted against the run's advisory.
    pub advisory: CalibrationSummary,
}

/// One fit per run, in the data stage's order, found by run id.
#[derive(Debug, Clone)]
pub struct RunFits {
    fits: Vec<RunFit>,
    index: BTreeMap<String, usize>,
}

impl RunFits {
    /// Every fit, in the data stage's run order.
    pub fn all(&self) -> &[RunFit] {
        &self.fits
    }

    /// The fit of run `id`.
    pub fn of(&self, id: &str) -> Option<&RunFit> {
        self.index.get(id).map(|&i| &self.fits[i])
    }

    /// Statistics of every calibrated gene and of the fit RMSE, and each run's genes.
    pub fn summary(&self) -> CalibrationSummary {
        let mut columns: Vec<(String, Vec<f64>)> = edm::GENES
            .iter()
            .enumerate()
            .map(|(g, name)| {
                (
                    (*name).to_owned(),
                    self.fits.iter().map(|f| f.params.to_genome()[g]).collect(),
                )
            })
            .collect();
        columns.push((
            "rmse_mps".to_owned(),
            self.fits.iter().map(|f| f.rmse_mps).collect(),
        ));
        let bounds = edm::gene_bounds();
        CalibrationSummary {
            stats: columns
                .into_iter()
                .enumerate()
                .map(|(g, (name, v))| ColumnStats::of(name, &v, bounds.get(g).copied()))
                .collect(),
            runs: self
                .fits
                .iter()
                .map(|f| RunGenes {
                    run_id: f.run_id.clone(),
                    genes: f.params.to_genome(),
                    rmse_mps: f.rmse_mps,
                })
                .collect(),
        }
    }

    /// One row per run: ids, every calibrated parameter, fit RMSE and the GA's effort.
    pub fn table(&self) -> Vec<(&'static str, TableColumn)> {
        fits_table(&self.fits)
    }

    /// The median of each calibrated gene over the runs `ids`, on `base` (`None` when no id
    /// has a fit).
    pub fn median_params(
        &self,
        ids: &[&str],
        base: &edm::EdmParams,
    ) -> Result<Option<edm::EdmParams>> {
        let genomes: Vec<[f64; 5]> = ids
            .iter()
            .filter_map(|id| self.of(id))
            .map(|f| f.params.to_genome())
            .collect();
        if genomes.is_empty() {
            return Ok(None);
        }
        let median: Vec<f64> = (0..edm::GENES.len())
            .map(|g| {
                let mut v: Vec<f64> = genomes.iter().map(|x| x[g]).collect();
                v.sort_by(f64::total_cmp);
                let n = v.len();
                if n % 2 == 1 {
                    v[n / 2]
                } else {
                    0.5 * (v[n / 2 - 1] + v[n / 2])
                }
            })
            .collect();
        Ok(Some(edm::EdmParams::from_genome(&median, base)?))
    }
}

fn fits_table(f: &[RunFit]) -> Vec<(&'static str, TableColumn)> {
    let mut cols: Vec<(&'static str, TableColumn)> = vec![
        (
            "run_id",
            TableColumn::Text(f.iter().map(|x| x.run_id.clone()).collect()),
        ),
        (
            "driver_id",
            TableColumn::Text(f.iter().map(|x| x.driver_id.clone()).collect()),
        ),
    ];
    for (g, name) in edm::GENES.iter().enumerate() {
        cols.push((
            name,
            TableColumn::Float(f.iter().map(|x| x.params.to_genome()[g]).collect()),
        ));
    }
    cols.push((
        "rmse_mps",
        TableColumn::Float(f.iter().map(|x| x.rmse_mps).collect()),
    ));
    cols.push((
        "generations",
        TableColumn::Int(f.iter().map(|x| x.generations as i64).collect()),
    ));
    cols.push((
        "evaluations",
        TableColumn::Int(f.iter().map(|x| x.evaluations as i64).collect()),
    ));
    cols.push((
        "stop",
        TableColumn::Text(
            f.iter()
                .map(|x| format!("{:?}", x.stop).to_lowercase())
                .collect(),
        ),
    ));
    cols
}

/// Population statistics of one calibrated quantity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ColumnStats {
    /// Gene name (`edm::GENES`) or `rmse_mps`.
    pub name: String,
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Runs whose value sits at the gene's lower bound (`None` for the fit RMSE).
    pub at_lower: Option<usize>,
    /// Runs whose value sits at the gene's upper bound (`None` for the fit RMSE).
    pub at_upper: Option<usize>,
}

/// A value within this fraction of the bounds' span from a bound counts as at the bound.
pub const AT_BOUND: f64 = 1e-6;

impl ColumnStats {
    fn of(name: String, v: &[f64], bounds: Option<(f64, f64)>) -> Self {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let at = |b: f64, span: f64| {
            v.iter()
                .filter(|x| (*x - b).abs() <= AT_BOUND * span)
                .count()
        };
        Self {
            name,
            mean,
            std,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            at_lower: bounds.map(|(lo, hi)| at(lo, hi - lo)),
            at_upper: bounds.map(|(lo, hi)| at(hi, hi - lo)),
        }
    }
}

/// One run's calibrated genes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunGenes {
    /// Run id.
    pub run_id: String,
    /// `[a, b, δ, θ0, C1]` (`edm::GENES` order).
    pub genes: [f64; 5],
    /// Fit RMSE, m/s.
    pub rmse_mps: f64,
}

/// The calibration as it appears in the results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSummary {
    /// Every gene, then `rmse_mps`.
    pub stats: Vec<ColumnStats>,
    /// Per run, in data order.
    pub runs: Vec<RunGenes>,
}

/// Forwards the GA's generations to a [`Progress`] as [`Stage::Calibration`] units: one per
/// generation (plus generation 0) of each run; a run that stops early gives back the rest of
/// its budget, so the units always add up to `runs × (generations + 1)`.
#[derive(Debug)]
pub struct GaProgress<P: Progress> {
    progress: P,
    budget: u64,
    done: Vec<u64>,
}

impl<P: Progress> GaProgress<P> {
    /// Progress of `runs` GA runs of at most `generations` generations each (pass `&mut p` to
    /// keep using `p` afterwards).
    pub fn new(progress: P, runs: usize, generations: usize) -> Self {
        Self {
            progress,
            budget: generations as u64 + 1,
            done: vec![0; runs],
        }
    }

    /// The progress it reports to.
    pub fn progress_mut(&mut self) -> &mut P {
        &mut self.progress
    }
}

impl<P: Progress> calibrate::ManyObserver for GaProgress<P> {
    fn on_generation(&mut self, problem: usize, stats: &calibrate::GenerationStats) {
        if let Some(d) = self.done.get_mut(problem) {
            *d += 1;
            self.progress.advance(
                Stage::Calibration,
                1,
                &format!("best {:.3} m/s", stats.best_cost),
            );
        }
    }

    fn on_finish(
        &mut self,
        problem: usize,
        _result: &Result<calibrate::Solution, calibrate::CalibrateError>,
    ) {
        // A run that stopped early gives back the rest of its budget.
        if let Some(d) = self.done.get_mut(problem) {
            let rest = self.budget.saturating_sub(*d);
            *d = self.budget;
            self.progress.advance(Stage::Calibration, rest, "");
        }
    }
}

/// The progress units the calibration of `runs` runs reports: one per generation, plus
/// generation 0, of every run, for each reference.
pub fn progress_units(plan: &Plan, runs: usize) -> u64 {
    (FitReference::ALL.len() * runs) as u64 * (plan.ga().generations() as u64 + 1)
}

/// Fits every run against its advisory in `pairs`.
fn fit_all(
    plan: &Plan,
    data: &StudyData,
    pairs: &[(&traces::Run, &traces::Advisory)],
    progress: &mut impl Progress,
) -> Result<RunFits> {
    let mut observer = GaProgress::new(&mut *progress, pairs.len(), plan.ga().generations());
    let fits = edm::calibrate_pairs_from(
        &data.route,
        pairs,
        plan.base_params(),
        &calibrate::Optimizer::Ga(plan.ga().clone()),
        plan.seed(),
        0,
        plan.ga_precision(),
        &mut observer,
    );
    let fits = fits
        .into_iter()
        .zip(&data.runs)
        .map(|(f, r)| f.map_err(|e| PipelineError::from(e).in_run(Stage::Calibration, r.id())))
        .collect::<Result<Vec<_>>>()?;
    RunFits::from_fits(fits)
}

/// Runs the calibration stage: every run of `data` fitted with the speed limit as the
/// reference, then against its own advisory. The GA seed of run `i` is
/// `calibrate::derive_seed(plan.seed(), i)` in both, so results do not depend on the thread
/// count. A run that fails is an error naming it.
pub fn run(plan: &Plan, data: &StudyData, progress: &mut impl Progress) -> Result<Calibration> {
    let limit = &data.speed_limit;
    let pairs: Vec<_> = data.runs.iter().map(|r| (&r.run, limit)).collect();
    let speed_limit = fit_all(plan, data, &pairs, progress)?;
    let pairs: Vec<_> = data.runs.iter().map(|r| (&r.run, &r.advisory)).collect();
    let advisory = fit_all(plan, data, &pairs, progress)?;
    Ok(Calibration {
        speed_limit,
        advisory,
    })
}

impl RunFits {
    /// Fits made elsewhere (for example read back from `calibration.csv`), keyed by their
    /// run ids, which must be unique.
    pub fn from_fits(fits: Vec<RunFit>) -> Result<Self> {
        let mut index = BTreeMap::new();
        for (i, f) in fits.iter().enumerate() {
            if index.insert(f.run_id.clone(), i).is_some() {
                return Err(PipelineError::Empty {
                    stage: Stage::Calibration,
                    what: format!("run id {} fitted twice", f.run_id),
                });
            }
        }
        Ok(Self { fits, index })
    }
}
