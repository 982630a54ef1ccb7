//! Builds a small route and a one-minute 10 Hz drive on it, validates the drive into a
//! [`traces::Run`], prints a summary, then shows that a corrupted copy is refused with an
//! error naming the row and the column.
//!
//! Run with `cargo run -p traces --release --example validate_run`.

use traces::{
    Channels, Route, RouteSpec, Run, RunRules, SignalSpec, StopSignSpec, TraceError, ZoneSpec,
};

/// 1 km: 10 m/s up to 400 m, then 50 mph; a stop sign at 300 m and a light at 700 m.
fn route() -> Result<Route, TraceError> {
    RouteSpec {
        name: "demo".into(),
        length_m: 1000.0,
        zones: vec![
            ZoneSpec {
                start_m: 0.0,
                end_m: 400.0,
                limit_mps: Some(10.0),
                limit_mph: None,
            },
            ZoneSpec {
                start_m: 400.0,
                end_m: 1000.0,
                limit_mps: None,
                limit_mph: Some(50.0),
            },
        ],
        stop_signs: vec![StopSignSpec { x_m: 300.0 }],
        signals: vec![SignalSpec {
            x_m: 700.0,
            green_s: 30.0,
            yellow_s: 4.0,
            red_s: 26.0,
            cycle_s: Some(60.0),
            offset_s: 0.0,
        }],
    }
    .check()
}

/// A drive of `duration_s` at 10 Hz that speeds up gently from 5 m/s, lagging the advisory.
fn drive(route: &Route, duration_s: f64) -> Channels {
    let n = (duration_s * 10.0).round() as usize + 1;
    let mut ch = Channels::with_capacity(n);
    let (mut x, mut v) = (0.0, 5.0);
    for i in 0..n {
        let t = i as f64 * 0.1;
        let v_ref = route.speed_limit_at(x).min(12.0);
        let a = (0.5 * (v_ref - v)).clamp(-2.0, 1.5);
        let (d_tl, phase) = route.light_ahead(x, t);
        ch.t_s.push(t);
        ch.x_m.push(x);
        ch.v_mps.push(v);
        ch.a_mps2.push(a);
        ch.v_ref_mps.push(v_ref);
        ch.v_limit_mps.push(route.speed_limit_at(x));
        ch.d_tl_m.push(d_tl);
        ch.tl_phase.push(phase);
        ch.err_mps.push(v - v_ref);
        x += v * 0.1;
        v = (v + a * 0.1).max(0.0);
    }
    ch
}

fn main() -> Result<(), TraceError> {
    let route = route()?;
    println!(
        "route {:?}: {} m, {} zones, {} stops",
        route.name(),
        route.length_m(),
        route.zones().len(),
        route.stops().len()
    );

    let rules = RunRules::default();
    let ch = drive(&route, 70.0);
    let run = Run::new("demo-run", "driver-1", ch.clone(), &rules)?;
    let (lo, hi) = run.speed_range();
    println!(
        "run {} ({}): {} samples, dt {:.3} s, {:.1} s, {:.1} m, speed {:.2}–{:.2} m/s, \
         tracking RMSE {:.3} m/s",
        run.run_id(),
        run.driver_id(),
        run.len(),
        run.dt_s(),
        run.duration_s(),
        run.distance_m(),
        lo,
        hi,
        run.tracking_rmse()
    );

    // Corruptions a reader may meet; each is refused with the row and the column.
    let mut dropped = ch.clone();
    dropped.t_s[200] = dropped.t_s[199];
    let mut stale_err = ch.clone();
    stale_err.err_mps[350] += 0.5;
    let short = drive(&route, 30.0);
    for (what, bad) in [
        ("repeated time stamp", dropped),
        ("stale tracking error", stale_err),
        ("too short", short),
    ] {
        match Run::new("demo-run", "driver-1", bad, &rules) {
            Ok(_) => println!("{what}: unexpectedly accepted"),
            Err(e) => println!("{what}: refused: {e}"),
        }
    }
    Ok(())
}
