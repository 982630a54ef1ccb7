//! `report.md`: the reproduction, readable on its own, rendered from [`Results`] alone (so a
//! results file can be re-rendered without rerunning anything).
//!
//! Every sentence that states a result is computed from the results it is rendered from; the
//! effect of an option appears only in a report of a run that used it.

use std::fmt::Write as _;

use metrics::{MarkdownTable, Table1Row, fmt_num};

use crate::eval::Protocol1;
use crate::results::Results;
use crate::{ModelId, Result};

/// The figures the report links, with what each shows (the files `figures::render` makes).
pub const FIGURES: [(&str, &str); 14] = [
    (
        "fig3_run",
        "one run's speed and tracking error against the advisory (paper Fig. 3)",
    ),
    (
        "fig4_cohort",
        "every run's speed over position with the speed limit (Fig. 4)",
    ),
    (
        "fig6_parameters",
        "calibrated EDM parameter distributions (Fig. 6)",
    ),
    (
        "fig7_predictions",
        "EDM and LSTM predictions against the data for one test run (Fig. 7)",
    ),
    (
        "fig8_speed_hist",
        "speed distributions of data, LSTM and EDM (Fig. 8)",
    ),
    ("fig9_error_hist", "tracking-error distributions (Fig. 9)"),
    ("horizon_rmse", "speed RMSE per horizon step, protocol 2"),
    (
        "closed_loop",
        "every test run's closed-loop drive (protocol 3; the first 12 runs) in time and in \
         position: data, the EDMs fitted to the run, the LSTM and the hybrids on the advisory fit",
    ),
    (
        "energy_lost",
        "energy lost to imperfect following, every run by participant",
    ),
    (
        "energy_run",
        "one test run's energy over position: recorded, advisory, models",
    ),
    (
        "advise_profiles_ev",
        "advisory profiles over position, electric vehicle: limit, paper, eco, human-aware",
    ),
    (
        "advise_scatter_ev",
        "held-out participants' energy against travel time per advisory, electric vehicle",
    ),
    (
        "advise_profiles_ice",
        "advisory profiles over position, conventional vehicle",
    ),
    (
        "advise_scatter_ice",
        "held-out participants' energy against travel time per advisory, conventional vehicle",
    ),
];

fn table(header: &[&str], rows: Vec<Vec<String>>) -> String {
    let mut t = MarkdownTable::new(header.iter().copied());
    for row in rows {
        // Rows are built here with the header's width.
        let _ = t.push_row(row);
    }
    t.render()
}

fn verdict(yes: bool) -> &'static str {
    if yes { "yes" } else { "**no**" }
}

