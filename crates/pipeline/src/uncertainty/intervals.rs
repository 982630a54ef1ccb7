//! Intervals and scores of one model and channel: split-conformal radii from the calibration
//! runs, online intervals (ACI with its step size chosen on two calibration folds, and DtACI),
//! and the per-step coverage, width, CRPS and RMSE on the test runs, for the LSTM and for a
//! baseline.

use lstmed::Dist;
use metrics::{ConformalMode, ConformalRadii, PerStep};
use traces::learn::N_OUTPUTS;

use super::group::Group;
use super::types::{ChannelScores, IntervalRow, OnlineRow};
use super::{ACI_GAMMA, ACI_GAMMAS, LEVELS, Z75};
use crate::Result;

/// Channel `o` of a `[n, horizon, 2]` array.
fn channel(a: &[f64], o: usize) -> Vec<f64> {
    a.iter().skip(o).step_by(N_OUTPUTS).copied().collect()
}

/// Conformal radii of the three interval rows: 50 % and 90 % marginal, 90 % joint.
fn calibrate_rows(scores: &[f64], horizon: usize) -> Result<Vec<ConformalRadii>> {
    Ok(vec![
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[0], ConformalMode::Marginal)?,
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[1], ConformalMode::Marginal)?,
        ConformalRadii::calibrate(scores, horizon, 1.0 - LEVELS[1], ConformalMode::Joint)?,
    ])
}

/// How the test windows fall into runs and when their outcomes become known.
#[derive(Debug, Clone, Copy)]
pub(super) struct Timing<'a> {
    /// Origin time of every test window, s.
    pub(super) origin_s: &'a [f64],
    /// Lead time of every step, s.
    pub(super) lead_s: &'a [f64],
    /// Windows per test run, in order.
    pub(super) runs: &'a [usize],
}

impl<'a> Timing<'a> {
    /// The online-interval inputs of forecasts `center` (scaled by `scale`) of `actual`.
    fn forecasts(
        self,
        center: &'a [f64],
        scale: Option<&'a [f64]>,
        actual: &'a [f64],
    ) -> metrics::probabilistic::OnlineForecasts<'a> {
        metrics::probabilistic::OnlineForecasts {
            center,
            scale,
            actual,
            origin_s: self.origin_s,
            lead_s: self.lead_s,
            runs: self.runs,
        }
    }
}

/// The calibration runs' windows for choosing `γ`: origin times, windows per run and each
/// run's fold (by participant, alternating in sorted order).
#[derive(Debug, Clone)]
pub(super) struct CalFolds {
    /// Origin time of every calibration window, s.
    pub(super) origin_s: Vec<f64>,
    /// Windows per calibration run, in order.
    pub(super) runs: Vec<usize>,
    /// Fold (0 or 1) of every calibration run.
    pub(super) fold: Vec<usize>,
}

impl CalFolds {
    /// Folds of `group`'s runs by their drivers.
    pub(super) fn of(group: &Group, driver_of: impl Fn(&str) -> String) -> Self {
        let drivers: Vec<String> = group.runs.iter().map(|(id, _)| driver_of(id)).collect();
        let mut unique = drivers.clone();
        unique.sort();
        unique.dedup();
        let fold = drivers
            .iter()
            .map(|d| unique.iter().position(|u| u == d).unwrap_or(0) % 2)
            .collect();
        Self {
            origin_s: group.origin_s.clone(),
            runs: group.runs.iter().map(|r| r.1).collect(),
            fold,
        }
    }
}

/// The element indices (`[window, step]` flattened with `horizon`) of fold `f`'s windows, or of
/// the other fold's; and the fold's origins and run lengths.
fn fold_parts(
    folds: &CalFolds,
    f: usize,
    horizon: usize,
) -> (Vec<usize>, Vec<usize>, Vec<f64>, Vec<usize>) {
    let (mut own, mut other, mut origin, mut runs) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut w = 0;
    for (r, &len) in folds.runs.iter().enumerate() {
        let elems = (w * horizon)..((w + len) * horizon);
        if folds.fold[r] == f {
            own.extend(elems);
            origin.extend_from_slice(&folds.origin_s[w..w + len]);
            runs.push(len);
        } else {
            other.extend(elems);
        }
        w += len;
    }
    (own, other, origin, runs)
}

