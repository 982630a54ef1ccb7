//! The SPaT input (`WindowSpec::spat_cap_s`): windows of runs on a route with a fixed-time
//! light carry a seventh input, the time until the light ahead changes phase, read from the
//! route's program. Trains a tiny model on them, forecasts along a run (which needs the
//! route), and shows that a route on another clock is refused rather than read wrong.
//!
//! `cargo run -p lstmed --release --example spat_input`

use std::error::Error;
use std::ops::ControlFlow;

use lstmed::{EpochStats, LstmedConfigRaw, TrainOptions, rolling_forecast, train};
use traces::derive::route_channels;
use traces::learn::{DEFAULT_SPAT_CAP_S, F_SPAT, MinMaxScaler, WindowSet, WindowSpec};
use traces::{Channels, Route, RouteSpec, Run, RunRules, SignalSpec, TraceError, ZoneSpec};

/// History of the windows, samples (s at 1 Hz).
const HISTORY: usize = 10;
/// Horizon of the windows, samples.
const HORIZON: usize = 3;

/// 2 km with one light at 600 m: green 25 s, yellow 3 s, red 20 s, green from `offset_s`.
fn one_light_route(offset_s: f64) -> Result<Route, TraceError> {
    RouteSpec {
        name: "one light".into(),
        length_m: 2000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 2000.0,
            limit_mps: Some(15.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![SignalSpec {
            x_m: 600.0,
            green_s: 25.0,
            yellow_s: 3.0,
            red_s: 20.0,
            cycle_s: None,
            offset_s,
        }],
    }
    .check()
}

/// A 1 Hz run starting at `t0`: the driver aims at 12 m/s, slows towards the stop line while
/// the light ahead is red and waits there, then goes. Light channels from `route`.
fn run_on(route: &Route, id: usize, t0: f64) -> Result<Run, TraceError> {
    let (mut t, mut x, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let (mut xi, mut vi) = (0.0_f64, 0.0_f64);
    for i in 0..120 {
        let ti = t0 + i as f64;
        t.push(ti);
        x.push(xi);
        v.push(vi);
        let target = match route.light_state_ahead(xi, ti) {
            Some((d, s)) if s.phase != traces::Phase::Green && d < 120.0 => {
                (d - 3.0).max(0.0) * 0.15
            }
            _ => 12.0,
        };
        let v_next = (vi + 0.4 * (target - vi)).max(0.0);
        xi += 0.5 * (vi + v_next);
        vi = v_next;
    }
    let (limit, d, phase) = route_channels(route, &t, &x);
    let n = t.len();
    let a: Vec<f64> = (0..n)
        .map(|i| if i + 1 < n { v[i + 1] - v[i] } else { 0.0 })
        .collect();
    let c = Channels {
        err_mps: v.iter().map(|v| v - 12.0).collect(),
        t_s: t,
        x_m: x,
        v_mps: v,
        a_mps2: a,
        v_ref_mps: vec![12.0; n],
        v_limit_mps: limit,
        d_tl_m: d,
        tl_phase: phase,
    };
    Run::new(
        format!("r{id}"),
        "d0",
        c,
        &RunRules::DEFAULT.without_min_duration(),
    )
}

fn main() -> Result<(), Box<dyn Error>> {
    let route = one_light_route(0.0)?;
    // Runs leaving at different moments of the light's cycle.
    let runs = (0..6)
        .map(|i| run_on(&route, i, 7.0 * i as f64))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Run> = runs.iter().collect();
    let spec = WindowSpec::new(HISTORY, HORIZON, 1, 500.0)?.with_spat(Some(DEFAULT_SPAT_CAP_S))?;
    println!("inputs: {:?}", spec.input_names());

    let scaler = MinMaxScaler::fit_for(&refs[..5], Some(&route), &spec)?;
    let mut train_set = WindowSet::build(&refs[..5], Some(&route), spec)?;
    scaler.scale_set(&mut train_set);
    let first = spec.features(&runs[0], Some(&route))?;
    println!(
        "run r0, countdown at t = 0, 10, 20, 30 s: {:?} s",
        [0, 10, 20, 30].map(|i| first[i][F_SPAT])
    );

    let cfg = LstmedConfigRaw {
        n_e: 8,
        n_d: 8,
        history: HISTORY,
        horizon: HORIZON,
        epochs: 150,
        lr: 1e-2,
        patience: 0,
        ..LstmedConfigRaw::default()
    }
    .check()?;
    let mut quiet = |_: &EpochStats| ControlFlow::Continue(());
    let model = train(
        &cfg,
        &scaler,
        &train_set,
        &TrainOptions::default(),
        &mut quiet,
    )?
    .model;
    println!(
        "trained a model of {} encoder inputs on {} windows",
        model.architecture().inputs(),
        train_set.len()
    );

    let test = &runs[5];
    let forecasts = rolling_forecast(&model, test, Some(&route))?;
    let v = &test.channels().v_mps;
    let se: f64 = forecasts
        .iter()
        .map(|f| (f.steps[HORIZON - 1][0] - v[f.start + HISTORY + HORIZON - 1]).powi(2))
        .sum();
    println!(
        "run {}: {} forecasts, {HORIZON}-s speed RMSE {:.2} m/s",
        test.run_id(),
        forecasts.len(),
        (se / forecasts.len() as f64).sqrt()
    );

    // The same run against a route whose light runs 5 s late: refused by row.
    match rolling_forecast(&model, test, Some(&one_light_route(5.0)?)) {
        Err(e) => println!("on a clock 5 s late: {e}"),
        Ok(_) => return Err("a route on another clock must be refused".into()),
    }
    // And without a route at all.
    match rolling_forecast(&model, test, None) {
        Err(e) => println!("without a route: {e}"),
        Ok(_) => return Err("a SPaT model needs the route".into()),
    }
    Ok(())
}
