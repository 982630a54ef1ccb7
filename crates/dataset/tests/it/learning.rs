//! Learning data: resampling, splits (by run and by participant), the scaler fit on training
//! runs only, and window timing.

use std::collections::BTreeSet;

use dataset::DatasetError;
use dataset::learning::{self, LearningConfig, LearningConfigRaw, LearningData, Split, SplitSpec};
use dataset::study::{self, StudyConfigRaw};
use proptest::prelude::*;
use traces::learn::{F_V, MinMaxScaler, N_OUTPUTS};
use traces::{Channels, Phase, RouteSpec, Run, RunRules};

/// Twelve 10 Hz runs of six participants from the virtual study.
fn runs() -> Vec<Run> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let route = toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap();
    let adv = study::reference_advisories(&route, 10).unwrap();
    let cfg = StudyConfigRaw {
        participants: 6,
        bad_runs: 0,
        ..StudyConfigRaw::default()
    }
    .check()
    .unwrap();
    study::generate(&route, &adv, &cfg, 21).unwrap().runs
}

/// A synthetic run for the split property tests (only the ids matter).
fn stub(run_id: String, driver_id: String) -> Run {
    let mut c = Channels::with_capacity(61);
    for k in 0..=60 {
        c.t_s.push(k as f64);
        c.x_m.push(k as f64);
        c.v_mps.push(1.0);
        c.a_mps2.push(0.0);
        c.v_ref_mps.push(1.0);
        c.v_limit_mps.push(10.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(0.0);
    }
    Run::new(run_id, driver_id, c, &RunRules::default()).unwrap()
}

fn assert_partition(split: &Split, n: usize) {
    let train: BTreeSet<_> = split.train.iter().copied().collect();
    let test: BTreeSet<_> = split.test.iter().copied().collect();
    assert!(train.is_disjoint(&test));
    assert_eq!(train.len() + test.len(), n);
    assert!(train.iter().chain(&test).all(|&i| i < n));
    assert!(split.train.windows(2).all(|w| w[0] < w[1]));
    assert!(split.test.windows(2).all(|w| w[0] < w[1]));
}

/// The paper's split: 66 train, 5 test, seeded and disjoint.
#[test]
fn split_by_run_is_seeded_and_disjoint() {
    let runs: Vec<Run> = (0..71)
        .map(|i| {
            stub(
                format!("p{:02}-r{}", i / 2 + 1, i % 2 + 1),
                format!("p{:02}", i / 2 + 1),
            )
        })
        .collect();
    let a = learning::split_by_run(&runs, 5, 3).unwrap();
    assert_eq!((a.train.len(), a.test.len()), (66, 5));
    assert_partition(&a, 71);
    assert_eq!(a, learning::split_by_run(&runs, 5, 3).unwrap());
    assert_ne!(a, learning::split_by_run(&runs, 5, 4).unwrap());
    for n in [0, 71] {
        assert!(matches!(
            learning::split_by_run(&runs, n, 3),
            Err(DatasetError::Split { .. })
        ));
    }
}

proptest! {
    /// By participant: every run of a test participant is a test run, no participant is on
    /// both sides, and exactly the requested number of participants is held out.
    #[test]
    fn split_by_participant_keeps_participants_apart(
        runs_of in proptest::collection::vec(1usize..4, 2..12),
        pick in 0usize..100,
        seed in any::<u64>(),
    ) {
        let mut runs = Vec::new();
        for (p, &k) in runs_of.iter().enumerate() {
            for r in 0..k {
                runs.push(stub(format!("p{p:02}-r{r}"), format!("p{p:02}")));
            }
        }
        let n_test = 1 + pick % (runs_of.len() - 1);
        let s = learning::split_by_participant(&runs, n_test, seed).unwrap();
        assert_partition(&s, runs.len());
        let drivers = |idx: &[usize]| -> BTreeSet<String> {
            idx.iter().map(|&i| runs[i].driver_id().to_owned()).collect()
        };
        let (tr, te) = (drivers(&s.train), drivers(&s.test));
        prop_assert!(tr.is_disjoint(&te));
        prop_assert_eq!(te.len(), n_test);
        prop_assert_eq!(tr.len() + te.len(), runs_of.len());
        prop_assert_eq!(s, learning::split_by_participant(&runs, n_test, seed).unwrap());
    }

    /// By run: sizes as asked, disjoint, covering.
    #[test]
    fn split_by_run_partitions(n in 2usize..80, pick in 0usize..100, seed in any::<u64>()) {
        let runs: Vec<Run> = (0..n).map(|i| stub(format!("r{i}"), format!("d{i}"))).collect();
        let n_test = 1 + pick % (n - 1);
        let s = learning::split_by_run(&runs, n_test, seed).unwrap();
        prop_assert_eq!(s.test.len(), n_test);
        assert_partition(&s, n);
    }
}

fn config(split: SplitSpec) -> LearningConfig {
    LearningConfigRaw {
        split,
        ..LearningConfigRaw::default()
    }
    .check()
    .unwrap()
}

/// Resampling 10 Hz to 1 Hz keeps whole seconds, the first and every tenth sample.
#[test]
fn resampling_picks_whole_seconds() {
    let runs = runs();
    let slow = learning::resample_runs(&runs[..2], 1.0).unwrap();
    for (fast, slow) in runs.iter().zip(&slow) {
        assert!((slow.dt_s() - 1.0).abs() < 1e-9);
        assert_eq!(slow.len(), (fast.duration_s() + 1e-9).floor() as usize + 1);
        for k in 0..slow.len() {
            assert!((slow.channels().t_s[k] - k as f64).abs() < 1e-9);
            let (a, b) = (slow.channels().v_mps[k], fast.channels().v_mps[10 * k]);
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }
}

/// The prepared data: disjoint parts, deterministic, windows where they should be, the
/// scaler fit on the training runs only, the first target right after the last history sample.
#[test]
fn prepare_splits_scales_and_windows() {
    let runs = runs();
    let cfg = config(SplitSpec::Run {
        n_test: 3,
        n_val: 2,
    });
    let d = LearningData::prepare(&runs, None, &cfg, 5).unwrap();
    let (tr, va, te): (BTreeSet<_>, BTreeSet<_>, BTreeSet<_>) = (
        d.split.train.iter().copied().collect(),
        d.split.val.iter().copied().collect(),
        d.split.test.iter().copied().collect(),
    );
    assert_eq!((tr.len(), va.len(), te.len()), (7, 2, 3));
    assert!(tr.is_disjoint(&va) && tr.is_disjoint(&te) && va.is_disjoint(&te));
    assert_eq!(d, LearningData::prepare(&runs, None, &cfg, 5).unwrap());
    // The test part is the plain by-run split of the same seed.
    assert_eq!(
        d.split.test,
        learning::split_by_run(&d.runs, 3, 5).unwrap().test
    );

    let train: Vec<&Run> = d.split.train.iter().map(|&i| &d.runs[i]).collect();
    assert_eq!(d.scaler, MinMaxScaler::fit(&train, 500.0).unwrap());

    let spec = cfg.windows();
    assert_eq!((spec.history, spec.horizon), (30, 5));
    for (set, idx) in [
        (&d.train, &d.split.train),
        (&d.val, &d.split.val),
        (&d.test, &d.split.test),
    ] {
        let expected: usize = idx.iter().map(|&i| d.runs[i].len() - spec.span() + 1).sum();
        assert_eq!(set.len(), expected);
        for w in (0..set.len()).step_by(97) {
            let o = set.origin[w];
            let run = &d.runs[idx[o.run]];
            let t = &run.channels().t_s;
            let last_hist = o.start + spec.history - 1;
            assert!((t[last_hist + 1] - t[last_hist] - 1.0).abs() < 1e-9);
            // The first target is the speed one step after the history.
            let y0 = f64::from(set.y_of(w)[0]);
            let v = d.scaler.unscale(F_V, y0);
            assert!(
                (v - run.channels().v_mps[last_hist + 1]).abs() < 1e-3,
                "{v}"
            );
            assert_eq!(set.y_of(w).len(), spec.horizon * N_OUTPUTS);
        }
    }
    // Scaled training inputs lie in [0, 1].
    assert!(d.train.x.iter().all(|&v| (-1e-6..=1.0 + 1e-6).contains(&v)));
}

/// An extreme speed planted in a test run does not reach the scaler, but shows up (beyond 1)
/// in the scaled test windows.
#[test]
fn scaler_never_sees_test_data() {
    let mut runs = runs();
    let cfg = config(SplitSpec::Run {
        n_test: 3,
        n_val: 2,
    });
    // Resampling keeps whole-second samples, and prepare's test split is the by-run split.
    let test = learning::split_by_run(&runs, 3, 9).unwrap().test;
    let victim = test[0];
    let run = runs[victim].clone();
    let (id, driver) = (run.run_id().to_owned(), run.driver_id().to_owned());
    let mut c = run.into_channels();
    c.v_mps[1000] = 99.0;
    c.err_mps[1000] = 99.0 - c.v_ref_mps[1000];
    runs[victim] = Run::new(id, driver, c, &RunRules::default()).unwrap();

    let d = LearningData::prepare(&runs, None, &cfg, 9).unwrap();
    assert!(d.split.test.contains(&victim));
    assert!(d.scaler.max[F_V] < 40.0, "scaler max {}", d.scaler.max[F_V]);
    assert!(d.test.x.iter().any(|&v| v > 2.0));
}

/// By participant, no driver appears in two of train, validation and test.
#[test]
fn participant_split_keeps_drivers_apart() {
    let runs = runs();
    let cfg = config(SplitSpec::Participant {
        n_test: 2,
        n_val: 1,
    });
    let d = LearningData::prepare(&runs, None, &cfg, 4).unwrap();
    let drivers = |idx: &[usize]| -> BTreeSet<String> {
        idx.iter()
            .map(|&i| d.runs[i].driver_id().to_owned())
            .collect()
    };
    let (tr, va, te) = (
        drivers(&d.split.train),
        drivers(&d.split.val),
        drivers(&d.split.test),
    );
    assert_eq!((tr.len(), va.len(), te.len()), (3, 1, 2));
    assert!(tr.is_disjoint(&va) && tr.is_disjoint(&te) && va.is_disjoint(&te));
    assert_eq!(
        d.split.train.len() + d.split.val.len() + d.split.test.len(),
        12
    );
}

/// Bad settings are rejected with the field named.
#[test]
fn config_check_rejects_bad_values() {
    let field = |raw: LearningConfigRaw| match raw.check() {
        Err(DatasetError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    let d = LearningConfigRaw::default;
    assert_eq!(
        field(LearningConfigRaw { dt_s: 0.0, ..d() }),
        "learning.dt_s"
    );
    assert_eq!(
        field(LearningConfigRaw {
            history_s: 30.5,
            ..d()
        }),
        "learning.history_s"
    );
    assert_eq!(
        field(LearningConfigRaw {
            horizon_s: 0.0,
            ..d()
        }),
        "learning.horizon_s"
    );
    assert_eq!(
        field(LearningConfigRaw {
            split: SplitSpec::Run {
                n_test: 0,
                n_val: 0
            },
            ..d()
        }),
        "learning.split.n_test"
    );
    // Half-second steps: 30 s history is 60 samples.
    let half = LearningConfigRaw { dt_s: 0.5, ..d() }.check().unwrap();
    assert_eq!(half.windows().history, 60);
    assert_eq!(half.windows().horizon, 10);
    // The default is the paper's geometry, and it round-trips through TOML.
    assert_eq!(d().check().unwrap(), LearningConfig::default());
    let text = toml::to_string(&d()).unwrap();
    assert_eq!(toml::from_str::<LearningConfigRaw>(&text).unwrap(), d());
    // More validation runs than training runs left is an error.
    let cfg = config(SplitSpec::Run {
        n_test: 3,
        n_val: 9,
    });
    assert!(matches!(
        LearningData::prepare(&runs()[..12], None, &cfg, 1),
        Err(DatasetError::Split { .. })
    ));
}
