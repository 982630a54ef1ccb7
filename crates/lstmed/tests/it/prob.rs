//! The probabilistic heads (hand-computed losses, gradients against finite differences, a fit
//! on synthetic residuals of known spread, files) and the adaptation to one driver (split,
//! guard, bad input).

use crate::common;

use common::{random_model, scaled_set, synthetic_run, synthetic_runs, tiny_raw};
use lstmed::{
    AdaptConfigRaw, Features, HeadKind, Lstmed, LstmedError, ProbConfigRaw, ProbHead, Radii, adapt,
    features, set_features, split_run,
};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Features of one window, one step, one hidden unit.
fn one(z: f32, mu: [f64; 2], y: [f64; 2]) -> Features {
    Features {
        z: vec![z],
        mu: mu.to_vec(),
        y: y.to_vec(),
        n: 1,
        horizon: 1,
        n_d: 1,
    }
}

fn head(kind: HeadKind, levels: &[f64], n_d: usize, horizon: usize, params: Vec<f64>) -> ProbHead {
    ProbHead {
        kind,
        levels: levels.to_vec(),
        n_d,
        horizon,
        params: params.iter().map(|&v| v as f32).collect(),
        radii: Vec::new(),
    }
}

#[test]
fn gaussian_loss_by_hand() {
    // Speed: log σ = −0.125 + 0.25·0.5 = 0, r = 0.3: 0 + 0.09/2 = 0.045. Error: log σ = 0,
    // r = 0.
    let f = one(0.5, [0.2, 0.3], [0.5, 0.3]);
    let h = head(HeadKind::Gaussian, &[], 1, 1, vec![0.25, 0.0, -0.125, 0.0]);
    assert!((h.loss(&f) - 0.0225).abs() < 1e-12);
    // log σ = ln 2 for both, r = 0.3 and 0: (ln 2 + 0.09/8 + ln 2) / 2.
    let p = [0.0, 0.0, 2f64.ln(), 2f64.ln()];
    let want = (2.0 * 2f64.ln() + 0.09 / 8.0) / 2.0;
    assert!((h.loss_grad(&p, &f).0 - want).abs() < 1e-12);
}

#[test]
fn pinball_loss_by_hand() {
    // Median: q_v = 0.2 + 0.125 = 0.325 below y = 0.5 → 0.5·0.175; q_e = 0.3 − 0.25 = 0.05
    // below 0.3 → 0.5·0.25. Level 0.9 with q_v = 0.2 + 0.5 = 0.7 above 0.5 → 0.1·0.2;
    // q_e = 0.3 = y → 0.
    let f = one(1.0, [0.2, 0.3], [0.5, 0.3]);
    let h = head(
        HeadKind::Quantile,
        &[0.5],
        1,
        1,
        vec![0.0, 0.0, 0.125, -0.25],
    );
    assert!((h.loss(&f) - (0.0875 + 0.125) / 2.0).abs() < 1e-12);
    let h = head(
        HeadKind::Quantile,
        &[0.5, 0.9],
        1,
        1,
        // Slopes [g][o]: 0, 0, 0.5, 0; offsets [g][k][o]: 0.125, −0.25, 0, 0.
        vec![0.0, 0.0, 0.5, 0.0, 0.125, -0.25, 0.0, 0.0],
    );
    let want = (0.0875 + 0.125 + 0.02 + 0.0) / 4.0;
    assert!((h.loss(&f) - want).abs() < 1e-12);
}

/// Random features of `n` windows.
fn random_features(n: usize, horizon: usize, n_d: usize, seed: u64) -> Features {
    let mut rng = lstmed::internals::stream_rng(seed, 1);
    let len = n * horizon * 2;
    Features {
        z: (0..n * horizon * n_d)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect(),
        mu: (0..len).map(|_| rng.random_range(0.0..1.0)).collect(),
        y: (0..len).map(|_| rng.random_range(0.0..1.0)).collect(),
        n,
        horizon,
        n_d,
    }
}

fn check_gradient(kind: HeadKind, levels: &[f64]) {
    let (n, h, nd) = (7, 3, 4);
    let f = random_features(n, h, nd, 3);
    let ch = levels.len().max(1);
    let len = ch * 2 * (nd + h);
    let mut rng = lstmed::internals::stream_rng(4, 2);
    let p: Vec<f64> = (0..len).map(|_| rng.random_range(-0.5..0.5)).collect();
    let hd = head(kind, levels, nd, h, p.clone());
    let (_, g) = hd.loss_grad(&p, &f);
    let eps = 1e-6;
    for i in 0..len {
        let mut up = p.clone();
        up[i] += eps;
        let mut dn = p.clone();
        dn[i] -= eps;
        let fd = (hd.loss_grad(&up, &f).0 - hd.loss_grad(&dn, &f).0) / (2.0 * eps);
        assert!(
            (fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()),
            "{kind:?} parameter {i}: analytic {} finite difference {fd}",
            g[i]
        );
    }
}

