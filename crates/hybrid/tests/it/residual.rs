//! The trained residual's values: a zero network is the EDM bit for bit, a random one stays
//! within its bound and breaks no stop rule, the fit lowers its loss on a learnable target,
//! training keeps the fit that drives the training runs closest to their recordings (never
//! worse than the backbone alone), a batch equals one call per drive, and bad settings are
//! refused by field name.

use crate::scene;
use edm::{SimOptions, Start, State};
use hybrid::residual::{
    Features, N_FEATURES, Sample, TrainConfigRaw, fit, forecast_trained, rmse_in_position,
    teacher_samples, train,
};
use hybrid::{
    DriveJob, HybridError, ResidualNet, Scheme, TrainRun, drive_trained, drive_trained_many,
};
use traces::RunRules;
use traces::sanity::{DriveRules, drive_violations};

#[test]
fn a_zero_network_is_the_edm_bit_for_bit() {
    let (route, adv, p) = scene();
    let net = ResidualNet::zero(8, 0.5, 1);
    let opts = SimOptions::default();
    let d = drive_trained(&net, &route, &adv, &p, &opts).expect("drive");
    let plain = edm::simulate_run(&route, &adv, &p, &opts).expect("edm");
    assert_eq!(d.run, plain);
    assert_eq!(d.stats.abs_sum_mps2, 0.0);
    assert_eq!(d.stats.updates, plain.len());
    let c = plain.channels();
    let start = Start::from(State {
        t_s: c.t_s[900],
        x_m: c.x_m[900],
        v_mps: c.v_mps[900],
    });
    let (tr, _) = forecast_trained(&net, &route, &adv, &p, &start, 5.0, 0.1, 0.0).expect("f");
    assert_eq!(
        tr,
        edm::simulate_from(&route, &adv, &p, &start, 5.0, 0.1).expect("from")
    );
}

#[test]
fn a_random_network_stays_bounded_and_stops_stay_the_physics() {
    let (route, adv, p) = scene();
    let rules = DriveRules::default();
    let opts = SimOptions::default();
    let plain = edm::simulate_run(&route, &adv, &p, &opts).expect("edm");
    for (seed, bound, sd) in [(1, 0.5, 1.0), (2, 1.0, 3.0), (3, 3.0, 10.0)] {
        let net = ResidualNet::random(16, bound, sd, seed);
        let d = drive_trained(&net, &route, &adv, &p, &opts).expect("drive");
        assert_ne!(d.run, plain, "seed {seed}");
        assert!(d.stats.mean_abs_mps2() > 0.01 && d.stats.mean_abs_mps2() <= bound);
        let v = drive_violations(&d.run, &route, &rules);
        assert_eq!(v.red_crossings, 0, "seed {seed}: {v:?}");
        assert_eq!(v.signs_not_served, 0, "seed {seed}: {v:?}");
        // A bound above the law's maximum acceleration (1.7 m/s² here) can cancel it and
        // stall the vehicle: that is counted (`unfinished`), not prevented.
        if bound < p.a() {
            assert_eq!(v.unfinished, 0, "seed {seed}: {v:?}");
        }
        assert!(d.run.channels().v_mps.iter().all(|&v| v >= 0.0));
        let again = drive_trained(&net, &route, &adv, &p, &opts).expect("again");
        assert_eq!(again, d);
        let mut f = Features::new(&p);
        for i in 0..200 {
            let x = f.at(
                &route,
                &adv,
                f64::from(i),
                10.0 * f64::from(i),
                30.0,
                3.0,
                1.0,
            );
            assert!(net.residual(&x).abs() <= bound);
        }
    }
}

#[test]
fn the_fit_learns_a_learnable_target() {
    // Target 0.3·x0 − 0.2·x2 on features spread over [−1, 1]: well within R = 0.5.
    let mut seed = 1u64;
    let mut u = || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let samples: Vec<Sample> = (0..2000)
        .map(|_| {
            let x: [f64; N_FEATURES] = std::array::from_fn(|_| u());
            Sample {
                x,
                target: 0.3 * x[0] - 0.2 * x[2],
            }
        })
        .collect();
    let var = samples.iter().map(|s| s.target * s.target).sum::<f64>() / 2000.0;
    let cfg = TrainConfigRaw {
        epochs: 30,
        ..TrainConfigRaw::default()
    }
    .check()
    .expect("cfg");
    let mut net = ResidualNet::zero(16, 0.5, 3);
    let mse = fit(&mut net, &samples, &cfg);
    assert!(mse < 0.02 * var, "mse {mse} against variance {var}");
    // Same seed, same weights.
    let mut again = ResidualNet::zero(16, 0.5, 3);
    assert_eq!(fit(&mut again, &samples, &cfg), mse);
    assert_eq!(again, net);
}

