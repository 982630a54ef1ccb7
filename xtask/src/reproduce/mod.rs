//! `cargo xtask reproduce`: the whole study end to end — data, EDM calibration, LSTM training,
//! the three comparison protocols, the report, the figures, and the regression check.

mod check;
mod eval;
mod figures;
mod report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use dataset::ReadOptions;
use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
use serde::Serialize;
use traces::{AdvisoryBasis, Route, Run};

use crate::cmd_study;
use eval::{DistributionScores, Forecasts, Scores, TestRun};

/// Arguments of `reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Recorded runs to use instead of the virtual study (.parquet or .csv).
    #[arg(long, requires = "route")]
    data: Option<PathBuf>,
    /// Route file of the recorded runs.
    #[arg(long, requires = "data")]
    route: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "target/reproduce")]
    out: PathBuf,
    /// A reduced configuration (fewer participants, generations, epochs) for CI.
    #[arg(long)]
    quick: bool,
    /// Compare results.json with the expected values in fixtures/reproduce/ and fail on a
    /// difference beyond tolerance.
    #[arg(long, conflicts_with = "bless")]
    check: bool,
    /// Rewrite the expected values in fixtures/reproduce/ from this run.
    #[arg(long)]
    bless: bool,
    /// Seed of everything random (study, split, GA, training).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Noise on the LSTM's training inputs (scaled units; 0, the paper's setting, by default):
    /// 0.03 makes its closed loop stable at some cost in open-loop accuracy (docs/lstmed.md).
    #[arg(long, default_value_t = 0.0)]
    input_noise: f64,
}

/// The sizes of one reproduction.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Name (`full` or `quick`).
    pub name: &'static str,
    /// Participants of the virtual study.
    pub participants: usize,
    /// Test runs.
    pub n_test: usize,
    /// Validation runs taken from the training side.
    pub n_val: usize,
    /// GA population.
    pub population: usize,
    /// GA generations at most.
    pub generations: usize,
    /// Training epochs at most.
    pub epochs: usize,
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Self {
                name: "quick",
                participants: 12,
                n_test: 3,
                n_val: 3,
                population: 24,
                generations: 20,
                epochs: 20,
            }
        } else {
            let ga = edm::default_ga();
            Self {
                name: "full",
                participants: 36,
                n_test: 5,
                n_val: 6,
                population: ga.population,
                generations: ga.generations,
                epochs: lstmed::LstmedConfigRaw::default().epochs,
            }
        }
    }
}

/// Every number of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// Format of this file.
    pub format_version: u32,
    /// The sizes used.
    pub plan: Plan,
    /// Seed.
    pub seed: u64,
    /// Where the data came from.
    pub data: DataSummary,
    /// EDM calibration over every run.
    pub calibration: CalibrationSummary,
    /// LSTM training.
    pub training: TrainingSummary,
    /// Protocol 1 (the paper's), per test run and pooled.
    pub protocol1: Protocol1,
    /// Protocol 2 (like for like): every model on the same windows.
    pub protocol2: BTreeMap<String, Scores>,
    /// Protocol 2 per test run (speed and error RMSE of each model).
    pub protocol2_per_run: Vec<PerRun>,
    /// Protocol 3 (closed loop): RMSE over time and distribution distances to the data.
    pub protocol3: BTreeMap<String, ClosedLoop>,
    /// Wall time of each stage, s.
    pub timings_s: BTreeMap<String, f64>,
}

/// Data summary.
#[derive(Debug, Clone, Serialize)]
pub struct DataSummary {
    /// `virtual study` or the trace file.
    pub source: String,
    /// Runs used.
    pub runs: usize,
    /// Runs removed as outliers, with the reason.
    pub removed: Vec<String>,
    /// Test run ids.
    pub test_runs: Vec<String>,
    /// Training windows.
    pub train_windows: usize,
    /// Test windows.
    pub test_windows: usize,
}

