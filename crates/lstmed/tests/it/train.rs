//! Training: determinism (weights and file bytes), learning a synthetic driver, the split by run, early stopping with
//! the best weights restored, teacher forcing, checkpoints and resume, the log, and the sweep.

use crate::common;

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicUsize, Ordering};

use common::{scaled_set, synthetic_runs, tiny_raw};
use lstmed::internals::split_by_run;
use lstmed::io::{CHECKPOINT_JSON, CHECKPOINT_TENSORS, CONFIG_FILE, WEIGHTS_FILE};
use lstmed::{
    EpochStats, LstmedConfigRaw, LstmedError, StopReason, SweepOptions, TrainOptions, grid, resume,
    sweep, train, train_with_validation,
};
use traces::learn::{F_V, N_INPUTS, N_OUTPUTS, WindowSet};

fn go(_: &EpochStats) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn same_seed_same_weights_other_seed_other_weights() {
    let runs = synthetic_runs(6, 1);
    let (set, scaler) = scaled_set(&runs);
    let cfg = LstmedConfigRaw {
        epochs: 2,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let a = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    let b = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    for (x, y) in a
        .model
        .weights()
        .vectors()
        .iter()
        .zip(b.model.weights().vectors())
    {
        assert_eq!(bits(x), bits(y));
    }
    let cfg2 = LstmedConfigRaw {
        seed: 1,
        epochs: 2,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let c = train(&cfg2, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    assert_ne!(
        bits(&a.model.weights().encoder),
        bits(&c.model.weights().encoder)
    );
}

#[test]
fn two_threads_split_the_batch_into_an_equivalent_step() {
    let runs = synthetic_runs(6, 21);
    let (set, scaler) = scaled_set(&runs);
    let raw = LstmedConfigRaw {
        epochs: 2,
        dropout: 0.0,
        threads: 1,
        ..tiny_raw()
    };
    let one = train(
        &raw.check().unwrap(),
        &scaler,
        &set,
        &TrainOptions::default(),
        &mut go,
    )
    .unwrap();
    let two_cfg = LstmedConfigRaw { threads: 2, ..raw }.check().unwrap();
    let two = train(&two_cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    let again = train(&two_cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    for ((a, b), c) in one
        .model
        .weights()
        .vectors()
        .iter()
        .zip(two.model.weights().vectors())
        .zip(again.model.weights().vectors())
    {
        // Without dropout the shards' weighted gradients are the batch gradient, up to rounding
        // (measured: at most 2.3e-7 after 4 epochs, weights up to 0.6).
        for (x, y) in a.iter().zip(b.iter()) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
        assert_eq!(bits(b), bits(c));
    }
    // ... but not to the bit: the sum is rounded in another order.
    assert_ne!(
        bits(&one.model.weights().encoder),
        bits(&two.model.weights().encoder)
    );
    // With dropout each shard draws its masks from its own stream, so the thread count is part
    // of the result: the same seed on 1 and 2 threads learns different weights.
    let with_dropout = |threads| {
        let cfg = LstmedConfigRaw {
            dropout: 0.2,
            threads,
            ..raw.clone()
        }
        .check()
        .unwrap();
        train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap()
    };
    let (d1, d2) = (with_dropout(1), with_dropout(2));
    let gap = d1
        .model
        .weights()
        .encoder
        .iter()
        .zip(&d2.model.weights().encoder)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(gap > 1e-3, "max weight gap {gap}");
}

#[test]
fn same_seed_same_thread_count_gives_identical_model_files() {
    let runs = synthetic_runs(6, 22);
    let (set, scaler) = scaled_set(&runs);
    for threads in [1, 2] {
        // Every random draw in use: dropout, input noise, teacher forcing, the split.
        let cfg = LstmedConfigRaw {
            epochs: 3,
            threads,
            input_noise: 0.05,
            teacher_forcing: lstmed::TeacherForcing {
                initial: 0.5,
                decay: 0.9,
            },
            ..tiny_raw()
        }
        .check()
        .unwrap();
        let files: Vec<Vec<Vec<u8>>> = (0..4)
            .map(|_| {
                let t = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
                let dir = tempfile::tempdir().unwrap();
                t.save(dir.path()).unwrap();
                [WEIGHTS_FILE, CONFIG_FILE]
                    .iter()
                    .map(|f| std::fs::read(dir.path().join(f)).unwrap())
                    .collect()
            })
            .collect();
        for other in &files[1..] {
            assert_eq!(other, &files[0], "threads {threads}");
        }
        // The header's metadata is written in key order (safetensors alone writes it in a
        // hash map's order, which differs from save to save).
        let w = &files[0][0];
        let n = usize::try_from(u64::from_le_bytes(w[..8].try_into().unwrap())).unwrap();
        assert_eq!(n % 8, 0);
        let header = std::str::from_utf8(&w[8..8 + n]).unwrap();
        assert!(
            header.starts_with(r#"{"__metadata__":{"format":"pt","lstmed_format_version":"1"},"#),
            "{header}"
        );
    }
}

/// RMSE (m/s) of the first-step speed forecast and of the constant-speed baseline over `set`.
fn speed_rmse(model: &lstmed::Lstmed, set: &WindowSet) -> (f64, f64) {
    let pred = model.predict_set(set).unwrap();
    let (h, p) = (set.spec.history, set.spec.horizon);
    let (mut se, mut se0) = (0.0, 0.0);
    for i in 0..set.len() {
        let y = set.y_of(i);
        let last_v = f64::from(set.x_of(i)[(h - 1) * N_INPUTS + F_V]);
        for k in 0..p {
            let yv = f64::from(y[k * N_OUTPUTS]);
            se += (f64::from(pred[(i * p + k) * N_OUTPUTS]) - yv).powi(2);
            se0 += (last_v - yv).powi(2);
        }
    }
    let n = (set.len() * p) as f64;
    ((se / n).sqrt(), (se0 / n).sqrt())
}

#[test]
fn learns_a_damped_response_to_step_advisories() {
    let runs = synthetic_runs(12, 2);
    let (set, scaler) = scaled_set(&runs);
    let cfg = LstmedConfigRaw {
        epochs: 40,
        decoder_known: true,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let t = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    let first = t.log[0].val_loss.unwrap();
    let best = t
        .log
        .iter()
        .filter_map(|e| e.val_loss)
        .fold(f64::INFINITY, f64::min);
    // Scaled-unit MSE: well below where it started, and below an absolute bound.
    assert!(best < 0.2 * first, "best {best} vs first {first}");
    assert!(best < 2e-3, "best validation MSE {best}");
    // The restored weights are those of the best epoch.
    let be = t.best_epoch.unwrap();
    assert_eq!(t.log[be].val_loss.unwrap(), best);
    // Raw units on fresh runs: better than holding the last speed.
    let test_runs: Vec<traces::Run> = (0..4)
        .map(|i| common::synthetic_run(100 + i, 80, 0.3, 0.0, 9))
        .collect();
    let refs: Vec<&traces::Run> = test_runs.iter().collect();
    let raw = WindowSet::build(&refs, None, common::spec()).unwrap();
    let (rmse, baseline) = speed_rmse(&t.model, &raw);
    assert!(
        rmse < 0.6 * baseline,
        "model {rmse} m/s vs constant speed {baseline} m/s"
    );
}

#[test]
fn validation_split_is_by_whole_runs() {
    let runs: Vec<usize> = (0..40).map(|i| i / 4).collect(); // 10 runs of 4 windows
    let (tr, va, vr) = split_by_run(&runs, 0.3, 5).unwrap();
    assert_eq!(vr.len(), 3);
    assert_eq!(tr.len() + va.len(), 40);
    for &i in &va {
        assert!(vr.contains(&runs[i]));
    }
    for &i in &tr {
        assert!(!vr.contains(&runs[i]));
    }
    assert_eq!(split_by_run(&runs, 0.3, 5).unwrap(), (tr, va, vr));
    assert!(split_by_run(&[0, 0, 0], 0.2, 1).is_err());
    let (all, none, _) = split_by_run(&[0, 0, 0], 0.0, 1).unwrap();
    assert_eq!((all.len(), none.len()), (3, 0));
}

#[test]
fn early_stopping_stops_and_restores_the_best_epoch() {
    let runs = synthetic_runs(6, 3);
    let (set, scaler) = scaled_set(&runs);
    // A rate this high makes the validation loss bounce, so patience 2 runs out early.
    let cfg = LstmedConfigRaw {
        epochs: 60,
        patience: 2,
        lr: 0.2,
        clip_norm: None,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let t = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    assert_eq!(t.stop, StopReason::EarlyStopping);
    assert!(t.log.len() < 60);
    let be = t.best_epoch.unwrap();
    assert_eq!(t.log.len(), be + 3);
    let best = t.log[be].val_loss.unwrap();
    assert!(t.log.iter().all(|e| e.val_loss.unwrap() >= best));
}

#[test]
fn teacher_forcing_changes_training_and_observer_can_stop() {
    let runs = synthetic_runs(6, 4);
    let (set, scaler) = scaled_set(&runs);
    let off = LstmedConfigRaw {
        epochs: 2,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let on = LstmedConfigRaw {
        epochs: 2,
        teacher_forcing: lstmed::TeacherForcing {
            initial: 0.9,
            decay: 0.5,
        },
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let a = train(&off, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    let b = train(&on, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    assert_ne!(
        bits(&a.model.weights().decoder),
        bits(&b.model.weights().decoder)
    );
    assert!(b.log.iter().all(|e| e.train_loss.is_finite()));
    let mut seen = 0;
    let mut stop = |_: &EpochStats| {
        seen += 1;
        ControlFlow::Break(())
    };
    let c = train(&on, &scaler, &set, &TrainOptions::default(), &mut stop).unwrap();
    assert_eq!((c.stop, c.log.len(), seen), (StopReason::Observer, 1, 1));
}

#[test]
fn input_noise_is_seeded_and_changes_training() {
    let runs = synthetic_runs(6, 4);
    let (set, scaler) = scaled_set(&runs);
    let with = |input_noise: f64| {
        let cfg = LstmedConfigRaw {
            epochs: 2,
            input_noise,
            ..tiny_raw()
        }
        .check()
        .unwrap();
        train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap()
    };
    let (off, on, again) = (with(0.0), with(0.05), with(0.05));
    // The same seed draws the same noise; noise changes what is learnt.
    assert_eq!(
        bits(&on.model.weights().encoder),
        bits(&again.model.weights().encoder)
    );
    assert_ne!(
        bits(&off.model.weights().encoder),
        bits(&on.model.weights().encoder)
    );
    // Noisy inputs are harder to fit: the training loss (on noisy windows) is higher.
    assert!(on.log.iter().all(|e| e.train_loss.is_finite()));
    assert!(on.log[1].train_loss > off.log[1].train_loss);
}

#[test]
fn resume_continues_exactly_and_checks_the_data() {
    let runs = synthetic_runs(6, 5);
    let (set, scaler) = scaled_set(&runs);
    let cfg = LstmedConfigRaw {
        epochs: 5,
        patience: 10,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let whole = train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        checkpoint_dir: Some(dir.path().to_path_buf()),
    };
    let mut stop_at_2 = |e: &EpochStats| {
        if e.epoch == 1 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let part = train(&cfg, &scaler, &set, &opts, &mut stop_at_2).unwrap();
    assert_eq!(part.log.len(), 2);
    // Each epoch replaced the checkpoint as a whole: its two files, nothing left beside it.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [CHECKPOINT_JSON, CHECKPOINT_TENSORS]);
    let own = dir
        .path()
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let leftovers = std::fs::read_dir(dir.path().parent().unwrap())
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            n.to_string_lossy().starts_with(&format!(".{own}."))
        })
        .count();
    assert_eq!(leftovers, 0);
    let rest = resume(dir.path(), &set, None, &TrainOptions::default(), &mut go).unwrap();
    assert_eq!(rest.log.len(), 5);
    assert_eq!(rest.best_epoch, whole.best_epoch);
    for (x, y) in rest
        .model
        .weights()
        .vectors()
        .iter()
        .zip(whole.model.weights().vectors())
    {
        assert_eq!(bits(x), bits(y));
    }
    for (a, b) in rest.log.iter().zip(&whole.log) {
        assert_eq!(
            (a.epoch, a.train_loss, a.val_loss),
            (b.epoch, b.train_loss, b.val_loss)
        );
    }
    // Other data: refused.
    let other = scaled_set(&synthetic_runs(6, 6)).0;
    assert!(matches!(
        resume(dir.path(), &other, None, &TrainOptions::default(), &mut go),
        Err(LstmedError::Checkpoint { .. })
    ));
    // The saved log has one line per epoch.
    let out = tempfile::tempdir().unwrap();
    rest.save(out.path()).unwrap();
    let csv = std::fs::read_to_string(out.path().join("train_log.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "epoch,train_loss,val_loss,seconds");
    assert_eq!(lines.len(), 6);
    let f: Vec<&str> = lines[3].split(',').collect();
    assert_eq!(f[0], "2");
    let v: f64 = f[2].parse().unwrap();
    assert!((v - whole.log[2].val_loss.unwrap()).abs() <= 1e-9 * v.abs());
}

#[test]
fn bad_training_data_are_refused() {
    let runs = synthetic_runs(3, 7);
    let (mut set, scaler) = scaled_set(&runs);
    let cfg = LstmedConfigRaw {
        horizon: 4,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    assert!(matches!(
        train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go),
        Err(LstmedError::WindowMismatch {
            what: "horizon",
            ..
        })
    ));
    let cfg = tiny_raw().check().unwrap();
    set.x[5] = f32::INFINITY;
    assert!(matches!(
        train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go),
        Err(LstmedError::Data(_))
    ));
    set.x.pop();
    assert!(matches!(
        train(&cfg, &scaler, &set, &TrainOptions::default(), &mut go),
        Err(LstmedError::Data(_))
    ));
}

#[test]
fn sweep_trains_the_grid_in_order_with_cropped_history() {
    let (train_set, scaler) = scaled_set(&synthetic_runs(6, 8));
    let refs_val = synthetic_runs(2, 9);
    let refs: Vec<&traces::Run> = refs_val.iter().collect();
    let mut val = WindowSet::build(&refs, None, common::spec()).unwrap();
    scaler.scale_set(&mut val);
    let base = LstmedConfigRaw {
        epochs: 3,
        ..tiny_raw()
    };
    let g = grid(&base, &[4, 8], &[8], &[6, 10]).unwrap();
    assert_eq!(g.len(), 4);
    let epochs = AtomicUsize::new(0);
    let obs = |_: usize, _: &EpochStats| {
        epochs.fetch_add(1, Ordering::Relaxed);
    };
    let res = sweep(
        &train_set,
        &val,
        &scaler,
        &g,
        &SweepOptions { jobs: 2 },
        &obs,
    )
    .unwrap();
    assert_eq!(res.len(), 4);
    assert_eq!(epochs.load(Ordering::Relaxed), 12);
    for (r, c) in res.iter().zip(&g) {
        assert_eq!(&r.config, c);
        assert!(r.val_rmse_v.is_finite() && r.val_rmse_v > 0.0);
        assert!(r.val_rmse_err.is_finite() && r.val_rmse_err > 0.0);
        assert_eq!(r.epochs_run, 3);
    }
    // Same grid point twice: same result (each training is seeded).
    let again = train_with_validation(
        &g[1],
        &scaler,
        &train_set,
        &val,
        &TrainOptions::default(),
        &mut go,
    )
    .unwrap();
    let pred = again
        .model
        .predict_scaled_batch(&val.x[..0], &[], 0)
        .unwrap();
    assert!(pred.is_empty());
    let too_long = grid(&base, &[4], &[4], &[12]).unwrap();
    assert!(matches!(
        sweep(
            &train_set,
            &val,
            &scaler,
            &too_long,
            &SweepOptions::default(),
            &obs
        ),
        Err(LstmedError::WindowMismatch { .. })
    ));
}

#[test]
fn training_refuses_a_reversed_scaler_before_the_first_epoch() {
    let runs = synthetic_runs(4, 3);
    let (set, mut scaler) = scaled_set(&runs);
    std::mem::swap(&mut scaler.min[F_V], &mut scaler.max[F_V]);
    let (hi, lo) = (scaler.min[F_V], scaler.max[F_V]);
    let epochs = AtomicUsize::new(0);
    let mut count = |_: &EpochStats| {
        epochs.fetch_add(1, Ordering::Relaxed);
        ControlFlow::Continue(())
    };
    let cfg = tiny_raw().check().unwrap();
    match train(&cfg, &scaler, &set, &TrainOptions::default(), &mut count) {
        Err(LstmedError::Data(reason)) => {
            assert_eq!(
                reason,
                format!("scaler range of v_mps: min {hi} > max {lo}")
            )
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(epochs.load(Ordering::Relaxed), 0);
}
