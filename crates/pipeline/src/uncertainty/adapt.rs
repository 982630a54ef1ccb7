//! Stage 7, adaptation: the population model fine-tuned to each test participant on their
//! first run (guarded, then interpolated with the population weights), scored on the other
//! run beside the population model, the in-sample ceiling and the study's own driver as a
//! forecaster.

use super::*;

/// Per window of the scaled windows `set`, the mean squared speed error over the horizon of
/// `m`'s forecasts, (m/s)².
fn speed_sq_errors(m: &Lstmed, set: &WindowSet) -> Result<Vec<f64>> {
    let known: &[f32] = if m.config().decoder_known() {
        &set.known
    } else {
        &[]
    };
    let mut y = m.predict_scaled_batch_plain(&set.x, known, set.len())?;
    m.scaler().unscale_outputs(&mut y);
    let mut actual = set.y.clone();
    m.scaler().unscale_outputs(&mut actual);
    let per = y.len() / set.len().max(1);
    Ok(y.chunks(per)
        .zip(actual.chunks(per))
        .map(|(p, a)| {
            let se: f64 = p
                .iter()
                .zip(a)
                .step_by(N_OUTPUTS)
                .map(|(p, a)| (f64::from(*p) - f64::from(*a)).powi(2))
                .sum();
            se / (per / N_OUTPUTS) as f64
        })
        .collect())
}

/// Speed RMSE over the horizon of `m`'s forecasts of the scaled windows `set`, m/s.
fn speed_rmse(m: &Lstmed, set: &WindowSet) -> Result<f64> {
    let se = speed_sq_errors(m, set)?;
    Ok((se.iter().sum::<f64>() / se.len().max(1) as f64).sqrt())
}

/// Whether the gain of `adapted` over `population` in squared speed error on the held-back
/// windows (in time order) is significant: the per-window differences averaged over blocks of
/// [`GUARD_BLOCK`] consecutive windows (overlapping windows of a run are far from independent;
/// blocks of that many seconds nearly are), and the blocks' mean at least [`GUARD_Z`] standard
/// errors above 0 (a one-sided test at 5 %). Fewer than two blocks are never significant.
pub(super) fn significant_gain(population: &[f64], adapted: &[f64]) -> bool {
    let d: Vec<f64> = population
        .chunks(GUARD_BLOCK)
        .zip(adapted.chunks(GUARD_BLOCK))
        .filter(|(p, _)| p.len() == GUARD_BLOCK)
        .map(|(p, a)| p.iter().zip(a).map(|(p, a)| p - a).sum::<f64>() / GUARD_BLOCK as f64)
        .collect();
    let b = d.len() as f64;
    if d.len() < 2 {
        return false;
    }
    let mean = d.iter().sum::<f64>() / b;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (b - 1.0);
    mean > 0.0 && mean >= GUARD_Z * (var / b).sqrt()
}

/// The oracle's 5-s speed RMSE on the windows `set` of one run (`run`, at the model rate, and
/// `sr`, the recording it was resampled from): every window's origin is its last history
/// sample, the futures are read at the model rate's horizon steps, and the targets are the
/// model-rate speeds the forecasters are scored against, m/s. `None` when the recording is not
/// the run the study generated (a planted fault that was kept).
fn oracle_rmse(
    truth: &dataset::study::GroundTruth,
    route: &traces::Route,
    sr: &crate::data::StudyRun,
    run: &Run,
    set: &WindowSet,
) -> Result<Option<OracleRow>> {
    let (history, horizon) = (set.spec.history, set.spec.horizon);
    let raw_dt = sr.run.dt_s();
    let ratio = (run.dt_s() / raw_dt).round() as usize;
    let c = run.channels();
    let mut origins = Vec::with_capacity(set.len());
    let mut actual = Vec::with_capacity(set.len() * horizon);
    for o in &set.origin {
        let j0 = o.start + history - 1;
        origins.push(((c.t_s[j0] - sr.run.channels().t_s[0]) / raw_dt).round() as usize);
        actual.extend((1..=horizon).map(|h| c.v_mps[j0 + h]));
    }
    let horizons: Vec<usize> = (1..=horizon).map(|h| h * ratio).collect();
    use dataset::study::Knowledge;
    let rmse = |knowledge: Knowledge| -> std::result::Result<Option<f64>, dataset::DatasetError> {
        let cfg = dataset::study::OracleConfigRaw {
            paths: ORACLE_PATHS,
            seed: ORACLE_SEED,
            knowledge,
        }
        .check()?;
        let f = truth.forecast(route, &sr.advisory, &sr.run, &origins, &horizons, &cfg)?;
        Ok(f.limit_mse(&actual).map(f64::sqrt))
    };
    let (own, (participant, population)) = rayon::join(
        || rmse(Knowledge::Run),
        || {
            rayon::join(
                || rmse(Knowledge::Participant),
                || rmse(Knowledge::Population),
            )
        },
    );
    oracle_outcome(run.run_id(), own, participant, population)
}