#[test]
fn gaussian_gradient_matches_finite_differences() {
    check_gradient(HeadKind::Gaussian, &[]);
}

#[test]
fn quantile_gradient_matches_finite_differences() {
    // The pinball loss has kinks; random values keep every kink farther than ε away.
    check_gradient(HeadKind::Quantile, &[0.1, 0.5, 0.9]);
}

/// Residuals whose spread grows with the first feature: σ = 0.05 (1 + z₀) per step.
fn heteroscedastic(n: usize, seed: u64) -> Features {
    let mut rng = lstmed::internals::stream_rng(seed, 3);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let (h, nd) = (2, 2);
    let mut f = Features {
        z: Vec::new(),
        mu: Vec::new(),
        y: Vec::new(),
        n,
        horizon: h,
        n_d: nd,
    };
    for _ in 0..n {
        for _ in 0..h {
            let z0: f32 = rng.random_range(0.0..1.0);
            f.z.extend([z0, rng.random_range(-1.0..1.0)]);
            for _ in 0..2 {
                let mu = rng.random_range(0.3..0.7);
                f.mu.push(mu);
                f.y.push(mu + 0.05 * (1.0 + f64::from(z0)) * normal.sample(&mut rng));
            }
        }
    }
    f
}

#[test]
fn heads_learn_a_spread_that_follows_the_features() {
    let train = heteroscedastic(4000, 1);
    let test = heteroscedastic(4000, 2);
    let model = random_model(&tiny_raw().check().unwrap(), 1);
    for kind in HeadKind::ALL {
        let cfg = ProbConfigRaw {
            kind,
            iterations: 400,
            lr: 0.02,
            ..ProbConfigRaw::default()
        }
        .check()
        .unwrap();
        let hd = ProbHead::fit(&cfg, &train).unwrap();
        let d = hd.dist(&model, &test).unwrap();
        // Scale in raw units: σ_scaled · 20 (speed range of the fixture scaler). At z₀ the
        // true σ is 0.05 (1 + z₀) · 20 = 1 + z₀.
        for (i, s) in d.scale.iter().enumerate().step_by(2) {
            let z0 = f64::from(test.z[(i / 2) * 2]);
            assert!(
                (s - (1.0 + z0)).abs() < 0.2,
                "{kind:?}: scale {s} at z0 {z0}"
            );
        }
        // A 90 % central interval of the fitted spread covers about 90 %.
        let inside = (0..test.y.len())
            .step_by(2)
            .filter(|&i| {
                let y = 20.0 * test.y[i];
                (y - d.center[i]).abs() <= 1.645 * d.scale[i]
            })
            .count() as f64
            / (test.y.len() / 2) as f64;
        assert!((inside - 0.9).abs() < 0.02, "{kind:?}: coverage {inside}");
    }
}