/// Calibration summary.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationSummary {
    /// Mean of each gene and of the fit RMSE.
    pub mean: BTreeMap<String, f64>,
    /// Standard deviation of each.
    pub std: BTreeMap<String, f64>,
    /// Per run: run id, genes, fit RMSE.
    pub runs: Vec<(String, [f64; 5], f64)>,
}

/// Training summary.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingSummary {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch whose weights were kept.
    pub best_epoch: Option<usize>,
    /// Best validation loss (scaled MSE).
    pub best_val_loss: Option<f64>,
    /// Final training loss (scaled MSE).
    pub final_train_loss: f64,
    /// Noise on the training inputs (`LstmedConfigRaw::input_noise`).
    pub input_noise: f64,
}

/// Protocol 1 figures.
#[derive(Debug, Clone, Serialize)]
pub struct Protocol1 {
    /// Per test run.
    pub runs: Vec<PerRun>,
    /// LSTM, pooled over the test runs.
    pub lstm: Scores,
    /// EDM over whole runs, pooled: speed RMSE, m/s.
    pub edm_v_rmse: f64,
    /// EDM over whole runs, pooled: tracking-error RMSE, m/s.
    pub edm_err_rmse: f64,
}

/// One test run's RMSE of the LSTM and the EDM (speed, error).
#[derive(Debug, Clone, Serialize)]
pub struct PerRun {
    /// Run id.
    pub run_id: String,
    /// LSTM speed RMSE, m/s.
    pub lstm_v: f64,
    /// EDM speed RMSE, m/s.
    pub edm_v: f64,
    /// LSTM tracking-error RMSE, m/s.
    pub lstm_err: f64,
    /// EDM tracking-error RMSE, m/s.
    pub edm_err: f64,
    /// Constant-speed baseline speed RMSE, m/s (protocol 2 only; 0 in protocol 1).
    pub const_v: f64,
}

/// Closed-loop figures of one model.
#[derive(Debug, Clone, Serialize)]
pub struct ClosedLoop {
    /// Speed RMSE over the common time span, m/s.
    pub v_rmse: f64,
    /// Tracking-error RMSE over the common time span, m/s.
    pub err_rmse: f64,
    /// Mean |arrival time − recorded|, s.
    pub arrival_abs_s: f64,
    /// Distances of its speed and error distributions to the data's.
    pub distributions: DistributionScores,
}

