//! Stage 7, figures: the paper's Figs. 3, 4, 6, 7, 8–9, the RMSE per horizon step and the two
//! energy figures, each rendered in memory as PNG and SVG (the caller writes them).

use metrics::figure::{self as fig, Parameter, RunSeries, Sample, Trajectory, Xy};
use metrics::{Bins, Figure, FigureSize};

use crate::calibration::Calibration;
use crate::data::StudyData;
use crate::energy::Energy;
use crate::eval::{Evaluation, TestCase};
use crate::progress::Stage;
use crate::{ModelId, PipelineError, Result};

/// One figure with its file stem (`fig3_run` → `fig3_run.png`, `fig3_run.svg`).
#[derive(Debug, Clone)]
pub struct NamedFigure {
    /// File stem, one of `report::FIGURES`.
    pub name: &'static str,
    /// The rendered figure.
    pub figure: Figure,
}

/// Renders every figure of the report, in `report::FIGURES` order.
pub fn render(
    data: &StudyData,
    calibration: &Calibration,
    cases: &[TestCase<'_>],
    ev: &Evaluation,
    energy: &Energy,
) -> Result<Vec<NamedFigure>> {
    let size = FigureSize::DEFAULT;
    let (Some(first), Some(f0), Some(d0)) =
        (cases.first(), ev.forecasts.first(), ev.drives.first())
    else {
        return Err(PipelineError::Empty {
            stage: Stage::Figures,
            what: "no test run to draw".to_owned(),
        });
    };
    let mut out = Vec::new();
    let mut push = |name, figure| out.push(NamedFigure { name, figure });

    // Fig. 3: one run against its advisory.
    push(
        "fig3_run",
        fig::run_figure(
            &format!(
                "Run {}: speed and tracking error against the advisory",
                first.id
            ),
            &RunSeries::from_run(first.run),
            size,
        )?,
    );

    // Fig. 4: every run over position with the speed limit.
    let runs: Vec<traces::Run> = data.bare_runs().cloned().collect();
    push(
        "fig4_cohort",
        fig::cohort_speed_figure_for(
            &format!(
                "{} runs: speed over position and the speed limit",
                runs.len()
            ),
            &runs,
            &data.route,
            size,
        )?,
    );

    // Fig. 6: calibrated parameter distributions.
    // The paper's calibration: the speed limit as the reference.
    let fits = calibration.speed_limit.all();
    let genes: Vec<Vec<f64>> = (0..edm::GENES.len())
        .map(|g| fits.iter().map(|f| f.params.to_genome()[g]).collect())
        .collect();
    let rmse: Vec<f64> = fits.iter().map(|f| f.rmse_mps).collect();
    let units = ["m/s²", "m/s²", "-", "m/s", "-"];
    let names = ["a", "b", "δ", "θ0", "C1"];
    let mut params: Vec<Parameter<'_>> = (0..edm::GENES.len())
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
    push(
        "fig6_parameters",
        fig::parameter_distributions(
            &format!(
                "EDM parameters fitted to the speed limit over {} runs",
                fits.len()
            ),
            &params,
            12,
            size,
        )?,
    );

    // Fig. 7: EDM and LSTM against the data for the first test run.
    let lstm = f0
        .by_model
        .get(&ModelId::LstmEd)
        .ok_or(PipelineError::Missing {
            stage: Stage::Figures,
            run_id: first.id.to_owned(),
            what: "LSTM forecasts",
        })?;
    let drive = |id: ModelId| {
        d0.by_model
            .get(&id)
            .map(|(r, _)| r)
            .ok_or(PipelineError::Missing {
                stage: Stage::Figures,
                run_id: first.id.to_owned(),
                what: "closed-loop drive",
            })
    };
    let dt = first.run_1hz.dt_s();
    let horizon = lstm.horizon;
    let (t1, v1, e1) = lstm.step(0, dt);
    let (t5, v5, e5) = lstm.step(horizon - 1, dt);
    let lead = format!("LSTM-ED, {horizon} s ahead");
    let c1 = first.run_1hz.channels();
    let preds = [
        Trajectory::from_run(
            "EDM fitted to speed limit, whole run (protocol 1)",
            drive(ModelId::EdmLimitFit)?,
        ),
        Trajectory::from_run("LSTM-ED, closed loop (protocol 3)", drive(ModelId::LstmEd)?),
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
    push(
        "fig7_predictions",
        fig::prediction_figure(
            &format!("Test run {}: predictions against the data", first.id),
            &Trajectory::from_run("data", first.run_1hz),
            Some(Xy::new(&c1.t_s, &c1.v_ref_mps)),
            &preds,
            size,
        )?,
    );

    // Figs. 8–9: distributions of speed and tracking error on the test runs.
    let cat = |f: fn(&traces::Channels) -> &[f64]| -> Vec<f64> {
        cases
            .iter()
            .flat_map(|c| f(c.run_1hz.channels()).iter().copied())
            .collect()
    };
    let data_v = cat(|c| &c.v_mps);
    let data_e = cat(|c| &c.err_mps);
    let of_lstm = |f: fn(&crate::eval::RunForecasts) -> &[f64]| -> Vec<f64> {
        ev.forecasts
            .iter()
            .filter_map(|c| c.by_model.get(&ModelId::LstmEd))
            .flat_map(|r| f(r).iter().copied())
            .collect()
    };
    let lstm_v = of_lstm(|r| &r.v.pred);
    let lstm_e = of_lstm(|r| &r.err.pred);
    let of_edm = |f: fn(&traces::Run) -> &[f64]| -> Vec<f64> {
        ev.drives
            .iter()
            .filter_map(|c| c.by_model.get(&ModelId::EdmLimitFit))
            .flat_map(|(r, _)| f(r).iter().copied())
            .collect()
    };
    let edm_v = of_edm(|r| &r.channels().v_mps);
    let edm_e = of_edm(|r| &r.channels().err_mps);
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
        push(
            name,
            fig::histogram_comparison(title, desc, &samples, &bins, size)?,
        );
    }

    // RMSE per horizon step, protocol 2.
    let series: Vec<(&str, &Vec<f64>)> = ev
        .protocol2
        .pooled
        .iter()
        .map(|(k, s)| (k.label(), &s.v_rmse_per_step))
        .collect();
    let samples: Vec<Sample<'_>> = series.iter().map(|(k, v)| Sample::new(k, v)).collect();
    push(
        "horizon_rmse",
        fig::horizon_rmse_figure(
            "Speed RMSE per horizon step, like-for-like forecasts (protocol 2)",
            "speed RMSE (m/s)",
            dt,
            &samples,
            size,
        )?,
    );

    // Every test run's closed loop (protocol 3), in time and in position.
    push("closed_loop", closed_loop(cases, ev)?);

    // Energy lost to imperfect following, per participant.
    let e = &energy.results;
    let mut by_driver: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for r in &e.runs {
        by_driver.entry(&r.driver_id).or_default().push(r.lost_pct);
    }
    let groups: Vec<Sample<'_>> = by_driver.iter().map(|(id, v)| Sample::new(id, v)).collect();
    push(
        "energy_lost",
        fig::strip_figure(
            &format!(
                "Energy lost to imperfect following, by participant ({})",
                e.vehicle
            ),
            "recorded − advisory (% of the advisory's energy)",
            &groups,
            size,
        )?,
    );

    // One test run's cumulative energy over position.
    let (run_id, curves) = &energy.curves;
    let named: Vec<fig::Curve<'_>> = curves
        .iter()
        .map(|c| fig::Curve::new(&c.name, Xy::new(&c.x_m, &c.kwh)))
        .collect();
    push(
        "energy_run",
        fig::curves_figure(
            &format!(
                "Test run {run_id}: energy used over position ({})",
                e.vehicle
            ),
            "position (m)",
            "energy used (kWh)",
            &named,
            size,
        )?,
    );
    Ok(out)
}

/// The advise stage's figures, in `report::FIGURES` order: per vehicle (the electric one
/// first) the profiles over position and the held-out participants' energy against time.
pub fn advise(a: &crate::advise::Advise) -> Result<Vec<NamedFigure>> {
    let size = FigureSize::DEFAULT;
    let mut out = Vec::new();
    let mut order: Vec<usize> = (0..a.results.vehicles.len()).collect();
    // Electric first, whatever the plan's vehicle.
    order.sort_by_key(|&i| a.results.vehicles[i].vehicle != crate::advise::ELECTRIC_VEHICLE);
    for (i, (profiles, scatter)) in order.into_iter().zip([
        ("advise_profiles_ev", "advise_scatter_ev"),
        ("advise_profiles_ice", "advise_scatter_ice"),
    ]) {
        let v = &a.results.vehicles[i];
        let curves: Vec<fig::Curve<'_>> = a.profiles[i]
            .iter()
            .map(|(name, adv)| fig::Curve::new(name, Xy::new(adv.knots(), adv.speeds())))
            .collect();
        out.push(NamedFigure {
            name: profiles,
            figure: fig::curves_figure(
                &format!("Advisory profiles over position ({})", v.vehicle),
                "position (m)",
                "advised speed (m/s)",
                &curves,
                size,
            )?,
        });
        let mut names: Vec<&str> = Vec::new();
        for p in &v.points {
            if !names.contains(&p.advisory.as_str()) {
                names.push(&p.advisory);
            }
        }
        // The paper advisories other than the budget's one would crowd the chart.
        let keep = |n: &str| !n.starts_with("edm:") || n.ends_with(crate::advise::PAPER_ADVISORY);
        let series: Vec<(String, Vec<f64>, Vec<f64>)> = names
            .iter()
            .filter(|n| keep(n))
            .map(|n| {
                let pts = v.points.iter().filter(|p| p.advisory == *n);
                (
                    (*n).to_owned(),
                    pts.clone().map(|p| p.time_s).collect(),
                    pts.map(|p| p.kwh_per_100km).collect(),
                )
            })
            .collect();
        let groups: Vec<fig::Curve<'_>> = series
            .iter()
            .map(|(n, x, y)| fig::Curve::new(n, Xy::new(x, y)))
            .collect();
        out.push(NamedFigure {
            name: scatter,
            figure: fig::scatter_figure(
                &format!(
                    "Held-out participants: energy against travel time ({})",
                    v.vehicle
                ),
                "travel time (s)",
                "energy (kWh/100 km)",
                &groups,
                size,
            )?,
        });
    }
    Ok(out)
}

/// Test runs drawn in [`closed_loop`] at most: the figure's height is bounded.
const CLOSED_LOOP_RUNS: usize = 12;

/// The closed-loop models drawn against each test run: the EDMs fitted to the run, the LSTM,
/// and the hybrids on the advisory fit (those the evaluation made).
const CLOSED_LOOP_MODELS: [ModelId; 6] = [
    ModelId::EdmAdvisoryFit,
    ModelId::EdmLimitFit,
    ModelId::LstmEd,
    ModelId::HybridAdvisoryFit,
    ModelId::HybridTrainedAdvisoryFit,
    ModelId::HybridJointFit,
];

/// One row per test run (the first [`CLOSED_LOOP_RUNS`]): speed against time on the left,
/// against position on the right, the recording and every closed-loop model that drove each
/// drawn run.
fn closed_loop(cases: &[TestCase<'_>], ev: &Evaluation) -> Result<Figure> {
    let n = cases.len().min(CLOSED_LOOP_RUNS);
    // Each case's drives found by its run id.
    let drives: Vec<&crate::eval::CaseDrives> = cases[..n]
        .iter()
        .map(|c| {
            ev.drives
                .iter()
                .find(|d| d.run_id == c.id)
                .ok_or(PipelineError::Missing {
                    stage: Stage::Figures,
                    run_id: c.id.to_owned(),
                    what: "closed-loop drives",
                })
        })
        .collect::<Result<_>>()?;
    let models: Vec<ModelId> = CLOSED_LOOP_MODELS
        .into_iter()
        .filter(|m| drives.iter().all(|d| d.by_model.contains_key(m)))
        .collect();
    let captions: Vec<[String; 2]> = cases[..n]
        .iter()
        .map(|c| {
            [
                format!("{}: speed over time", c.id),
                format!("{}: speed over position", c.id),
            ]
        })
        .collect();
    let curves: Vec<[Vec<fig::Curve<'_>>; 2]> = cases[..n]
        .iter()
        .zip(&drives)
        .map(|(case, d)| {
            let rec = case.run_1hz.channels();
            let mut by_t = vec![fig::Curve::new("data", Xy::new(&rec.t_s, &rec.v_mps))];
            let mut by_x = vec![fig::Curve::new("data", Xy::new(&rec.x_m, &rec.v_mps))];
            for m in &models {
                let c = d.by_model[m].0.channels();
                by_t.push(fig::Curve::new(m.label(), Xy::new(&c.t_s, &c.v_mps)));
                by_x.push(fig::Curve::new(m.label(), Xy::new(&c.x_m, &c.v_mps)));
            }
            [by_t, by_x]
        })
        .collect();
    let panels: Vec<fig::Panel<'_>> = curves
        .iter()
        .zip(&captions)
        .flat_map(|([t, x], [ct, cx])| {
            [
                fig::Panel {
                    caption: ct,
                    x_desc: "time (s)",
                    y_desc: "speed (m/s)",
                    curves: t,
                },
                fig::Panel {
                    caption: cx,
                    x_desc: "position (m)",
                    y_desc: "speed (m/s)",
                    curves: x,
                },
            ]
        })
        .collect();
    let shown = if n < cases.len() {
        format!(" (the first {n} of {})", cases.len())
    } else {
        String::new()
    };
    let height = (300 * n as u32).clamp(FigureSize::MIN_SIDE.max(700), FigureSize::MAX_SIDE);
    Ok(fig::panels_figure(
        &format!("Closed loop (protocol 3): every test run{shown}"),
        2,
        &panels,
        FigureSize::new(1800, height)?,
    )?)
}
