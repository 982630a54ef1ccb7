//! The SPaT input (`WindowSpec::spat_cap_s`) end to end: a model trained with it has seven
//! encoder inputs and keeps the input through save and load; rolling forecasts and rollouts
//! read the countdown from the route and refuse to go without it; model files with a wrong
//! SPaT field, and mismatched scalers or validation windows, are refused by name.

use crate::common;

use std::ops::ControlFlow;

use common::{synthetic_run, tiny_raw};
use lstmed::io::CONFIG_FILE;
use lstmed::{
    DadConfigRaw, DadRun, EpochStats, Lstmed, LstmedError, SeedHistory, TrainOptions, dad_windows,
    fine_tune, rolling_forecast, rollout, train_with_validation,
};
use traces::derive::route_channels;
use traces::learn::{F_SPAT, MAX_INPUTS, MinMaxScaler, N_INPUTS, WindowSet, WindowSpec};
use traces::{
    Advisory, AdvisoryBasis, Route, RouteSpec, Run, RunRules, SignalSpec, TraceError, ZoneSpec,
};

const CAP: f64 = 60.0;

fn go(_: &EpochStats) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// 3 km at 20 m/s with two lights (250 m and 600 m) on short programs, so that 80 s runs see
/// several phase changes.
fn route() -> Route {
    let light = |x_m: f64, offset_s: f64| SignalSpec {
        x_m,
        green_s: 20.0,
        yellow_s: 3.0,
        red_s: 15.0,
        cycle_s: None,
        offset_s,
    };
    RouteSpec {
        name: "lights".into(),
        length_m: 3000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 3000.0,
            limit_mps: Some(20.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![light(250.0, 0.0), light(600.0, 9.0)],
    }
    .check()
    .unwrap()
}

/// The fixture's synthetic run with its light channels taken from `route`.
fn run_on(route: &Route, id: usize, seed: u64) -> Run {
    let r = synthetic_run(id, 80, 0.3, 0.5 * (id % 3) as f64 - 0.5, seed);
    let mut c = r.channels().clone();
    let (_, d, phase) = route_channels(route, &c.t_s, &c.x_m);
    c.d_tl_m = d;
    c.tl_phase = phase;
    Run::new(
        r.run_id(),
        r.driver_id(),
        c,
        &RunRules::DEFAULT.without_min_duration(),
    )
    .unwrap()
}

fn runs(route: &Route, n: usize) -> Vec<Run> {
    (0..n).map(|i| run_on(route, i, 21)).collect()
}

fn spat_spec() -> WindowSpec {
    common::spec().with_spat(Some(CAP)).unwrap()
}

fn scaled(route: &Route, runs: &[Run], spec: WindowSpec) -> (WindowSet, MinMaxScaler) {
    let refs: Vec<&Run> = runs.iter().collect();
    let scaler = MinMaxScaler::fit_for(&refs, Some(route), &spec).unwrap();
    let mut set = WindowSet::build(&refs, Some(route), spec).unwrap();
    scaler.scale_set(&mut set);
    (set, scaler)
}

fn trained(route: &Route, epochs: usize) -> Lstmed {
    let (set, scaler) = scaled(route, &runs(route, 8), spat_spec());
    common::train_tiny(&set, &scaler, epochs)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_spat_model_has_seven_inputs_and_keeps_them_through_save_and_load() {
    let route = route();
    let model = trained(&route, 3);
    assert_eq!(model.spec().spat_cap_s, Some(CAP));
    assert_eq!(model.spec().n_inputs(), MAX_INPUTS);
    assert_eq!(model.architecture().inputs(), MAX_INPUTS);
    assert_eq!(model.scaler().n_inputs(), MAX_INPUTS);
    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path(), &[]).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join(CONFIG_FILE)).unwrap()).unwrap();
    assert_eq!(json["window"]["spat_cap_s"], CAP);
    assert_eq!(json["inputs"].as_array().unwrap().len(), MAX_INPUTS);
    assert_eq!(json["inputs"][F_SPAT], "t_tl_change_s");
    assert_eq!(json["scaler"]["max"].as_array().unwrap().len(), MAX_INPUTS);
    let back = Lstmed::load(dir.path()).unwrap();
    assert_eq!(back.spec(), model.spec());
    let run = run_on(&route, 20, 21);
    let a = rolling_forecast(&model, &run, Some(&route)).unwrap();
    let b = rolling_forecast(&back, &run, Some(&route)).unwrap();
    assert_eq!(a, b);
    // A model without the input writes no SPaT field and six input names, as before.
    let plain = common::random_model(&tiny_raw().check().unwrap(), 1);
    let d2 = tempfile::tempdir().unwrap();
    plain.save(d2.path(), &[]).unwrap();
    let text = std::fs::read_to_string(d2.path().join(CONFIG_FILE)).unwrap();
    assert!(!text.contains("spat"), "{text}");
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["inputs"].as_array().unwrap().len(), N_INPUTS);
}

