//! Stage 6, uncertainty: the participant split's population LSTM and its heads, every model's
//! scores on the calibration and test participants' windows, the targets, and the band figure.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use dataset::learning::{LearningConfigRaw, LearningData, SplitSpec};
use lstmed::{Dist, HeadKind, ProbConfigRaw, ProbHead, Radii};
use metrics::ConformalRadii;
use traces::Run;
use traces::learn::N_OUTPUTS;

use super::group::{Group, group, lstm_dist};
use super::intervals::{CalFolds, Timing, baseline_channel, lstm_channel};
use super::types::{
    BandSeries, ModelScores, ParticipantSplit, Target, Uncertainty, UncertaintyResults,
};
use super::{COVERAGE_TARGETS, CRPS_TARGET, FIGURE, LEVELS};
use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::progress::{Progress, Stage};
use crate::{ModelId, PipelineError, Plan, Result};

/// The participant split's learning configuration: the plan's with the split replaced.
fn learning_config(
    plan: &Plan,
    u: &crate::plan::UncertaintyPlan,
) -> Result<dataset::learning::LearningConfig> {
    let l = plan.learning();
    let (w, dt) = (l.windows(), l.dt_s());
    Ok(LearningConfigRaw {
        dt_s: dt,
        history_s: w.history as f64 * dt,
        horizon_s: w.horizon as f64 * dt,
        split: SplitSpec::Participant {
            n_test: u.test_participants,
            n_val: u.val_participants,
        },
        accel: w.accel,
        spat_cap_s: w.spat_cap_s,
        ..LearningConfigRaw::default()
    }
    .check()?)
}

/// Runs the uncertainty stage (one progress unit per epoch of the population model).
pub fn run(
    plan: &Plan,
    u: &crate::plan::UncertaintyPlan,
    data: &StudyData,
    calibration: &Calibration,
    progress: &mut impl Progress,
) -> Result<Uncertainty> {
    let runs: Vec<Run> = data.bare_runs().cloned().collect();
    let ld = LearningData::prepare(
        &runs,
        Some(&data.route),
        &learning_config(plan, u)?,
        plan.seed(),
    )?;
    let empty = |what: &str| PipelineError::Empty {
        stage: Stage::Uncertainty,
        what: what.to_owned(),
    };
    if ld.test.is_empty() || ld.val.is_empty() {
        return Err(empty(
            "no test or calibration window in the participant split",
        ));
    }
    let cfg = lstmed::LstmedConfigRaw {
        epochs: u.epochs,
        ..plan.lstm().raw().clone()
    }
    .check()?;
    let mut observer = |s: &lstmed::EpochStats| {
        progress.advance(Stage::Uncertainty, 1, &format!("train {:.5}", s.train_loss));
        ControlFlow::Continue(())
    };
    let trained = lstmed::train(
        &cfg,
        &ld.scaler,
        &ld.train,
        &lstmed::TrainOptions::default(),
        &mut observer,
    )?;
    let model = trained.model;
    let h = cfg.horizon();
    let ids = |idx: &[usize]| -> Vec<&str> { idx.iter().map(|&i| ld.runs[i].run_id()).collect() };
    let train_ids = ids(&ld.split.train);
    let edm = calibration
        .speed_limit
        .median_params(&train_ids, plan.base_params())?;
    let cal = group(data, &ld, &ld.val, &ld.split.val, edm)?;
    let test = group(data, &ld, &ld.test, &ld.split.test, edm)?;

    let lead_s: Vec<f64> = (1..=h).map(|k| k as f64 * cfg.sample_step_s()).collect();
    let run_lengths: Vec<usize> = test.runs.iter().map(|r| r.1).collect();
    let timing = Timing {
        origin_s: &test.origin_s,
        lead_s: &lead_s,
        runs: &run_lengths,
    };
    let folds = CalFolds::of(&cal, |id| {
        data.run(id)
            .map_or_else(String::new, |r| r.run.driver_id().to_owned())
    });
    let defaults = ProbConfigRaw::default();
    let feats = lstmed::set_features(&model, &ld.train, defaults.max_windows, plan.seed())?;
    let mut lstm = BTreeMap::new();
    let mut default_model = None;
    let mut figure = None;
    for kind in HeadKind::ALL {
        let pc = ProbConfigRaw {
            kind,
            seed: plan.seed(),
            ..defaults.clone()
        }
        .check()?;
        let mut head = ProbHead::fit(&pc, &feats)?;
        let cal_d = lstm_dist(&model, &head, &ld.val, &cal.windows)?;
        let test_d = lstm_dist(&model, &head, &ld.test, &test.windows)?;
        let (v, rv) = lstm_channel(
            &cal_d,
            &test_d,
            &cal.actual[0],
            &test.actual[0],
            0,
            timing,
            &folds,
        )?;
        let (err, re) = lstm_channel(
            &cal_d,
            &test_d,
            &cal.actual[1],
            &test.actual[1],
            1,
            timing,
            &folds,
        )?;
        if kind == defaults.kind {
            for (i, level) in LEVELS.iter().enumerate() {
                head.radii.push(Radii {
                    coverage: *level,
                    v: rv[i].radii.iter().map(|&r| r as f32).collect(),
                    err: re[i].radii.iter().map(|&r| r as f32).collect(),
                });
            }
            // Times of the predicted samples of the first test run's forecasts.
            let first = &ld.runs[ld.split.test[0]];
            let n0 = test.runs.first().map_or(0, |r| r.1);
            let t: Vec<f64> = test.windows[..n0]
                .iter()
                .map(|&w| first.channels().t_s[ld.test.origin[w].start + cfg.history() + h - 1])
                .collect();
            figure = Some(band_series(&test, &test_d, &rv, h, cfg.sample_step_s(), t)?);
            default_model = Some(model.clone().with_prob_head(head)?);
        }
        lstm.insert(kind, ModelScores { v, err });
    }
    let mut baselines = BTreeMap::new();
    for (&id, cp) in &cal.baselines {
        let tp = test
            .baselines
            .get(&id)
            .ok_or_else(|| empty("a baseline forecast the calibration runs only"))?;
        let v = baseline_channel(
            &cp[0],
            &cal.actual[0],
            &tp[0],
            &test.actual[0],
            timing,
            &folds,
        )?;
        let err = baseline_channel(
            &cp[1],
            &cal.actual[1],
            &tp[1],
            &test.actual[1],
            timing,
            &folds,
        )?;
        baselines.insert(id, ModelScores { v, err });
    }
    let targets = uncertainty_targets(
        &lstm[&defaults.kind],
        baselines.get(&ModelId::EdmPopulation),
    );
    let results = UncertaintyResults {
        split: ParticipantSplit {
            test_runs: ids(&ld.split.test).into_iter().map(str::to_owned).collect(),
            calibration_runs: ids(&ld.split.val).into_iter().map(str::to_owned).collect(),
            train_runs: ld.split.train.len(),
            calibration_windows: cal.windows.len(),
            test_windows: test.windows.len(),
            epochs: trained.log.len(),
        },
        default_head: defaults.kind,
        lstm,
        baselines,
        targets,
    };
    Ok(Uncertainty {
        results,
        model: default_model.ok_or_else(|| empty("no default head"))?,
        learning: ld,
        figure,
    })
}