/// Renders the report.
pub fn render(r: &Results) -> Result<String> {
    let mut s = String::new();
    let p1 = r.protocol1()?;
    let d = &r.data;
    let _ = writeln!(
        s,
        "# Reproduction: LSTM encoder-decoder vs Enhanced Driver Model\n"
    );
    let _ = writeln!(
        s,
        "Configuration `{}` (seed {}), data: {}. {} runs: {} training, {} test ({}); validation \
         windows {}; {} training, {} validation and {} test windows (30 s history, 5 s horizon, \
         1 Hz).\n",
        r.plan.name,
        r.plan.seed,
        d.source,
        d.runs,
        d.train_runs,
        d.test_runs.len(),
        d.test_runs.join(", "),
        match r.plan.split {
            dataset::learning::SplitSpec::RunTail { val_fraction, .. } => format!(
                "from the last {:.0} % of {} training runs",
                100.0 * val_fraction,
                d.val_runs.len()
            ),
            _ if d.val_runs.is_empty() => {
                "none (a fixed number of epochs, no early stopping)".to_owned()
            }
            _ => format!(
                "from {} held-out runs ({})",
                d.val_runs.len(),
                d.val_runs.join(", ")
            ),
        },
        d.train_windows,
        d.val_windows,
        d.test_windows
    );
    if !d.removed.is_empty() {
        let _ = writeln!(s, "Removed as outliers: {}.\n", d.removed.join("; "));
    }
    protocol1_section(&mut s, &p1);
    protocol2_section(&mut s, r);
    protocol3_section(&mut s, r);
    crate::uncertainty::report_section(&mut s, r.uncertainty.as_ref(), r.adaptation.as_ref());
    energy_section(&mut s, r);
    if let Some(a) = &r.advise {
        advise_section(&mut s, a);
    }
    calibration_section(&mut s, r);
    training_section(&mut s, r);
    crate::eval::residual::report_section(&mut s, r.hybrid_residual.as_ref());
    crate::eval::select::report_section(&mut s, r.hybrid_select.as_ref());
    crate::eval::joint::report_section(&mut s, r.hybrid_joint.as_ref());
    let _ = writeln!(s, "## Figures\n");
    for (f, what) in FIGURES {
        let _ = writeln!(
            s,
            "- [{f}](figures/{f}.png) ([svg](figures/{f}.svg)): {what}"
        );
    }
    if r.uncertainty.is_some() {
        let (f, what) = (crate::uncertainty::FIGURE, crate::uncertainty::FIGURE_WHAT);
        let _ = writeln!(
            s,
            "- [{f}](figures/{f}.png) ([svg](figures/{f}.svg)): {what}"
        );
    }
    if let Some(t) = &r.timings_s {
        let _ = writeln!(s, "\n## Time per stage\n");
        let mut rows: Vec<Vec<String>> = t
            .stages
            .iter()
            .map(|(k, v)| vec![k.to_string(), fmt_num(*v, 1)])
            .collect();
        rows.push(vec!["total".to_owned(), fmt_num(t.total, 1)]);
        s += &table(&["stage", "seconds"], rows);
    }
    Ok(s)
}

fn protocol1_section(s: &mut String, p1: &Protocol1) {
    let _ = writeln!(s, "## Table 1 analogue (protocol 1, the paper's)\n");
    let _ = writeln!(
        s,
        "Compared, as the paper computes it: the EDM calibrated to each test run with the route's \
         speed limit as its reference, then shown the run's advisory and simulated over the \
         whole run; its tracking error is its speed minus the advisory the recording shows at \
         the same time, so its speed and error RMSEs are equal. Beside it, the LSTM forecasting \
         5 s ahead from the recorded history (RMSE over every forecast step). The columns do \
         not measure the same thing: the EDM drifts over a whole run, the LSTM restarts from \
         the truth every second (protocol 2 compares like for like). m/s.\n"
    );
    let rows: Vec<Table1Row> = p1
        .runs
        .iter()
        .chain(std::iter::once(&p1.pooled))
        .map(|x| Table1Row {
            label: x.run_id.clone(),
            speed_lstm: x.lstm_v,
            speed_edm: x.edm_v,
            error_lstm: x.lstm_err,
            error_edm: x.edm_err,
        })
        .collect();
    match metrics::table1_markdown(&rows, 2) {
        Ok(t) => *s += &t,
        Err(e) => {
            let _ = writeln!(s, "(table unavailable: {e})");
        }
    }
    let _ = writeln!(
        s,
        "\nVariants, m/s: the same EDM's error at its own position (its speed minus the \
         advisory where it is), and the EDM calibrated against the displayed advisory instead \
         of the speed limit.\n"
    );
    let rows = p1
        .runs
        .iter()
        .chain(std::iter::once(&p1.pooled))
        .map(|x| {
            vec![
                x.run_id.clone(),
                fmt_num(x.edm_err_at_position, 2),
                fmt_num(x.advisory_fit_v, 2),
                fmt_num(x.advisory_fit_err, 2),
            ]
        })
        .collect();
    *s += &table(
        &[
            "run",
            "EDM error at own position",
            "advisory-fitted EDM speed",
            "advisory-fitted EDM error",
        ],
        rows,
    );
    let _ = writeln!(
        s,
        "\nThe paper's published values, for reference (its drivers, its data):\n"
    );
    *s += &metrics::paper_table1_markdown();
    let wins = p1.runs.iter().filter(|x| x.lstm_v < x.edm_v).count();
    let _ = writeln!(
        s,
        "\nLSTM speed RMSE below the EDM's on {wins} of {} test runs: {}.\n",
        p1.runs.len(),
        verdict(wins == p1.runs.len())
    );
}

