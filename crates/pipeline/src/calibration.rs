//! Stage 3, calibration: the EDM fitted to every run by the genetic algorithm, against the
//! advisory the run carries, with the plan's GA budget and seed.

use std::collections::BTreeMap;

use dataset::TableColumn;
use edm::RunFit;
use serde::{Deserialize, Serialize};

use crate::data::StudyData;
use crate::progress::{Progress, Stage};
use crate::{PipelineError, Plan, Result};

/// The output of the calibration stage: one fit per run, in the data stage's order.
#[derive(Debug, Clone)]
pub struct Calibration {
    fits: Vec<RunFit>,
    index: BTreeMap<String, usize>,
}

impl Calibration {
    /// Every fit, in the data stage's run order.
    pub fn fits(&self) -> &[RunFit] {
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
        CalibrationSummary {
            stats: columns
                .into_iter()
                .map(|(name, v)| ColumnStats::of(name, &v))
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

    /// One row per run: ids, every calibrated parameter, fit RMSE and the GA's effort, as the
    /// columns of `calibration.csv`.
    pub fn table(&self) -> Vec<(&'static str, TableColumn)> {
        let f = &self.fits;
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
}

impl ColumnStats {
    fn of(name: String, v: &[f64]) -> Self {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        Self {
            name,
            mean,
            std,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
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

/// Forwards the GA's generations to a [`Progress`], one unit per generation of any run.
struct Observer<'p, P: Progress> {
    progress: &'p mut P,
    budget: u64,
    done: Vec<u64>,
}

impl<P: Progress> calibrate::ManyObserver for Observer<'_, P> {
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
/// generation 0, of every run.
pub fn progress_units(plan: &Plan, runs: usize) -> u64 {
    runs as u64 * (plan.ga().generations() as u64 + 1)
}

/// Runs the calibration stage: every run of `data` fitted against its own advisory. The GA
/// seed of run `i` is `calibrate::derive_seed(plan.seed(), i)`, so results do not depend on
/// the thread count. A run that fails is an error naming it.
pub fn run(plan: &Plan, data: &StudyData, progress: &mut impl Progress) -> Result<Calibration> {
    let pairs: Vec<_> = data.runs.iter().map(|r| (&r.run, &r.advisory)).collect();
    let mut observer = Observer {
        progress,
        budget: plan.ga().generations() as u64 + 1,
        done: vec![0; pairs.len()],
    };
    let fits = edm::calibrate_pairs(
        &data.route,
        &pairs,
        plan.base_params(),
        plan.ga(),
        plan.seed(),
        &mut observer,
    );
    let fits = fits
        .into_iter()
        .zip(&data.runs)
        .map(|(f, r)| f.map_err(|e| PipelineError::from(e).in_run(Stage::Calibration, r.id())))
        .collect::<Result<Vec<_>>>()?;
    let index = fits
        .iter()
        .enumerate()
        .map(|(i, f)| (f.run_id.clone(), i))
        .collect();
    Ok(Calibration { fits, index })
}

impl Calibration {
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