/// One oracle result per knowledge ([`OracleRow`]'s order) → the row: `None` when the run's
/// replay does not match its recording (a kept run that is not the one generated, say a
/// planted fault the outlier rule let through: the other participants still have theirs);
/// any other error is the stage's.
pub(super) fn oracle_outcome(
    run_id: &str,
    own: std::result::Result<Option<f64>, dataset::DatasetError>,
    participant: std::result::Result<Option<f64>, dataset::DatasetError>,
    population: std::result::Result<Option<f64>, dataset::DatasetError>,
) -> Result<Option<OracleRow>> {
    match (own, participant, population) {
        (Err(dataset::DatasetError::ReplayMismatch { .. }), _, _) => Ok(None),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => {
            Err(PipelineError::from(e).in_run(Stage::Adaptation, run_id))
        }
        (Ok(Some(run)), Ok(Some(participant)), Ok(Some(population))) => Ok(Some(OracleRow {
            run,
            participant,
            population,
        })),
        _ => Err(PipelineError::Empty {
            stage: Stage::Adaptation,
            what: format!("no oracle windows in run {run_id}"),
        }),
    }
}

/// Runs the adaptation stage on the uncertainty stage's population model (one progress unit
/// per test participant).
pub fn adaptation(
    data: &StudyData,
    u: &Uncertainty,
    progress: &mut impl Progress,
) -> Result<AdaptationResults> {
    let ld = &u.learning;
    let set = &ld.test;
    let model = &u.model;
    // Test runs by driver, in data order.
    let mut by_driver: BTreeMap<&str, Vec<(usize, usize)>> = BTreeMap::new();
    for (k, &ri) in ld.split.test.iter().enumerate() {
        by_driver
            .entry(ld.runs[ri].driver_id())
            .or_default()
            .push((ri, k));
    }
    let mut rows = Vec::new();
    for (driver, mut runs) in by_driver {
        runs.sort_unstable();
        let [(ra, ka), (re, ke), ..] = runs[..] else {
            continue;
        };
        let of = |k: usize| -> Vec<usize> {
            (0..set.len()).filter(|&w| set.origin[w].run == k).collect()
        };
        let first = set.select(&of(ka));
        let defaults = lstmed::AdaptConfigRaw::default();
        // The guard compares what the stage is judged on, the speed RMSE, on the held-back end
        // of the first run (the part `lstmed::adapt` stops on); the other run is never seen.
        let (_, holdback) = lstmed::split_run(&first, defaults.holdout)?;
        let hb_errors = speed_sq_errors(model, &holdback)?;
        let hb_population = speed_rmse(model, &holdback)?;
        let mut best: Option<(f64, f64, Vec<f64>, lstmed::Adapted)> = None;
        for lr in ADAPT_LRS {
            let cfg = lstmed::AdaptConfigRaw { lr, ..defaults }.check()?;
            let a = lstmed::adapt(model, &cfg, &first)?;
            let (hb, errors) = if a.kept_population {
                (f64::INFINITY, Vec::new())
            } else {
                let e = speed_sq_errors(&a.model, &holdback)?;
                ((e.iter().sum::<f64>() / e.len().max(1) as f64).sqrt(), e)
            };
            if best.as_ref().is_none_or(|(_, b, _, _)| hb < *b) {
                best = Some((lr, hb, errors, a));
            }
        }
        let Some((lr, mut hb_adapted, errors, mut adapted)) = best else {
            continue;
        };
        // Holding back a quarter of one run leaves a hundred-odd windows: a small gain there is
        // noise, and the other run (another advisory) does not share it.
        if !hb_adapted.is_finite() {
            hb_adapted = hb_population;
        }
        if hb_adapted >= hb_population || !significant_gain(&hb_errors, &errors) {
            adapted.kept_population = true;
            adapted.model = model.clone();
        } else {
            // A significant gain on the first run may still be that run's (its advisory's):
            // half the fine-tuning's step in weight space keeps part of it and risks half.
            adapted.model = model.interpolate(&adapted.model, ADAPT_BLEND)?;
        }
        let other = set.select(&of(ke));
        let rmse = |m: &Lstmed| speed_rmse(m, &other);
        let eval_1hz = &ld.runs[re];
        let sr = data
            .run(eval_1hz.run_id())
            .ok_or_else(|| PipelineError::Missing {
                stage: Stage::Adaptation,
                run_id: eval_1hz.run_id().to_owned(),
                what: "recorded run",
            })?;
        let drive = |m: &Lstmed| -> Result<f64> {
            let max = crate::eval::protocol3::MAX_DURATION_FACTOR * sr.run.duration_s();
            let r = lstmed::rollout(
                m,
                &data.route,
                &sr.advisory,
                lstmed::SeedHistory::Recorded(eval_1hz),
                eval_1hz.dt_s(),
                max,
            )?;
            let d = Drive::align(&r, eval_1hz, sr.run.duration_s());
            Ok(metrics::rmse(&d.v, &d.v_rec)?)
        };
        let ceiling_cfg = lstmed::AdaptConfigRaw {
            lr: ADAPT_LRS[ADAPT_LRS.len() - 1],
            ..lstmed::AdaptConfigRaw::default()
        }
        .check()?;
        let ceiling = lstmed::adapt_in_sample(model, &ceiling_cfg, &other)?;
        rows.push(AdaptationRow {
            driver: driver.to_owned(),
            adapt_run: ld.runs[ra].run_id().to_owned(),
            eval_run: eval_1hz.run_id().to_owned(),
            lr,
            kept_population: adapted.kept_population,
            holdback_population_rmse: hb_population,
            holdback_adapted_rmse: hb_adapted,
            population_rmse: rmse(model)?,
            adapted_rmse: rmse(&adapted.model)?,
            ceiling_rmse: rmse(&ceiling)?,
            population_drive_rmse: drive(model)?,
            adapted_drive_rmse: drive(&adapted.model)?,
            oracle: match &data.truth {
                Some(truth) => oracle_rmse(truth, &data.route, sr, eval_1hz, &other)?,
                None => None,
            },
        });
        progress.advance(Stage::Adaptation, 1, driver);
    }
    if rows.is_empty() {
        return Err(PipelineError::Empty {
            stage: Stage::Adaptation,
            what: "no test participant with two runs".to_owned(),
        });
    }
    let changes: Vec<f64> = rows
        .iter()
        .map(|r| r.adapted_rmse / r.population_rmse - 1.0)
        .collect();
    let mean_change = changes.iter().sum::<f64>() / changes.len() as f64;
    let worst_change = changes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ceiling_mean_change = rows
        .iter()
        .map(|r| r.ceiling_rmse / r.population_rmse - 1.0)
        .sum::<f64>()
        / rows.len() as f64;
    // Over the participants that have an oracle (all of a virtual study's, unless a kept run
    // is not the one generated).
    let mean_of = |f: &dyn Fn(&AdaptationRow) -> Option<f64>| {
        let v: Vec<f64> = rows.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let oracle_mean_change = mean_of(&|r| r.oracle.map(|o| o.run / r.population_rmse - 1.0));
    let habits_mean_change = mean_of(&|r| r.oracle.map(|o| o.participant / o.population - 1.0));
    let targets = vec![
        Target {
            name: format!(
                "5-s speed RMSE on the other run ≥ {:.0} % lower, mean over participants",
                100.0 * ADAPT_TARGET.0
            ),
            value: format!("{:+.1} %", 100.0 * mean_change),
            met: mean_change <= -ADAPT_TARGET.0,
        },
        Target {
            name: format!(
                "no participant worse by more than {:.0} %",
                100.0 * ADAPT_TARGET.1
            ),
            value: format!("worst {:+.1} %", 100.0 * worst_change),
            met: worst_change <= ADAPT_TARGET.1,
        },
    ];
    Ok(AdaptationResults {
        participants: rows,
        mean_change,
        worst_change,
        ceiling_mean_change,
        oracle_mean_change,
        habits_mean_change,
        targets,
    })
}
