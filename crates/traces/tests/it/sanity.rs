//! The drive checks: each violation is counted on a drive made to commit it, a clean drive
//! has none, and every bad rule is refused naming its field.

use traces::sanity::{DriveRules, DriveRulesRaw, DriveViolations, drive_violations};
use traces::{
    Phase, Route, RouteSpec, Run, RunBuilder, RunRules, Sample, SignalSpec, StopSignSpec,
    TraceError, ZoneSpec,
};

/// 500 m at 15 m/s, a stop sign at 100 m, a light at 300 m: green 0–30 s, yellow 30–33 s,
/// red 33–60 s, every 60 s.
fn road() -> Route {
    RouteSpec {
        name: "checks".into(),
        length_m: 500.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 500.0,
            limit_mps: Some(15.0),
            limit_mph: None,
        }],
        stop_signs: vec![StopSignSpec { x_m: 100.0 }],
        signals: vec![SignalSpec {
            x_m: 300.0,
            green_s: 30.0,
            yellow_s: 3.0,
            red_s: 27.0,
            cycle_s: None,
            offset_s: 0.0,
        }],
    }
    .check()
    .unwrap()
}

/// A 1 Hz drive through `legs`: each `(speed, seconds)` held, position integrated exactly.
fn drive(legs: &[(f64, usize)]) -> Run {
    let rules = RunRules::DEFAULT.without_min_duration();
    let mut b = RunBuilder::with_capacity(64, &rules);
    let (mut t, mut x, mut v_prev) = (0.0, 0.0, legs[0].0);
    let mut push = |t: f64, x: f64, v: f64| {
        b.push(Sample {
            t_s: t,
            x_m: x,
            v_mps: v,
            a_mps2: 0.0,
            v_ref_mps: v,
            v_limit_mps: 15.0,
            d_tl_m: None,
            tl_phase: Phase::None,
            err_mps: 0.0,
        })
    };
    push(t, x, v_prev);
    for &(v, secs) in legs {
        for _ in 0..secs {
            x += 0.5 * (v_prev + v);
            t += 1.0;
            push(t, x, v);
            v_prev = v;
        }
    }
    b.finish("r", "d").unwrap()
}

fn check(run: &Run) -> DriveViolations {
    drive_violations(run, &road(), &DriveRules::default())
}

#[test]
fn a_clean_drive_has_no_violation() {
    // 10 m/s to 90 m, at rest 5 m before the sign at 10 s, 10 m/s on: the sign at 11 s, the
    // light (300 m) at 31 s, on yellow.
    let v = check(&drive(&[(10.0, 9), (0.0, 1), (10.0, 45)]));
    assert_eq!(v.total(), 0, "{v:?}");
    assert_eq!(v.stop_lines_passed, 2);
    assert_eq!(v.light_stops, 0);
    assert_eq!(v.unfinished, 0);
}

#[test]
fn speeding_counts_samples_beyond_the_larger_margin() {
    // Limit 15 m/s: the margin is max(2, 1.5) = 2, so 16.9 m/s passes and 17.1 m/s does not.
    let ok = check(&drive(&[(16.9, 5), (2.0, 5), (16.9, 30)]));
    assert_eq!(ok.speeding_episodes, 0, "{ok:?}");
    // The first sample is the start speed: 17.1 m/s for samples 0–3 (4 s), then again for
    // samples 14–16 after the sign: two episodes, 7 s.
    let fast = check(&drive(&[(17.1, 3), (1.0, 10), (17.1, 3), (10.0, 40)]));
    assert_eq!(fast.speeding_episodes, 2, "{fast:?}");
    assert!((fast.speeding_s - 7.0).abs() < 1e-12, "{fast:?}");
}

#[test]
fn a_line_crossed_on_red_and_a_sign_passed_are_counted() {
    // 8 m/s without slowing: the sign at 12.5 s, the light at 37.5 s (red from 33 s).
    let v = check(&drive(&[(8.0, 70)]));
    assert_eq!(v.signs_not_served, 1, "{v:?}");
    assert_eq!(v.red_crossings, 1, "{v:?}");
    assert_eq!(v.total(), 2);
    // A rolling stop at 2 m/s by the sign serves it.
    let rolling = check(&drive(&[(10.0, 9), (2.0, 3), (10.0, 45)]));
    assert_eq!(rolling.signs_not_served, 0, "{rolling:?}");
}

#[test]
fn a_stop_at_the_light_and_an_unfinished_drive_are_counted() {
    // Past the sign at 13 s, to 290 m by 32 s, at rest 5 m before the light from 33 s (red)
    // to the next green at 60 s, over the line at 61 s, then on to 410 m only.
    let v = check(&drive(&[
        (10.0, 9),
        (0.0, 3),
        (10.0, 20),
        (0.0, 28),
        (10.0, 12),
    ]));
    assert_eq!(v.light_stops, 1, "{v:?}");
    assert_eq!(v.red_crossings, 0, "{v:?}");
    assert_eq!(v.unfinished, 1);
    assert_eq!(v.total(), 1);
}

#[test]
fn every_bad_rule_is_refused_naming_its_field() {
    let ok = DriveRulesRaw::default();
    assert!(ok.check().is_ok());
    for (raw, field) in [
        (
            DriveRulesRaw {
                limit_margin_mps: f64::NAN,
                ..ok
            },
            "limit_margin_mps",
        ),
        (
            DriveRulesRaw {
                limit_margin_rel: 1.0,
                ..ok
            },
            "limit_margin_rel",
        ),
        (
            DriveRulesRaw {
                sign_served_mps: -0.1,
                ..ok
            },
            "sign_served_mps",
        ),
        (
            DriveRulesRaw {
                sign_window_m: 0.0,
                ..ok
            },
            "sign_window_m",
        ),
    ] {
        match raw.check() {
            Err(TraceError::DriveRule { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
