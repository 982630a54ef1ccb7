//! The trace model: route queries, light programs, advisory interpolation, run validation,
//! derived channels, resampling and learning windows, with explicit tolerances.

use proptest::prelude::*;
use traces::derive::{acceleration_from_speed, position_from_speed, resample, speed_at_positions};
use traces::learn::{MinMaxScaler, WindowSet, WindowSpec, features};
use traces::*;

fn route() -> Route {
    RouteSpec {
        name: "t".into(),
        length_m: 1000.0,
        zones: vec![
            ZoneSpec {
                start_m: 400.0,
                end_m: 1000.0,
                limit_mps: None,
                limit_mph: Some(50.0),
            },
            ZoneSpec {
                start_m: 0.0,
                end_m: 400.0,
                limit_mps: Some(10.0),
                limit_mph: None,
            },
        ],
        stop_signs: vec![StopSignSpec { x_m: 300.0 }],
        signals: vec![SignalSpec {
            x_m: 700.0,
            green_s: 30.0,
            yellow_s: 4.0,
            red_s: 26.0,
            cycle_s: Some(60.0),
            offset_s: 10.0,
        }],
    }
    .check()
    .unwrap()
}

#[test]
fn speed_limit_and_stops() {
    let r = route();
    assert_eq!(r.speed_limit_at(-5.0), 10.0);
    assert_eq!(r.speed_limit_at(399.999), 10.0);
    assert!((r.speed_limit_at(400.0) - 50.0 * MPS_PER_MPH).abs() < 1e-12);
    assert!((r.speed_limit_at(5000.0) - 22.352).abs() < 1e-12);
    assert_eq!(r.next_stop_after(0.0).unwrap().kind, StopKind::Sign);
    assert_eq!(r.next_stop_after(300.0).unwrap().kind, StopKind::Signal(0));
    assert!(r.next_stop_after(700.0).is_none());
    assert_eq!(r.next_signal_after(100.0).unwrap().0, 0);
    assert_eq!(r.light_ahead(650.0, 10.0), (Some(50.0), Phase::Green));
    assert_eq!(r.light_ahead(701.0, 10.0), (None, Phase::None));
}

#[test]
fn light_program() {
    let s = route().signals()[0];
    // Green starts at t = 10 s (offset), then yellow at 40, red at 44, green again at 70.
    let at = |t: f64| s.state_at(t);
    assert_eq!(at(10.0).phase, Phase::Green);
    assert!((at(10.0).time_to_change_s - 30.0).abs() < 1e-12);
    assert_eq!(at(40.0).phase, Phase::Yellow);
    assert!((at(41.0).time_to_change_s - 3.0).abs() < 1e-12);
    assert_eq!(at(44.0).phase, Phase::Red);
    assert!((at(60.0).time_to_change_s - 10.0).abs() < 1e-12);
    // Before the offset the program runs backwards in time too.
    assert_eq!(at(5.0).phase, Phase::Red);
    assert!((s.next_green_at(41.0) - 70.0).abs() < 1e-12);
    assert!((s.next_green_at(20.0) - 20.0).abs() < 1e-12);
}

#[test]
fn route_rules() {
    let mut spec = route().to_spec();
    spec.zones[0].end_m = 350.0;
    assert!(matches!(
        spec.check(),
        Err(TraceError::ZoneGap {
            from_m: 350.0,
            to_m: 400.0
        })
    ));
    let mut spec = route().to_spec();
    spec.zones[0].end_m = 450.0;
    assert!(matches!(spec.check(), Err(TraceError::ZonesOverlap { .. })));
    let mut spec = route().to_spec();
    spec.signals[0].x_m = 1000.0;
    assert!(matches!(spec.check(), Err(TraceError::OffRoad { .. })));
    let mut spec = route().to_spec();
    spec.stop_signs[0].x_m = 695.0;
    assert!(matches!(
        spec.check(),
        Err(TraceError::StopsTooClose { .. })
    ));
    let mut spec = route().to_spec();
    spec.signals[0].cycle_s = Some(61.0);
    assert!(matches!(
        spec.check(),
        Err(TraceError::CycleMismatch { .. })
    ));
    let mut spec = route().to_spec();
    spec.zones[1].limit_mph = Some(30.0);
    assert!(matches!(
        spec.check(),
        Err(TraceError::ZoneLimitUnit { index: 1 })
    ));
    let mut spec = route().to_spec();
    spec.signals[0].red_s = 0.0;
    assert!(matches!(spec.check(), Err(TraceError::RouteValue { .. })));
    assert_eq!(route().to_spec().check().unwrap(), route());
}

