//! The report's figures (paper Figs. 3, 4, 6, 7, 8–9, and RMSE per horizon step), each written
//! as PNG and SVG, atomically.

use std::path::Path;

use edm::RunFit;
use metrics::figure::{self as fig, Parameter, RunSeries, Sample, Trajectory, Xy};
use metrics::{Bins, Figure, FigureSize};
use traces::{Route, Run};

use super::Evaluation;
use super::eval::TestRun;

fn save(dir: &Path, name: &str, fig: &Figure) -> anyhow::Result<()> {
    dataset::atomic::write_bytes_atomic(&dir.join(format!("{name}.png")), &fig.png)?;
    dataset::atomic::write_bytes_atomic(&dir.join(format!("{name}.svg")), fig.svg.as_bytes())?;
    Ok(())
}

/// Writes every figure into `out/figures/`.
pub fn write_all(
    out: &Path,
    route: &Route,
    runs: &[Run],
    fits: &[RunFit],
    tests: &[TestRun<'_>],
    ev: &Evaluation,
) -> anyhow::Result<()> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir)?;
    let size = FigureSize::DEFAULT;
    let first = &tests[0];

    // Fig. 3: one run against its advisory.
    let series = RunSeries::from_run(first.run);
    let figure = fig::run_figure(
        &format!(
            "Run {}: speed and tracking error against the advisory",
            first.run.run_id()
        ),
        &series,
        size,
    )?;
    save(&dir, "fig3_run", &figure)?;

    // Fig. 4: every run over position with the speed limit.
    let figure = fig::cohort_speed_figure_for(
        &format!(
            "{} runs: speed over position and the speed limit",
            runs.len()
        ),
        runs,
        route,
        size,
    )?;
    save(&dir, "fig4_cohort", &figure)?;

    // Fig. 6: calibrated parameter distributions.
    let genes: Vec<Vec<f64>> = (0..5)
        .map(|g| fits.iter().map(|f| f.params.to_genome()[g]).collect())
        .collect();
    let rmse: Vec<f64> = fits.iter().map(|f| f.rmse_mps).collect();
    let units = ["m/s²", "m/s²", "-", "m/s", "-"];
    let names = ["a", "b", "δ", "θ0", "C1"];
    let mut params: Vec<Parameter<'_>> = (0..5)
        .map(|g| Parameter {
            name: names[g],
            unit: units[g],
            values: &genes[g],
        })
        .collect();
    params.push(Parameter {
        name: "fit RMSE",
        unit: "m/s",
        values: &rmse,
    });
    let figure = fig::parameter_distributions(
        &format!("Calibrated EDM parameters over {} runs", fits.len()),
        &params,
        12,
        size,
    )?;
    save(&dir, "fig6_parameters", &figure)?;

    // Fig. 7: EDM and LSTM against the data for one test run.
    let c1 = first.run_1hz.channels();
    let (origins, f) = &ev.lstm[0];
    let horizon = f.v.pred.len() / origins.len().max(1);
    let step = |k: usize| -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let t = origins.iter().map(|&o| c1.t_s[o + k + 1]).collect();
        let v = (0..origins.len())
            .map(|i| f.v.pred[i * horizon + k])
            .collect();
        let e = (0..origins.len())
            .map(|i| f.err.pred[i * horizon + k])
            .collect();
        (t, v, e)
    };
    let (t1, v1, e1) = step(0);
    let (t5, v5, e5) = step(horizon - 1);
    let edm = &ev.edm_runs[0];
    let closed = &ev.lstm_runs[0];
    let lead = format!("LSTM-ED, {} s ahead", horizon);
    let preds = [
        Trajectory::from_run("EDM, whole run (protocol 1)", edm),
        Trajectory::from_run("LSTM-ED, closed loop (protocol 3)", closed),
        Trajectory {
            name: "LSTM-ED, 1 s ahead",
            t_s: &t1,
            v_mps: &v1,
            err_mps: &e1,
        },
        Trajectory {
            name: &lead,
            t_s: &t5,
            v_mps: &v5,
            err_mps: &e5,
        },
    ];
    let figure = fig::prediction_figure(
        &format!(
            "Test run {}: predictions against the data",
            first.run.run_id()
        ),
        &Trajectory::from_run("data", first.run_1hz),
        Some(Xy::new(&c1.t_s, &c1.v_ref_mps)),
        &preds,
        size,
    )?;
    save(&dir, "fig7_predictions", &figure)?;

    // Figs. 8–9: distributions of speed and tracking error on the test runs.
    let data_v: Vec<f64> = tests
        .iter()
        .flat_map(|t| t.run_1hz.channels().v_mps.clone())
        .collect();
    let data_e: Vec<f64> = tests
        .iter()
        .flat_map(|t| t.run_1hz.channels().err_mps.clone())
        .collect();
    let lstm_v: Vec<f64> = ev.lstm.iter().flat_map(|(_, f)| f.v.pred.clone()).collect();
    let lstm_e: Vec<f64> = ev
        .lstm
        .iter()
        .flat_map(|(_, f)| f.err.pred.clone())
        .collect();
    let edm_v: Vec<f64> = ev
        .edm_runs
        .iter()
        .flat_map(|r| r.channels().v_mps.clone())
        .collect();
    let edm_e: Vec<f64> = ev
        .edm_runs
        .iter()
        .flat_map(|r| r.channels().err_mps.clone())
        .collect();
    for (name, title, desc, d, l, e) in [
        (
            "fig8_speed_hist",
            "Speed on the test runs",
            "speed (m/s)",
            &data_v,
            &lstm_v,
            &edm_v,
        ),
        (
            "fig9_error_hist",
            "Tracking error on the test runs",
            "tracking error v − v_ref (m/s)",
            &data_e,
            &lstm_e,
            &edm_e,
        ),
    ] {
        let bins = Bins::covering(&[d, l, e], 40)?;
        let samples = [
            Sample::new("data", d),
            Sample::new("LSTM-ED (5-s forecasts)", l),
            Sample::new("EDM (whole run)", e),
        ];
        let figure = fig::histogram_comparison(title, desc, &samples, &bins, size)?;
        save(&dir, name, &figure)?;
    }

    // RMSE per horizon step, protocol 2.
    let models: Vec<(&String, &Vec<f64>)> = ev
        .protocol2
        .iter()
        .map(|(k, s)| (k, &s.v_rmse_per_step))
        .collect();
    let samples: Vec<Sample<'_>> = models.iter().map(|(k, v)| Sample::new(k, v)).collect();
    let figure = fig::horizon_rmse_figure(
        "Speed RMSE per horizon step, like-for-like forecasts (protocol 2)",
        "speed RMSE (m/s)",
        first.run_1hz.dt_s(),
        &samples,
        size,
    )?;
    save(&dir, "horizon_rmse", &figure)?;
    Ok(())
}
