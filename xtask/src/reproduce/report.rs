//! `report.md`: the reproduction, readable on its own.

use std::fmt::Write as _;

use metrics::{MarkdownTable, Table1Row, fmt_num};

use super::Results;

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
pub fn render(r: &Results) -> String {
    let mut s = String::new();
    let p1 = &r.protocol1;
    let _ = writeln!(
        s,
        "# Reproduction: LSTM encoder-decoder vs Enhanced Driver Model\n"
    );
    let _ = writeln!(
        s,
        "Configuration `{}` (seed {}), data: {}. {} runs, {} test runs ({}), {} training and {} test windows (30 s history, 5 s horizon, 1 Hz).\n",
        r.plan.name,
        r.seed,
        r.data.source,
        r.data.runs,
        r.data.test_runs.len(),
        r.data.test_runs.join(", "),
        r.data.train_windows,
        r.data.test_windows
    );
    if !r.data.removed.is_empty() {
        let _ = writeln!(s, "Removed as outliers: {}.\n", r.data.removed.join("; "));
    }

    let _ = writeln!(s, "## Table 1 analogue (protocol 1, the paper's)\n");
    let _ = writeln!(
        s,
        "The calibrated EDM is simulated over the whole run against the displayed advisory; the \
         LSTM forecasts 5 s ahead from the recorded history (RMSE over every forecast step). m/s.\n"
    );
    let rows: Vec<Table1Row> = p1
        .runs
        .iter()
        .map(|x| Table1Row {
            label: x.run_id.clone(),
            speed_lstm: x.lstm_v,
            speed_edm: x.edm_v,
            error_lstm: x.lstm_err,
            error_edm: x.edm_err,
        })
        .collect();
    match metrics::table1_markdown(&rows, 2) {
        Ok(t) => s += &t,
        Err(e) => {
            let _ = writeln!(s, "(table unavailable: {e})");
        }
    }
    let _ = writeln!(
        s,
        "\nThe paper's published values, for reference (its drivers, its data):\n"
    );
    s += &metrics::paper_table1_markdown();
    let wins1 = p1.runs.iter().filter(|x| x.lstm_v < x.edm_v).count();
    let _ = writeln!(
        s,
        "\nLSTM speed RMSE below the EDM's on {wins1} of {} test runs: {}.\n",
        p1.runs.len(),
        verdict(wins1 == p1.runs.len())
    );

    let _ = writeln!(s, "## Protocol 2: like for like\n");
    let _ = writeln!(
        s,
        "Every model forecasts the same 5-s windows from the same recorded state (physical models \
         restarted from the recorded time, position and speed at each window start). Tracking \
         error of a physical model: its speed minus the advisory at the position it reaches. m/s.\n"
    );
    let horizon = r
        .protocol2
        .values()
        .next()
        .map_or(0, |x| x.v_rmse_per_step.len());
    let mut header: Vec<String> = vec![
        "model".into(),
        "speed RMSE".into(),
        "error RMSE".into(),
        "speed bias".into(),
    ];
    for k in 1..=horizon {
        header.push(format!("speed RMSE {k} s"));
    }
    let rows = r
        .protocol2
        .iter()
        .map(|(name, x)| {
            let mut row = vec![
                name.clone(),
                fmt_num(x.v_rmse, 3),
                fmt_num(x.err_rmse, 3),
                fmt_num(x.v_bias, 3),
            ];
            row.extend(x.v_rmse_per_step.iter().map(|v| fmt_num(*v, 3)));
            row
        })
        .collect();
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    s += &table(&hdr, rows);
    let rows = r
        .protocol2_per_run
        .iter()
        .map(|x| {
            vec![
                x.run_id.clone(),
                fmt_num(x.lstm_v, 2),
                fmt_num(x.edm_v, 2),
                fmt_num(x.const_v, 2),
                fmt_num(x.lstm_err, 2),
                fmt_num(x.edm_err, 2),
            ]
        })
        .collect();
    let _ = writeln!(s, "\nPer test run:\n");
    s += &table(
        &[
            "run",
            "speed LSTM",
            "speed EDM",
            "speed const.",
            "error LSTM",
            "error EDM",
        ],
        rows,
    );
    let wins2 = r
        .protocol2_per_run
        .iter()
        .filter(|x| x.lstm_v < x.edm_v)
        .count();
    let werr = r
        .protocol2_per_run
        .iter()
        .filter(|x| x.lstm_err < x.edm_err)
        .count();
    let n = r.protocol2_per_run.len();
    let _ = writeln!(
        s,
        "\nLSTM below the EDM on every test run: speed {wins2}/{n} ({}), tracking error {werr}/{n} ({}).",
        verdict(wins2 == n),
        verdict(werr == n)
    );
    if let (Some(l), Some(c)) = (
        r.protocol2.get("LSTM-ED"),
        r.protocol2.get("constant speed"),
    ) {
        let gain_v = 100.0 * (1.0 - l.v_rmse / c.v_rmse);
        let gain_e = 100.0 * (1.0 - l.err_rmse / c.err_rmse);
        let _ = writeln!(
            s,
            "LSTM vs constant speed, averaged over the horizon: speed RMSE {gain_v:.1} % lower, tracking-error RMSE {gain_e:.1} % lower (target ≥ 20 %: {}).\n",
            verdict(gain_v >= 20.0 && gain_e >= 20.0)
        );
    }

    let _ = writeln!(s, "## Protocol 3: closed loop\n");
    let _ = writeln!(
        s,
        "Each model drives the whole test run on its own (the LSTM on its own predictions, seeded \
         with the first 30 s of the recording), against the same advisory and lights. RMSE over \
         the common time span; distances between the model's and the data's distributions.\n"
    );
    let rows = r
        .protocol3
        .iter()
        .map(|(name, x)| {
            let d = &x.distributions;
            vec![
                name.clone(),
                fmt_num(x.v_rmse, 2),
                fmt_num(x.err_rmse, 2),
                fmt_num(x.arrival_abs_s, 1),
                fmt_num(d.v_w1, 3),
                fmt_num(d.v_ks, 3),
                fmt_num(d.err_w1, 3),
                fmt_num(d.err_ks, 3),
                fmt_num(d.err_mean, 2),
                fmt_num(d.err_std, 2),
            ]
        })
        .collect();
    s += &table(
        &[
            "model",
            "speed RMSE",
            "error RMSE",
            "|Δ arrival| s",
            "speed W1",
            "speed KS",
            "error W1",
            "error KS",
            "error mean",
            "error sd",
        ],
        rows,
    );

    if let (Some(l), Some(e)) = (
        r.protocol3.get("LSTM-ED"),
        r.protocol3.get("EDM (calibrated)"),
    ) {
        let _ = writeln!(
            s,
            "\nClosed-loop speed RMSE of the LSTM below the EDM's: {}. A model trained on 5-s \
             forecasts from recorded history is never trained on its own output: errors that feed \
             back through its history (stop-and-go oscillation and overshoot, in the rollouts \
             looked at so far) show here and not in protocols 1–2. {}",
            verdict(l.v_rmse < e.v_rmse),
            if r.training.input_noise > 0.0 {
                format!(
                    "This model was trained with input noise σ = {} (`--input-noise`), which \
                     trades 5-s accuracy for closed-loop stability (docs/lstmed.md).",
                    r.training.input_noise
                )
            } else {
                "Training with noise on the history inputs (`--input-noise 0.03`) halves the \
                 closed-loop error at some cost in 5-s accuracy (docs/lstmed.md)."
                    .to_owned()
            }
        );
    }
    let _ = writeln!(s, "\n## EDM calibration (all runs)\n");
    let rows = r
        .calibration
        .mean
        .iter()
        .map(|(k, m)| vec![k.clone(), fmt_num(*m, 3), fmt_num(r.calibration.std[k], 3)])
        .collect();
    s += &table(&["parameter", "mean", "sd"], rows);

    let t = &r.training;
    let _ = writeln!(
        s,
        "\n## LSTM training\n\n{} epochs, best epoch {}, best validation loss {}, final training loss {} (scaled MSE); input noise {}.\n",
        t.epochs,
        t.best_epoch.map_or("-".into(), |e| e.to_string()),
        t.best_val_loss.map_or("-".into(), |v| fmt_num(v, 5)),
        fmt_num(t.final_train_loss, 5),
        if t.input_noise > 0.0 {
            format!("σ = {}", t.input_noise)
        } else {
            "none".to_owned()
        }
    );

    let _ = writeln!(s, "## Figures\n");
    for (f, what) in [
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
    ] {
        let _ = writeln!(
            s,
            "- [{f}](figures/{f}.png) ([svg](figures/{f}.svg)): {what}"
        );
    }

    let _ = writeln!(s, "\n## Time per stage\n");
    let rows = r
        .timings_s
        .iter()
        .map(|(k, v)| vec![k.clone(), fmt_num(*v, 1)])
        .collect();
    s += &table(&["stage", "seconds"], rows);
    s
}
