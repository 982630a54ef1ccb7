//! API contracts: trajectory indexing, option validation, rebuilding a run's advisory, and
//! advisory profiles made from calibrations.

use crate::common;

use common::{constant, fixture_route, road};
use edm::{
    EdmError, SimOptions, Start, State, advisory_for_route, advisory_from_run, calibration,
    simulate_from, simulate_run, simulate_run_reusing,
};
use traces::AdvisoryBasis;

#[test]
fn trajectory_excludes_the_start_and_has_round_horizon_over_dt_steps() {
    let route = road(1000.0, 20.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 10.0);
    let p = calibration("moderate").unwrap().params;
    let start = Start::from(State {
        t_s: 5.0,
        x_m: 10.0,
        v_mps: 3.0,
    });
    let tr = simulate_from(&route, &adv, &p, &start, 5.0, 0.1).unwrap();
    assert_eq!(tr.len(), 50);
    for k in 0..50 {
        assert!((tr.t_s[k] - (5.0 + 0.1 * (k + 1) as f64)).abs() < 1e-9);
    }
    assert!(tr.x_m[0] > 10.0);
    assert!(
        simulate_from(&route, &adv, &p, &start, 0.0, 0.1)
            .unwrap()
            .is_empty()
    );
    for (h, dt) in [
        (5.0, 0.0),
        (5.0, f64::NAN),
        (-1.0, 0.1),
        (f64::INFINITY, 0.1),
    ] {
        assert!(matches!(
            simulate_from(&route, &adv, &p, &start, h, dt),
            Err(EdmError::Option { .. })
        ));
    }
    let bad = Start::from(State {
        t_s: 0.0,
        x_m: 0.0,
        v_mps: -1.0,
    });
    assert!(simulate_from(&route, &adv, &p, &bad, 5.0, 0.1).is_err());
}

#[test]
fn run_options_are_validated_and_ids_kept() {
    let route = road(2000.0, 20.0, &[], &[]);
    let adv = constant(AdvisoryBasis::Time, 15.0);
    let p = calibration("moderate").unwrap().params;
    let opts = SimOptions {
        run_id: "r7".into(),
        driver_id: "d3".into(),
        dt_s: 0.05,
        ..SimOptions::default()
    };
    let run = simulate_run(&route, &adv, &p, &opts).unwrap();
    assert_eq!((run.run_id(), run.driver_id()), ("r7", "d3"));
    assert!((run.dt_s() - 0.05).abs() < 1e-12);
    // A budget shorter than the drive truncates it there.
    let short = simulate_run(
        &route,
        &adv,
        &p,
        &SimOptions {
            max_duration_s: 70.0,
            ..SimOptions::default()
        },
    )
    .unwrap();
    assert!((short.duration_s() - 70.0).abs() < 1e-9);
    for bad in [
        SimOptions {
            dt_s: 0.0,
            ..SimOptions::default()
        },
        SimOptions {
            max_duration_s: -1.0,
            ..SimOptions::default()
        },
        SimOptions {
            initial: State {
                t_s: 0.0,
                x_m: f64::NAN,
                v_mps: 0.0,
            },
            ..SimOptions::default()
        },
    ] {
        assert!(matches!(
            simulate_run(&route, &adv, &p, &bad),
            Err(EdmError::Option { .. })
        ));
    }
    // A short route is a valid drive under the simulation's rules; the recorded-data rules
    // (60 s minimum) refuse it through the data model.
    let tiny = road(50.0, 20.0, &[], &[]);
    let run = simulate_run(&tiny, &adv, &p, &SimOptions::default()).unwrap();
    assert!(run.duration_s() < 60.0 && run.channels().x_m[run.len() - 1] >= 50.0);
    let strict = SimOptions {
        rules: traces::RunRules::default(),
        ..SimOptions::default()
    };
    assert!(matches!(
        simulate_run(&tiny, &adv, &p, &strict),
        Err(EdmError::Trace(traces::TraceError::TooShort { .. }))
    ));
}