#[test]
fn rolling_forecasts_read_the_countdown_and_refuse_without_a_route() {
    let route = route();
    let model = trained(&route, 2);
    let run = run_on(&route, 21, 21);
    match rolling_forecast(&model, &run, None) {
        Err(LstmedError::Trace(TraceError::SpatNeedsRoute { run })) => assert_eq!(run, "r21"),
        other => panic!("expected SpatNeedsRoute, got {other:?}"),
    }
    // The forecasts are the model's on the windows `WindowSet::build` cuts with the route.
    let got: Vec<f32> = rolling_forecast(&model, &run, Some(&route))
        .unwrap()
        .iter()
        .flat_map(|f| f.steps.iter().flat_map(|s| s.map(|v| v as f32)))
        .collect();
    let set = WindowSet::build(&[&run], Some(&route), *model.spec()).unwrap();
    let want = model.predict_set(&set).unwrap();
    assert_eq!(bits(&got), bits(&want));
    // The same weights read a different countdown on a shifted clock: the route is refused
    // there rather than read wrong.
    let mut shifted = route.to_spec();
    shifted.signals[0].offset_s += 5.0;
    let shifted = shifted.check().unwrap();
    assert!(matches!(
        rolling_forecast(&model, &run, Some(&shifted)),
        Err(LstmedError::Trace(TraceError::SpatMismatch { .. }))
    ));
}

#[test]
fn a_spat_rollout_feeds_the_model_the_countdown_of_its_own_drive() {
    let route = route();
    let model = trained(&route, 3);
    let spec = *model.spec();
    let advisory = Advisory::new(AdvisoryBasis::Time, vec![0.0, 60.0], vec![8.0, 14.0]).unwrap();
    let seed = run_on(&route, 3, 12);
    let h = common::HISTORY;
    let r = rollout(
        &model,
        &route,
        &advisory,
        SeedHistory::Recorded(&seed),
        1.0,
        40.0,
    )
    .unwrap();
    let f = spec.features(&r, Some(&route)).unwrap();
    let c = r.channels();
    for n in h..r.len() {
        let w: Vec<f32> = f[n - h..n]
            .iter()
            .flat_map(|row| row.iter().map(|&v| v as f32))
            .collect();
        let v = f64::from(model.predict(&w, &[]).unwrap()[0][0]).max(0.0);
        assert_eq!(v.to_bits(), c.v_mps[n].to_bits(), "step {n}");
    }
    // The countdown is the route's own at each sample, capped.
    for (i, row) in f.iter().enumerate() {
        let want = route
            .light_state_ahead(c.x_m[i], c.t_s[i])
            .map_or(CAP, |(_, s)| s.time_to_change_s.min(CAP));
        assert_eq!(row[F_SPAT].to_bits(), want.to_bits(), "sample {i}");
    }
    assert!(
        f.iter().any(|row| row[F_SPAT] < 10.0),
        "some change within 10 s"
    );
}

