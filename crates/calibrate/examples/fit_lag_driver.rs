//! Fits a two-parameter driver model to a recorded-looking speed trace with the genetic
//! algorithm, through a custom [`Problem`]:
//! `cargo run --release -p calibrate --example fit_lag_driver`.
//!
//! The "driver" follows a stepped speed advisory with a first-order lag (time constant `tau`)
//! and a constant offset; the trace is simulated from known values, so the fit must recover
//! them. The program exits with an error if it does not.

use calibrate::{GaConfigRaw, GenerationStats, Problem, minimize};

const DT_S: f64 = 0.1;
const TRUE_TAU_S: f64 = 2.5;
const TRUE_OFFSET_MPS: f64 = -0.8;

/// Speed of a lagging driver following `advisory` from standstill, one value per step.
fn simulate(advisory: &[f64], tau_s: f64, offset_mps: f64) -> Vec<f64> {
    let mut v = 0.0f64;
    advisory
        .iter()
        .map(|&target| {
            v += DT_S / tau_s * (target + offset_mps - v);
            v = v.max(0.0);
            v
        })
        .collect()
}

/// Genome `[tau_s, offset_mps]`; cost: RMSE between the simulated and the observed speed.
struct LagFit {
    advisory: Vec<f64>,
    observed: Vec<f64>,
    bounds: [(f64, f64); 2],
}

impl Problem for LagFit {
    fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    fn cost(&self, genome: &[f64]) -> f64 {
        let simulated = simulate(&self.advisory, genome[0], genome[1]);
        let sq: f64 = simulated
            .iter()
            .zip(&self.observed)
            .map(|(s, o)| (s - o).powi(2))
            .sum();
        (sq / self.observed.len() as f64).sqrt()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // 120 s of advisory at 10 Hz: 12 m/s, a slow-down to 6 m/s, then 15 m/s.
    let advisory: Vec<f64> = (0..1200)
        .map(|i| match f64::from(i) * DT_S {
            t if t < 40.0 => 12.0,
            t if t < 80.0 => 6.0,
            _ => 15.0,
        })
        .collect();
    let observed = simulate(&advisory, TRUE_TAU_S, TRUE_OFFSET_MPS);
    let problem = LagFit {
        advisory,
        observed,
        bounds: [(0.2, 10.0), (-3.0, 3.0)],
    };

    let config = GaConfigRaw {
        population: 40,
        target_cost: Some(1e-3),
        ..GaConfigRaw::default()
    }
    .check()?;
    let mut log = |s: &GenerationStats| {
        if s.generation.is_multiple_of(10) {
            println!(
                "generation {:3}: best RMSE {:.6} m/s",
                s.generation, s.best_cost
            );
        }
    };
    let best = minimize(&problem, &config, 2024, &mut log)?;

    let (tau, offset) = (best.genome[0], best.genome[1]);
    println!(
        "fit: tau = {tau:.3} s (true {TRUE_TAU_S}), offset = {offset:.3} m/s (true {TRUE_OFFSET_MPS})"
    );
    println!(
        "RMSE {:.2e} m/s after {} evaluations ({:?})",
        best.cost, best.evaluations, best.stop
    );
    if (tau - TRUE_TAU_S).abs() > 0.05 || (offset - TRUE_OFFSET_MPS).abs() > 0.05 {
        return Err("the fit did not recover the true parameters".into());
    }
    Ok(())
}
