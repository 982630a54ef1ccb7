//! The SPaT input (`WindowSpec::spat_cap_s`): the time until the light ahead changes phase,
//! computed from the route's programs at every sample, checked by hand on a small route; the
//! six paper inputs unchanged bit for bit; a run on another clock or route refused by row; the
//! spec's field checked, and absent from a spec that does not use it.

use traces::derive::route_channels;
use traces::learn::{
    F_SPAT, FeatureRow, MAX_INPUTS, MinMaxScaler, N_INPUTS, WindowSet, WindowSpec,
};
use traces::*;

/// 1 km, one light at 500 m (green 30, yellow 4, red 26 s, green from t = 10 s).
fn route(offset_s: f64) -> Route {
    RouteSpec {
        name: "spat".into(),
        length_m: 1000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 1000.0,
            limit_mps: Some(15.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![SignalSpec {
            x_m: 500.0,
            green_s: 30.0,
            yellow_s: 4.0,
            red_s: 26.0,
            cycle_s: None,
            offset_s,
        }],
    }
    .check()
    .unwrap()
}

/// 10 m/s from x = 0 at t = 0, one sample a second for 80 s; light channels from `route`.
fn run_on(route: &Route) -> Run {
    let t: Vec<f64> = (0..=80).map(f64::from).collect();
    let x: Vec<f64> = t.iter().map(|t| 10.0 * t).collect();
    let (limit, d, phase) = route_channels(route, &t, &x);
    let n = t.len();
    let c = Channels {
        t_s: t,
        x_m: x,
        v_mps: vec![10.0; n],
        a_mps2: vec![0.0; n],
        v_ref_mps: vec![11.0; n],
        v_limit_mps: limit,
        d_tl_m: d,
        tl_phase: phase,
        err_mps: vec![-1.0; n],
    };
    Run::new("r1", "d1", c, &RunRules::DEFAULT).unwrap()
}

fn spat_spec(cap: f64) -> WindowSpec {
    WindowSpec::new(3, 2, 1, 500.0)
        .unwrap()
        .with_spat(Some(cap))
        .unwrap()
}

#[test]
fn spat_is_the_countdown_of_the_light_ahead_capped() {
    let route = route(10.0);
    let run = run_on(&route);
    let f = spat_spec(20.0).features(&run, Some(&route)).unwrap();
    let plain = WindowSpec::new(3, 2, 1, 500.0)
        .unwrap()
        .features(&run, None)
        .unwrap();
    // By hand: t in [0, 10) is red (the cycle's red runs 34–60 s before the green at 10 s),
    // green 10–40, yellow 40–44, red 44–70 s; the light is ahead while x = 10 t < 500, i.e.
    // up to t = 49 s. Countdown capped at 20 s.
    let want = |t: f64| -> f64 {
        let left = if t < 10.0 {
            10.0 - t
        } else if t < 40.0 {
            40.0 - t
        } else if t < 44.0 {
            44.0 - t
        } else {
            70.0 - t
        };
        left.min(20.0)
    };
    for (i, r) in f.iter().enumerate() {
        let t = i as f64;
        let expect = if t < 50.0 { want(t) } else { 20.0 };
        assert!(
            (r[F_SPAT] - expect).abs() < 1e-9,
            "t = {t}: SPaT {} against {expect}",
            r[F_SPAT]
        );
        // The paper's six inputs are the spec's without SPaT, bit for bit.
        for k in 0..N_INPUTS {
            assert_eq!(
                r[k].to_bits(),
                plain[i][k].to_bits(),
                "t = {t}, feature {k}"
            );
        }
        assert_eq!(
            plain[i][F_SPAT], 0.0,
            "a spec without SPaT leaves the slot at 0"
        );
    }
    // Spot checks: 5 s of red left at t = 5, 10 s of green at t = 30, 1 s of yellow at 43,
    // a 26 s red capped at 20 at t = 44, no light ahead from t = 50 on.
    for (t, v) in [(5, 5.0), (30, 10.0), (43, 1.0), (44, 20.0), (60, 20.0)] {
        assert!((f[t][F_SPAT] - v).abs() < 1e-9, "t = {t}");
    }
}

#[test]
fn windows_and_scaler_carry_seven_inputs_with_spat() {
    let route = route(10.0);
    let run = run_on(&route);
    let spec = spat_spec(60.0);
    assert_eq!(spec.n_inputs(), MAX_INPUTS);
    assert_eq!(spec.input_names().last(), Some(&"t_tl_change_s"));
    let set = WindowSet::build(&[&run], Some(&route), spec).unwrap();
    let plain = WindowSet::build(&[&run], None, WindowSpec::new(3, 2, 1, 500.0).unwrap()).unwrap();
    assert_eq!(set.len(), plain.len());
    assert_eq!(set.x.len(), set.len() * 3 * MAX_INPUTS);
    // Targets and known channels do not involve the SPaT input.
    assert_eq!((&set.y, &set.known), (&plain.y, &plain.known));
    let f: Vec<FeatureRow> = spec.features(&run, Some(&route)).unwrap();
    for (i, o) in set.origin.iter().enumerate() {
        let want: Vec<f32> = f[o.start..o.start + 3]
            .iter()
            .flat_map(|r| r.iter().map(|&v| v as f32))
            .collect();
        assert_eq!(set.x_of(i), &want[..]);
    }
    let s = MinMaxScaler::fit_for(&[&run], Some(&route), &spec).unwrap();
    assert_eq!(s.n_inputs(), MAX_INPUTS);
    // The countdown's range over the run: from the yellow's last second to a whole green, and
    // the 60 s cap after the light.
    assert_eq!((s.min[F_SPAT], s.max[F_SPAT]), (1.0, 60.0));
    let mut scaled = set.clone();
    s.scale_set(&mut scaled);
    assert!(scaled.x.iter().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn spat_without_a_route_or_on_another_clock_is_refused() {
    let own = route(10.0);
    let run = run_on(&own);
    let spec = spat_spec(60.0);
    assert_eq!(
        spec.features(&run, None).unwrap_err(),
        TraceError::SpatNeedsRoute { run: "r1".into() }
    );
    assert!(WindowSet::build(&[&run], None, spec).is_err());
    assert!(MinMaxScaler::fit_for(&[&run], None, &spec).is_err());
    // The same light 5 s later: the first sample whose phase differs is named.
    let late = route(15.0);
    let e = spec.features(&run, Some(&late)).unwrap_err();
    match &e {
        TraceError::SpatMismatch {
            run,
            row,
            trace,
            route,
            ..
        } => {
            // t = 10 s (row 11): the run saw green, the late clock is still red; t = 11 is
            // still within one step of the earlier sample's view, so the first refusal
            // comes at row 12 at the latest.
            assert_eq!(run, "r1");
            assert!((11..=12).contains(row), "row {row}");
            assert_eq!((*trace, *route), ("green", "red"));
        }
        other => panic!("expected a SPaT mismatch, got {other:?}"),
    }
    assert_eq!(e.column(), Some("tl_phase"));
    assert!(e.to_string().contains("run r1, row"));
    // A route without the light: the trace's light is not there.
    let mut spec_route = own.to_spec();
    spec_route.signals.clear();
    let bare = spec_route.check().unwrap();
    assert!(matches!(
        spec.features(&run, Some(&bare)),
        Err(TraceError::SpatMismatch { row: 1, .. })
    ));
    // A spec without SPaT reads no route, whatever is passed.
    let plain = WindowSpec::default();
    assert_eq!(
        plain.features(&run, Some(&late)).unwrap(),
        plain.features(&run, None).unwrap()
    );
}

#[test]
fn the_spat_cap_is_checked_and_absent_unless_used() {
    let base = WindowSpec::default();
    assert_eq!(base.spat_cap_s, None);
    assert_eq!(base.n_inputs(), N_INPUTS);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 3600.5] {
        let e = base.with_spat(Some(bad)).unwrap_err();
        assert!(e.to_string().contains("spat_cap_s"), "{bad}: {e}");
        let raw = WindowSpec {
            spat_cap_s: Some(bad),
            ..base
        };
        assert!(raw.check().is_err());
    }
    assert_eq!(base.with_spat(Some(3600.0)).unwrap().n_inputs(), MAX_INPUTS);
    assert_eq!(base.with_spat(None).unwrap(), base);
    // A spec without SPaT serialises as before the field existed; one with it round-trips.
    let json = serde_json::to_string(&base).unwrap();
    assert!(!json.contains("spat"), "{json}");
    let with = base.with_spat(Some(45.0)).unwrap();
    let json = serde_json::to_string(&with).unwrap();
    assert!(json.contains("\"spat_cap_s\":45.0"), "{json}");
    assert_eq!(serde_json::from_str::<WindowSpec>(&json).unwrap(), with);
}

#[test]
fn a_sample_read_one_step_late_takes_the_countdown_of_the_state_it_shows() {
    // As a resample can leave it: the sample at t = 10 s (row 11) still shows the red of the
    // step before, though the light turned green at 10 s. It agrees with the route at the
    // previous sample's (x, t), and its countdown is that state's (1 s of red left at 9 s),
    // consistent with the phase it shows.
    let route = route(10.0);
    let run = run_on(&route);
    let mut c = run.channels().clone();
    assert_eq!((c.tl_phase[10], c.tl_phase[9]), (Phase::Green, Phase::Red));
    c.tl_phase[10] = Phase::Red;
    let late = Run::new("r1", "d1", c, &RunRules::DEFAULT).unwrap();
    let f = spat_spec(20.0).features(&late, Some(&route)).unwrap();
    assert!((f[10][F_SPAT] - 1.0).abs() < 1e-9, "{}", f[10][F_SPAT]);
    // Two steps late is beyond what a resample does: refused at that row.
    let mut c = late.channels().clone();
    c.tl_phase[11] = Phase::Red;
    let later = Run::new("r1", "d1", c, &RunRules::DEFAULT).unwrap();
    assert!(matches!(
        spat_spec(20.0).features(&later, Some(&route)),
        Err(TraceError::SpatMismatch { row: 12, .. })
    ));
}