fn protocol2_section(s: &mut String, r: &Results) {
    let p2 = &r.protocol2;
    let _ = writeln!(s, "## Protocol 2: like for like\n");
    let _ = writeln!(
        s,
        "Compared: every model forecasting the same 5-s windows from the same recorded state \
         (physical models restarted from the recorded time, position and speed at each window \
         start). Tracking error of a physical model: its speed minus the advisory at the \
         position it reaches. m/s.\n"
    );
    let horizon = p2
        .pooled
        .values()
        .next()
        .map_or(0, |x| x.v_rmse_per_step.len());
    let mut header: Vec<String> = ["model", "speed RMSE", "error RMSE", "speed bias"]
        .map(String::from)
        .to_vec();
    header.extend((1..=horizon).map(|k| format!("speed RMSE {k} s")));
    let rows = p2
        .pooled
        .iter()
        .map(|(id, x)| {
            let mut row = vec![
                id.to_string(),
                fmt_num(x.v_rmse, 3),
                fmt_num(x.err_rmse, 3),
                fmt_num(x.v_bias, 3),
            ];
            row.extend(x.v_rmse_per_step.iter().map(|v| fmt_num(*v, 3)));
            row
        })
        .collect();
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    *s += &table(&hdr, rows);
    let cell = |m: &std::collections::BTreeMap<ModelId, crate::eval::RunScore>,
                id: ModelId,
                f: fn(&crate::eval::RunScore) -> f64| {
        m.get(&id).map_or("-".to_owned(), |x| fmt_num(f(x), 2))
    };
    let rows = p2
        .per_run
        .iter()
        .map(|x| {
            vec![
                x.run_id.clone(),
                cell(&x.models, ModelId::LstmEd, |s| s.v_rmse),
                cell(&x.models, ModelId::EdmLimitFit, |s| s.v_rmse),
                cell(&x.models, ModelId::EdmOtherRun, |s| s.v_rmse),
                cell(&x.models, ModelId::EdmPopulation, |s| s.v_rmse),
                cell(&x.models, ModelId::ConstantSpeed, |s| s.v_rmse),
                cell(&x.models, ModelId::LstmEd, |s| s.err_rmse),
                cell(&x.models, ModelId::EdmLimitFit, |s| s.err_rmse),
            ]
        })
        .collect();
    let _ = writeln!(
        s,
        "\nPer test run (EDM: fitted to the speed limit on the run itself; other run: fitted on \
         the participant's other drive; population: the training runs' median parameters; `-`: \
         not measured):\n"
    );
    *s += &table(
        &[
            "run",
            "speed LSTM",
            "speed EDM",
            "speed EDM other run",
            "speed EDM population",
            "speed const.",
            "error LSTM",
            "error EDM",
        ],
        rows,
    );
    let below = |f: fn(&crate::eval::RunScore) -> f64| {
        p2.per_run
            .iter()
            .filter(|x| {
                match (
                    x.models.get(&ModelId::LstmEd),
                    x.models.get(&ModelId::EdmLimitFit),
                ) {
                    (Some(l), Some(e)) => f(l) < f(e),
                    _ => false,
                }
            })
            .count()
    };
    let (wv, we, n) = (below(|s| s.v_rmse), below(|s| s.err_rmse), p2.per_run.len());
    let _ = writeln!(
        s,
        "\nLSTM below the EDM fitted to each run (in sample) on every test run: speed {wv}/{n} \
         ({}), tracking error {we}/{n} ({}).",
        verdict(wv == n),
        verdict(we == n)
    );
    if let (Some(l), Some(c)) = (
        p2.pooled.get(&ModelId::LstmEd),
        p2.pooled.get(&ModelId::ConstantSpeed),
    ) {
        let gain_v = 100.0 * (1.0 - l.v_rmse / c.v_rmse);
        let gain_e = 100.0 * (1.0 - l.err_rmse / c.err_rmse);
        let _ = writeln!(
            s,
            "LSTM vs constant speed, averaged over the horizon: speed RMSE {gain_v:.1} % lower, \
             tracking-error RMSE {gain_e:.1} % lower (target ≥ 20 %: {}).\n",
            verdict(gain_v >= 20.0 && gain_e >= 20.0)
        );
    }
}

