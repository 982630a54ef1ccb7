//! `cargo xtask lstmed ...`: train, predict, roll out and sweep the LSTM encoder-decoder.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
use dataset::{ReadOptions, TableColumn};
use lstmed::{Lstmed, LstmedConfigRaw, SeedHistory};
use traces::{Route, Run};

use crate::cmd_ranges::{RUN_SAMPLE_BYTES, count, within_budget};

/// Most grid points one sweep trains: each is a whole training.
const MAX_GRID_POINTS: usize = 1000;

/// LSTM commands.
#[derive(Debug, Subcommand)]
pub enum LstmedCmd {
    /// Train on the runs of a trace file (test and validation runs held out) and save the model.
    Train(TrainArgs),
    /// Rolling 5-s forecasts along every run of a trace file, as a table.
    Predict(PredictArgs),
    /// Let the model drive a route under an advisory in closed loop; writes a trace file.
    Rollout(RolloutArgs),
    /// Train a grid of sizes and history lengths and report validation RMSE.
    Sweep(SweepArgs),
    /// Fine-tune a model on one driver's run and save the adapted model (docs/lstmed.md,
    /// "Adaptation to one driver").
    Adapt(AdaptArgs),
}

/// Arguments of `lstmed adapt`.
#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// Model directory of the population model.
    #[arg(long)]
    model: PathBuf,
    /// Trace file holding exactly one run of the driver.
    #[arg(long)]
    data: PathBuf,
    /// Route file, when the trace leaves route channels out.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Model directory to write (replaced whole or not at all).
    #[arg(long)]
    out: PathBuf,
    /// Fine-tuning epochs at most, 1–1000.
    #[arg(long, default_value_t = lstmed::AdaptConfigRaw::default().epochs, value_parser = count::<1, 1000>)]
    epochs: usize,
    /// Constant learning rate, in (0, 0.1].
    #[arg(long, default_value_t = lstmed::AdaptConfigRaw::default().lr, value_parser = crate::cmd_ranges::adapt_lr)]
    lr: f64,
    /// Share of the run's windows, at its end, held back for early stopping, in [0.05, 0.5].
    #[arg(long, default_value_t = lstmed::AdaptConfigRaw::default().holdout, value_parser = crate::cmd_ranges::holdout)]
    holdout: f64,
}

/// Data arguments shared by `train` and `sweep`.
#[derive(Debug, Args)]
pub struct DataArgs {
    /// Trace file (.parquet or .csv).
    #[arg(long)]
    data: PathBuf,
    /// Route file, when the trace leaves route channels out.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Test runs held out (reported after training), 0–100000.
    #[arg(long, default_value_t = 5, value_parser = count::<0, 100_000>)]
    n_test: usize,
    /// Validation runs taken from the rest, for early stopping, 0–100000.
    #[arg(long, default_value_t = 6, value_parser = count::<0, 100_000>)]
    n_val: usize,
    /// Seed of the split and of training.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Add the SPaT input: the time until the light ahead changes phase, from the route
    /// file's programs (needs --route), capped at this many seconds, in (0, 3600] (the flag
    /// alone: 60). Off by default, as in the paper.
    #[arg(long, num_args = 0..=1, default_missing_value = "60", value_parser = crate::cmd_ranges::spat_cap)]
    spat: Option<f64>,
    /// Most epochs, 1–100000 (default: the model's default, 60).
    #[arg(long, value_parser = count::<1, 100_000>)]
    epochs: Option<usize>,
}

/// Arguments of `lstmed train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Model directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Also feed the decoder the advisory and phase of the horizon.
    #[arg(long)]
    decoder_known: bool,
    /// Noise on the scaled speed, acceleration and error inputs while training (0: none);
    /// 0.03 makes closed-loop rollouts stable at some cost in 5-s accuracy (docs/lstmed.md);
    /// in [0, 1].
    #[arg(long, default_value_t = 0.0, value_parser = crate::cmd_ranges::unit_interval)]
    input_noise: f64,
    /// Also fit a probabilistic head, `gaussian` or `quantile` (docs/lstmed.md), and calibrate
    /// its 50 % and 90 % intervals on the validation runs (at least 9 windows).
    #[arg(long, value_parser = parse_head)]
    probabilistic: Option<lstmed::HeadKind>,
}