/// Runs `reproduce`.
pub fn run(a: &ReproduceArgs) -> anyhow::Result<std::process::ExitCode> {
    let plan = Plan::new(a.quick);
    if (a.check || a.bless) && a.input_noise != 0.0 {
        anyhow::bail!(
            "--check and --bless concern the default configuration; drop --input-noise {}",
            a.input_noise
        );
    }
    let mut timings = BTreeMap::new();
    let all = Instant::now();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    // 1. Data.
    let t0 = Instant::now();
    let (route, runs, source, removed) = load_data(a, &plan)?;
    timings.insert("1 data".to_owned(), t0.elapsed().as_secs_f64());
    eprintln!("data: {} runs from {source}", runs.len());

    // 2. Learning data: 1 Hz, split by run, scaler on the training runs.
    let learn_cfg = LearningConfigRaw {
        split: SplitSpec::Run {
            n_test: plan.n_test,
            n_val: plan.n_val,
        },
        ..LearningConfigRaw::default()
    }
    .check()?;
    let learn = LearningData::prepare(&runs, &learn_cfg, a.seed)?;

    // 3. EDM calibration of every run.
    let t0 = Instant::now();
    let mut ga = edm::default_ga();
    ga.population = plan.population;
    ga.generations = plan.generations;
    let base = edm::calibration("moderate")?.params;
    let fits = crate::cmd_calibrate::calibrate_all(
        &route,
        &runs,
        AdvisoryBasis::Position,
        &base,
        &ga,
        a.seed,
    )?;
    crate::cmd_calibrate::write_fits(&a.out.join("calibration.csv"), &fits)?;
    timings.insert("2 calibration".to_owned(), t0.elapsed().as_secs_f64());

    // 4. LSTM training.
    let t0 = Instant::now();
    let (model, training) = train_lstm(&learn, &plan, a, &a.out.join("model"))?;
    timings.insert("3 training".to_owned(), t0.elapsed().as_secs_f64());

    // 5. Evaluation on the test runs.
    let t0 = Instant::now();
    let tests: Vec<TestRun<'_>> = learn
        .split
        .test
        .iter()
        .map(|&i| TestRun::new(&runs[i], &learn.runs[i], fits[i].params))
        .collect::<anyhow::Result<_>>()?;
    let evaluation = evaluate(&route, &model, &tests)?;
    timings.insert("4 evaluation".to_owned(), t0.elapsed().as_secs_f64());

    // 6. Figures.
    let t0 = Instant::now();
    figures::write_all(&a.out, &route, &runs, &fits, &tests, &evaluation)?;
    timings.insert("5 figures".to_owned(), t0.elapsed().as_secs_f64());
    timings.insert("total".to_owned(), all.elapsed().as_secs_f64());

    let results = Results {
        format_version: 1,
        plan,
        seed: a.seed,
        data: DataSummary {
            source,
            runs: runs.len(),
            removed,
            test_runs: tests.iter().map(|t| t.run.run_id().to_owned()).collect(),
            train_windows: learn.train.len(),
            test_windows: learn.test.len(),
        },
        calibration: calibration_summary(&fits),
        training,
        protocol1: evaluation.protocol1.clone(),
        protocol2: evaluation.protocol2.clone(),
        protocol2_per_run: evaluation.protocol2_per_run.clone(),
        protocol3: evaluation.protocol3.clone(),
        timings_s: timings,
    };
    let json = serde_json::to_string_pretty(&results)?;
    dataset::atomic::write_bytes_atomic(&a.out.join("results.json"), json.as_bytes())?;
    let md = report::render(&results);
    dataset::atomic::write_bytes_atomic(&a.out.join("report.md"), md.as_bytes())?;
    println!(
        "{}: report.md, results.json and figures written",
        a.out.display()
    );

    let expected = check::expected_path(a.quick);
    if a.bless {
        dataset::atomic::write_bytes_atomic(&expected, check::expected_of(&results)?.as_bytes())?;
        println!("blessed {}", expected.display());
    }
    if a.check {
        let want = std::fs::read_to_string(&expected)
            .with_context(|| format!("reading {}", expected.display()))?;
        let diffs = check::compare(
            &serde_json::to_value(&results)?,
            &serde_json::from_str(&want)?,
        );
        if diffs.is_empty() {
            println!(
                "check: results match {} within tolerance",
                expected.display()
            );
        } else {
            eprintln!(
                "check: {} values differ from {}:",
                diffs.len(),
                expected.display()
            );
            for d in &diffs {
                eprintln!("  {d}");
            }
            return Ok(std::process::ExitCode::FAILURE);
        }
    }
    Ok(std::process::ExitCode::SUCCESS)
}

type Loaded = (Route, Vec<Run>, String, Vec<String>);

fn load_data(a: &ReproduceArgs, plan: &Plan) -> anyhow::Result<Loaded> {
    match (&a.data, &a.route) {
        (Some(d), Some(r)) => {
            let route = dataset::read_route(r)?;
            let runs = dataset::read_runs(
                d,
                &ReadOptions {
                    route: Some(&route),
                    ..ReadOptions::default()
                },
            )?;
            Ok((route, runs, d.display().to_string(), Vec::new()))
        }
        _ => {
            let route = cmd_study::study_route()?;
            let study = cmd_study::generate_study(&route, plan.participants, a.seed)?;
            let removed = study
                .removed
                .iter()
                .map(|r| format!("{}: {}", r.run_id, r.reason))
                .collect();
            let source = format!(
                "virtual study ({} participants, seed {})",
                study.participants.len(),
                a.seed
            );
            Ok((route, study.runs, source, removed))
        }
    }
}