#[test]
fn advisory_interpolates_and_holds() {
    let a = Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, 10.0, 20.0],
        vec![0.0, 5.0, 5.0],
    )
    .unwrap();
    assert_eq!(a.at(99.0, -1.0), 0.0);
    assert!((a.at(0.0, 2.5) - 1.25).abs() < 1e-12);
    assert_eq!(a.at(0.0, 15.0), 5.0);
    assert_eq!(a.at(0.0, 1e9), 5.0);
    let t = Advisory::new(AdvisoryBasis::Time, vec![0.0, 1.0], vec![2.0, 4.0]).unwrap();
    assert!((t.at(0.5, 1e6) - 3.0).abs() < 1e-12);
    assert!(matches!(
        Advisory::new(AdvisoryBasis::Time, vec![0.0, 0.0], vec![1.0, 1.0]),
        Err(TraceError::Advisory { index: 1, .. })
    ));
    assert!(Advisory::new(AdvisoryBasis::Time, vec![0.0], vec![-1.0]).is_err());
    assert!(Advisory::new(AdvisoryBasis::Time, vec![], vec![]).is_err());
}

/// A 10 Hz run at speed `v(t) = 5 + t/10` on the test route.
fn ramp_run(n: usize) -> Run {
    let r = route();
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
    let v: Vec<f64> = t.iter().map(|t| 5.0 + t / 10.0).collect();
    let x = position_from_speed(&t, &v, 0.0);
    let (v_limit_mps, d_tl_m, tl_phase) = traces::derive::route_channels(&r, &t, &x);
    let v_ref_mps = vec![6.0; n];
    let err_mps = v.iter().map(|v| v - 6.0).collect();
    let c = Channels {
        a_mps2: acceleration_from_speed(&t, &v),
        t_s: t,
        x_m: x,
        v_mps: v,
        v_ref_mps,
        v_limit_mps,
        d_tl_m,
        tl_phase,
        err_mps,
    };
    Run::new("ramp", "d1", c, &RunRules::default()).unwrap()
}

#[test]
fn derived_channels_are_exact_on_a_ramp() {
    let run = ramp_run(900);
    let c = run.channels();
    // Trapezoid and central differences are exact for a linear speed.
    assert!(c.a_mps2.iter().all(|a| (a - 0.1).abs() < 1e-9));
    let t = c.t_s[899];
    assert!((c.x_m[899] - (5.0 * t + t * t / 20.0)).abs() < 1e-9);
    assert!((run.dt_s() - 0.1).abs() < 1e-12);
    assert!((run.duration_s() - 89.9).abs() < 1e-9);
    assert_eq!(run.speed_range(), (5.0, c.v_mps[899]));
}

#[test]
fn resample_to_one_hertz_picks_samples() {
    let run = ramp_run(901);
    let r1 = resample(&run, 1.0, &RunRules::default()).unwrap();
    assert_eq!(r1.len(), 91);
    for k in 0..r1.len() {
        let c = r1.channels();
        assert!((c.t_s[k] - k as f64).abs() < 1e-9);
        assert!((c.v_mps[k] - run.channels().v_mps[10 * k]).abs() < 1e-9);
        assert_eq!(c.tl_phase[k], run.channels().tl_phase[10 * k]);
        assert!((c.err_mps[k] - (c.v_mps[k] - c.v_ref_mps[k])).abs() < 1e-12);
    }
    assert!(resample(&run, 0.0, &RunRules::default()).is_err());
}

#[test]
fn windows_follow_history_directly() {
    let run = resample(&ramp_run(1201), 1.0, &RunRules::default()).unwrap();
    let spec = WindowSpec::default();
    let set = WindowSet::build(&[&run], None, spec).unwrap();
    // 121 samples, span 35: 87 windows at stride 1.
    assert_eq!(set.len(), 121 - 35 + 1);
    let f = features(&run, spec.d_tl_cap_m);
    for i in [0, 40, set.len() - 1] {
        let o = set.origin[i];
        let last_hist = &set.x_of(i)[(spec.history - 1) * 6..];
        assert_eq!(
            f64::from(last_hist[0]),
            f[o.start + spec.history - 1][0] as f32 as f64
        );
        // The first target is the sample right after the last history sample.
        assert_eq!(set.y_of(i)[0], f[o.start + spec.history][0] as f32);
        assert_eq!(set.known_of(i)[0], f[o.start + spec.history][3] as f32);
        let t_last = run.channels().t_s[o.start + spec.history - 1];
        let t_first = run.channels().t_s[o.start + spec.history];
        assert!((t_first - t_last - 1.0).abs() < 1e-9);
    }
    let sub = set.select(&[3, 1]);
    assert_eq!(sub.x_of(0), set.x_of(3));
    assert_eq!(sub.origin[1], set.origin[1]);
}

