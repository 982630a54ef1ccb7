//! The joint calibration: never worse than its start, exact on a backbone it can recover,
//! its cost the objective of what it returns, deterministic, bad settings refused by name;
//! and the two objectives against hand-computed values.

use crate::drive::random_model;
use crate::scene;
use edm::{EdmParams, SimOptions};
use hybrid::{
    HybridConfigRaw, HybridError, JointFitRaw, Objective, fit_backbone, speed_rmse_in_position,
    speed_rmse_in_time,
};
use traces::{Run, RunRules};

fn config(bound: f64, joint: JointFitRaw) -> hybrid::HybridConfig {
    HybridConfigRaw {
        bound_mps2: bound,
        horizon_bound_mps2: None,
        residual: None,
        joint: Some(joint),
    }
    .check()
    .expect("valid")
}

/// The backbone with its free-road genes moved away from `p`.
fn perturbed(p: &EdmParams) -> EdmParams {
    let mut g = p.to_genome();
    let bounds = edm::gene_bounds();
    for (i, x) in g.iter_mut().enumerate() {
        let (lo, hi) = bounds[i];
        *x = (*x + 0.15 * (hi - lo)).min(hi - 1e-9 * (hi - lo));
    }
    EdmParams::from_genome(&g, p).expect("inside the bounds")
}

#[test]
fn the_fit_recovers_its_own_recording_and_never_loses_to_its_start() {
    let (route, adv, p) = scene();
    let model = random_model(3);
    let opts = SimOptions::default();
    for objective in [Objective::Time, Objective::Position] {
        let joint = JointFitRaw {
            population: 8,
            generations: 6,
            objective,
            seed: 11,
        };
        let cfg = config(0.5, joint);
        let j = cfg.joint().expect("asked for");
        // The recording is the hybrid's own drive on `p`.
        let recorded = hybrid::drive(&model, &route, &adv, &p, &opts, &cfg)
            .expect("drive")
            .run;
        let exact = fit_backbone(&model, &route, &adv, &recorded, &p, &opts, &cfg, j).expect("fit");
        assert_eq!(exact.start_cost, 0.0, "{objective:?}");
        assert_eq!(exact.cost, 0.0, "{objective:?}");

        let start = perturbed(&p);
        let fit =
            fit_backbone(&model, &route, &adv, &recorded, &start, &opts, &cfg, j).expect("fit");
        assert!(fit.start_cost > 0.1, "{objective:?}: {fit:?}");
        assert!(fit.cost < fit.start_cost, "{objective:?}: {fit:?}");
        // Generation 0, then at most the offspring of six generations (clones keep their
        // parent's cost).
        assert!(
            fit.evaluations > 8 && fit.evaluations <= 8 + 6 * (8 - 2),
            "{objective:?}: {}",
            fit.evaluations
        );
        // The cost is the objective of the returned backbone's drive.
        let d = hybrid::drive(&model, &route, &adv, &fit.params, &opts, &cfg)
            .expect("drive")
            .run;
        let again = match objective {
            Objective::Time => speed_rmse_in_time(&d, &recorded),
            Objective::Position => speed_rmse_in_position(&d, &recorded),
        };
        assert_eq!(again, fit.cost, "{objective:?}");
        // Only the five genes move.
        assert_eq!(fit.params.dwell_s(), start.dwell_s());
        assert_eq!(fit.params.stop_margin_m(), start.stop_margin_m());
        // Deterministic for a seed.
        let twice =
            fit_backbone(&model, &route, &adv, &recorded, &start, &opts, &cfg, j).expect("fit");
        assert_eq!(twice, fit);
    }
}

#[test]
fn the_objectives_match_hand_computed_values() {
    let (route, adv, p) = scene();
    let run = edm::simulate_run(&route, &adv, &p, &SimOptions::default()).expect("edm");
    assert_eq!(speed_rmse_in_time(&run, &run), 0.0);
    assert_eq!(speed_rmse_in_position(&run, &run), 0.0);
    // The recording 1 m/s faster at the same positions and times: 1 m/s either way.
    let mut ch = run.channels().clone();
    for v in ch.v_mps.iter_mut() {
        *v += 1.0;
    }
    for e in ch.err_mps.iter_mut() {
        *e += 1.0;
    }
    let faster = Run::new("faster", "d", ch, &RunRules::default()).expect("valid");
    assert!((speed_rmse_in_time(&run, &faster) - 1.0).abs() < 1e-12);
    assert!((speed_rmse_in_position(&run, &faster) - 1.0).abs() < 1e-12);
    // Only the span both cover counts: the first half of the drive against the whole
    // recording scores the first half.
    let half = run.len() / 2;
    let mut first = run.channels().clone();
    first.t_s.truncate(half);
    first.x_m.truncate(half);
    first.v_mps.truncate(half);
    first.a_mps2.truncate(half);
    first.v_ref_mps.truncate(half);
    first.v_limit_mps.truncate(half);
    first.d_tl_m.truncate(half);
    first.tl_phase.truncate(half);
    first.err_mps.truncate(half);
    for (v, e) in first.v_mps.iter_mut().zip(first.err_mps.iter_mut()) {
        *v += 2.0;
        *e += 2.0;
    }
    let first = Run::new("first", "d", first, &RunRules::default()).expect("valid");
    assert!((speed_rmse_in_time(&first, &run) - 2.0).abs() < 1e-12);
}

#[test]
fn a_start_that_stops_short_of_the_recording_is_refused() {
    let (route, adv, p) = scene();
    let model = random_model(3);
    let cfg = config(0.5, JointFitRaw::default());
    let j = cfg.joint().expect("asked for");
    let recorded = hybrid::drive(&model, &route, &adv, &p, &SimOptions::default(), &cfg)
        .expect("drive")
        .run;
    // A minute is not enough to reach the recording's end: every candidate, the start too,
    // would be scored over a part only, so the start has no objective.
    let short = SimOptions {
        max_duration_s: 60.0,
        ..SimOptions::default()
    };
    match fit_backbone(&model, &route, &adv, &recorded, &p, &short, &cfg, j) {
        Err(HybridError::StartNotScored { cost }) => assert_eq!(cost, f64::INFINITY),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_joint_settings_are_refused_by_name() {
    let d = JointFitRaw::default();
    for (raw, field) in [
        (JointFitRaw { population: 3, ..d }, "joint.population"),
        (
            JointFitRaw {
                population: 1001,
                ..d
            },
            "joint.population",
        ),
        (
            JointFitRaw {
                generations: 1001,
                ..d
            },
            "joint.generations",
        ),
    ] {
        let want = field;
        assert!(
            matches!(raw.check(), Err(HybridError::Config { field: f, .. }) if f == want),
            "{raw:?}"
        );
        let h = HybridConfigRaw {
            bound_mps2: 0.5,
            horizon_bound_mps2: None,
            residual: None,
            joint: Some(raw),
        };
        assert!(
            matches!(h.check(), Err(HybridError::Config { field: f, .. }) if f == want),
            "{raw:?}"
        );
    }
    assert!(d.check().is_ok());
    // Missing fields take the defaults.
    let parsed: JointFitRaw = serde_json::from_str(r#"{"objective":"position"}"#).expect("json");
    assert_eq!(
        parsed,
        JointFitRaw {
            objective: Objective::Position,
            ..d
        }
    );
}
