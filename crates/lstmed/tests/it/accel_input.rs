//! The acceleration input chosen by the window spec (`WindowSpec::accel`), end to end: a model
//! trained with each choice keeps it through save and load, rolling forecasts and rollouts
//! compute it as the model's spec says, and training refuses validation or resumed data with
//! another choice.

use crate::common;

use std::ops::ControlFlow;

use common::{random_model, scaled_set_with, synthetic_run, synthetic_runs, tiny_raw};
use lstmed::io::CONFIG_FILE;
use lstmed::{
    EpochStats, Lstmed, LstmedConfigRaw, LstmedError, SeedHistory, TrainOptions, resume,
    rolling_forecast, rollout, train, train_with_validation,
};
use traces::learn::{AccelInput, F_A, F_V, N_OUTPUTS, WindowSet};
use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, ZoneSpec};

fn go(_: &EpochStats) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

fn trained_with(accel: AccelInput, epochs: usize) -> Lstmed {
    let (set, scaler) = scaled_set_with(&synthetic_runs(10, 11), accel);
    common::train_tiny(&set, &scaler, epochs)
}

fn open_road(length_m: f64) -> Route {
    RouteSpec {
        name: "open".into(),
        length_m,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: length_m,
            limit_mps: Some(20.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![],
    }
    .check()
    .unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_model_trained_with_each_accel_input_saves_and_loads_with_it() {
    let runs = synthetic_runs(10, 11);
    let sets: Vec<_> = AccelInput::ALL
        .iter()
        .map(|&a| scaled_set_with(&runs, a))
        .collect();
    // The synthetic runs record the forward difference, so the two choices are different data.
    assert_ne!(sets[0].0.x, sets[1].0.x);
    for (accel, name) in [
        (AccelInput::Recorded, "recorded"),
        (AccelInput::BackwardDifference, "backward_difference"),
    ] {
        let m = trained_with(accel, 3);
        assert_eq!(m.spec().accel, accel);
        let d = tempfile::tempdir().unwrap();
        m.save(d.path(), &[]).unwrap();
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.path().join(CONFIG_FILE)).unwrap()).unwrap();
        assert_eq!(v["window"]["accel"], serde_json::json!(name));
        let l = Lstmed::load(d.path()).unwrap();
        assert_eq!(l.spec(), m.spec());
        assert_eq!(l.scaler(), m.scaler());
        let (x, known) = common::raw_windows(m.config(), 3, 9);
        assert_eq!(
            bits(&l.predict_batch(&x, &known, 3).unwrap()),
            bits(&m.predict_batch(&x, &known, 3).unwrap())
        );
    }
}

#[test]
fn rolling_forecast_reads_the_models_accel_input() {
    let cfg = tiny_raw().check().unwrap();
    let rec = random_model(&cfg, 2);
    let spec = rec.spec().with_accel(AccelInput::BackwardDifference);
    let bd = Lstmed::new(
        cfg.clone(),
        spec,
        rec.scaler().clone(),
        rec.weights().clone(),
    )
    .unwrap();
    let run = synthetic_run(0, 40, 0.3, 0.0, 3);
    let fc = rolling_forecast(&bd, &run, None).unwrap();
    let want = bd
        .predict_set(&WindowSet::build(&[&run], None, spec).unwrap())
        .unwrap();
    let other = rec
        .predict_set(&WindowSet::build(&[&run], None, *rec.spec()).unwrap())
        .unwrap();
    let got: Vec<f32> = fc
        .iter()
        .flat_map(|f| f.steps.iter().flat_map(|s| s.map(|v| v as f32)))
        .collect();
    assert_eq!(
        got.len(),
        (run.len() - cfg.history() - cfg.horizon() + 1) * cfg.horizon() * N_OUTPUTS
    );
    assert_eq!(bits(&got), bits(&want));
    // Same weights, other acceleration input: other forecasts.
    let most = got
        .iter()
        .zip(&other)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(most > 1e-3, "largest difference {most}");
}