/// The first test run's forecasts at the last step with their bands.
fn band_series(
    test: &Group,
    d: &Dist,
    radii: &[ConformalRadii],
    h: usize,
    dt: f64,
    t: Vec<f64>,
) -> Result<BandSeries> {
    let (id, n) = test.runs.first().cloned().unwrap_or_default();
    let k = h - 1;
    let mut s = BandSeries {
        run_id: id,
        lead_s: h as f64 * dt,
        t,
        actual: Vec::new(),
        center: Vec::new(),
        band50: (Vec::new(), Vec::new()),
        band90: (Vec::new(), Vec::new()),
    };
    for w in 0..n {
        let i = (w * h + k) * N_OUTPUTS;
        let (c, sc) = (d.center[i], d.scale[i]);
        s.actual.push(test.actual[0][w * h + k]);
        s.center.push(c);
        let (r50, r90) = (radii[0].radii[k] * sc, radii[1].radii[k] * sc);
        s.band50.0.push(c - r50);
        s.band50.1.push(c + r50);
        s.band90.0.push(c - r90);
        s.band90.1.push(c + r90);
    }
    Ok(s)
}

/// The target "cover `lo`–`hi` at every step" of one row of per-step coverages.
fn coverage_target(what: &str, coverage: &[f64], (lo, hi): (f64, f64)) -> Target {
    let (min, max) = coverage
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &c| {
            (a.min(c), b.max(c))
        });
    Target {
        name: format!(
            "{what} cover {:.0}–{:.0} % at every step",
            100.0 * lo,
            100.0 * hi
        ),
        value: format!("{:.1}–{:.1} %", 100.0 * min, 100.0 * max),
        met: min >= lo && max <= hi,
    }
}

/// Coverage and CRPS targets of the default head.
fn uncertainty_targets(lstm: &ModelScores, edm: Option<&ModelScores>) -> Vec<Target> {
    let mut t = Vec::new();
    for (name, ch) in [("speed", &lstm.v), ("tracking error", &lstm.err)] {
        for (row, (lo, hi)) in ch.intervals.iter().take(2).zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % split-conformal intervals",
                    100.0 * row.level
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
        for (row, (lo, hi)) in ch.online.iter().zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % online intervals (ACI, γ = {})",
                    100.0 * row.level,
                    row.gamma
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
        for (row, (lo, hi)) in ch.dtaci.iter().zip(COVERAGE_TARGETS) {
            t.push(coverage_target(
                &format!(
                    "{name}: {:.0} % online intervals (DtACI)",
                    100.0 * row.level
                ),
                &row.coverage,
                (lo, hi),
            ));
        }
    }
    if let Some(e) = edm {
        for (name, l, b) in [
            ("speed", &lstm.v, &e.v),
            ("tracking error", &lstm.err, &e.err),
        ] {
            let ratio = l.crps_mean / b.crps_mean;
            t.push(Target {
                name: format!("{name}: CRPS ≤ {CRPS_TARGET}× the population EDM's, horizon mean"),
                value: format!("{ratio:.2}×"),
                met: ratio <= CRPS_TARGET,
            });
        }
    }
    t
}

/// The band figure of the stage's first test run.
pub fn figure(series: &BandSeries) -> Result<crate::figures::NamedFigure> {
    let bands = [
        metrics::figure::Band {
            name: "90 % interval",
            lo: &series.band90.0,
            hi: &series.band90.1,
        },
        metrics::figure::Band {
            name: "50 % interval",
            lo: &series.band50.0,
            hi: &series.band50.1,
        },
    ];
    let figure = metrics::figure::band_figure(
        &format!(
            "Run {}: speed {:.0} s ahead with conformal intervals",
            series.run_id, series.lead_s
        ),
        ["time (s)", "speed (m/s)"],
        &series.t,
        &series.actual,
        &series.center,
        &bands,
        metrics::FigureSize::DEFAULT,
    )?;
    Ok(crate::figures::NamedFigure {
        name: FIGURE,
        figure,
    })
}
