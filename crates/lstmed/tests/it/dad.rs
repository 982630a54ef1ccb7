//! Closed-loop training data ("data as demonstrator"): windows whose history ends in the
//! model's own drive, with the recorded targets of the window of the same start; fine-tuning
//! continues from the model's weights; bad settings are refused.

use crate::common;

use std::ops::ControlFlow;

use common::{HISTORY, HORIZON, random_model, scaled_set, synthetic_runs, tiny_raw};
use lstmed::{
    DadConfigRaw, DadRun, EpochStats, LstmedConfigRaw, LstmedError, SeedHistory, TrainOptions,
    dad_windows, fine_tune, rollout,
};
use traces::learn::N_INPUTS;
use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, Run, RunRules, ZoneSpec};

fn road() -> Route {
    RouteSpec {
        name: "flat".into(),
        length_m: 5000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 5000.0,
            limit_mps: Some(20.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: vec![],
    }
    .check()
    .unwrap()
}

/// The run's own advisory channel as a time advisory (what the synthetic driver was shown).
fn advisory_of(run: &Run) -> Advisory {
    let c = run.channels();
    Advisory::new(AdvisoryBasis::Time, c.t_s.clone(), c.v_ref_mps.clone()).unwrap()
}

#[test]
fn windows_end_in_the_models_drive_and_keep_the_recorded_targets() {
    let runs = synthetic_runs(3, 5);
    let (recorded, _) = scaled_set(&runs);
    let cfg = tiny_raw().check().unwrap();
    let model = random_model(&cfg, 3);
    let route = road();
    let advisories: Vec<Advisory> = runs.iter().map(advisory_of).collect();
    let dad: Vec<DadRun<'_>> = runs
        .iter()
        .zip(&advisories)
        .enumerate()
        .map(|(index, (run, advisory))| DadRun {
            run,
            advisory,
            index,
        })
        .collect();
    let cut = DadConfigRaw {
        every_steps: 20,
        steps: 6,
    }
    .check()
    .unwrap();
    let own = dad_windows(&model, &route, &dad, &recorded, &cut).unwrap();
    // 80-s runs, history 10, horizon 3: drives start at samples 10, 30, 50 and 70, and each
    // gives the windows starting at s − 10 + k for k = 1..=6 whose recorded twin exists (starts
    // 0..=67): all of them, 24 a run.
    let per_run: usize = [10, 30, 50, 70]
        .iter()
        .map(|&s| {
            (1..=6)
                .filter(|k| s - HISTORY + k + HISTORY + HORIZON <= 80)
                .count()
        })
        .sum();
    assert_eq!(per_run, 24);
    assert_eq!(own.origin.len(), 3 * per_run);
    assert_eq!(own.x.len(), own.origin.len() * HISTORY * N_INPUTS);
    let (no, nk) = (
        recorded.y.len() / recorded.origin.len() / HORIZON,
        recorded.known.len() / recorded.origin.len() / HORIZON,
    );
    assert_eq!(own.y.len(), own.origin.len() * HORIZON * no);
    assert_eq!(own.known.len(), own.origin.len() * HORIZON * nk);

    // Window 2 of run 0's first drive (start 10, k = 3): the recorded twin starts at 3.
    let w = 2;
    assert_eq!(own.origin[w].run, 0);
    assert_eq!(own.origin[w].start, 3);
    let j = recorded
        .origin
        .iter()
        .position(|o| o.run == 0 && o.start == 3)
        .unwrap();
    let span = HORIZON * no;
    assert_eq!(
        own.y[w * span..(w + 1) * span],
        recorded.y[j * span..(j + 1) * span]
    );
    // Its history: the recorded samples 3..10, then the model's first three steps, scaled.
    let seed = {
        let c = runs[0].channels();
        let mut ch = traces::Channels::with_capacity(HISTORY);
        for i in 0..HISTORY {
            ch.t_s.push(c.t_s[i]);
            ch.x_m.push(c.x_m[i]);
            ch.v_mps.push(c.v_mps[i]);
            ch.a_mps2.push(c.a_mps2[i]);
            ch.v_ref_mps.push(c.v_ref_mps[i]);
            ch.v_limit_mps.push(c.v_limit_mps[i]);
            ch.d_tl_m.push(c.d_tl_m[i]);
            ch.tl_phase.push(c.tl_phase[i]);
            ch.err_mps.push(c.err_mps[i]);
        }
        let rules = RunRules::DEFAULT.without_min_duration();
        Run::new("seed", "d", ch, &rules).unwrap()
    };
    let rolled = rollout(
        &model,
        &route,
        &advisories[0],
        SeedHistory::Recorded(&seed),
        1.0,
        6.0,
    )
    .unwrap();
    let feats = model.spec().features(&rolled, None).unwrap();
    let row = w * HISTORY * N_INPUTS;
    for (i, f) in feats[3..3 + HISTORY].iter().enumerate() {
        for (k, &v) in f[..N_INPUTS].iter().enumerate() {
            let want = model.scaler().scale(k, v) as f32;
            let got = own.x[row + i * N_INPUTS + k];
            assert!(
                (got - want).abs() < 1e-6,
                "row {i} feature {k}: {got} vs {want}"
            );
        }
    }
    // The last three history rows are the model's, not the recording's (it is untrained).
    let rec_row = j * HISTORY * N_INPUTS + (HISTORY - 1) * N_INPUTS;
    assert_ne!(
        own.x[row + (HISTORY - 1) * N_INPUTS],
        recorded.x[rec_row],
        "the model's last speed differs from the recorded one"
    );
    // Deterministic.
    let again = dad_windows(&model, &route, &dad, &recorded, &cut).unwrap();
    assert_eq!(again, own);
}

#[test]
fn fine_tuning_starts_from_the_models_weights() {
    let runs = synthetic_runs(6, 9);
    let (set, scaler) = scaled_set(&runs);
    let cfg = LstmedConfigRaw {
        epochs: 8,
        val_fraction: 0.0,
        ..tiny_raw()
    }
    .check()
    .unwrap();
    let quiet = |_: &EpochStats| ControlFlow::Continue(());
    let first = lstmed::train(&cfg, &scaler, &set, &TrainOptions::default(), &mut {
        quiet
    })
    .unwrap();
    let empty = traces::learn::WindowSet {
        x: Vec::new(),
        y: Vec::new(),
        known: Vec::new(),
        origin: Vec::new(),
        ..set.clone()
    };
    let one = LstmedConfigRaw {
        epochs: 1,
        ..cfg.raw().clone()
    }
    .check()
    .unwrap();
    let tuned = fine_tune(
        &first.model,
        &one,
        &set,
        &empty,
        &TrainOptions::default(),
        &mut { quiet },
    )
    .unwrap();
    // One more epoch from the trained weights: its loss is near the last one, far below the
    // first epoch of a fresh start.
    let last = first.log.last().unwrap().train_loss;
    let fresh = first.log[0].train_loss;
    let cont = tuned.log[0].train_loss;
    assert!(cont < 0.5 * fresh, "{cont} vs fresh {fresh}");
    assert!(cont < 1.5 * last, "{cont} vs last {last}");

    // Another architecture is refused.
    let wide = LstmedConfigRaw {
        n_e: 16,
        ..one.raw().clone()
    }
    .check()
    .unwrap();
    let err = fine_tune(
        &first.model,
        &wide,
        &set,
        &empty,
        &TrainOptions::default(),
        &mut { quiet },
    )
    .unwrap_err();
    assert!(matches!(err, LstmedError::Data(_)), "{err}");
}

#[test]
fn bad_drive_settings_are_refused_naming_the_field() {
    for (raw, field) in [
        (
            DadConfigRaw {
                every_steps: 0,
                steps: 5,
            },
            "dad.every_steps",
        ),
        (
            DadConfigRaw {
                every_steps: 5,
                steps: lstmed::DAD_MAX_STEPS + 1,
            },
            "dad.steps",
        ),
    ] {
        match raw.check() {
            Err(LstmedError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