#[test]
fn a_head_leaves_the_point_forecast_alone_and_survives_a_file() {
    let runs = synthetic_runs(4, 3);
    let (set, scaler) = scaled_set(&runs);
    let cfg = tiny_raw().check().unwrap();
    let arch = lstmed::params::Architecture::new(&cfg);
    let w = lstmed::params::Weights::init(&arch, &mut lstmed::internals::stream_rng(2, 0));
    let model = Lstmed::new(cfg, set.spec, scaler, w).unwrap();
    let f = set_features(&model, &set, 200, 5).unwrap();
    assert_eq!(f.n, 200);
    let hd = ProbHead::fit(
        &ProbConfigRaw {
            kind: HeadKind::Quantile,
            iterations: 20,
            ..ProbConfigRaw::default()
        }
        .check()
        .unwrap(),
        &f,
    )
    .unwrap();
    let mut hd = hd;
    hd.radii.push(Radii {
        coverage: 0.9,
        v: vec![1.5, 1.625, 1.75],
        err: vec![1.25, 1.5, 1.0],
    });
    let with = model.clone().with_prob_head(hd.clone()).unwrap();
    let x = set.x_of(0);
    assert_eq!(
        with.predict_scaled(x, &[]).unwrap(),
        model.predict_scaled(x, &[]).unwrap()
    );
    // The features' point forecast is the plain path's, bit for bit.
    let f1 = features(&model, x, &[], 1).unwrap();
    let p = model.predict_scaled(x, &[]).unwrap();
    assert_eq!(f1.mu, p.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m");
    with.save(&path, &[]).unwrap();
    let back = Lstmed::load(&path).unwrap();
    assert_eq!(back.prob_head(), Some(&hd));
    // Saving the point model over it removes the head's file.
    model.save(&path, &[]).unwrap();
    assert!(!path.join(lstmed::io::PROB_FILE).exists());
    assert!(Lstmed::load(&path).unwrap().prob_head().is_none());
}

#[test]
fn a_bad_head_file_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m");
    let model = common::saved(&path, tiny_raw(), 4);
    let file = path.join(lstmed::io::PROB_FILE);
    std::fs::write(&file, b"{ not json").unwrap();
    match Lstmed::load(&path) {
        Err(LstmedError::Json { path: p, .. }) => assert_eq!(p, file),
        other => panic!("{other:?}"),
    }
    // Right JSON, wrong shape: the parameter count of another hidden size.
    let hd = head(HeadKind::Gaussian, &[], 8, 3, vec![0.0; 5]);
    std::fs::write(&file, serde_json::to_vec(&hd).unwrap()).unwrap();
    match Lstmed::load(&path) {
        Err(LstmedError::BadModelFile { path: p, field, .. }) => {
            assert_eq!(p, file);
            assert_eq!(field, "prob_head");
        }
        other => panic!("{other:?}"),
    }
    // Attached in code, the same head is refused too.
    assert!(model.with_prob_head(hd).is_err());
}

#[test]
fn bad_settings_are_refused() {
    let bad_levels = [vec![], vec![0.1, 0.9], vec![0.5, 0.4], vec![0.0, 0.5]];
    for levels in bad_levels {
        let r = ProbConfigRaw {
            kind: HeadKind::Quantile,
            levels: levels.clone(),
            ..ProbConfigRaw::default()
        }
        .check();
        assert!(
            matches!(
                r,
                Err(LstmedError::Config {
                    field: "prob.levels",
                    ..
                })
            ),
            "{levels:?}"
        );
    }
    for (raw, field) in [
        (
            AdaptConfigRaw {
                epochs: 0,
                ..AdaptConfigRaw::default()
            },
            "adapt.epochs",
        ),
        (
            AdaptConfigRaw {
                lr: 0.0,
                ..AdaptConfigRaw::default()
            },
            "adapt.lr",
        ),
        (
            AdaptConfigRaw {
                holdout: 0.9,
                ..AdaptConfigRaw::default()
            },
            "adapt.holdout",
        ),
    ] {
        assert!(
            matches!(raw.check(), Err(LstmedError::Config { field: f, .. }) if f == field),
            "{field}"
        );
    }
}

#[test]
fn the_run_split_shares_no_sample_and_refuses_two_runs() {
    let runs = [synthetic_run(0, 80, 0.3, 0.0, 1)];
    let (set, _) = scaled_set(&runs);
    // 80 samples, span 13: 68 windows; cut at round(0.75·68) = 51.
    assert_eq!(set.len(), 68);
    let (train, val) = split_run(&set, 0.25).unwrap();
    assert_eq!(val.len(), 17);
    assert_eq!(train.len(), 51 - 13 + 1);
    let last_train_end = train.origin.iter().map(|o| o.start + 13).max().unwrap();
    let first_val = val.origin.iter().map(|o| o.start).min().unwrap();
    assert!(last_train_end <= first_val);
    let two = synthetic_runs(2, 1);
    let (both, _) = scaled_set(&two);
    assert!(matches!(split_run(&both, 0.25), Err(LstmedError::Data(_))));
}

/// A population model trained on drivers with one gain, and the scaled windows of one run of
/// a driver with another.
fn population_and_driver() -> (lstmed::Trained, traces::learn::WindowSet) {
    let runs = synthetic_runs(6, 2);
    let (set, scaler) = scaled_set(&runs);
    let cfg = tiny_raw().check().unwrap();
    let trained = lstmed::train(
        &cfg,
        &scaler,
        &set,
        &lstmed::TrainOptions::default(),
        &mut |_: &lstmed::EpochStats| std::ops::ControlFlow::Continue(()),
    )
    .unwrap();
    let driver = [synthetic_run(9, 120, 0.8, 1.5, 7)];
    let refs: Vec<&traces::Run> = driver.iter().collect();
    let mut one = traces::learn::WindowSet::build(&refs, None, common::spec()).unwrap();
    trained.model.scaler().scale_set(&mut one);
    (trained, one)
}