fn parse_head(s: &str) -> Result<lstmed::HeadKind, String> {
    s.parse().map_err(|e: lstmed::LstmedError| e.to_string())
}

/// Arguments of `lstmed predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Model directory.
    #[arg(long)]
    model: PathBuf,
    /// Trace file.
    #[arg(long)]
    data: PathBuf,
    /// Route file, when the trace leaves route channels out.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Output table (.csv or .parquet): run, time, horizon step, predicted and actual speed
    /// and error.
    #[arg(long)]
    out: PathBuf,
}

/// Arguments of `lstmed rollout`.
#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// Model directory.
    #[arg(long)]
    model: PathBuf,
    /// Route file.
    #[arg(long)]
    route: PathBuf,
    /// Advisory file (CSV with t_s or x_m, and v_ref_mps).
    #[arg(long)]
    advisory: PathBuf,
    /// Output trace file.
    #[arg(long)]
    out: PathBuf,
    /// Longest drive, s, in (0, 86400]; the drive at the model's step must fit in 4 GiB.
    #[arg(long, default_value_t = 3600.0, value_parser = crate::cmd_ranges::rollout_duration)]
    max_duration: f64,
}

/// Arguments of `lstmed sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Encoder sizes, each 1–1024.
    #[arg(long, value_delimiter = ',', default_value = "16,32,64,128", value_parser = count::<1, 1024>)]
    n_e: Vec<usize>,
    /// Decoder sizes, each 1–1024.
    #[arg(long, value_delimiter = ',', default_value = "16,32,64,128", value_parser = count::<1, 1024>)]
    n_d: Vec<usize>,
    /// History lengths, samples of the model rate, each 1–600.
    #[arg(long, value_delimiter = ',', default_value = "10,20,30", value_parser = count::<1, 600>)]
    history: Vec<usize>,
    /// Grid points trained at once (one thread each), 1–64; together they must fit in 4 GiB.
    #[arg(long, default_value_t = 2, value_parser = count::<1, 64>)]
    jobs: usize,
    /// Output table of results (.csv or .parquet).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn load(data: &PathBuf, route: Option<&PathBuf>) -> anyhow::Result<(Option<Route>, Vec<Run>)> {
    let route = route.map(dataset::read_route).transpose()?;
    let runs = dataset::read_runs(
        data,
        &ReadOptions {
            route: route.as_ref(),
            ..ReadOptions::default()
        },
    )?;
    Ok((route, runs))
}

/// The learning data of `d`, and its route if one was given.
fn prepare(d: &DataArgs, history_s: f64) -> anyhow::Result<(LearningData, Option<Route>)> {
    if d.spat.is_some() && d.route.is_none() {
        anyhow::bail!("--spat reads the lights' programs from the route file: give --route");
    }
    let (route, runs) = load(&d.data, d.route.as_ref())?;
    let cfg = LearningConfigRaw {
        history_s,
        split: SplitSpec::Run {
            n_test: d.n_test,
            n_val: d.n_val,
        },
        spat_cap_s: d.spat,
        ..LearningConfigRaw::default()
    }
    .check()?;
    let learn = LearningData::prepare(&runs, route.as_ref(), &cfg, d.seed).with_context(|| {
        format!(
            "{}: learning windows (runs resampled to the model's {} s step; a row counts samples \
             at that step)",
            d.data.display(),
            cfg.dt_s()
        )
    })?;
    Ok((learn, route))
}