#[test]
fn a_rollout_feeds_the_model_the_features_of_its_own_run() {
    let route = open_road(5000.0);
    let advisory = Advisory::new(AdvisoryBasis::Time, vec![0.0, 60.0], vec![8.0, 14.0]).unwrap();
    let seed = synthetic_run(3, 80, 0.3, 0.0, 12);
    let h = common::HISTORY;
    for accel in AccelInput::ALL {
        let model = trained_with(accel, 10);
        let spec = *model.spec();
        let r = rollout(
            &model,
            &route,
            &advisory,
            SeedHistory::Recorded(&seed),
            1.0,
            40.0,
        )
        .unwrap();
        assert_eq!(r.len(), h + 40);
        let f = spec.features(&r, None).unwrap();
        // Every rolled speed is the model's forecast from the features `spec` computes on the
        // rolled run — what `WindowSet::build` would have cut from it for training.
        for n in h..r.len() {
            let w: Vec<f32> = f[n - h..n]
                .iter()
                .flat_map(|r| &r[..spec.n_inputs()])
                .map(|&v| v as f32)
                .collect();
            let v = f64::from(model.predict(&w, &[]).unwrap()[0][0]).max(0.0);
            assert_eq!(
                v.to_bits(),
                r.channels().v_mps[n].to_bits(),
                "{accel:?} {n}"
            );
        }
        let moving = r.channels().v_mps[h..].iter().filter(|&&v| v > 1.0).count();
        assert!(moving > 30, "{accel:?}: {moving} samples above 1 m/s");
        // The seed's acceleration input is the one training computed from the seed run.
        let trained = spec.features(&seed, None).unwrap();
        for i in 0..h {
            assert_eq!(f[i][F_V].to_bits(), trained[i][F_V].to_bits());
            assert_eq!(
                f[i][F_A].to_bits(),
                trained[i][F_A].to_bits(),
                "{accel:?} {i}"
            );
        }
        if accel == AccelInput::BackwardDifference {
            let v = &seed.channels().v_mps;
            assert_eq!(f[0][F_A], 0.0);
            assert_eq!(f[1][F_A], v[1] - v[0]);
        }
    }
}

#[test]
fn training_refuses_validation_windows_with_another_accel_input() {
    let runs = synthetic_runs(6, 4);
    let (train_set, scaler) = scaled_set_with(&runs[..4], AccelInput::Recorded);
    let (val, _) = scaled_set_with(&runs[4..], AccelInput::BackwardDifference);
    let cfg = tiny_raw().check().unwrap();
    let mut epochs = 0;
    let e = train_with_validation(
        &cfg,
        &scaler,
        &train_set,
        &val,
        &TrainOptions::default(),
        &mut |_: &EpochStats| {
            epochs += 1;
            ControlFlow::Continue(())
        },
    )
    .expect_err("must be refused");
    assert_eq!(epochs, 0);
    match e {
        LstmedError::Data(msg) => assert_eq!(
            msg,
            "the validation windows' acceleration input is `backward_difference`, \
             the training windows' `recorded`"
        ),
        e => panic!("expected Data, got {e:?}"),
    }
}

#[test]
fn resume_refuses_data_relabelled_with_another_accel_input() {
    let (set, scaler) = scaled_set_with(&synthetic_runs(6, 5), AccelInput::Recorded);
    let cfg = LstmedConfigRaw {
        epochs: 3,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        checkpoint_dir: Some(dir.path().to_path_buf()),
    };
    let mut stop = |_: &EpochStats| ControlFlow::Break(());
    train(&cfg, &scaler, &set, &opts, &mut stop).unwrap();
    // The same values said to be backward differences: not the data the checkpoint saw.
    let mut relabelled = set.clone();
    relabelled.spec.accel = AccelInput::BackwardDifference;
    match resume(
        dir.path(),
        &relabelled,
        None,
        &TrainOptions::default(),
        &mut go,
    ) {
        Err(LstmedError::Checkpoint { path, .. }) => assert_eq!(path, dir.path()),
        other => panic!("expected Checkpoint, got {:?}", other.map(|t| t.log.len())),
    }
    // As labelled when it was started, it resumes.
    let done = resume(dir.path(), &set, None, &TrainOptions::default(), &mut go).unwrap();
    assert_eq!(done.log.len(), 3);
    assert_eq!(done.model.spec().accel, AccelInput::Recorded);
}

#[test]
fn standstill_rollouts_start_at_zero_acceleration_either_way() {
    let route = open_road(400.0);
    let advisory =
        Advisory::new(AdvisoryBasis::Position, vec![0.0, 400.0], vec![10.0, 10.0]).unwrap();
    let cfg = tiny_raw().check().unwrap();
    let rec = random_model(&cfg, 7);
    let bd = Lstmed::new(
        cfg,
        rec.spec().with_accel(AccelInput::BackwardDifference),
        rec.scaler().clone(),
        rec.weights().clone(),
    )
    .unwrap();
    let a = rollout(&rec, &route, &advisory, SeedHistory::Standstill, 1.0, 20.0).unwrap();
    let b = rollout(&bd, &route, &advisory, SeedHistory::Standstill, 1.0, 20.0).unwrap();
    // At rest both definitions read 0, so the first forecast is the same; the rolled run's
    // acceleration channel is the backward difference over the step in both.
    let h = common::HISTORY;
    assert_eq!(a.channels().v_mps[h], b.channels().v_mps[h]);
    for r in [&a, &b] {
        let c = r.channels();
        for i in h..r.len() {
            assert_eq!(c.a_mps2[i], (c.v_mps[i] - c.v_mps[i - 1]) / 1.0);
        }
        assert!(c.a_mps2[..h].iter().all(|&x| x == 0.0));
    }
    let fb = bd.spec().features(&b, None).unwrap();
    assert!(fb[..h].iter().all(|r| r[F_A] == 0.0));
}
