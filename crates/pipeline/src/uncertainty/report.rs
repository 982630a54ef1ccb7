//! The report's sections of the uncertainty and adaptation stages: coverage, width and CRPS
//! tables with their targets, and the adaptation table.

use super::*;

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

fn num(v: f64) -> String {
    metrics::fmt_num(v, 3)
}

fn table(header: &[String], rows: Vec<Vec<String>>) -> String {
    let mut t = metrics::MarkdownTable::new(header.iter().map(String::as_str));
    for row in rows {
        // Rows are built here with the header's width.
        let _ = t.push_row(row);
    }
    t.render()
}

fn targets_list(s: &mut String, targets: &[Target]) {
    use std::fmt::Write as _;
    for t in targets {
        let _ = writeln!(
            s,
            "- {}: {} — {}",
            t.name,
            t.value,
            if t.met { "met" } else { "**not met**" }
        );
    }
    s.push('\n');
}

/// The report's section on probabilistic forecasts and adaptation.
pub fn report_section(
    s: &mut String,
    u: Option<&UncertaintyResults>,
    a: Option<&AdaptationResults>,
) {
    use std::fmt::Write as _;
    let Some(u) = u else {
        return;
    };
    let sp = &u.split;
    let _ = writeln!(s, "## Probabilistic forecasts on held-out participants\n");
    let _ = writeln!(
        s,
        "A population LSTM trained for {} epochs on {} runs of the training participants of a \
         participant split; intervals calibrated (split conformal, per step) on {} windows of \
         the calibration participants' runs ({}), scored on {} windows of the test \
         participants' runs ({}). LSTM head: {}; the baselines' intervals come from their own \
         residuals on the same calibration windows.\n",
        sp.epochs,
        sp.train_runs,
        sp.calibration_windows,
        sp.calibration_runs.join(", "),
        sp.test_windows,
        sp.test_runs.join(", "),
        u.default_head.name()
    );
    let steps = u.lstm.values().next().map_or(0, |m| m.v.crps.len());
    let mut models: Vec<(String, &ModelScores)> = u
        .lstm
        .iter()
        .map(|(k, m)| (format!("LSTM ({})", k.name()), m))
        .collect();
    models.extend(u.baselines.iter().map(|(id, m)| (id.to_string(), m)));
    let step_cols = |what: &str| -> Vec<String> {
        let mut h = vec!["model".to_owned(), what.to_owned()];
        h.extend((1..=steps).map(|k| format!("{k} s")));
        h
    };
    let _ = writeln!(
        s,
        "Coverage per step, % (targets: 50 % intervals 47–53, 90 % intervals 88–92; the joint \
         row is the share of windows covered at all {steps} steps, CF-RNN's guarantee):\n"
    );
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in &c.intervals {
                let label = match row.mode {
                    ConformalMode::Marginal => format!("{ch} {:.0} %", 100.0 * row.level),
                    ConformalMode::Joint => format!(
                        "{ch} {:.0} % joint (all steps {})",
                        100.0 * row.level,
                        pct(row.joint_coverage)
                    ),
                };
                let mut r = vec![name.clone(), label];
                r.extend(row.coverage.iter().map(|&c| pct(c)));
                rows.push(r);
            }
        }
    }
    s.push_str(&table(&step_cols("interval"), rows));
    let _ = writeln!(s, "\nMean interval width per step, m/s:\n");
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in &c.intervals {
                let label = match row.mode {
                    ConformalMode::Marginal => format!("{ch} {:.0} %", 100.0 * row.level),
                    ConformalMode::Joint => format!("{ch} {:.0} % joint", 100.0 * row.level),
                };
                let mut r = vec![name.clone(), label];
                r.extend(row.width.iter().map(|&w| num(w)));
                rows.push(r);
            }
        }
    }
    s.push_str(&table(&step_cols("interval"), rows));
    let _ = writeln!(
        s,
        "\nOnline intervals (adaptive conformal inference): the same calibration scores, but \
         each test run's working level moves after every outcome that has become known (a \
         step-k outcome k s after its forecast), from the nominal level at the run's start. \
         The step size γ of each model and channel is chosen from {ACI_GAMMAS:?} on the \
         calibration participants alone (two folds by participant, each fold's runs given \
         online intervals from the other's scores; for each level the γ of the lowest mean interval \
         score wins). \
         Coverage per step, %; in brackets γ, the mean width at the last step, m/s, and the \
         largest share of windows of a step whose radius was held at the largest calibration \
         score, %:\n"
    );
    s.push_str(&table(
        &step_cols("interval"),
        online_table_rows(&models, |c| &c.online, |g| format!("{g}")),
    ));
    let _ = writeln!(
        s,
        "\nOnline intervals by DtACI (Gibbs and Candès 2024): one ACI expert per step size of \
         {:?}, the issued level their weighted mean, the weights moved by each expert's pinball \
         loss as outcomes become known (η {}, σ {}, the reference implementation's); nothing \
         is chosen on the calibration participants. In brackets the weight-averaged γ, the mean \
         width at the last step, m/s, and the largest saturated share, %:\n",
        metrics::DtAciConfigRaw::DEFAULT_GAMMAS,
        metrics::DtAciConfigRaw::DEFAULT_ETA,
        metrics::DtAciConfigRaw::DEFAULT_SIGMA,
    );
    s.push_str(&table(
        &step_cols("interval"),
        online_table_rows(&models, |c| &c.dtaci, |g| format!("{g:.3}")),
    ));
    let _ = writeln!(
        s,
        "\nCRPS per step, m/s (each model's distribution recalibrated on the calibration runs; \
         lower is better):\n"
    );
    let mut h = step_cols("channel");
    h.push("mean".to_owned());
    let mut rows = Vec::new();
    for (name, m) in &models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            let mut r = vec![name.clone(), ch.to_owned()];
            r.extend(c.crps.iter().map(|&v| num(v)));
            r.push(num(c.crps_mean));
            rows.push(r);
        }
    }
    s.push_str(&table(&h, rows));
    let _ = writeln!(s, "\nTargets (default head):\n");
    targets_list(s, &u.targets);
    let Some(a) = a else {
        return;
    };
    let _ = writeln!(s, "## Adaptation to one driver\n");
    let _ = writeln!(
        s,
        "The population model fine-tuned on each test participant's first run (learning rate \
         from {ADAPT_LRS:?} picked by the speed RMSE on the run's held-back end, its last 25 %; \
         the population model kept unless the gain there is significant: blocks of \
         {GUARD_BLOCK} windows, one-sided at 5 %; an adapted model is the population \
         weights moved {ADAPT_BLEND} of the way to the fine-tuned ones), scored on the \
         participant's \
         other run: 5-s speed RMSE (protocol 2) and the closed-loop drive's speed RMSE \
         (protocol 3), m/s. The held-back column is what the guard saw: population → adapted \
         speed RMSE on the first run's held-back end.\n"
    );
    let oracle = a.oracle_mean_change.is_some();
    let mut header: Vec<String> = [
        "participant",
        "adapted on",
        "scored on",
        "lr",
        "held-back",
        "5-s RMSE population",
        "5-s RMSE adapted",
        "change %",
        "ceiling (in-sample)",
    ]
    .iter()
    .map(|h| (*h).to_owned())
    .collect();
    if oracle {
        header.extend(
            [
                "limit: the run's driver",
                "its state, habits known",
                "its state, population",
            ]
            .map(str::to_owned),
        );
    }
    header.extend([
        "drive RMSE population".to_owned(),
        "drive RMSE adapted".to_owned(),
    ]);
    let rows = a
        .participants
        .iter()
        .map(|r| {
            let mut row = vec![
                r.driver.clone(),
                r.adapt_run.clone(),
                r.eval_run.clone(),
                if r.kept_population {
                    "kept population".to_owned()
                } else {
                    format!("{:e}", r.lr)
                },
                format!(
                    "{} → {}",
                    num(r.holdback_population_rmse),
                    num(r.holdback_adapted_rmse)
                ),
                num(r.population_rmse),
                num(r.adapted_rmse),
                format!("{:+.1}", 100.0 * (r.adapted_rmse / r.population_rmse - 1.0)),
                format!(
                    "{} ({:+.1} %)",
                    num(r.ceiling_rmse),
                    100.0 * (r.ceiling_rmse / r.population_rmse - 1.0)
                ),
            ];
            if oracle && r.oracle.is_none() {
                row.extend(["–", "–", "–"].map(str::to_owned));
            }
            if let Some(o) = r.oracle {
                row.push(format!(
                    "{} ({:+.1} %)",
                    num(o.run),
                    100.0 * (o.run / r.population_rmse - 1.0)
                ));
                row.push(format!(
                    "{} ({:+.1} %)",
                    num(o.participant),
                    100.0 * (o.participant / o.population - 1.0)
                ));
                row.push(num(o.population));
            }
            row.extend([num(r.population_drive_rmse), num(r.adapted_drive_rmse)]);
            row
        })
        .collect();
    s.push_str(&table(&header, rows));
    let _ = writeln!(
        s,
        "\nThe ceiling column fine-tunes the population model on the scored run itself (rate \
         {:e}, in-sample, no guard): the most one run of fine-tuning can lower that run's error. \
         Its mean change: {:+.1} %.\n",
        ADAPT_LRS[ADAPT_LRS.len() - 1],
        100.0 * a.ceiling_mean_change
    );
    if let (Some(m), Some(h)) = (a.oracle_mean_change, a.habits_mean_change) {
        let _ = writeln!(
            s,
            "The last three 5-s columns use the virtual study's own driver as the forecaster: \
             the run replayed from the study's seed to every window's origin, then the mean \
             speed of {ORACLE_PATHS} futures with fresh attention noise, the Monte Carlo part of \
             the error removed. *The run's driver* knows the run's traits and the driver's \
             whole hidden state: no forecaster that sees only recordings, adapted or not, beats \
             it in expectation (mean change against the population model {:+.1} %). The other \
             two keep that state but draw each future's driver: around the participant's \
             habits (what a perfect adaptation to them could know; its change is against the \
             next column) or from the whole population, as if the history showed nothing of \
             the driver. Knowing the habits changes the error by {:+.1} % on average: an upper \
             estimate of what a driver's identity is worth to a 5-s forecast once the state is \
             known (a forecaster also reads the driver from the history).\n",
            100.0 * m,
            100.0 * h
        );
        let missing: Vec<&str> = a
            .participants
            .iter()
            .filter(|r| r.oracle.is_none())
            .map(|r| r.driver.as_str())
            .collect();
        if !missing.is_empty() {
            let _ = writeln!(
                s,
                "No oracle for {}: the scored run does not replay from the study's seed (a \
                 spoiled run the outlier rule kept); the means are over the others.\n",
                missing.join(", ")
            );
        }
    }
    let _ = writeln!(s, "Targets:\n");
    targets_list(s, &a.targets);
}

/// Rows of an online-interval table: per model, channel and level, the coverage per step, with
/// `γ` (formatted by `gamma`), the last step's mean width and the largest saturated share.
fn online_table_rows<'a>(
    models: &'a [(String, &'a ModelScores)],
    rows_of: impl Fn(&'a ChannelScores) -> &'a [OnlineRow],
    gamma: impl Fn(f64) -> String,
) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    for (name, m) in models {
        for (ch, c) in [("speed", &m.v), ("error", &m.err)] {
            for row in rows_of(c) {
                let mut r = vec![
                    name.clone(),
                    format!(
                        "{ch} {:.0} % (γ {}, {}, {})",
                        100.0 * row.level,
                        gamma(row.gamma),
                        row.width.last().map_or_else(String::new, |&w| num(w)),
                        pct(row.saturated.iter().copied().fold(0.0, f64::max))
                    ),
                ];
                r.extend(row.coverage.iter().map(|&c| pct(c)));
                rows.push(r);
            }
        }
    }
    rows
}