/// Runs an lstmed subcommand.
pub fn run(cmd: LstmedCmd) -> anyhow::Result<()> {
    match cmd {
        LstmedCmd::Train(a) => train(&a),
        LstmedCmd::Predict(a) => predict(&a),
        LstmedCmd::Rollout(a) => {
            let model = Lstmed::load(&a.model)?;
            let route = dataset::read_route(&a.route)?;
            let advisory = dataset::read_advisory(&a.advisory)?;
            let dt = model.config().sample_step_s();
            // The drive is held sample by sample: refuse before a step is taken.
            let steps = a.max_duration / dt;
            within_budget(
                "--max-duration",
                a.max_duration,
                steps * RUN_SAMPLE_BYTES,
                &format!("samples at the model's step of {dt} s"),
                format!(
                    "{:.0} s",
                    crate::cmd_ranges::MEMORY_BUDGET as f64 / RUN_SAMPLE_BYTES * dt
                ),
            )?;
            let run = lstmed::rollout(
                &model,
                &route,
                &advisory,
                SeedHistory::Standstill,
                dt,
                a.max_duration,
            )?;
            dataset::write_runs(&a.out, std::slice::from_ref(&run))?;
            println!(
                "{}: {} samples, {:.0} s, {:.0} m, tracking RMSE {:.2} m/s",
                a.out.display(),
                run.len(),
                run.duration_s(),
                run.distance_m(),
                run.tracking_rmse()
            );
            Ok(())
        }
        LstmedCmd::Sweep(a) => sweep(&a),
        LstmedCmd::Adapt(a) => adapt(&a),
    }
}

fn adapt(a: &AdaptArgs) -> anyhow::Result<()> {
    let cfg = lstmed::AdaptConfigRaw {
        epochs: a.epochs,
        lr: a.lr,
        holdout: a.holdout,
        ..lstmed::AdaptConfigRaw::default()
    }
    .check()?;
    let model = Lstmed::load(&a.model)?;
    let (route, runs) = load(&a.data, a.route.as_ref())?;
    let [run] = &runs[..] else {
        anyhow::bail!(
            "{}: {} runs; adapt takes exactly one run of one driver",
            a.data.display(),
            runs.len()
        );
    };
    let dt = model.config().sample_step_s();
    let r = traces::derive::resample(run, dt, &traces::RunRules::default())
        .with_context(|| format!("resampling {}", run.run_id()))?;
    let mut set = traces::learn::WindowSet::build(&[&r], route.as_ref(), *model.spec())?;
    model.scaler().scale_set(&mut set);
    let adapted = lstmed::adapt(&model, &cfg, &set)
        .with_context(|| format!("{}: run {}", a.data.display(), run.run_id()))?;
    adapted.model.save(&a.out, &adapted.log)?;
    println!(
        "{}: {} (run {}, {} training and {} held-back windows); held-back loss population \
         {:.5}, adapted {:.5}",
        a.out.display(),
        if adapted.kept_population {
            "fine-tuning did not beat the population model, which is saved unchanged"
        } else {
            "adapted model saved"
        },
        run.run_id(),
        adapted.windows.0,
        adapted.windows.1,
        adapted.population_loss,
        adapted.adapted_loss
    );
    Ok(())
}

/// Fits the probabilistic head `kind` on the training windows and calibrates its 50 % and
/// 90 % intervals per step on the validation windows.
fn with_head(
    model: Lstmed,
    kind: lstmed::HeadKind,
    learn: &LearningData,
    seed: u64,
) -> anyhow::Result<Lstmed> {
    let pc = lstmed::ProbConfigRaw {
        kind,
        seed,
        ..lstmed::ProbConfigRaw::default()
    }
    .check()?;
    let train = lstmed::set_features(&model, &learn.train, pc.raw().max_windows, seed)?;
    let mut head = lstmed::ProbHead::fit(&pc, &train)?;
    let val = lstmed::set_features(&model, &learn.val, usize::MAX, seed)?;
    if val.n == 0 {
        anyhow::bail!("--probabilistic needs validation windows to calibrate on (--n-val ≥ 1)");
    }
    let d = head.dist(&model, &val)?;
    let mut actual = val.y.iter().map(|&v| v as f32).collect::<Vec<_>>();
    model.scaler().unscale_outputs(&mut actual);
    let h = val.horizon;
    let ch = |a: &[f64], o: usize| a.iter().skip(o).step_by(2).copied().collect::<Vec<f64>>();
    let act: Vec<f64> = actual.iter().map(|&v| f64::from(v)).collect();
    for level in [0.5, 0.9] {
        let mut per = Vec::new();
        for o in 0..2 {
            let scores = metrics::probabilistic::scaled_scores(
                &ch(&d.center, o),
                &ch(&d.scale, o),
                &ch(&act, o),
            )?;
            let r = metrics::ConformalRadii::calibrate(
                &scores,
                h,
                1.0 - level,
                metrics::ConformalMode::Marginal,
            )?;
            per.push(r.radii.iter().map(|&v| v as f32).collect::<Vec<f32>>());
        }
        head.radii.push(lstmed::Radii {
            coverage: level,
            v: per[0].clone(),
            err: per[1].clone(),
        });
    }
    Ok(model.with_prob_head(head)?)
}