fn train_lstm(
    learn: &LearningData,
    plan: &Plan,
    a: &ReproduceArgs,
    dir: &Path,
) -> anyhow::Result<(lstmed::Lstmed, TrainingSummary)> {
    let cfg = lstmed::LstmedConfigRaw {
        epochs: plan.epochs,
        seed: a.seed,
        input_noise: a.input_noise,
        ..lstmed::LstmedConfigRaw::default()
    }
    .check()?;
    let trained =
        crate::cmd_lstmed::train_with_progress(&cfg, learn, &lstmed::TrainOptions::default())?;
    trained.save(dir)?;
    let summary = TrainingSummary {
        epochs: trained.log.len(),
        best_epoch: trained.best_epoch,
        best_val_loss: trained
            .log
            .iter()
            .filter_map(|e| e.val_loss)
            .min_by(f64::total_cmp),
        final_train_loss: trained.log.last().map_or(f64::NAN, |e| e.train_loss),
        input_noise: a.input_noise,
    };
    Ok((trained.model, summary))
}

/// What the evaluation produces, for the report and the figures.
pub struct Evaluation {
    /// Protocol 1.
    pub protocol1: Protocol1,
    /// Protocol 2, pooled, per model.
    pub protocol2: BTreeMap<String, Scores>,
    /// Protocol 2 per run.
    pub protocol2_per_run: Vec<PerRun>,
    /// Protocol 3 per model.
    pub protocol3: BTreeMap<String, ClosedLoop>,
    /// Per test run: the LSTM's forecasts and origins (for figures).
    pub lstm: Vec<(Vec<usize>, Forecasts)>,
    /// Per test run: the EDM's whole-run drive.
    pub edm_runs: Vec<Run>,
    /// Per test run: the LSTM's closed-loop drive.
    pub lstm_runs: Vec<Run>,
}

