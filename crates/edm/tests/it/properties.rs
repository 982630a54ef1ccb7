//! Property tests over the documented parameter ranges and random routes (random zones, stop
//! signs and lights): the simulated run is finite, never negative, reaches the end, never
//! enters a signalized intersection on red, rests 0–5 m before every stop line where it
//! stops, and in free driving never exceeds the advisory plus the offset.

use edm::{
    EdmParams, EdmParamsRaw, N_PARAMS, PARAM_TABLE, STOP_ZONE_M, SimOptions, advisory_for_route,
    calibrations, simulate_run,
};
use proptest::prelude::*;
use traces::{
    Advisory, AdvisoryBasis, Phase, Route, RouteSpec, Run, SignalSpec, StopKind, StopSignSpec,
    ZoneSpec,
};

/// Overshoot allowed above the free-driving bound, m/s (rounding only: the integrator stops
/// at the free law's equilibrium instead of crossing it).
const FREE_TOL_MPS: f64 = 1e-6;

fn params() -> impl Strategy<Value = EdmParams> {
    let ranges: Vec<_> = PARAM_TABLE.iter().map(|p| p.min..=p.max).collect();
    ranges.prop_map(|v| {
        let v: [f64; N_PARAMS] = v.try_into().expect("one range per parameter");
        EdmParamsRaw::from_values(v).check().unwrap()
    })
}

/// Random routes: 1.5–4 km, 1–5 zones of 8–30 m/s, up to 6 stops at least 60 m apart (and
/// from the ends), lights with 10–40 s green and red, 3–5 s yellow.
fn routes() -> impl Strategy<Value = Route> {
    let zones = prop::collection::vec((0.05f64..1.0, 8.0f64..30.0), 1..=5);
    let stop = prop::option::of((10.0f64..40.0, 3.0f64..5.0, 10.0f64..40.0, 0.0f64..60.0));
    let stops = prop::collection::vec((0.0f64..1.0, stop), 0..=6);
    (1500.0f64..4000.0, zones, stops).prop_map(|(length_m, zones, stops)| {
        let total: f64 = zones.iter().map(|z| z.0).sum();
        let mut at = 0.0;
        let mut zs = Vec::new();
        for (i, (w, limit)) in zones.iter().enumerate() {
            let end = if i + 1 == zones.len() {
                length_m
            } else {
                at + w / total * length_m
            };
            zs.push(ZoneSpec {
                start_m: at,
                end_m: end,
                limit_mps: Some(*limit),
                limit_mph: None,
            });
            at = end;
        }
        // Stops on a 60 m grid between 60 m and length − 60 m, duplicates dropped.
        let slots = ((length_m - 120.0) / 60.0).floor() as usize;
        let mut used = std::collections::BTreeSet::new();
        let (mut signs, mut signals) = (Vec::new(), Vec::new());
        for (u, kind) in stops {
            let slot = ((u * slots as f64) as usize).min(slots);
            if !used.insert(slot) {
                continue;
            }
            let x_m = 60.0 + 60.0 * slot as f64;
            match kind {
                None => signs.push(StopSignSpec { x_m }),
                Some((g, y, r, o)) => signals.push(SignalSpec {
                    x_m,
                    green_s: g,
                    yellow_s: y,
                    red_s: r,
                    cycle_s: None,
                    offset_s: o,
                }),
            }
        }
        RouteSpec {
            name: "random".into(),
            length_m,
            zones: zs,
            stop_signs: signs,
            signals,
        }
        .check()
        .unwrap()
    })
}

/// The posted limits as a position advisory (1 m ramps at zone changes).
fn limit_advisory(route: &Route) -> Advisory {
    let (mut k, mut v) = (Vec::new(), Vec::new());
    for z in route.zones() {
        k.push(z.start_m);
        v.push(z.limit_mps);
        k.push(z.end_m - 1.0);
        v.push(z.limit_mps);
    }
    Advisory::new(AdvisoryBasis::Position, k, v).unwrap()
}

fn simulate(route: &Route, adv: &Advisory, p: &EdmParams) -> Run {
    simulate_run(route, adv, p, &SimOptions::default()).unwrap()
}