#[test]
fn scaler_maps_training_range_to_unit() {
    let run = resample(&ramp_run(1201), 1.0, &RunRules::default()).unwrap();
    let s = MinMaxScaler::fit(&[&run], 500.0).unwrap();
    assert!((s.scale(0, 5.0) - 0.0).abs() < 1e-12);
    assert!((s.scale(0, s.max[0]) - 1.0).abs() < 1e-12);
    // The advisory is constant: unit range, maps to 0, no division by zero.
    assert_eq!(s.scale(3, 6.0), 0.0);
    let mut set = WindowSet::build(&[&run], None, WindowSpec::default()).unwrap();
    s.scale_set(&mut set);
    let bad: Vec<_> = set
        .x
        .iter()
        .enumerate()
        .filter(|(_, v)| !(-1e-6..=1.0 + 1e-6).contains(*v))
        .take(3)
        .collect();
    assert!(bad.is_empty(), "{bad:?}");
    let mut y = set.y_of(0).to_vec();
    s.unscale_outputs(&mut y);
    assert!((f64::from(y[0]) - run.channels().v_mps[30]).abs() < 1e-4);
}

proptest! {
    #[test]
    fn validation_never_panics_and_names_rows(
        v in prop::collection::vec(-1.0f64..30.0, 2..50),
        jitter in prop::collection::vec(-0.01f64..0.01, 50),
    ) {
        let n = v.len();
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1 + jitter[i]).collect();
        let c = Channels {
            x_m: position_from_speed(&t, &v, 0.0),
            a_mps2: acceleration_from_speed(&t, &v),
            err_mps: v.iter().map(|v| v - 1.0).collect(),
            v_ref_mps: vec![1.0; n],
            v_limit_mps: vec![10.0; n],
            d_tl_m: vec![None; n],
            tl_phase: vec![Phase::None; n],
            t_s: t,
            v_mps: v,
        };
        let rules = RunRules::DEFAULT.without_min_duration();
        match Run::new("p", "d", c.clone(), &rules) {
            Ok(r) => {
                prop_assert!(r.channels().v_mps.iter().all(|v| *v >= 0.0));
            }
            Err(e) => {
                if let Some(row) = e.row() {
                    prop_assert!((1..=n).contains(&row));
                    let needle = format!("row {}", row);
                    prop_assert!(e.to_string().contains(&needle));
                    prop_assert!(e.column().is_some());
                }
            }
        }
    }
}

/// Positions and times on and around every zone end, stop line and phase change of
/// [`route`], so that the cursor is tested exactly at the edges.
fn edge_values() -> (Vec<f64>, Vec<f64>) {
    let mut xs = vec![-50.0, 0.0, 1000.0, 1200.0];
    for e in [300.0, 400.0, 700.0] {
        xs.extend([e - 1e-9, e, e + 1e-9, e - 0.05, e + 0.05]);
    }
    let mut ts = vec![-100.0, 0.0];
    for k in -2..6 {
        let c = 10.0 + 60.0 * f64::from(k);
        for e in [c, c + 30.0, c + 34.0] {
            ts.extend([e - 1e-9, e, e + 1e-9, e - 0.1, e + 0.1]);
        }
    }
    (xs, ts)
}