fn train(a: &TrainArgs) -> anyhow::Result<()> {
    let base = LstmedConfigRaw::default();
    let history_s = base.history as f64 * base.sample_step_s;
    // Checked before the data are read: a refusal costs nothing.
    let cfg = LstmedConfigRaw {
        epochs: a.data.epochs.unwrap_or(base.epochs),
        decoder_known: a.decoder_known,
        input_noise: a.input_noise,
        seed: a.data.seed,
        ..base
    }
    .check()?;
    let (learn, route) = prepare(&a.data, history_s)?;
    let trained = train_with_progress(
        &cfg,
        &learn,
        &lstmed::TrainOptions {
            checkpoint_dir: Some(a.out.join("checkpoint")),
        },
    )?;
    let mut trained = trained;
    if let Some(kind) = a.probabilistic {
        trained.model = with_head(trained.model, kind, &learn, a.data.seed)?;
    }
    trained.save(&a.out)?;
    for e in &trained.log {
        println!(
            "epoch {:>3}  train {:.5}  val {}  {:.1} s",
            e.epoch,
            e.train_loss,
            e.val_loss.map_or("-".into(), |v| format!("{v:.5}")),
            e.seconds
        );
    }
    // Test RMSE in SI units on the held-out runs.
    let mut pred = Vec::new();
    let mut act = Vec::new();
    for &i in &learn.split.test {
        for f in lstmed::rolling_forecast(&trained.model, &learn.runs[i], route.as_ref())? {
            for (k, s) in f.steps.iter().enumerate() {
                pred.push(s[0]);
                act.push(
                    learn.runs[i].channels().v_mps[f.start + trained.model.spec().history + k],
                );
            }
        }
    }
    if pred.is_empty() {
        println!(
            "{}: model saved; best epoch {:?}; no test run",
            a.out.display(),
            trained.best_epoch
        );
        return Ok(());
    }
    println!(
        "{}: model saved; best epoch {:?}; test speed RMSE over 5-s forecasts {:.3} m/s on {} runs",
        a.out.display(),
        trained.best_epoch,
        metrics::rmse(&pred, &act)?,
        learn.split.test.len()
    );
    Ok(())
}

/// Trains on the learning data's training windows, validating on its validation windows,
/// showing the epochs' progress.
pub fn train_with_progress(
    cfg: &lstmed::LstmedConfig,
    learn: &LearningData,
    opts: &lstmed::TrainOptions,
) -> anyhow::Result<lstmed::Trained> {
    let mut progress = crate::progress::Reporter::new();
    progress.begin("train", cfg.raw().epochs as u64);
    let mut observer = |s: &lstmed::EpochStats| {
        progress.step(
            1,
            &format!(
                "train {:.5} val {}",
                s.train_loss,
                s.val_loss.map_or("-".into(), |v| format!("{v:.5}"))
            ),
        );
        std::ops::ControlFlow::Continue(())
    };
    let trained = lstmed::train_with_validation(
        cfg,
        &learn.scaler,
        &learn.train,
        &learn.val,
        opts,
        &mut observer,
    )?;
    progress.end("");
    Ok(trained)
}