#[test]
fn training_keeps_a_fit_no_worse_than_the_backbone_on_the_training_runs() {
    let (route, adv, p) = scene();
    // "Recordings": a livelier EDM at 0.1 s, resampled to 1 Hz.
    let mut raw = p.to_raw();
    raw.a *= 1.3;
    let driver = raw.check().expect("driver");
    let opts = SimOptions::default();
    let rec = edm::simulate_run(&route, &adv, &driver, &opts).expect("recording");
    let rec_1hz = traces::derive::resample(&rec, 1.0, &RunRules::DEFAULT.without_min_duration())
        .expect("1 Hz");
    let runs = [TrainRun {
        run_1hz: &rec_1hz,
        advisory: &adv,
        params: p,
        opts: opts.clone(),
    }];
    let tf = teacher_samples(&route, &adv, &p, &rec_1hz, 0.1).expect("samples");
    assert_eq!(tf.len(), rec_1hz.len() - 1);
    for scheme in [Scheme::TeacherForcing, Scheme::Dagger, Scheme::DaggerOnly] {
        let cfg = TrainConfigRaw {
            scheme,
            ..TrainConfigRaw::default()
        }
        .check()
        .expect("cfg");
        let (net, log) = train(&route, &runs, 0.5, 0.1, &cfg).expect("train");
        let fits = if scheme == Scheme::TeacherForcing {
            2
        } else {
            2 + cfg.raw().rounds
        };
        assert_eq!(log.train_rmse_position.len(), fits, "{scheme:?}");
        assert_eq!(log.shrink.len(), hybrid::residual::SHRINK.len());
        let kept = if log.alpha == 1.0 {
            log.train_rmse_position[log.kept]
        } else {
            log.shrink
                .iter()
                .find(|s| s[0] == log.alpha)
                .expect("factor")[1]
        };
        assert!(
            log.train_rmse_position.iter().all(|&s| kept <= s),
            "{scheme:?}: {log:?}"
        );
        assert!(
            log.shrink.iter().all(|s| kept <= s[1]),
            "{scheme:?}: {log:?}"
        );
        // The kept network drives the training run to the logged score.
        let d = drive_trained(&net, &route, &adv, &p, &opts).expect("drive");
        let e = rmse_in_position(&d.run, &rec_1hz);
        assert!((e - kept).abs() < 1e-9, "{scheme:?}: {e} against {kept}");
    }
}

#[test]
fn a_batch_is_one_call_per_drive() {
    let (route, adv, p) = scene();
    let net = ResidualNet::random(8, 0.5, 1.0, 4);
    let jobs: Vec<DriveJob<'_>> = (0..6)
        .map(|i| {
            let mut raw = p.to_raw();
            raw.a += 0.1 * f64::from(i);
            DriveJob {
                advisory: &adv,
                params: raw.check().expect("p"),
                opts: SimOptions::default(),
            }
        })
        .collect();
    let many = drive_trained_many(&net, &route, &jobs);
    for (j, d) in jobs.iter().zip(many) {
        let one = drive_trained(&net, &route, j.advisory, &j.params, &j.opts).expect("one");
        assert_eq!(d.expect("batch"), one);
    }
}

#[test]
fn bad_training_settings_are_refused_by_name() {
    let d = TrainConfigRaw::default();
    let cases: [(TrainConfigRaw, &str); 7] = [
        (TrainConfigRaw { hidden: 0, ..d }, "residual.hidden"),
        (TrainConfigRaw { epochs: 0, ..d }, "residual.epochs"),
        (TrainConfigRaw { batch: 0, ..d }, "residual.batch"),
        (TrainConfigRaw { lr: f64::NAN, ..d }, "residual.lr"),
        (TrainConfigRaw { l2: -1.0, ..d }, "residual.l2"),
        (TrainConfigRaw { rounds: 11, ..d }, "residual.rounds"),
        (TrainConfigRaw { tau_s: 0.0, ..d }, "residual.tau_s"),
    ];
    for (raw, want) in cases {
        match raw.check() {
            Err(HybridError::Config { field, .. }) => assert_eq!(field, want),
            other => panic!("{want}: {other:?}"),
        }
    }
    // Through the hybrid's settings too.
    let h = hybrid::HybridConfigRaw {
        bound_mps2: 0.5,
        horizon_bound_mps2: None,
        residual: Some(TrainConfigRaw { hidden: 0, ..d }),
        joint: None,
    };
    assert!(matches!(
        h.check(),
        Err(HybridError::Config {
            field: "residual.hidden",
            ..
        })
    ));
}
