//! Renders every figure from synthetic, study-like data and writes the PNGs and SVGs to a
//! directory, to look at them: `cargo run -p metrics --example gallery -- /tmp/gallery`.
//!
//! The data are smooth deterministic curves (sums of sines), not a simulation: they only have
//! to look like runs so that the layout can be judged.

use std::path::PathBuf;

use metrics::figure::{
    Curve, Panel, Parameter, RunSeries, Sample, Trajectory, Xy, cohort_speed_figure,
    histogram_comparison, horizon_rmse_figure, panels_figure, parameter_distributions,
    prediction_figure, run_figure,
};
use metrics::{Bins, Figure, FigureSize};

/// Channels of one synthetic drive.
struct Drive {
    t: Vec<f64>,
    x: Vec<f64>,
    v: Vec<f64>,
    v_ref: Vec<f64>,
    err: Vec<f64>,
}

/// A stepped advisory over 480 s at 10 Hz, with stops, and a driver following it with lag.
fn drive(seed: f64) -> Drive {
    let t: Vec<f64> = (0..4800).map(|i| f64::from(i) * 0.1).collect();
    let v_ref: Vec<f64> = t
        .iter()
        .map(|&t| match t {
            t if t < 10.0 => 1.1 * t,
            t if t < 110.0 => 11.0,
            t if t < 125.0 => 11.0 - 0.73 * (t - 110.0),
            t if t < 135.0 => 0.0,
            t if t < 155.0 => 0.9 * (t - 135.0),
            t if t < 300.0 => 18.0,
            t if t < 320.0 => 18.0 - 0.4 * (t - 300.0),
            t if t < 450.0 => 10.0,
            t => (10.0 - 0.4 * (t - 450.0)).max(0.0),
        })
        .collect();
    let mut v = Vec::with_capacity(t.len());
    let mut cur = 0.0f64;
    for (i, &r) in v_ref.iter().enumerate() {
        let wobble = 0.6 * (0.05 * t[i] + seed).sin() + 0.3 * (0.31 * t[i] + 2.0 * seed).sin();
        cur += 0.1 * 0.8 * (r + wobble * (r / 18.0) + 0.4 * seed.cos() - cur);
        v.push(cur.max(0.0));
    }
    let err: Vec<f64> = v.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let mut x = Vec::with_capacity(t.len());
    let mut acc = 0.0;
    for &s in &v {
        acc += 0.1 * s;
        x.push(acc);
    }
    Drive {
        t,
        x,
        v,
        v_ref,
        err,
    }
}