#[test]
fn mismatched_scalers_validation_windows_and_model_files_are_refused() {
    let route = route();
    let model = trained(&route, 1);
    // A six-range scaler with a SPaT spec.
    let six = MinMaxScaler::new(
        model.scaler().min[..N_INPUTS].to_vec(),
        model.scaler().max[..N_INPUTS].to_vec(),
    )
    .unwrap();
    match Lstmed::new(
        model.config().clone(),
        *model.spec(),
        six,
        model.weights().clone(),
    ) {
        Err(LstmedError::Data(m)) => assert!(m.contains("6 inputs"), "{m}"),
        other => panic!("expected a data error, got {other:?}"),
    }
    // Validation windows without the input.
    let rs = runs(&route, 6);
    let (train_set, scaler) = scaled(&route, &rs[..4], spat_spec());
    let (val, _) = scaled(&route, &rs[4..], common::spec());
    let cfg = tiny_raw().check().unwrap();
    match train_with_validation(
        &cfg,
        &scaler,
        &train_set,
        &val,
        &TrainOptions::default(),
        &mut go,
    ) {
        Err(LstmedError::Data(m)) => assert_eq!(
            m,
            "the validation windows' SPaT cap is None s, the training windows' Some(60.0) s"
        ),
        other => panic!("expected a data error, got {:?}", other.map(|_| ())),
    }
    // Model files: a cap below the scaler's range, a bad cap, and the field dropped while the
    // seven input names stay.
    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path(), &[]).unwrap();
    let path = dir.path().join(CONFIG_FILE);
    let good: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    // `None`: the field removed.
    let cases: [(Option<serde_json::Value>, &str); 5] = [
        (Some(serde_json::json!(10.0)), "window.spat_cap_s"),
        (Some(serde_json::json!(-1.0)), "window.spat_cap_s"),
        (Some(serde_json::Value::Null), "window.spat_cap_s"),
        (Some(serde_json::json!("60")), "window.spat_cap_s"),
        (None, "inputs"),
    ];
    for (value, field) in cases {
        let mut j = good.clone();
        match &value {
            None => {
                j["window"].as_object_mut().unwrap().remove("spat_cap_s");
            }
            Some(v) => j["window"]["spat_cap_s"] = v.clone(),
        }
        std::fs::write(&path, serde_json::to_vec_pretty(&j).unwrap()).unwrap();
        match Lstmed::load(dir.path()) {
            Err(LstmedError::BadModelFile { field: f, .. }) => assert_eq!(f, field, "{value:?}"),
            other => panic!(
                "{value:?}: expected a bad model file, got {:?}",
                other.map(|_| ())
            ),
        }
    }
}

#[test]
fn closed_loop_training_and_fine_tuning_refuse_windows_of_other_features() {
    let route = route();
    let model = trained(&route, 1);
    let rs = runs(&route, 3);
    // Recorded windows without the SPaT input, scaled by their own six-range scaler.
    let (plain, _) = scaled(&route, &rs, common::spec());
    let advisory = Advisory::new(AdvisoryBasis::Time, vec![0.0, 80.0], vec![10.0, 10.0]).unwrap();
    let dad: Vec<DadRun<'_>> = rs
        .iter()
        .enumerate()
        .map(|(index, run)| DadRun {
            run,
            advisory: &advisory,
            index,
        })
        .collect();
    let cut = DadConfigRaw {
        every_steps: 20,
        steps: 6,
    }
    .check()
    .unwrap();
    match dad_windows(&model, &route, &dad, &plain, &cut) {
        Err(LstmedError::Data(m)) => assert!(m.contains("SPaT cap None / Some(60.0)"), "{m}"),
        other => panic!("expected a data error, got {:?}", other.map(|w| w.len())),
    }
    let empty = WindowSet {
        x: Vec::new(),
        y: Vec::new(),
        known: Vec::new(),
        origin: Vec::new(),
        ..plain.clone()
    };
    match fine_tune(
        &model,
        model.config(),
        &plain,
        &empty,
        &TrainOptions::default(),
        &mut go,
    ) {
        Err(LstmedError::Data(m)) => assert!(m.contains("SPaT cap None / Some(60.0)"), "{m}"),
        other => panic!("expected a data error, got {:?}", other.map(|_| ())),
    }
}
