//! Scores two speed forecasters per lead time and renders the comparison to PNG and SVG in
//! memory, optionally writing the PNG:
//! `cargo run --release -p metrics --example horizon_rmse -- [OUT.png]`.
//!
//! The forecasts are synthetic `[n_windows, horizon]` blocks: a "model" whose error grows
//! slowly with the lead time and a "hold speed" baseline that repeats the last observed speed.
//! The program checks that the RMSE grows with the lead time and that the bytes are a PNG.

use metrics::figure::{Sample, horizon_rmse_figure};
use metrics::{FigureSize, rmse, rmse_per_step};

const HORIZON: usize = 5;
const WINDOWS: usize = 200;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A drive whose speed oscillates around 12 m/s; window `w` starts at second `w`.
    let speed = |t: f64| 12.0 + 3.0 * (0.15 * t).sin() + 0.5 * (0.9 * t).sin();
    let (mut actual, mut model, mut hold) = (Vec::new(), Vec::new(), Vec::new());
    for w in 0..WINDOWS {
        let now = w as f64;
        for k in 1..=HORIZON {
            let t = now + k as f64;
            actual.push(speed(t));
            // The model's error grows with the lead time (and changes sign with the window).
            model.push(speed(t) + 0.1 * k as f64 * (0.7 * now).cos());
            hold.push(speed(now));
        }
    }

    let model_rmse = rmse_per_step(&model, &actual, HORIZON)?;
    let hold_rmse = rmse_per_step(&hold, &actual, HORIZON)?;
    for (k, (m, h)) in model_rmse.iter().zip(&hold_rmse).enumerate() {
        println!("lead {} s: model {m:.3} m/s, hold speed {h:.3} m/s", k + 1);
    }
    println!(
        "overall: model {:.3} m/s, hold speed {:.3} m/s",
        rmse(&model, &actual)?,
        rmse(&hold, &actual)?
    );
    if !model_rmse.windows(2).all(|p| p[0] < p[1]) {
        return Err("the model's RMSE should grow with the lead time".into());
    }

    let figure = horizon_rmse_figure(
        "Speed RMSE per lead time",
        "speed RMSE (m/s)",
        1.0,
        &[
            Sample::new("model", &model_rmse),
            Sample::new("hold speed", &hold_rmse),
        ],
        FigureSize::DEFAULT,
    )?;
    if !figure.png.starts_with(b"\x89PNG\r\n\x1a\n") || !figure.svg.contains("<svg") {
        return Err("the figure is not a PNG and an SVG".into());
    }
    println!(
        "figure: {} PNG bytes, {} SVG chars",
        figure.png.len(),
        figure.svg.len()
    );
    if let Some(out) = std::env::args().nth(1) {
        std::fs::write(&out, &figure.png)?;
        println!("wrote {out}");
    }
    Ok(())
}