/// Per level of [`LEVELS`], the `γ` of [`ACI_GAMMAS`] whose online intervals on each
/// calibration fold, calibrated on the other, have the lowest mean interval score (Gneiting and
/// Raftery's proper score of a central `1 − α` interval `[l, u]`:
/// `u − l + (2/α)·(l − y)⁺ + (2/α)·(y − u)⁺`, which rewards coverage and narrowness together;
/// coverage alone would always take the largest step, whose intervals swing widely);
/// [`ACI_GAMMA`] when the calibration runs do not make two folds. Each level chooses alone: a
/// fast level costs little at 50 %, where it never nears 0, and saturates at 90 %.
pub(super) fn choose_gamma(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    folds: &CalFolds,
    lead_s: &[f64],
) -> Result<[f64; 2]> {
    let h = lead_s.len();
    let parts: Vec<_> = (0..2).map(|f| fold_parts(folds, f, h)).collect();
    if parts
        .iter()
        .any(|(own, other, _, _)| own.is_empty() || other.is_empty())
    {
        return Ok([ACI_GAMMA; 2]);
    }
    let pick = |v: &[f64], idx: &[usize]| -> Vec<f64> { idx.iter().map(|&i| v[i]).collect() };
    let mut best = [(f64::INFINITY, ACI_GAMMA); 2];
    for gamma in ACI_GAMMAS {
        let mut dev = [0.0; 2];
        for (own, other, origin, runs) in &parts {
            let cal = pick(scores, other);
            let (c, a) = (pick(center, own), pick(actual, own));
            let sc = scale.map(|s| pick(s, own));
            let timing = Timing {
                origin_s: origin,
                lead_s,
                runs,
            };
            for (j, level) in LEVELS.into_iter().enumerate() {
                let iv = online_intervals(&cal, &c, sc.as_deref(), &a, timing, gamma, level)?;
                let alpha = 1.0 - level;
                dev[j] += iv
                    .intervals
                    .lo
                    .iter()
                    .zip(&iv.intervals.hi)
                    .zip(&a)
                    .map(|((l, u), y)| u - l + 2.0 / alpha * ((l - y).max(0.0) + (y - u).max(0.0)))
                    .sum::<f64>()
                    / a.len() as f64;
            }
        }
        for (b, d) in best.iter_mut().zip(dev) {
            if d < b.0 {
                *b = (d, gamma);
            }
        }
    }
    Ok(best.map(|b| b.1))
}

/// Online intervals at nominal coverage `level` from the calibration `scores`, step size
/// `gamma`.
fn online_intervals(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
    gamma: f64,
    level: f64,
) -> Result<metrics::probabilistic::OnlineIntervals> {
    let cfg = metrics::AdaptiveConfigRaw {
        alpha: 1.0 - level,
        gamma,
    }
    .check()?;
    let f = timing.forecasts(center, scale, actual);
    Ok(metrics::probabilistic::adaptive_intervals(
        &cfg, scores, &f,
    )?)
}

/// Online intervals at every level of [`LEVELS`] from the calibration `scores`, step sizes
/// `gammas` (one per level).
fn online_rows(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
    gammas: [f64; 2],
) -> Result<Vec<OnlineRow>> {
    let mut rows = Vec::new();
    for (level, gamma) in LEVELS.into_iter().zip(gammas) {
        let on = online_intervals(scores, center, scale, actual, timing, gamma, level)?;
        let sc = on.intervals.scores(actual)?;
        rows.push(OnlineRow {
            level,
            gamma,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            saturated: on.saturated,
        });
    }
    Ok(rows)
}

/// DtACI's online intervals (the reference implementation's settings) at every level of
/// [`LEVELS`] from the calibration `scores`.
fn dtaci_rows(
    scores: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    timing: Timing<'_>,
) -> Result<Vec<OnlineRow>> {
    let f = timing.forecasts(center, scale, actual);
    let mut rows = Vec::new();
    for level in LEVELS {
        let cfg = metrics::DtAciConfigRaw::with_alpha(1.0 - level).check()?;
        let on = metrics::probabilistic::dtaci_intervals(&cfg, scores, &f)?;
        let sc = on.online.intervals.scores(actual)?;
        rows.push(OnlineRow {
            level,
            gamma: on.mean_gamma.iter().sum::<f64>() / on.mean_gamma.len().max(1) as f64,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            saturated: on.online.saturated,
        });
    }
    Ok(rows)
}

