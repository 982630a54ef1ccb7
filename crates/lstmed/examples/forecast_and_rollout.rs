//! Trains a tiny model on synthetic windows, saves it, loads it back, forecasts one window and
//! rolls out a drive from standstill on a short route, printing the forecast and a summary of
//! the rolled run (the crate-level docs example as a program).
//!
//! `cargo run -p lstmed --release --example forecast_and_rollout`

use std::error::Error;
use std::ops::ControlFlow;

use lstmed::{EpochStats, Lstmed, LstmedConfigRaw, SeedHistory, TrainOptions, rollout, train};
use traces::learn::{AccelInput, MinMaxScaler, WindowSet, WindowSpec};
use traces::{Advisory, AdvisoryBasis, Channels, Phase, RouteSpec, Run, RunRules, ZoneSpec};

/// History of the windows, samples (s at 1 Hz).
const HISTORY: usize = 10;
/// Horizon of the windows, samples.
const HORIZON: usize = 3;
/// Length of the rollout's road, m.
const ROUTE_M: f64 = 1000.0;
/// Longest rollout after the seed, s.
const MAX_DURATION_S: f64 = 20.0;

/// A 1 Hz run of `n` samples: the advisory steps between levels every 20 s and the driver
/// closes 30 % of the gap to it each second.
fn synthetic_run(id: usize, n: usize) -> Result<Run, traces::TraceError> {
    let mut c = Channels::with_capacity(n);
    let (mut x, mut v) = (0.0, 0.0);
    for i in 0..n {
        let level = 6.0 + 2.0 * ((i / 20 + id) % 4) as f64;
        let v_next = v + 0.3 * (level - v);
        c.t_s.push(i as f64);
        c.x_m.push(x);
        c.v_mps.push(v);
        c.a_mps2.push(v_next - v);
        c.v_ref_mps.push(level);
        c.v_limit_mps.push(20.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(v - level);
        x += 0.5 * (v + v_next);
        v = v_next;
    }
    let rules = RunRules::DEFAULT.without_min_duration();
    Run::new(format!("r{id}"), "d0", c, &rules)
}

fn main() -> Result<(), Box<dyn Error>> {
    let runs = (0..4)
        .map(|id| synthetic_run(id, 60))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Run> = runs.iter().collect();

    let spec = WindowSpec {
        history: HISTORY,
        horizon: HORIZON,
        stride: 1,
        d_tl_cap_m: 500.0,
        accel: AccelInput::Recorded,
        spat_cap_s: None,
    };
    let scaler = MinMaxScaler::fit_for(&refs, None, &spec)?;
    let raw = WindowSet::build(&refs, None, spec)?;
    let mut scaled = raw.clone();
    scaler.scale_set(&mut scaled);
    println!("{} windows from {} runs", raw.len(), runs.len());

    let cfg = LstmedConfigRaw {
        n_e: 4,
        n_d: 4,
        history: HISTORY,
        horizon: HORIZON,
        epochs: 1,
        ..LstmedConfigRaw::default()
    }
    .check()?;
    let mut go = |s: &EpochStats| {
        let val = s.val_loss.map_or("-".to_owned(), |v| format!("{v:.4}"));
        println!(
            "epoch {}: train MSE {:.4}, validation MSE {val} (scaled units)",
            s.epoch, s.train_loss
        );
        ControlFlow::Continue(())
    };
    let trained = train(&cfg, &scaler, &scaled, &TrainOptions::default(), &mut go)?;

    let dir = std::env::temp_dir().join(format!("lstmed-example-{}", std::process::id()));
    trained.save(&dir)?;
    let loaded = Lstmed::load(&dir);
    println!("saved to and loaded back from {}", dir.display());
    std::fs::remove_dir_all(&dir)?;
    let loaded = loaded?;

    let forecast = loaded.predict(raw.x_of(0), &[])?;
    assert_eq!(forecast, trained.model.predict(raw.x_of(0), &[])?);
    println!("forecast of window 0 (the loaded model predicts what the trained one does):");
    for (k, [v, err]) in forecast.iter().enumerate() {
        println!("  t+{}s: speed {v:.3} m/s, error {err:.3} m/s", k + 1);
    }

    let route = RouteSpec {
        name: "example".into(),
        length_m: ROUTE_M,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: ROUTE_M,
            limit_mps: Some(20.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![],
    }
    .check()?;
    let advisory = Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, ROUTE_M],
        vec![10.0, 10.0],
    )?;
    let run = rollout(
        &loaded,
        &route,
        &advisory,
        SeedHistory::Standstill,
        1.0,
        MAX_DURATION_S,
    )?;
    let c = run.channels();
    assert!(c.v_mps.iter().all(|v| v.is_finite() && *v >= 0.0));
    let v_max = c.v_mps.iter().copied().fold(0.0, f64::max);
    println!(
        "rollout {}: {} samples ({HISTORY} seed), {:.1} s, {:.1} m driven, final speed {:.2} m/s, \
         max speed {v_max:.2} m/s",
        run.run_id(),
        run.len(),
        c.t_s[c.t_s.len() - 1] - c.t_s[0],
        c.x_m[c.x_m.len() - 1],
        c.v_mps[c.v_mps.len() - 1],
    );
    Ok(())
}