fn predict(a: &PredictArgs) -> anyhow::Result<()> {
    let model = Lstmed::load(&a.model)?;
    let route = a.route.as_ref().map(dataset::read_route).transpose()?;
    let opts = ReadOptions {
        route: route.as_ref(),
        ..ReadOptions::default()
    };
    let dt = model.config().sample_step_s();
    let hist = model.spec().history;
    let horizon = model.spec().horizon as f64;
    // Run by run: the file is read one run at a time and each run's forecasts are written as
    // they are made, so memory is one run's forecasts (checked against the budget before it
    // is forecast), whatever the file's size.
    // With a calibrated head: [speed, error] × [50 %, 90 %] × [lo, hi] columns.
    let levels: Vec<f64> = model
        .prob_head()
        .map(|h| h.radii.iter().map(|r| r.coverage).collect())
        .unwrap_or_default();
    let mut names = Vec::new();
    for ch in ["v", "err"] {
        for l in &levels {
            for end in ["lo", "hi"] {
                names.push(format!("{ch}_{end}{:.0}_mps", 100.0 * l));
            }
        }
    }
    let mut out = dataset::TableWriter::create(&a.out)?;
    let (mut n, mut sq) = (0usize, 0.0f64);
    for check in dataset::RunStream::open(&a.data, &opts)? {
        let run = check?.result?;
        let points = run.duration_s() / dt * horizon;
        let point_bytes =
            (7.0 * 8.0 + 24.0 + run.run_id().len() as f64 + 8.0 * names.len() as f64) * 2.0;
        within_budget(
            "--model",
            format!("(step {dt} s, horizon {horizon})"),
            points * point_bytes,
            &format!("forecasts for run {}", run.run_id()),
            format!(
                "{:.0} forecast points",
                crate::cmd_ranges::MEMORY_BUDGET as f64 / point_bytes
            ),
        )?;
        let r = traces::derive::resample(&run, dt, &traces::RunRules::default())
            .with_context(|| format!("resampling {}", run.run_id()))?;
        let c = r.channels();
        let (mut id, mut t, mut step, mut lead) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut vp, mut va, mut ep, mut ea) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut bands: Vec<Vec<f64>> = vec![Vec::new(); 4 * levels.len()];
        let iv = if levels.is_empty() {
            Vec::new()
        } else {
            lstmed::rolling_intervals(&model, &r, route.as_ref())?
        };
        for (fi, f) in lstmed::rolling_forecast(&model, &r, route.as_ref())?
            .iter()
            .enumerate()
        {
            for (k, s) in f.steps.iter().enumerate() {
                if let Some(w) = iv.get(fi) {
                    for (j, lh) in w[k].iter().enumerate() {
                        bands[2 * j].push(lh[0]);
                        bands[2 * j + 1].push(lh[1]);
                    }
                }
                let i = f.start + hist + k;
                id.push(r.run_id().to_owned());
                t.push(f.t_s);
                step.push(k as i64 + 1);
                lead.push((k + 1) as f64 * dt);
                vp.push(s[0]);
                va.push(c.v_mps[i]);
                ep.push(s[1]);
                ea.push(c.err_mps[i]);
            }
        }
        n += vp.len();
        sq += vp
            .iter()
            .zip(&va)
            .map(|(p, a)| (p - a) * (p - a))
            .sum::<f64>();
        let mut cols: Vec<(&str, TableColumn)> = vec![
            ("run_id", TableColumn::Text(id)),
            ("t_s", TableColumn::Float(t)),
            ("step", TableColumn::Int(step)),
            ("lead_s", TableColumn::Float(lead)),
            ("v_pred_mps", TableColumn::Float(vp)),
            ("v_mps", TableColumn::Float(va)),
            ("err_pred_mps", TableColumn::Float(ep)),
            ("err_mps", TableColumn::Float(ea)),
        ];
        for (name, b) in names.iter().zip(bands) {
            cols.push((name.as_str(), TableColumn::Float(b)));
        }
        out.push(&cols)?;
    }
    if n == 0 {
        anyhow::bail!(
            "{}: no forecast point (every run is shorter than the model's window)",
            a.data.display()
        );
    }
    out.finish()?;
    let rmse = (sq / n as f64).sqrt();
    println!(
        "{}: {n} forecast points, speed RMSE {rmse:.3} m/s",
        a.out.display()
    );
    Ok(())
}