proptest! {
    #[test]
    fn cursor_matches_route_queries(
        steps in prop::collection::vec((-3.0f64..12.0, 0.0f64..0.5, 0usize..40, 0usize..60, 0u8..10), 1..400),
    ) {
        let r = route();
        let (xs, ts) = edge_values();
        let mut cursor = r.cursor();
        let (mut x, mut t) = (-20.0, -5.0);
        for (dx, dt, xi, ti, kind) in steps {
            // Mostly forward, as along a run; sometimes a jump anywhere or onto an edge.
            match kind {
                0 => x = xs[xi % xs.len()],
                1 => t = ts[ti % ts.len()],
                2 => (x, t) = (xs[xi % xs.len()], ts[ti % ts.len()]),
                3 => x -= 40.0 * dx.abs(),
                _ => (x, t) = (x + dx, t + dt),
            }
            prop_assert_eq!(cursor.speed_limit_at(x).to_bits(), r.speed_limit_at(x).to_bits());
            prop_assert_eq!(cursor.light_ahead(x, t), r.light_ahead(x, t), "x {} t {}", x, t);
        }
    }

    #[test]
    fn validation_accepts_exactly_the_valid_rows(
        n in 2usize..40,
        faults in prop::collection::vec((0usize..40, 0u8..9), 0..3),
    ) {
        let mut c = Channels {
            t_s: (0..n).map(|i| i as f64 * 0.1).collect(),
            x_m: (0..n).map(|i| i as f64).collect(),
            v_mps: vec![10.0; n],
            a_mps2: vec![0.0; n],
            v_ref_mps: vec![9.0; n],
            v_limit_mps: vec![20.0; n],
            d_tl_m: (0..n).map(|i| Some(100.0 - i as f64)).collect(),
            tl_phase: vec![Phase::Green; n],
            err_mps: vec![1.0; n],
        };
        for (row, kind) in &faults {
            let i = row % n;
            match kind {
                0 => c.v_mps[i] = -0.5,
                1 => c.a_mps2[i] = f64::NAN,
                2 => c.d_tl_m[i] = None,
                3 => c.tl_phase[i] = Phase::None,
                4 => c.d_tl_m[i] = Some(-1.0),
                5 => c.err_mps[i] = 2.0,
                6 => c.t_s[i] += 0.05,
                7 => c.v_limit_mps[i] = f64::INFINITY,
                _ => c.v_ref_mps[i] = -1.0,
            }
        }
        // The first row breaking any rule, written out independently of the validator (the
        // run's step is its first one, each step within 2 % of it).
        let step = c.t_s[1] - c.t_s[0];
        let bad = |i: usize| {
            let finite = [c.t_s[i], c.x_m[i], c.v_mps[i], c.a_mps2[i], c.v_ref_mps[i],
                c.v_limit_mps[i], c.d_tl_m[i].unwrap_or(0.0), c.err_mps[i]]
                .iter().all(|v| v.is_finite());
            let speeds = c.v_mps[i] >= 0.0 && c.v_ref_mps[i] >= 0.0 && c.v_limit_mps[i] >= 0.0;
            let light = match c.d_tl_m[i] {
                Some(d) => d >= 0.0 && c.tl_phase[i] != Phase::None,
                None => c.tl_phase[i] == Phase::None,
            };
            let time = i == 0
                || (c.t_s[i] > c.t_s[i - 1] && (c.t_s[i] - c.t_s[i - 1] - step).abs() <= 0.02 * step.abs());
            let err = (c.err_mps[i] - (c.v_mps[i] - c.v_ref_mps[i])).abs() <= 0.01;
            !(finite && speeds && light && time && err)
        };
        let first_bad = (0..n).find(|&i| bad(i));
        let rules = RunRules::DEFAULT.without_min_duration();
        // Built sample by sample, the run (or the error) is the same.
        let mut b = RunBuilder::with_capacity(0, &rules);
        for i in 0..n {
            b.push(Sample {
                t_s: c.t_s[i], x_m: c.x_m[i], v_mps: c.v_mps[i], a_mps2: c.a_mps2[i],
                v_ref_mps: c.v_ref_mps[i], v_limit_mps: c.v_limit_mps[i], d_tl_m: c.d_tl_m[i],
                tl_phase: c.tl_phase[i], err_mps: c.err_mps[i],
            });
        }
        let built = b.finish("p", "d").map_err(|e| e.to_string());
        prop_assert_eq!(&built, &Run::new("p", "d", c.clone(), &rules).map_err(|e| e.to_string()));
        match (Run::new("p", "d", c.clone(), &rules), first_bad) {
            (Ok(_), None) => {}
            (Err(e), Some(i)) => prop_assert_eq!(e.row(), Some(i + 1), "{}", e),
            (got, want) => prop_assert!(false, "validator {:?}, first bad row {:?}", got.err(), want),
        }
    }
}