/// Scores one channel on the test runs: intervals from `radii` (scaled by `scale` when given),
/// online intervals from the calibration `scores`, CRPS from `crps`, RMSE of `point`.
#[allow(clippy::too_many_arguments)]
fn channel_scores(
    radii: &[ConformalRadii],
    scores: &[f64],
    point: &[f64],
    center: &[f64],
    scale: Option<&[f64]>,
    actual: &[f64],
    crps: PerStep<metrics::probabilistic::MeanScore>,
    timing: Timing<'_>,
    gammas: [f64; 2],
) -> Result<ChannelScores> {
    let horizon = timing.lead_s.len();
    let mut intervals = Vec::new();
    for r in radii {
        let iv = match scale {
            Some(s) => r.intervals_scaled(center, s)?,
            None => r.intervals(center)?,
        };
        let sc = iv.scores(actual)?;
        intervals.push(IntervalRow {
            level: 1.0 - r.alpha,
            mode: r.mode,
            coverage: sc.steps.iter().map(|s| s.coverage).collect(),
            width: sc.steps.iter().map(|s| s.mean_width).collect(),
            joint_coverage: iv.joint_coverage(actual)?,
            radii: r.radii.clone(),
        });
    }
    let crps_steps: Vec<f64> = crps.steps.iter().map(|s| s.mean).collect();
    Ok(ChannelScores {
        intervals,
        online: online_rows(scores, center, scale, actual, timing, gammas)?,
        dtaci: dtaci_rows(scores, center, scale, actual, timing)?,
        crps_mean: crps_steps.iter().sum::<f64>() / crps_steps.len() as f64,
        crps: crps_steps,
        rmse: metrics::rmse_per_step(point, actual, horizon)?,
    })
}

/// Per-step factor `r50 / Φ⁻¹(0.75)` of a 50 % radius in units of the scale.
fn recalibration(r50: &ConformalRadii) -> Vec<f64> {
    r50.radii.iter().map(|r| (r / Z75).max(1e-6)).collect()
}

/// The LSTM's scores of one head and channel.
pub(super) fn lstm_channel(
    cal: &Dist,
    test: &Dist,
    cal_actual: &[f64],
    test_actual: &[f64],
    o: usize,
    timing: Timing<'_>,
    folds: &CalFolds,
) -> Result<(ChannelScores, Vec<ConformalRadii>)> {
    let h = test.horizon;
    let (cc, cs) = (channel(&cal.center, o), channel(&cal.scale, o));
    let scores = metrics::probabilistic::scaled_scores(&cc, &cs, cal_actual)?;
    let gammas = choose_gamma(&scores, &cc, Some(&cs), cal_actual, folds, timing.lead_s)?;
    let radii = calibrate_rows(&scores, h)?;
    let (tc, ts, tp) = (
        channel(&test.center, o),
        channel(&test.scale, o),
        channel(&test.point, o),
    );
    let factor = recalibration(&radii[0]);
    let crps = if test.quantiles.is_empty() {
        let sigma: Vec<f64> = ts
            .iter()
            .enumerate()
            .map(|(i, s)| s * factor[i % h])
            .collect();
        metrics::probabilistic::crps_gaussian_per_step(&tc, &sigma, test_actual, h)?
    } else {
        let k = test.levels.len();
        let mut q = Vec::with_capacity(tc.len() * k);
        for (i, c) in tc.iter().enumerate() {
            let (w, step) = (i / h, i % h);
            let base = ((w * h + step) * N_OUTPUTS + o) * k;
            for j in 0..k {
                q.push(c + factor[step] * (test.quantiles[base + j] - c));
            }
        }
        let levels = metrics::QuantileLevels::new(&test.levels)?;
        metrics::probabilistic::crps_quantiles_per_step(&levels, &q, test_actual, h)?
    };
    Ok((
        channel_scores(
            &radii,
            &scores,
            &tp,
            &tc,
            Some(&ts),
            test_actual,
            crps,
            timing,
            gammas,
        )?,
        radii,
    ))
}

/// A baseline's scores of one channel.
pub(super) fn baseline_channel(
    cal_pred: &[f64],
    cal_actual: &[f64],
    pred: &[f64],
    actual: &[f64],
    timing: Timing<'_>,
    folds: &CalFolds,
) -> Result<ChannelScores> {
    let h = timing.lead_s.len();
    let scores = metrics::probabilistic::abs_scores(cal_pred, cal_actual)?;
    let radii = calibrate_rows(&scores, h)?;
    let mut ms = vec![0.0f64; h];
    for (i, s) in scores.iter().enumerate() {
        ms[i % h] += s * s;
    }
    let n = (scores.len() / h) as f64;
    let rms: Vec<f64> = ms.iter().map(|m| (m / n).sqrt().max(1e-6)).collect();
    let sigma: Vec<f64> = (0..pred.len()).map(|i| rms[i % h]).collect();
    let crps = metrics::probabilistic::crps_gaussian_per_step(pred, &sigma, actual, h)?;
    let gammas = choose_gamma(&scores, cal_pred, None, cal_actual, folds, timing.lead_s)?;
    channel_scores(
        &radii, &scores, pred, pred, None, actual, crps, timing, gammas,
    )
}