fn protocol3_section(s: &mut String, r: &Results) {
    let p3 = &r.protocol3;
    let _ = writeln!(s, "## Protocol 3: closed loop\n");
    let _ = writeln!(
        s,
        "Compared: each model driving the whole test run on its own (the LSTM on its own \
         predictions, seeded with the first 30 s of the recording), against the same advisory \
         and lights. RMSE over the common time span, and in position (the model's speed where it \
         reaches each recorded sample's position, which does not punish meeting one light at \
         another time); distances between the model's and the data's distributions.\n"
    );
    let rows = p3
        .pooled
        .iter()
        .map(|(id, x)| {
            let d = &x.distributions;
            vec![
                id.to_string(),
                fmt_num(x.v_rmse, 2),
                fmt_num(x.v_rmse_position, 2),
                fmt_num(x.err_rmse, 2),
                fmt_num(x.arrival_abs_s, 1),
                fmt_num(d.v_w1, 3),
                fmt_num(d.v_ks, 3),
                fmt_num(d.err_w1, 3),
                fmt_num(d.err_ks, 3),
                fmt_num(d.a_w1, 3),
                fmt_num(d.a_ks, 3),
                fmt_num(d.err_mean, 2),
                fmt_num(d.err_std, 2),
            ]
        })
        .collect();
    *s += &table(
        &[
            "model",
            "speed RMSE",
            "speed RMSE in position",
            "error RMSE",
            "|Δ arrival| s",
            "speed W1",
            "speed KS",
            "error W1",
            "error KS",
            "accel W1",
            "accel KS",
            "error mean",
            "error sd",
        ],
        rows,
    );
    let _ = writeln!(
        s,
        "\nPhysical checks of the same drives, summed over the test runs (`traces::sanity`, \
         default rules: speeding is more than max(2 m/s, 10 %) above the limit, a sign is served \
         below 2 m/s within 15 m of its line; violations count speeding episodes, red \
         crossings, signs not served, unfinished drives and clamped steps, the model's own \
         outputs set to 0; the recorded drives' counts first):\n"
    );
    let viol = |name: String, v: &traces::sanity::DriveViolations| {
        vec![
            name,
            v.total().to_string(),
            v.speeding_episodes.to_string(),
            fmt_num(v.speeding_s, 1),
            v.red_crossings.to_string(),
            v.signs_not_served.to_string(),
            v.light_stops.to_string(),
            v.unfinished.to_string(),
            v.clamped_steps.to_string(),
        ]
    };
    let mut rows = vec![viol("recorded".to_owned(), &p3.recorded_violations)];
    rows.extend(
        p3.pooled
            .iter()
            .map(|(id, x)| viol(id.to_string(), &x.violations)),
    );
    *s += &table(
        &[
            "drive",
            "violations",
            "speeding episodes",
            "speeding s",
            "red crossings",
            "signs not served",
            "stops at lights",
            "unfinished",
            "clamped steps",
        ],
        rows,
    );
    if let (Some(l), Some(e)) = (
        p3.pooled.get(&ModelId::LstmEd),
        p3.pooled.get(&ModelId::EdmLimitFit),
    ) {
        let _ = writeln!(
            s,
            "\nClosed-loop speed RMSE of the LSTM below the EDM's (fitted to the speed limit): {}. A model trained on 5-s \
             forecasts from recorded history never sees its own output while training; errors \
             that feed back through its history show here and not in protocols 1–2. {}",
            verdict(l.v_rmse < e.v_rmse),
            if r.training.input_noise > 0.0 {
                format!(
                    "This model was trained with input noise σ = {} (`--input-noise`).",
                    r.training.input_noise
                )
            } else {
                "This model was trained without input noise (the paper's setting); \
                 `--input-noise` is the option to try (docs/lstmed.md)."
                    .to_owned()
            }
        );
    }
}

