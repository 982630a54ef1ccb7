//! Parameter checks of the learning module: `WindowSpec::check`/`new` return the checked spec,
//! `MinMaxScaler::new`/`fit` reject ranges and caps that would turn features into garbage.

use traces::learn::{MAX_INPUTS, MinMaxScaler, N_INPUTS, WindowSet, WindowSpec};
use traces::{Channels, Phase, Run, RunRules, TraceError};

/// 71 s at 10 m/s, 1 Hz, no light.
fn cruise_run() -> Run {
    let n = 71;
    let t: Vec<f64> = (0..n).map(f64::from).collect();
    let c = Channels {
        x_m: t.iter().map(|t| 10.0 * t).collect(),
        v_mps: vec![10.0; 71],
        a_mps2: vec![0.0; 71],
        v_ref_mps: vec![10.0; 71],
        v_limit_mps: vec![20.0; 71],
        d_tl_m: vec![None; 71],
        tl_phase: vec![Phase::None; 71],
        err_mps: vec![0.0; 71],
        t_s: t,
    };
    Run::new("r", "d", c, &RunRules::default()).unwrap()
}

fn learn_error<T: std::fmt::Debug>(r: Result<T, TraceError>) -> String {
    match r {
        Err(TraceError::Learn(msg)) => msg,
        other => panic!("expected a learning error, got {other:?}"),
    }
}

#[test]
fn window_spec_check_returns_the_checked_spec() {
    let d = WindowSpec::default();
    assert_eq!(d.check().unwrap(), d);
    assert_eq!(WindowSpec::new(30, 5, 1, 500.0).unwrap(), d);
    let s = WindowSpec::new(10, 2, 3, 80.0).unwrap();
    assert_eq!(
        (s.history, s.horizon, s.stride, s.d_tl_cap_m),
        (10, 2, 3, 80.0)
    );
    assert_eq!(s.span(), 12);
}

#[test]
fn window_spec_rejects_empty_windows_and_bad_caps() {
    for (h, p, s) in [(0, 5, 1), (30, 0, 1), (30, 5, 0)] {
        let msg = learn_error(WindowSpec::new(h, p, s, 500.0));
        assert_eq!(msg, "history, horizon and stride must be ≥ 1");
    }
    for cap in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let msg = learn_error(WindowSpec::new(30, 5, 1, cap));
        assert_eq!(msg, format!("d_tl_cap_m must be finite and > 0, got {cap}"));
    }
    // Consumers check the spec they are given, whoever built it.
    let run = cruise_run();
    let bad = WindowSpec {
        d_tl_cap_m: f64::NAN,
        ..WindowSpec::default()
    };
    assert!(learn_error(WindowSet::build(&[&run], None, bad)).starts_with("d_tl_cap_m"));
    let ok = WindowSet::build(&[&run], None, WindowSpec::default()).unwrap();
    assert_eq!(ok.len(), 71 - 35 + 1);
}

#[test]
fn scaler_new_takes_only_ordered_finite_ranges() {
    let min = vec![0.0; N_INPUTS];
    let max = vec![1.0, 2.0, 500.0, 30.0, 3.0, 5.0];
    let s = MinMaxScaler::new(min.clone(), max.clone()).unwrap();
    assert_eq!((&s.min, &s.max), (&min, &max));
    assert_eq!(s.n_inputs(), N_INPUTS);
    assert_eq!(s.scale(2, 250.0), 0.5);
    // A constant feature (min = max) is allowed: it maps to 0.
    assert_eq!(
        MinMaxScaler::new(max.clone(), max.clone())
            .unwrap()
            .scale(1, 2.0),
        0.0
    );
    let mut swapped = max.clone();
    swapped[1] = -1.0;
    assert_eq!(
        learn_error(MinMaxScaler::new(min.clone(), swapped)),
        "scaler range of a_mps2 must be finite with min ≤ max, got [0, -1]"
    );
    let mut nan = min.clone();
    nan[5] = f64::NAN;
    assert!(learn_error(MinMaxScaler::new(nan, max.clone())).contains("err_mps"));
    // Seven ranges (with the SPaT input) are a scaler; the SPaT range is named.
    let mut min7 = min.clone();
    min7.push(0.0);
    let mut max7 = max.clone();
    max7.push(60.0);
    assert_eq!(
        MinMaxScaler::new(min7.clone(), max7).unwrap().n_inputs(),
        MAX_INPUTS
    );
    assert!(learn_error(MinMaxScaler::new(min7.clone(), vec![-1.0; 7])).contains("v_mps"));
    let mut bad7 = vec![1.0; 7];
    bad7[6] = -1.0;
    assert!(learn_error(MinMaxScaler::new(min7, bad7)).contains("t_tl_change_s"));
    // Any other count, or sides of different lengths, is refused.
    for (lo, hi) in [(5, 5), (8, 8), (6, 7)] {
        assert_eq!(
            learn_error(MinMaxScaler::new(vec![0.0; lo], vec![1.0; hi])),
            format!("scaler ranges must have 6 or 7 bounds on each side, got {lo} and {hi}")
        );
    }
}

#[test]
fn scaler_fit_rejects_no_runs_and_bad_caps() {
    let run = cruise_run();
    let s = MinMaxScaler::fit(&[&run], 500.0).unwrap();
    assert_eq!((s.min[0], s.max[0]), (10.0, 10.0));
    // No light ahead reads as the cap.
    assert_eq!((s.min[2], s.max[2]), (500.0, 500.0));
    assert_eq!(
        learn_error(MinMaxScaler::fit(&[], 500.0)),
        "cannot fit a scaler on no runs"
    );
    assert!(learn_error(MinMaxScaler::fit(&[&run], -5.0)).starts_with("d_tl_cap_m"));
}