/// The data and a model over time and over position, for one row of the closed-loop panels.
fn run_curves<'a>(data: &'a Drive, model: &'a Drive) -> [[Curve<'a>; 2]; 2] {
    [
        [
            Curve::new("data", Xy::new(&data.t, &data.v)),
            Curve::new("model", Xy::new(&model.t, &model.v)),
        ],
        [
            Curve::new("data", Xy::new(&data.x, &data.v)),
            Curve::new("model", Xy::new(&model.x, &model.v)),
        ],
    ]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/metrics-gallery".into()),
    );
    std::fs::create_dir_all(&out)?;
    let size = FigureSize::DEFAULT;
    let mut figures: Vec<(&str, Figure)> = Vec::new();

    let Drive {
        t, v, v_ref, err, ..
    } = drive(0.3);
    let limit: Vec<f64> = v_ref
        .iter()
        .map(|&r| if r > 11.5 { 20.1 } else { 13.4 })
        .collect();
    let run = RunSeries {
        t_s: &t,
        v_mps: &v,
        v_ref_mps: &v_ref,
        err_mps: &err,
        v_limit_mps: Some(&limit),
    };
    figures.push((
        "fig3_run",
        run_figure("Run r03: speed and tracking error", &run, size)?,
    ));

    let drives: Vec<_> = (0..71).map(|i| drive(f64::from(i) * 0.37)).collect();
    let curves: Vec<Xy<'_>> = drives.iter().map(|d| Xy::new(&d.x, &d.v)).collect();
    let lim_x = [0.0, 1500.0, 1500.0, 4000.0, 4000.0, 6500.0];
    let lim_v = [13.4, 13.4, 20.1, 20.1, 13.4, 13.4];
    figures.push((
        "fig4_cohort",
        cohort_speed_figure(
            "Speed of every run over position",
            &curves,
            Xy::new(&lim_x, &lim_v),
            size,
        )?,
    ));

    let p: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            (0..71)
                .map(|i| 1.0 + f64::from(k) + (f64::from(i) * (1.3 + f64::from(k))).sin())
                .collect()
        })
        .collect();
    let names = [
        ("a_max", "m/s²"),
        ("d_max", "m/s²"),
        ("δ", "-"),
        ("C1", "-"),
        ("offset", "m/s"),
        ("τ", "s"),
    ];
    let params: Vec<Parameter<'_>> = names
        .iter()
        .zip(&p)
        .map(|(&(name, unit), values)| Parameter { name, unit, values })
        .collect();
    figures.push((
        "fig6_parameters",
        parameter_distributions("Calibrated EDM parameters (71 runs)", &params, 12, size)?,
    ));

    let v_l = drive(0.5).v;
    let v_e = drive(2.1).v;
    let e_l: Vec<f64> = v_l.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let e_e: Vec<f64> = v_e.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let data = Trajectory {
        name: "data",
        t_s: &t,
        v_mps: &v,
        err_mps: &err,
    };
    let preds = [
        Trajectory {
            name: "LSTM",
            t_s: &t[300..],
            v_mps: &v_l[300..],
            err_mps: &e_l[300..],
        },
        Trajectory {
            name: "EDM",
            t_s: &t,
            v_mps: &v_e,
            err_mps: &e_e,
        },
    ];
    figures.push((
        "fig7_predictions",
        prediction_figure(
            "Run r03: data and predictions",
            &data,
            Some(Xy::new(&t, &v_ref)),
            &preds,
            size,
        )?,
    ));

    let bins = Bins::covering(&[&v, &v_l, &v_e], 30)?;
    let samples = [
        Sample::new("data", &v),
        Sample::new("LSTM", &v_l),
        Sample::new("EDM", &v_e),
    ];
    figures.push((
        "fig8_speed_hist",
        histogram_comparison(
            "Speed on the test runs",
            "speed (m/s)",
            &samples,
            &bins,
            size,
        )?,
    ));
    let bins = Bins::uniform(-6.0, 6.0, 48)?;
    let samples = [
        Sample::new("data", &err),
        Sample::new("LSTM", &e_l),
        Sample::new("EDM", &e_e),
    ];
    figures.push((
        "fig9_error_hist",
        histogram_comparison(
            "Tracking error on the test runs",
            "tracking error v − v_ref (m/s)",
            &samples,
            &bins,
            size,
        )?,
    ));

    let lstm = [0.4, 0.7, 1.0, 1.3, 1.6];
    let edm = [1.9, 2.0, 2.2, 2.3, 2.5];
    let hold = [0.5, 1.0, 1.5, 2.0, 2.5];
    figures.push((
        "horizon_rmse",
        horizon_rmse_figure(
            "Speed RMSE per lead time (protocol 2)",
            "speed RMSE (m/s)",
            1.0,
            &[
                Sample::new("LSTM", &lstm),
                Sample::new("EDM", &edm),
                Sample::new("hold speed", &hold),
            ],
            size,
        )?,
    ));

    // Closed loop: two runs (data and a model), each over time and over position.
    let (d1, m1, d2, m2) = (&drives[0], &drives[1], &drives[2], &drives[3]);
    let (c1, c2) = (run_curves(d1, m1), run_curves(d2, m2));
    let panel = |caption, x_desc, curves| Panel {
        caption,
        x_desc,
        y_desc: "speed (m/s)",
        curves,
    };
    figures.push((
        "closed_loop",
        panels_figure(
            "Closed loop: every run over time and over position",
            2,
            &[
                panel("run 1: over time", "time (s)", &c1[0][..]),
                panel("run 1: over position", "position (m)", &c1[1][..]),
                panel("run 2: over time", "time (s)", &c2[0][..]),
                panel("run 2: over position", "position (m)", &c2[1][..]),
            ],
            FigureSize::new(1800, 900)?,
        )?,
    ));

    for (name, fig) in &figures {
        std::fs::write(out.join(format!("{name}.png")), &fig.png)?;
        std::fs::write(out.join(format!("{name}.svg")), &fig.svg)?;
        println!("{name}: PNG {} B, SVG {} B", fig.png.len(), fig.svg.len());
    }
    Ok(())
}