fn sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let max_hist = a.history.iter().copied().max().unwrap_or(30);
    let base = LstmedConfigRaw {
        epochs: a.data.epochs.unwrap_or(LstmedConfigRaw::default().epochs),
        seed: a.data.seed,
        threads: 1,
        ..LstmedConfigRaw::default()
    };
    let points = a.n_e.len() * a.n_d.len() * a.history.len();
    if points > MAX_GRID_POINTS {
        anyhow::bail!(
            "--n-e, --n-d and --history make {points} grid points; at most {MAX_GRID_POINTS}"
        );
    }
    let grid = lstmed::grid(&base, &a.n_e, &a.n_d, &a.history)?;
    // The `jobs` largest grid points may train at once.
    let mut sizes: Vec<f64> = grid.iter().map(|c| c.raw().training_bytes()).collect();
    sizes.sort_by(|x, y| y.total_cmp(x));
    let together: f64 = sizes.iter().take(a.jobs).sum();
    let largest = sizes.first().copied().unwrap_or(0.0).max(1.0);
    within_budget(
        "--jobs",
        a.jobs,
        together,
        "training state for the largest grid points at once",
        format!(
            "{} jobs",
            (crate::cmd_ranges::MEMORY_BUDGET as f64 / largest).floor()
        ),
    )?;
    // Windows cut at the longest history; shorter models drop the oldest samples.
    let (learn, _) = prepare(&a.data, max_hist as f64 * base.sample_step_s)?;
    let progress = std::sync::Mutex::new(crate::progress::Reporter::new());
    if let Ok(mut p) = progress.lock() {
        p.begin("sweep", (grid.len() * base.epochs) as u64);
    }
    let observer = |_: usize, _: &lstmed::EpochStats| {
        if let Ok(mut p) = progress.lock() {
            p.step(1, "");
        }
    };
    let results = lstmed::sweep(
        &learn.train,
        &learn.val,
        &learn.scaler,
        &grid,
        &lstmed::SweepOptions { jobs: a.jobs },
        &observer,
    )?;
    if let Ok(mut p) = progress.lock() {
        p.end("");
    }
    println!(
        "{:>5} {:>5} {:>8} {:>12} {:>12} {:>8}",
        "N_E", "N_D", "history", "val RMSE v", "val RMSE err", "s"
    );
    for r in &results {
        let c = r.config.raw();
        println!(
            "{:>5} {:>5} {:>8} {:>12.3} {:>12.3} {:>8.1}",
            c.n_e, c.n_d, c.history, r.val_rmse_v, r.val_rmse_err, r.seconds
        );
    }
    if let Some(best) = results
        .iter()
        .min_by(|x, y| x.val_rmse_v.total_cmp(&y.val_rmse_v))
    {
        let c = best.config.raw();
        println!(
            "best: N_E = {}, N_D = {}, history = {} (val speed RMSE {:.3} m/s)",
            c.n_e, c.n_d, c.history, best.val_rmse_v
        );
    }
    if let Some(out) = &a.out {
        let col = |f: fn(&lstmed::SweepResult) -> f64| {
            TableColumn::Float(results.iter().map(f).collect())
        };
        let int = |f: fn(&lstmed::SweepResult) -> usize| {
            TableColumn::Int(results.iter().map(|r| f(r) as i64).collect())
        };
        dataset::write_table(
            out,
            &[
                ("n_e", int(|r| r.config.raw().n_e)),
                ("n_d", int(|r| r.config.raw().n_d)),
                ("history", int(|r| r.config.raw().history)),
                ("val_rmse_v_mps", col(|r| r.val_rmse_v)),
                ("val_rmse_err_mps", col(|r| r.val_rmse_err)),
                ("epochs_run", int(|r| r.epochs_run)),
                ("seconds", col(|r| r.seconds)),
            ],
        )?;
    }
    Ok(())
}