/// The advise stage's section (also printed by `cargo xtask advise evaluate`).
pub fn advise_section(s: &mut String, a: &crate::advise::AdviseResults) {
    let _ = writeln!(s, "\n## Advisory design for human drivers\n");
    let oracle = a
        .designers
        .iter()
        .any(|d| d.starts_with(crate::advise::ORACLE_PREFIX));
    // The oracle's drivers are the held-out participants' own, or (`--truth-designers`) the
    // training participants'.
    let whose = if a.designers.iter().all(|d| {
        d.strip_prefix(crate::advise::ORACLE_PREFIX)
            .is_some_and(|id| a.held_out.iter().any(|h| h == id))
    }) {
        "the held-out participants' own stochastic drivers"
    } else {
        "the training participants' own stochastic drivers"
    };
    if oracle {
        // An oracle run must never read as a design method: say so before any number.
        let _ = writeln!(
            s,
            "**ORACLE (an upper bound, not a design method):** the human-aware advisories are \
             designed with {whose} ({}), on seeds disjoint from the evaluation's; the \
             `designers` columns are those oracle drives.\n",
            a.designers.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "Designers: {}. Held out: {} \
         ({} seeds each), each driving every advisory with their own stochastic driver. Per \
         advisory: perfect following, the designers' prediction, and the held-out drives \
         (mean energy and time, stops and red crossings, RMS tracking error, gap to perfect \
         following). See docs/advisory.md.\n",
        if oracle {
            format!("{whose} (ORACLE)")
        } else {
            format!(
                "the EDMs fitted to the {} runs of the training participants",
                a.designers.len()
            )
        },
        a.held_out.join(", "),
        a.seeds
    );
    for v in &a.vehicles {
        let _ = writeln!(
            s,
            "### {}\n\nEco budget (perfect-following time of `edm:{}`): {} s.\n",
            v.vehicle,
            crate::advise::PAPER_ADVISORY,
            fmt_num(v.eco_budget_s, 1),
        );
        for (name, d) in [
            ("human-aware", &v.design),
            ("human-aware:paper", &v.design_paper),
        ] {
            let _ = writeln!(
                s,
                "- `{name}`: budget {} s (designers' mean time); chosen accel {} m/s², decel {} \
                 m/s², green margin {} s, λ = {} J/s ({} of {} design points admissible).",
                fmt_num(d.budget_s, 1),
                fmt_num(d.accel_mps2, 2),
                fmt_num(d.decel_mps2, 2),
                fmt_num(d.green_margin_s, 1),
                fmt_num(d.time_price_j_per_s, 0),
                d.admissible,
                d.candidates
            );
        }
        s.push('\n');
        let rows = v
            .rows
            .iter()
            .map(|r| {
                vec![
                    r.advisory.clone(),
                    fmt_num(r.perfect_kwh_per_100km, 2),
                    fmt_num(r.perfect_time_s, 1),
                    fmt_num(r.designers_kwh_per_100km, 2),
                    fmt_num(r.designers_time_s, 1),
                    fmt_num(r.held_out_kwh_per_100km, 2),
                    fmt_num(r.held_out_time_s, 1),
                    fmt_num(r.stops, 1),
                    r.red_crossings.to_string(),
                    fmt_num(r.err_rms_mps, 2),
                    fmt_num(r.gap_pct, 1),
                ]
            })
            .collect();
        *s += &table(
            &[
                "advisory",
                "perfect kWh/100 km",
                "perfect s",
                "designers kWh/100 km",
                "designers s",
                "held-out kWh/100 km",
                "held-out s",
                "stops",
                "red",
                "err RMS m/s",
                "gap %",
            ],
            rows,
        );
        let ha = v.rows.iter().find(|r| r.advisory == "human-aware");
        if let Some(h) = ha {
            let beaten: Vec<&str> = v
                .rows
                .iter()
                .filter(|r| {
                    !r.advisory.starts_with("human-aware")
                        && r.held_out_time_s >= h.held_out_time_s
                        && r.held_out_kwh_per_100km <= h.held_out_kwh_per_100km
                })
                .map(|r| r.advisory.as_str())
                .collect();
            let _ = writeln!(
                s,
                "\nHuman-aware recovers {} % (paired standard error {} %) of the held-out \
                 drivers' loss against perfect following of the eco profile. Advisories at \
                 equal or longer held-out time with no more energy than the human-aware one: \
                 {}.\n",
                fmt_num(v.recovered_pct, 1),
                fmt_num(v.recovered_se_pct, 1),
                if beaten.is_empty() {
                    "none".to_owned()
                } else {
                    beaten.join(", ")
                }
            );
        }
        let p = &v.prediction;
        let _ = writeln!(
            s,
            "Do the designers predict the held-out drives? Over the {} advisories: energy \
             correlation {} (perfect following alone: {}), mean absolute error {} kWh/100 km; \
             human loss (energy above perfect following) correlation {}; time correlation {}, \
             mean absolute error {} s. Per light (crossing time mean ± sd, s; share of drives \
             stopping at it):\n",
            v.rows.len(),
            fmt_num(p.energy_corr, 2),
            fmt_num(p.perfect_energy_corr, 2),
            fmt_num(p.energy_mae, 2),
            fmt_num(p.gap_corr, 2),
            fmt_num(p.time_corr, 2),
            fmt_num(p.time_mae_s, 1),
        );
        let rows = v
            .lights
            .iter()
            .map(|l| {
                vec![
                    l.advisory.clone(),
                    l.signal.to_string(),
                    fmt_num(l.perfect_t_s, 1),
                    format!(
                        "{} ± {}",
                        fmt_num(l.designers_t_s, 1),
                        fmt_num(l.designers_sd_s, 1)
                    ),
                    fmt_num(l.designers_stop_share, 2),
                    format!(
                        "{} ± {}",
                        fmt_num(l.held_out_t_s, 1),
                        fmt_num(l.held_out_sd_s, 1)
                    ),
                    fmt_num(l.held_out_stop_share, 2),
                ]
            })
            .collect();
        *s += &table(
            &[
                "advisory",
                "light",
                "perfect s",
                "designers s",
                "designers stop",
                "held-out s",
                "held-out stop",
            ],
            rows,
        );
        s.push('\n');
    }
    if !a.lstm.is_empty() {
        let rows = a
            .lstm
            .iter()
            .map(|l| {
                vec![
                    l.advisory.clone(),
                    verdict(l.finished).to_owned(),
                    fmt_num(l.distance_m, 0),
                    fmt_num(l.time_s, 1),
                    fmt_num(l.kwh_per_100km, 2),
                    l.red_crossings.to_string(),
                ]
            })
            .collect();
        let _ = writeln!(
            s,
            "The learned model in closed loop from rest (the design does not use it):\n"
        );
        *s += &table(
            &["advisory", "finished", "m", "s", "kWh/100 km", "red"],
            rows,
        );
    }
}

fn energy_section(s: &mut String, r: &Results) {
    let e = &r.energy;
    let _ = writeln!(s, "\n## Energy ({}, {} model)\n", e.vehicle, e.backend);
    let _ = writeln!(
        s,
        "The vehicle's store energy (battery for an electric car, fuel for a conventional one) of \
         every recorded drive and of its advisory driven exactly; their difference is the energy \
         lost to imperfect following (negative: the driver used less than the advisory). A \
         position advisory driven exactly passes its stops without waiting, so its drive has no \
         standby time at lights and signs. Over all {} runs the drivers used {} % more than \
         their advisories (median run {} %).\n",
        e.runs.len(),
        fmt_num(e.lost_pct, 1),
        fmt_num(e.lost_pct_median, 1)
    );
    let rows = e
        .participants
        .iter()
        .map(|p| {
            vec![
                p.driver_id.clone(),
                p.runs.to_string(),
                fmt_num(p.recorded_kwh, 3),
                fmt_num(p.advisory_kwh, 3),
                fmt_num(p.lost_pct, 1),
            ]
        })
        .collect();
    *s += &table(
        &[
            "participant",
            "runs",
            "recorded kWh",
            "advisory kWh",
            "lost %",
        ],
        rows,
    );
    let _ = writeln!(
        s,
        "\nPer run (the EDM fitted to the run's advisory, in closed loop, in sample):\n"
    );
    let rows = e
        .runs
        .iter()
        .map(|x| {
            vec![
                x.run_id.clone(),
                fmt_num(x.distance_m, 0),
                fmt_num(x.recorded_kwh, 3),
                fmt_num(x.advisory_kwh, 3),
                fmt_num(x.lost_kwh, 3),
                fmt_num(x.lost_pct, 1),
                fmt_num(x.recorded_kwh_per_100km, 2),
                fmt_num(x.advisory_kwh_per_100km, 2),
                fmt_num(x.edm_kwh, 3),
                if x.recorded_followed { "yes" } else { "**no**" }.to_owned(),
            ]
        })
        .collect();
    *s += &table(
        &[
            "run",
            "m",
            "recorded kWh",
            "advisory kWh",
            "lost kWh",
            "lost %",
            "recorded kWh/100 km",
            "advisory kWh/100 km",
            "EDM kWh",
            "vehicle followed",
        ],
        rows,
    );
    let _ = writeln!(
        s,
        "\nEach closed-loop model's predicted energy against the recorded drive's, on the test \
         runs (protocol 3's drives; the recorded drive at the model's step; an unfinished drive \
         covers only the distance driven):\n"
    );
    let rows = e
        .models
        .iter()
        .map(|(id, m)| {
            vec![
                id.to_string(),
                fmt_num(m.mean_abs_pct, 1),
                fmt_num(m.mean_pct, 1),
                fmt_num(m.max_abs_pct, 1),
                m.unfinished.to_string(),
            ]
        })
        .collect();
    *s += &table(
        &[
            "model",
            "mean |error| %",
            "mean error %",
            "max |error| %",
            "unfinished",
        ],
        rows,
    );
    let ids: Vec<ModelId> = e
        .test_runs
        .first()
        .map(|t| t.models.keys().copied().collect())
        .unwrap_or_default();
    let mut header = vec!["run".to_owned(), "recorded kWh".to_owned()];
    header.extend(ids.iter().map(|id| format!("{id} %")));
    let rows = e
        .test_runs
        .iter()
        .map(|t| {
            let mut row = vec![
                t.run_id.clone(),
                t.models
                    .values()
                    .next()
                    .map_or("-".to_owned(), |m| fmt_num(m.recorded_kwh, 3)),
            ];
            row.extend(ids.iter().map(|id| {
                t.models.get(id).map_or("-".to_owned(), |m| {
                    let v = fmt_num(m.error_pct, 1);
                    if m.finished {
                        v
                    } else {
                        format!("{v} (unfinished)")
                    }
                })
            }));
            row
        })
        .collect();
    let _ = writeln!(s);
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    *s += &table(&header, rows);
}

fn calibration_section(s: &mut String, r: &Results) {
    let _ = writeln!(s, "\n## EDM calibration (all runs)\n");
    let p = &r.plan;
    // The plan's GA is `edm::reference_ga` with its population and generations replaced.
    let ga = edm::reference_ga();
    let _ = writeln!(
        s,
        "Genetic algorithm per run: population {}, at most {} generation{}{}, the named \
         calibrations in the first generation; costs {}.\n",
        p.population,
        p.generations,
        if p.generations == 1 { "" } else { "s" },
        ga.stall_generations.map_or(String::new(), |g| format!(
            " (a run stops after {g} generations without a {:e} relative gain)",
            ga.stall_tolerance
        )),
        match p.ga_precision {
            crate::plan::GaPrecision::F64 => "in f64 lanes",
            crate::plan::GaPrecision::F32 => {
                "with the laws in f32 lanes, each run's fit re-scored in f64 (docs/calibrate.md)"
            }
        }
    );
    for (name, c) in [
        (
            "the speed limit (the paper's reference)",
            &r.calibration.speed_limit,
        ),
        ("the displayed advisory", &r.calibration.advisory),
    ] {
        let _ = writeln!(
            s,
            "Fitted with {name} as the reference, over {} runs (at bound: runs whose value sits \
             at the gene's lower / upper bound):\n",
            c.runs.len()
        );
        let count = |n: Option<usize>| n.map_or("-".to_owned(), |n| n.to_string());
        let rows = c
            .stats
            .iter()
            .map(|x| {
                vec![
                    x.name.clone(),
                    fmt_num(x.mean, 3),
                    fmt_num(x.std, 3),
                    fmt_num(x.min, 3),
                    fmt_num(x.max, 3),
                    count(x.at_lower),
                    count(x.at_upper),
                ]
            })
            .collect();
        *s += &table(
            &[
                "parameter",
                "mean",
                "sd",
                "min",
                "max",
                "at lower bound",
                "at upper bound",
            ],
            rows,
        );
        s.push('\n');
    }
}

fn training_section(s: &mut String, r: &Results) {
    let t = &r.training;
    let _ = writeln!(
        s,
        "## LSTM training\n\n{} epochs, best epoch {}, best validation loss {}, final training \
         loss {} (scaled MSE); input noise {}; acceleration input: {}.\n",
        t.epochs,
        t.best_epoch.map_or("-".into(), |e| e.to_string()),
        t.best_val_loss.map_or("-".into(), |v| fmt_num(v, 5)),
        t.final_train_loss.map_or("-".into(), |v| fmt_num(v, 5)),
        if t.input_noise > 0.0 {
            format!("σ = {}", t.input_noise)
        } else {
            "none".to_owned()
        },
        match r.plan.accel {
            traces::learn::AccelInput::Recorded => "the recorded channel",
            traces::learn::AccelInput::BackwardDifference => {
                "the backward difference of the speed (as its closed loop computes it)"
            }
        }
    );
    if let Some(cap) = r.plan.spat_cap_s {
        let _ = writeln!(
            s,
            "SPaT input: the model also reads the time until the light ahead changes phase, from \
             the route's signal programs, capped at {cap} s (the paper's model does not).\n"
        );
    }
    if r.plan.decoder_known {
        let _ = writeln!(
            s,
            "Known horizon inputs: the decoder also reads the advisory and the light phase of \
             each of its steps (`--decoder-known`; the paper's model does not).\n"
        );
    }
    if let Some(d) = &r.plan.closed_loop_training {
        let _ = writeln!(
            s,
            "Closed-loop training (data as demonstrator): {} round(s), each letting the model \
             drive {} s from recorded states every {} s along every training run and \
             fine-tuning it for {} epochs on the recorded windows plus {} windows of its own \
             drives (the epochs above include them).\n",
            d.rounds,
            d.steps,
            d.every_steps,
            d.epochs,
            t.dad_windows
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
}

/// The diagnostic loss split (`cargo xtask advise evaluate --loss-split`; not part of the
/// results): what the held-out drivers' loss against perfect following consists of.
pub fn loss_split_section(s: &mut String, splits: &[crate::advise::LossSplit]) {
    if splits.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n## What the held-out loss consists of (diagnostic)\n\nHeld-out drives of each \
         advisory: all, split by whether the drive stops at a light, and the same drives \
         (same traits, same random stream) with the attention noise, the offset or both \
         switched off. kWh/100 km, loss = energy above perfect following.\n"
    );
    let rows = splits
        .iter()
        .flat_map(|l| {
            let p = l.perfect_kwh_per_100km;
            [
                ("all", &l.all),
                ("no light stop", &l.no_light_stop),
                ("light stop", &l.light_stop),
                ("no noise", &l.no_noise),
                ("no offset", &l.no_offset),
                ("neither", &l.neither),
            ]
            .into_iter()
            .map(move |(n, c)| {
                vec![
                    l.vehicle.clone(),
                    l.advisory.clone(),
                    n.to_owned(),
                    c.drives.to_string(),
                    fmt_num(c.kwh_per_100km, 2),
                    if c.drives > 0 {
                        fmt_num(c.kwh_per_100km - p, 2)
                    } else {
                        "–".to_owned()
                    },
                    fmt_num(c.time_s, 1),
                    fmt_num(c.light_stops, 2),
                ]
            })
        })
        .collect();
    *s += &table(
        &[
            "vehicle",
            "advisory",
            "drives",
            "n",
            "kWh/100 km",
            "loss",
            "s",
            "light stops",
        ],
        rows,
    );
}