#[test]
fn builder_reports_what_run_new_reports() {
    let sample = |t: f64| Sample {
        t_s: t,
        x_m: 10.0 * t,
        v_mps: 10.0,
        a_mps2: 0.0,
        v_ref_mps: 10.0,
        v_limit_mps: 20.0,
        d_tl_m: None,
        tl_phase: Phase::None,
        err_mps: 0.0,
    };
    // 30 s of samples against the default 60 s minimum: too short, as `Run::new` says.
    let mut b = RunBuilder::with_capacity(4, &RunRules::default());
    assert!(b.is_empty());
    for k in 0..=300 {
        b.push(sample(f64::from(k) * 0.1));
    }
    assert_eq!(b.len(), 301);
    let err = b.clone().finish("r", "d").unwrap_err();
    assert!(
        matches!(err, TraceError::TooShort { samples: 301, .. }),
        "{err}"
    );
    assert!(matches!(
        b.clone().finish("", "d"),
        Err(TraceError::EmptyId { what: "run" })
    ));
    // Long enough, into buffers that held other samples: they are cleared first.
    let spent = Channels {
        t_s: vec![5.0; 9],
        v_mps: vec![-1.0; 3],
        ..Channels::default()
    };
    let mut b = RunBuilder::reusing(spent, 0, &RunRules::default());
    for k in 0..=700 {
        b.push(sample(f64::from(k) * 0.1));
    }
    let run = b.finish("r", "d").unwrap();
    assert_eq!(run.len(), 701);
    assert!((run.dt_s() - 0.1).abs() < 1e-12);
}

#[test]
fn every_bad_run_rule_is_refused_naming_its_field() {
    let ok = RunRulesRaw::default();
    assert_eq!(ok.check().unwrap(), RunRules::DEFAULT);
    assert_eq!(RunRules::DEFAULT.raw(), ok);
    let no_min = RunRules::DEFAULT.without_min_duration();
    assert_eq!(no_min.min_duration_s(), 0.0);
    assert_eq!(no_min.step_tolerance(), RunRules::DEFAULT.step_tolerance());
    // The edges of the ranges are accepted.
    let edges = RunRulesRaw {
        step_tolerance: 0.0,
        min_duration_s: 0.0,
        err_tolerance_mps: 0.0,
    };
    assert_eq!(edges.check().unwrap().raw(), edges);
    let cases = [
        (
            RunRulesRaw {
                step_tolerance: f64::NAN,
                ..ok
            },
            "step_tolerance",
            "finite",
        ),
        (
            RunRulesRaw {
                step_tolerance: -0.01,
                ..ok
            },
            "step_tolerance",
            "finite",
        ),
        (
            RunRulesRaw {
                step_tolerance: 1.0,
                ..ok
            },
            "step_tolerance",
            "< 1",
        ),
        (
            RunRulesRaw {
                min_duration_s: f64::INFINITY,
                ..ok
            },
            "min_duration_s",
            "finite",
        ),
        (
            RunRulesRaw {
                min_duration_s: -1.0,
                ..ok
            },
            "min_duration_s",
            "finite",
        ),
        (
            RunRulesRaw {
                err_tolerance_mps: f64::NAN,
                ..ok
            },
            "err_tolerance_mps",
            "finite",
        ),
        (
            RunRulesRaw {
                err_tolerance_mps: -1e-9,
                ..ok
            },
            "err_tolerance_mps",
            "finite",
        ),
    ];
    for (raw, field, why) in cases {
        match raw.check() {
            Err(e @ TraceError::RunRule { field: f, .. }) => {
                assert_eq!(f, field);
                let msg = e.to_string();
                assert!(msg.contains(field) && msg.contains(why), "{msg}");
            }
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn run_rules_read_from_toml_or_json_refuse_unknown_fields() {
    let raw: RunRulesRaw = serde_json::from_str(r#"{"min_duration_s": 5.0}"#).unwrap();
    assert_eq!(raw.min_duration_s, 5.0);
    assert_eq!(raw.step_tolerance, RunRules::DEFAULT.step_tolerance());
    assert!(serde_json::from_str::<RunRulesRaw>(r#"{"min_duration": 5.0}"#).is_err());
}

#[test]
fn speed_at_positions_interpolates_where_the_drive_first_gets_there() {
    // A drive at 0, 10, 10 (a stop), 30 m with speeds 2, 4, 0, 6.
    let (x, v) = ([0.0, 10.0, 10.0, 30.0], [2.0, 4.0, 0.0, 6.0]);
    // 0 m: the first sample; 5 m: halfway 2 → 4; 10 m: first reached at sample 1 (4 m/s);
    // 20 m: past the stop, halfway 0 → 6; 30 m: the last; 31 m is beyond the drive.
    let got = speed_at_positions(&x, &v, &[0.0, 5.0, 10.0, 20.0, 30.0, 31.0, 40.0]);
    assert_eq!(got, vec![2.0, 3.0, 4.0, 3.0, 6.0]);
    assert!(speed_at_positions(&[], &[], &[1.0]).is_empty());
}