#[test]
fn adaptation_never_does_worse_on_the_held_back_part() {
    // A population trained on drivers with one gain, adapted to a driver with another.
    let (trained, one) = population_and_driver();
    for lr in [1e-3, 1e-2] {
        let a = adapt(
            &trained.model,
            &AdaptConfigRaw {
                epochs: 10,
                lr,
                ..AdaptConfigRaw::default()
            }
            .check()
            .unwrap(),
            &one,
        )
        .unwrap();
        assert!(a.adapted_loss <= a.population_loss);
        let (_, val) = split_run(&one, 0.25).unwrap();
        let got = lstmed::scaled_mse(&a.model, &val).unwrap();
        assert!((got - a.adapted_loss).abs() < 1e-12);
        if a.kept_population {
            assert_eq!(a.model.weights(), trained.model.weights());
        }
    }
}

#[test]
fn the_in_sample_ceiling_fits_the_run_it_is_scored_on() {
    // A driver with another gain than the population's: fine-tuned on all of the run, the loss
    // on that run drops well below the population model's (here by more than half).
    let (trained, one) = population_and_driver();
    let acfg = AdaptConfigRaw {
        epochs: 10,
        lr: 1e-2,
        ..AdaptConfigRaw::default()
    }
    .check()
    .unwrap();
    let before = lstmed::scaled_mse(&trained.model, &one).unwrap();
    let fitted = lstmed::adapt_in_sample(&trained.model, &acfg, &one).unwrap();
    let after = lstmed::scaled_mse(&fitted, &one).unwrap();
    assert!(
        after < 0.5 * before,
        "in-sample loss {after} vs population {before}"
    );
    // Deterministic: the same call gives the same weights.
    let again = lstmed::adapt_in_sample(&trained.model, &acfg, &one).unwrap();
    assert_eq!(again.weights(), fitted.weights());
    // No window, no fine-tuning.
    let empty = one.select(&[]);
    assert!(matches!(
        lstmed::adapt_in_sample(&trained.model, &acfg, &empty),
        Err(LstmedError::Data(_))
    ));
}

/// Weight interpolation: 0 is the first model and 1 the second, bit for bit; 0.5 is the
/// midpoint of every weight; the head is the first's; a bad weight or another geometry is an
/// error.
#[test]
fn interpolation_runs_from_one_model_to_the_other() {
    let (trained, one) = population_and_driver();
    let pop = &trained.model;
    let tuned = lstmed::adapt_in_sample(
        pop,
        &AdaptConfigRaw {
            epochs: 3,
            lr: 1e-2,
            ..AdaptConfigRaw::default()
        }
        .check()
        .unwrap(),
        &one,
    )
    .unwrap();
    assert_ne!(tuned.weights(), pop.weights());
    assert_eq!(
        pop.interpolate(&tuned, 0.0).unwrap().weights(),
        pop.weights()
    );
    assert_eq!(
        pop.interpolate(&tuned, 1.0).unwrap().weights(),
        tuned.weights()
    );
    let mid = pop.interpolate(&tuned, 0.5).unwrap();
    for ((m, a), b) in mid
        .weights()
        .vectors()
        .iter()
        .zip(pop.weights().vectors())
        .zip(tuned.weights().vectors())
    {
        for ((m, a), b) in m.iter().zip(a.iter()).zip(b.iter()) {
            assert!((m - 0.5 * (a + b)).abs() <= 1e-6 * (a.abs() + b.abs()).max(1e-6));
        }
    }
    assert_eq!(mid.prob_head(), pop.prob_head());
    let pop_mse = lstmed::scaled_mse(pop, &one).unwrap();
    let tuned_mse = lstmed::scaled_mse(&tuned, &one).unwrap();
    let mid_mse = lstmed::scaled_mse(&mid, &one).unwrap();
    assert!(
        mid_mse < pop_mse && tuned_mse < mid_mse,
        "{pop_mse} {mid_mse} {tuned_mse}"
    );
    for alpha in [-0.1, 1.1, f64::NAN] {
        assert!(matches!(
            pop.interpolate(&tuned, alpha),
            Err(lstmed::LstmedError::Config { field: "alpha", .. })
        ));
    }
}

/// Models of another geometry cannot be interpolated.
#[test]
fn interpolation_refuses_another_network() {
    let (trained, _) = population_and_driver();
    let other = random_model(
        &lstmed::LstmedConfigRaw {
            n_e: 12,
            n_d: 12,
            ..tiny_raw()
        }
        .check()
        .unwrap(),
        3,
    );
    assert!(matches!(
        trained.model.interpolate(&other, 0.5),
        Err(lstmed::LstmedError::Data(_))
    ));
}