/// Invariants that hold whatever the advisory.
fn check_common(route: &Route, run: &Run, p: &EdmParams) -> Result<(), TestCaseError> {
    let c = run.channels();
    let n = run.len();
    for i in 0..n {
        prop_assert!(c.x_m[i].is_finite() && c.v_mps[i].is_finite() && c.a_mps2[i].is_finite());
        prop_assert!(c.v_mps[i] >= 0.0, "negative speed {} at {}", c.v_mps[i], i);
        prop_assert!(c.a_mps2[i].abs() <= edm::HARD_DECEL_CAP_MPS2);
    }
    prop_assert!(
        c.x_m[n - 1] >= route.length_m(),
        "stuck at x = {} after {} s",
        c.x_m[n - 1],
        run.duration_s()
    );
    for stop in route.stops() {
        let Some(i) = (1..n).find(|&i| c.x_m[i - 1] < stop.x_m && c.x_m[i] >= stop.x_m) else {
            continue;
        };
        match stop.kind {
            StopKind::Signal(s) => {
                // Crossing time by linear interpolation of position within the step.
                let w = (stop.x_m - c.x_m[i - 1]) / (c.x_m[i] - c.x_m[i - 1]);
                let t = c.t_s[i - 1] + w * (c.t_s[i] - c.t_s[i - 1]);
                prop_assert!(
                    route.signals()[s].phase_at(t) != Phase::Red,
                    "entered the light at {} m on red at t = {t}",
                    stop.x_m
                );
            }
            StopKind::Sign => {
                let stopped = (0..i).any(|j| {
                    c.v_mps[j] == 0.0
                        && stop.x_m - c.x_m[j] >= 0.0
                        && stop.x_m - c.x_m[j] <= STOP_ZONE_M
                });
                prop_assert!(stopped, "did not stop at the sign at {} m", stop.x_m);
            }
        }
    }
    // Free-driving bound: the free law never accelerates above max(v_r, launch + θ0) + max(0,
    // −θ0); stops, the yellow floor and the hard cap only ever decelerate more.
    let off = (-p.theta0()).max(0.0);
    let mut bound = c.v_mps[0];
    for i in 0..n {
        bound = bound.max(c.v_ref_mps[i].max(p.launch_mps() + p.theta0()) + off);
        prop_assert!(
            c.v_mps[i] <= bound + FREE_TOL_MPS,
            "speed {} above the free bound {} at t = {}",
            c.v_mps[i],
            bound,
            c.t_s[i]
        );
    }
    Ok(())
}

/// With the limits as advisory the only reason to rest is a stop: every rest after the start
/// lies 0–5 m before the next stop line.
fn check_rests(route: &Route, run: &Run) -> Result<(), TestCaseError> {
    let c = run.channels();
    let moved = c.v_mps.iter().position(|&v| v > 0.0).unwrap_or(run.len());
    for i in moved..run.len() {
        if c.v_mps[i] == 0.0 {
            let next = route.next_stop_after(c.x_m[i]);
            let d = next.map(|s| s.x_m - c.x_m[i]);
            prop_assert!(
                d.is_some_and(|d| (0.0..=STOP_ZONE_M).contains(&d)),
                "rest at x = {} (t = {}) with next stop line {:?} m ahead",
                c.x_m[i],
                c.t_s[i],
                d
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    #[test]
    fn limits_as_advisory(route in routes(), p in params()) {
        let adv = limit_advisory(&route);
        let run = simulate(&route, &adv, &p);
        check_common(&route, &run, &p)?;
        check_rests(&route, &run)?;
    }

    #[test]
    fn edm_advisory(route in routes(), p in params(), which in 0usize..10) {
        let adv = advisory_for_route(&route, &calibrations()[which].params, 0.1).unwrap();
        let run = simulate(&route, &adv, &p);
        check_common(&route, &run, &p)?;
    }

    #[test]
    fn advisory_generation_is_valid(route in routes(), p in params()) {
        // The generator itself is an EDM run on the limits: its profile is finite, ≥ 0,
        // covers the whole route and never exceeds the highest limit plus the offset.
        let adv = advisory_for_route(&route, &p, 0.1).unwrap();
        let k = adv.knots();
        prop_assert!(k[k.len() - 1] >= route.length_m());
        let top = route.zones().iter().map(|z| z.limit_mps).fold(0.0, f64::max);
        let cap = top.max(p.launch_mps() + p.theta0()) + (-p.theta0()).max(0.0);
        for &v in adv.speeds() {
            prop_assert!(v.is_finite() && v >= 0.0 && v <= cap + FREE_TOL_MPS, "{v} > {cap}");
        }
    }
}