#[test]
fn advisory_from_run_rebuilds_what_was_shown() {
    let route = common::fixture_route();
    let p = calibration("brisk").unwrap().params;
    let adv = advisory_for_route(&route, &p, 0.1).unwrap();
    let run = simulate_run(&route, &adv, &p, &SimOptions::default()).unwrap();
    let c = run.channels();
    for basis in [AdvisoryBasis::Time, AdvisoryBasis::Position] {
        let shown = advisory_from_run(&run, basis).unwrap();
        assert_eq!(shown.basis(), basis);
        assert!(shown.knots().windows(2).all(|w| w[1] > w[0]));
        for i in 0..run.len() {
            let at = shown.at(c.t_s[i], c.x_m[i]);
            if basis == AdvisoryBasis::Time || shown.knots().contains(&c.x_m[i]) {
                assert!((at - c.v_ref_mps[i]).abs() < 1e-12, "{basis:?} row {i}");
            }
        }
    }
    // While stopped the position repeats: one knot per position.
    let by_x = advisory_from_run(&run, AdvisoryBasis::Position).unwrap();
    assert!(by_x.knots().len() < run.len());
    assert_eq!(
        advisory_from_run(&run, AdvisoryBasis::Time)
            .unwrap()
            .knots()
            .len(),
        run.len()
    );
}

#[test]
fn advisory_for_route_is_a_position_profile_with_stops_at_the_lines() {
    let route = common::fixture_route();
    for name in ["gentle", "aggressive"] {
        let p = calibration(name).unwrap().params;
        let adv = advisory_for_route(&route, &p, 0.1).unwrap();
        assert_eq!(adv.basis(), AdvisoryBasis::Position);
        assert_eq!((adv.knots()[0], adv.speeds()[0]), (0.0, 0.0));
        assert!(*adv.knots().last().unwrap() >= route.length_m());
        // Zero speed only at rest points: the start and 0–5 m before stop lines.
        for (&x, &v) in adv.knots().iter().zip(adv.speeds()).skip(1) {
            if v == 0.0 {
                let line = route.next_stop_after(x).unwrap().x_m;
                assert!((0.0..=5.0).contains(&(line - x)), "{name}: rest at {x}");
            }
            // The EDM meets a lower limit only on entering its zone (no anticipation), so just
            // after a drop the profile is briefly above it: more than 0.5 m/s only within the
            // first 100 m of a zone (measured: ≤ 98 m, ≤ 4.4 m/s over the ten calibrations).
            let z = route.zones().iter().rfind(|z| z.start_m <= x).unwrap();
            assert!(
                v <= z.limit_mps + 0.5 || x - z.start_m < 100.0,
                "{name}: {v} at {x}"
            );
        }
        // Both stop signs are in it.
        for sign in [500.0, 6300.0] {
            assert!(
                adv.knots()
                    .iter()
                    .zip(adv.speeds())
                    .any(|(&x, &v)| v == 0.0 && (sign - x) <= 5.0 && x < sign)
            );
        }
    }
    assert!(advisory_for_route(&route, &calibration("gentle").unwrap().params, 0.0).is_err());
}

#[test]
fn reusing_buffers_gives_the_same_run_in_the_same_memory() {
    let route = fixture_route();
    let p = calibration("moderate").unwrap().params;
    let adv = advisory_for_route(&route, &p, 0.1).unwrap();
    let opts = SimOptions::default();
    let fresh = simulate_run(&route, &adv, &p, &opts).unwrap();
    // A spent run of another calibration, longer or shorter: its buffers are cleared and kept.
    let mild = calibration("gentle").unwrap().params;
    let spent = simulate_run(&route, &adv, &mild, &opts)
        .unwrap()
        .into_channels();
    let (ptr, cap) = (spent.x_m.as_ptr(), spent.x_m.capacity());
    let reused = simulate_run_reusing(&route, &adv, &p, &opts, spent).unwrap();
    assert_eq!(reused, fresh);
    if cap >= reused.len() {
        assert_eq!(reused.channels().x_m.as_ptr(), ptr);
    }
    // A bad option is reported the same way.
    let bad = SimOptions {
        dt_s: 0.0,
        ..SimOptions::default()
    };
    assert!(matches!(
        simulate_run_reusing(&route, &adv, &p, &bad, reused.into_channels()),
        Err(EdmError::Option { field: "dt_s", .. })
    ));
}
