//! Rolling forecasts along a run and closed-loop rollouts on a route.

use crate::common;

use std::ops::ControlFlow;

use common::{random_model, scaled_set, synthetic_run, synthetic_runs, tiny_raw};
use lstmed::{
    EpochStats, LstmedConfigRaw, LstmedError, SeedHistory, TrainOptions, rolling_forecast, rollout,
    train,
};
use traces::learn::{N_OUTPUTS, WindowSet};
use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, Run, RunRules, SignalSpec, ZoneSpec};

fn trained(known: bool) -> lstmed::Lstmed {
    let (set, scaler) = scaled_set(&synthetic_runs(10, 11));
    let cfg = LstmedConfigRaw {
        epochs: 25,
        decoder_known: known,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    train(
        &cfg,
        &scaler,
        &set,
        &TrainOptions::default(),
        &mut |_: &EpochStats| ControlFlow::Continue(()),
    )
    .unwrap()
    .model
}

fn route(length_m: f64, light: bool) -> Route {
    RouteSpec {
        name: "test".into(),
        length_m,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: length_m,
            limit_mps: Some(20.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: light
            .then_some(SignalSpec {
                x_m: length_m / 2.0,
                green_s: 20.0,
                yellow_s: 3.0,
                red_s: 15.0,
                cycle_s: None,
                offset_s: 0.0,
            })
            .into_iter()
            .collect(),
    }
    .check()
    .unwrap()
}

#[test]
fn rolling_forecast_matches_the_window_set() {
    let cfg = LstmedConfigRaw {
        decoder_known: true,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let model = random_model(&cfg, 2);
    let run = synthetic_run(0, 40, 0.3, 0.0, 3);
    let fc = rolling_forecast(&model, &run, None).unwrap();
    let span = cfg.history() + cfg.horizon();
    assert_eq!(fc.len(), run.len() - span + 1);
    let set = WindowSet::build(&[&run], None, common::spec()).unwrap();
    let y = model.predict_set(&set).unwrap();
    for (i, f) in fc.iter().enumerate() {
        assert_eq!(f.start, i);
        assert_eq!(f.t_s, run.channels().t_s[i + cfg.history() - 1]);
        assert_eq!(f.steps.len(), cfg.horizon());
        for (k, s) in f.steps.iter().enumerate() {
            for o in 0..N_OUTPUTS {
                let want = f64::from(y[(i * cfg.horizon() + k) * N_OUTPUTS + o]);
                assert!((s[o] - want).abs() < 1e-6, "window {i} step {k}");
            }
        }
    }
    // Too short a run: no forecasts. Another rate: refused.
    let short = synthetic_run(1, 12, 0.3, 0.0, 3);
    assert!(rolling_forecast(&model, &short, None).unwrap().is_empty());
    let cfg2 = LstmedConfigRaw {
        sample_step_s: 0.1,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    assert!(matches!(
        rolling_forecast(&random_model(&cfg2, 2), &run, None),
        Err(LstmedError::StepMismatch { .. })
    ));
}

fn check_rollout(r: &Run, route: &Route, advisory: &Advisory) {
    let c = r.channels();
    // A valid run under the default rules (minus the minimum duration).
    let rules = RunRules::DEFAULT.without_min_duration();
    Run::new(r.run_id(), r.driver_id(), c.clone(), &rules).unwrap();
    for i in 0..r.len() {
        assert!(c.v_mps[i] >= 0.0);
        assert!((c.err_mps[i] - (c.v_mps[i] - c.v_ref_mps[i])).abs() < 1e-12);
        assert!((c.v_ref_mps[i] - advisory.at(c.t_s[i], c.x_m[i])).abs() < 1e-12);
        assert_eq!(
            (c.d_tl_m[i], c.tl_phase[i]),
            route.light_ahead(c.x_m[i], c.t_s[i])
        );
        if i > 0 {
            assert!((c.t_s[i] - c.t_s[i - 1] - 1.0).abs() < 1e-9);
            assert!(c.x_m[i] >= c.x_m[i - 1]);
        }
    }
}

#[test]
fn rollout_drives_to_the_route_end_and_is_a_valid_run() {
    for known in [false, true] {
        let model = trained(known);
        let advisory =
            Advisory::new(AdvisoryBasis::Position, vec![0.0, 400.0], vec![10.0, 10.0]).unwrap();
        // With a light (never seen in training): still a valid run.
        let lit = route(400.0, true);
        let r = rollout(&model, &lit, &advisory, SeedHistory::Standstill, 1.0, 300.0).unwrap();
        check_rollout(&r, &lit, &advisory);
        // On an open road like the training data: it drives the advisory to the end.
        let route = route(400.0, false);
        let r = rollout(
            &model,
            &route,
            &advisory,
            SeedHistory::Standstill,
            1.0,
            300.0,
        )
        .unwrap();
        check_rollout(&r, &route, &advisory);
        let c = r.channels();
        assert_eq!(
            *c.x_m.last().unwrap(),
            400.0,
            "known {known}: stopped at {:?}",
            c.x_m.last()
        );
        assert!(r.duration_s() < 300.0);
        // It got going: the mean speed after the seed is within 30% of the advisory.
        let moving = &c.v_mps[common::HISTORY..];
        let mean = moving.iter().sum::<f64>() / moving.len() as f64;
        assert!(
            (mean - 10.0).abs() < 3.0,
            "known {known}: mean speed {mean}"
        );
    }
}

#[test]
fn rollout_from_a_recorded_seed_keeps_it_and_respects_the_duration() {
    let model = trained(false);
    let seed = synthetic_run(3, 80, 0.3, 0.0, 12);
    let route = route(5000.0, true);
    let advisory = Advisory::new(AdvisoryBasis::Time, vec![0.0, 60.0], vec![8.0, 14.0]).unwrap();
    let r = rollout(
        &model,
        &route,
        &advisory,
        SeedHistory::Recorded(&seed),
        1.0,
        50.0,
    )
    .unwrap();
    check_rollout(&r, &route, &advisory);
    assert_eq!(r.len(), common::HISTORY + 50);
    let (a, b) = (r.channels(), seed.channels());
    assert_eq!(&a.v_mps[..common::HISTORY], &b.v_mps[..common::HISTORY]);
    assert_eq!(&a.x_m[..common::HISTORY], &b.x_m[..common::HISTORY]);
    assert!(matches!(
        rollout(
            &model,
            &route,
            &advisory,
            SeedHistory::Standstill,
            0.5,
            50.0
        ),
        Err(LstmedError::StepMismatch { .. })
    ));
    assert!(matches!(
        rollout(
            &model,
            &route,
            &advisory,
            SeedHistory::Standstill,
            1.0,
            f64::NAN
        ),
        Err(LstmedError::Data(_))
    ));
}

/// A batch of rollouts is each rollout on its own, in the order given, whatever the pool.
#[test]
fn rollout_many_is_each_rollout_in_order() {
    let cfg = tiny_raw().check().unwrap();
    let model = random_model(&cfg, 4);
    let road = route(2000.0, true);
    let run = synthetic_run(1, 40, 0.3, 0.0, 8);
    let advisories: Vec<Advisory> = [6.0, 9.0, 12.0]
        .iter()
        .map(|&v| Advisory::new(AdvisoryBasis::Position, vec![0.0, 2000.0], vec![v, v]).unwrap())
        .collect();
    let seeds = [SeedHistory::Standstill, SeedHistory::Recorded(&run)];
    let jobs: Vec<lstmed::RolloutJob<'_>> = advisories
        .iter()
        .flat_map(|advisory| {
            seeds
                .iter()
                .map(move |&seed| lstmed::RolloutJob { advisory, seed })
        })
        .collect();
    let batch = lstmed::rollout_many(&model, &road, &jobs, 1.0, 60.0);
    assert_eq!(batch.len(), 6);
    for (j, got) in jobs.iter().zip(batch) {
        let want = lstmed::rollout_counted(&model, &road, j.advisory, j.seed, 1.0, 60.0).unwrap();
        assert_eq!(got.unwrap(), want);
    }
    // A bad job fails in its place only.
    let bad = [lstmed::RolloutJob {
        advisory: &advisories[0],
        seed: SeedHistory::Standstill,
    }];
    assert!(lstmed::rollout_many(&model, &road, &bad, 1.0, -1.0)[0].is_err());
}