fn evaluate(
    route: &Route,
    model: &lstmed::Lstmed,
    tests: &[TestRun<'_>],
) -> anyhow::Result<Evaluation> {
    let horizon = model.spec().horizon;
    let bar = crate::progress::bar(tests.len() as u64, "evaluate");
    let mut lstm = Vec::new();
    let mut by_model: BTreeMap<String, Vec<Forecasts>> = BTreeMap::new();
    let mut edm_drives = Vec::new();
    let mut lstm_drives = Vec::new();
    let mut edm_runs = Vec::new();
    let mut lstm_runs = Vec::new();
    for t in tests {
        let (origins, f) = eval::lstm_forecasts(model, t)?;
        by_model
            .entry("LSTM-ED".into())
            .or_default()
            .push(f.clone());
        for p in eval::predictors(t.params) {
            let name = match p.name() {
                "edm" | "EDM" => "EDM (calibrated)".to_owned(),
                n => n.to_owned(),
            };
            let f = eval::predictor_forecasts(p.as_ref(), route, t, &origins, horizon)?;
            by_model.entry(name).or_default().push(f);
        }
        lstm.push((origins, f));
        let (er, ed) = eval::edm_drive(route, t)?;
        let (lr, ld) = eval::lstm_drive(model, route, t)?;
        edm_runs.push(er);
        lstm_runs.push(lr);
        edm_drives.push(ed);
        lstm_drives.push(ld);
        bar.inc(1);
    }
    bar.finish_and_clear();

    let mut protocol2 = BTreeMap::new();
    for (name, parts) in &by_model {
        protocol2.insert(name.clone(), eval::score(&eval::pool(parts), horizon)?);
    }
    let edm_name = by_model
        .keys()
        .find(|k| k.starts_with("EDM"))
        .cloned()
        .unwrap_or_default();
    let const_name = by_model
        .keys()
        .find(|k| {
            k.to_lowercase().contains("constant speed") || k.to_lowercase() == "constant-speed"
        })
        .cloned();
    let mut protocol2_per_run = Vec::new();
    let mut protocol1_runs = Vec::new();
    for (i, t) in tests.iter().enumerate() {
        let l = eval::score(&by_model["LSTM-ED"][i], horizon)?;
        let e = eval::score(&by_model[&edm_name][i], horizon)?;
        let c = match &const_name {
            Some(n) => eval::score(&by_model[n][i], horizon)?.v_rmse,
            None => f64::NAN,
        };
        protocol2_per_run.push(PerRun {
            run_id: t.run.run_id().to_owned(),
            lstm_v: l.v_rmse,
            edm_v: e.v_rmse,
            lstm_err: l.err_rmse,
            edm_err: e.err_rmse,
            const_v: c,
        });
        let d = &edm_drives[i];
        protocol1_runs.push(PerRun {
            run_id: t.run.run_id().to_owned(),
            lstm_v: l.v_rmse,
            edm_v: metrics::rmse(&d.v, &d.v_rec)?,
            lstm_err: l.err_rmse,
            edm_err: metrics::rmse(&d.err, &d.err_rec)?,
            const_v: 0.0,
        });
    }
    let pooled =
        |ds: &[eval::Drive], f: fn(&eval::Drive) -> (&[f64], &[f64])| -> anyhow::Result<f64> {
            let mut p = Vec::new();
            let mut q = Vec::new();
            for d in ds {
                let (a, b) = f(d);
                p.extend_from_slice(a);
                q.extend_from_slice(b);
            }
            Ok(metrics::rmse(&p, &q)?)
        };
    let protocol1 = Protocol1 {
        runs: protocol1_runs,
        lstm: protocol2["LSTM-ED"].clone(),
        edm_v_rmse: pooled(&edm_drives, |d| (&d.v, &d.v_rec))?,
        edm_err_rmse: pooled(&edm_drives, |d| (&d.err, &d.err_rec))?,
    };

    let mut protocol3 = BTreeMap::new();
    for (name, drives) in [("EDM (calibrated)", &edm_drives), ("LSTM-ED", &lstm_drives)] {
        let cat = |f: fn(&eval::Drive) -> &Vec<f64>| -> Vec<f64> {
            drives.iter().flat_map(|d| f(d).iter().copied()).collect()
        };
        let (v, e, vr, er) = (
            cat(|d| &d.v),
            cat(|d| &d.err),
            cat(|d| &d.v_rec),
            cat(|d| &d.err_rec),
        );
        let arrival = drives
            .iter()
            .zip(tests)
            .map(|(d, t)| (d.duration_s - t.run.duration_s()).abs())
            .sum::<f64>()
            / tests.len().max(1) as f64;
        protocol3.insert(
            name.to_owned(),
            ClosedLoop {
                v_rmse: metrics::rmse(&v, &vr)?,
                err_rmse: metrics::rmse(&e, &er)?,
                arrival_abs_s: arrival,
                distributions: eval::distribution_scores(&v, &e, &vr, &er)?,
            },
        );
    }
    Ok(Evaluation {
        protocol1,
        protocol2,
        protocol2_per_run,
        protocol3,
        lstm,
        edm_runs,
        lstm_runs,
    })
}

fn calibration_summary(fits: &[edm::RunFit]) -> CalibrationSummary {
    let mut mean = BTreeMap::new();
    let mut std = BTreeMap::new();
    let n = fits.len().max(1) as f64;
    let mut col = |name: &str, v: Vec<f64>| {
        let m = v.iter().sum::<f64>() / n;
        let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt();
        mean.insert(name.to_owned(), m);
        std.insert(name.to_owned(), s);
    };
    for (g, name) in edm::GENES.iter().enumerate() {
        col(name, fits.iter().map(|f| f.params.to_genome()[g]).collect());
    }
    col("rmse_mps", fits.iter().map(|f| f.rmse_mps).collect());
    CalibrationSummary {
        mean,
        std,
        runs: fits
            .iter()
            .map(|f| (f.run_id.clone(), f.params.to_genome(), f.rmse_mps))
            .collect(),
    }
}
