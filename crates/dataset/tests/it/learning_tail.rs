//! The paper's split (`SplitSpec::RunTail`): the same test runs as the by-run split, every other
//! run fitted on, validation windows from the end of each training run sharing no sample with a
//! training window, the scaler blind to the validation block, and the checked `val_fraction`.

use std::collections::BTreeSet;

use dataset::DatasetError;
use dataset::learning::{self, LearningConfig, LearningConfigRaw, LearningData, SplitSpec};
use dataset::study::{self, StudyConfigRaw};
use traces::learn::{F_V, MinMaxScaler};
use traces::{Channels, Phase, RouteSpec, Run, RunRules};

/// Twelve 10 Hz runs of six participants from the virtual study.
fn study_runs() -> Vec<Run> {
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

/// A 1 Hz run of `n` samples whose speed is its sample index / 10 (so every sample is told
/// apart), already at the model rate: resampling keeps it as it is.
fn ramp(run_id: &str, n: usize) -> Run {
    let mut c = Channels::with_capacity(n);
    for k in 0..n {
        let v = k as f64 / 10.0;
        c.t_s.push(k as f64);
        c.x_m.push(k as f64);
        c.v_mps.push(v);
        c.a_mps2.push(0.1);
        c.v_ref_mps.push(5.0);
        c.v_limit_mps.push(30.0);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(v - 5.0);
    }
    Run::new(run_id, format!("d-{run_id}"), c, &RunRules::default()).unwrap()
}

/// The first `n` samples of `run`.
fn head(run: &Run, n: usize) -> Run {
    let mut c = run.channels().clone();
    c.t_s.truncate(n);
    c.x_m.truncate(n);
    c.v_mps.truncate(n);
    c.a_mps2.truncate(n);
    c.v_ref_mps.truncate(n);
    c.v_limit_mps.truncate(n);
    c.d_tl_m.truncate(n);
    c.tl_phase.truncate(n);
    c.err_mps.truncate(n);
    Run::new(run.run_id(), run.driver_id(), c, &RunRules::default()).unwrap()
}

fn tail_config(n_test: usize, val_fraction: f64, stride_s: f64) -> LearningConfig {
    LearningConfigRaw {
        stride_s,
        split: SplitSpec::RunTail {
            n_test,
            val_fraction,
        },
        ..LearningConfigRaw::default()
    }
    .check()
    .unwrap()
}

/// The test runs are the by-run split's for the same seed and count; every other run is a
/// training run, none is held out whole, and the validation windows come from training runs.
#[test]
fn tail_split_tests_the_runs_the_run_split_tests() {
    let runs = study_runs();
    let by_run = LearningConfigRaw {
        split: SplitSpec::Run {
            n_test: 3,
            n_val: 2,
        },
        ..LearningConfigRaw::default()
    }
    .check()
    .unwrap();
    for seed in 0..4 {
        let d = LearningData::prepare(&runs, None, &tail_config(3, 0.2, 1.0), seed).unwrap();
        let r = LearningData::prepare(&runs, None, &by_run, seed).unwrap();
        assert_eq!(d.split.test, r.split.test);
        assert_eq!(
            d.split.test,
            learning::split_by_run(&d.runs, 3, seed).unwrap().test
        );
        assert_eq!(d.split.train.len(), 9);
        let all: BTreeSet<usize> = d.split.train.iter().chain(&d.split.test).copied().collect();
        assert_eq!(all, (0..12).collect());
        assert!(d.split.val.is_empty());
        // The study's runs are long enough for a 20 % block to hold windows.
        assert_eq!(d.split.val_tail, d.split.train);
        assert_eq!(d.split.val_window_runs(), &d.split.val_tail[..]);
        assert!(!d.val.is_empty());
    }
}

/// No validation window shares a sample with a training window of the same run; the starts
/// on either side of the boundary are at least one window span apart; every window carries the
/// samples its origin names (so `val_window_runs` is the list `val.origin.run` indexes, also
/// when uncut runs shift the positions).
#[test]
fn tail_windows_never_share_a_sample() {
    let mut runs = study_runs();
    // 70 s runs: a 20 % block of 15 samples holds no 35-sample window, so they stay uncut.
    for i in [0, 5] {
        runs[i] = head(&runs[i], 701);
    }
    let cfg = tail_config(3, 0.2, 1.0);
    let d = LearningData::prepare(&runs, None, &cfg, 7).unwrap();
    let uncut: Vec<usize> = d
        .split
        .train
        .iter()
        .copied()
        .filter(|i| [0, 5].contains(i))
        .collect();
    assert!(!uncut.is_empty());
    let cut: Vec<usize> = d
        .split
        .train
        .iter()
        .copied()
        .filter(|i| !uncut.contains(i))
        .collect();
    assert_eq!(d.split.val_tail, cut);
    let span = cfg.windows().span();
    let history = cfg.windows().history;
    for (k, &run) in d.split.val_window_runs().iter().enumerate() {
        let r = d.split.train.iter().position(|&i| i == run).unwrap();
        let train: Vec<usize> = (0..d.train.len())
            .filter(|&w| d.train.origin[w].run == r)
            .map(|w| d.train.origin[w].start)
            .collect();
        let val: Vec<usize> = (0..d.val.len())
            .filter(|&w| d.val.origin[w].run == k)
            .map(|w| d.val.origin[w].start)
            .collect();
        assert!(!train.is_empty() && !val.is_empty());
        let seen: BTreeSet<usize> = train.iter().flat_map(|&s| s..s + span).collect();
        assert!(
            val.iter()
                .flat_map(|&s| s..s + span)
                .all(|i| !seen.contains(&i))
        );
        let (last_train, first_val) = (*train.last().unwrap(), val[0]);
        assert!(first_val - last_train >= span);
        // Block of round(0.2 · L) samples at the end; stride 1 leaves exactly span − 1 out.
        let n = d.runs[run].len();
        let cut = n - (0.2 * n as f64).round() as usize;
        assert_eq!((last_train + span, first_val), (cut, cut));
        assert_eq!(*val.last().unwrap(), n - span);
    }
    for (set, idx) in [
        (&d.train, &d.split.train[..]),
        (&d.val, d.split.val_window_runs()),
    ] {
        for w in (0..set.len()).step_by(13) {
            let o = set.origin[w];
            let v = d.scaler.unscale(F_V, f64::from(set.y_of(w)[0]));
            let want = d.runs[idx[o.run]].channels().v_mps[o.start + history];
            assert!((v - want).abs() < 1e-3, "{v} vs {want}");
        }
    }
}

/// Window counts of hand-made runs, 30 s history + 5 s horizon (span 35), val_fraction 0.25:
///
/// | L | block, cut | stride 1: train starts, val starts | stride 2: train, val |
/// | --- | --- | --- | --- |
/// | 200 | 50, 150 | 0..=115 (116), 150..=165 (16) | 0..=114 even (58), 150..=164 even (8) |
/// | 201 | round(50.25) = 50, 151 | 0..=116 (117), 151..=166 (16) | 0..=116 even (59), 152..=166 even (8) |
/// | 100 | 25, 75: no start ≥ 75 fits (last 65), uncut | 0..=65 (66), none | 0..=64 even (33), none |
#[test]
fn tail_window_counts_by_hand() {
    let lens = [200, 201, 100, 200];
    let runs: Vec<Run> = lens
        .iter()
        .enumerate()
        .map(|(i, &n)| ramp(&format!("r{i}"), n))
        .collect();
    // (stride, per length: (train, val)), test windows of a run at that stride.
    let table = |stride: usize, n: usize| -> (usize, usize, usize) {
        match (stride, n) {
            (1, 200) => (116, 16, 166),
            (1, 201) => (117, 16, 167),
            (1, 100) => (66, 0, 66),
            (2, 200) => (58, 8, 83),
            (2, 201) => (59, 8, 84),
            (2, 100) => (33, 0, 33),
            _ => unreachable!(),
        }
    };
    for stride in [1, 2] {
        for seed in 0..4 {
            let d = LearningData::prepare(&runs, None, &tail_config(1, 0.25, stride as f64), seed)
                .unwrap();
            let len = |i: usize| lens[i];
            let (mut train, mut val) = (0, 0);
            for &i in &d.split.train {
                let (t, v, _) = table(stride, len(i));
                train += t;
                val += v;
            }
            let test = table(stride, len(d.split.test[0])).2;
            assert_eq!(
                (d.train.len(), d.val.len(), d.test.len()),
                (train, val, test)
            );
            // Only the runs of 200 and 201 samples are cut.
            let cut: Vec<usize> = d
                .split
                .train
                .iter()
                .copied()
                .filter(|&i| len(i) > 100)
                .collect();
            assert_eq!(d.split.val_tail, cut);
        }
    }
    // The validation starts of the cut 201-sample run, stride 2: on the whole run's grid.
    let mut checked = 0;
    for seed in 0..4 {
        let d = LearningData::prepare(&runs, None, &tail_config(1, 0.25, 2.0), seed).unwrap();
        if let Some(k) = d.split.val_tail.iter().position(|&i| i == 1) {
            let starts: Vec<usize> = (0..d.val.len())
                .filter(|&w| d.val.origin[w].run == k)
                .map(|w| d.val.origin[w].start)
                .collect();
            assert_eq!(starts, (152..=166).step_by(2).collect::<Vec<_>>());
            checked += 1;
        }
    }
    assert!(checked >= 2, "{checked}");
}

/// The scaler is fit on the samples before each cut run's validation block (the gap included)
/// and on whole uncut runs: a speed planted in a validation block stays out of it.
#[test]
fn tail_scaler_never_sees_the_validation_block() {
    let lens = [200, 201, 100, 200];
    let mut runs: Vec<Run> = lens
        .iter()
        .enumerate()
        .map(|(i, &n)| ramp(&format!("r{i}"), n))
        .collect();
    let seed = 3;
    let test = learning::split_by_run(&runs, 1, seed).unwrap().test[0];
    // Plant 99 m/s at sample 190 of a cut training run (block 150..200).
    let victim = [0, 3].into_iter().find(|&i| i != test).unwrap();
    let mut c = runs[victim].channels().clone();
    c.v_mps[190] = 99.0;
    c.err_mps[190] = 99.0 - c.v_ref_mps[190];
    let (id, driver) = (
        runs[victim].run_id().to_owned(),
        runs[victim].driver_id().to_owned(),
    );
    runs[victim] = Run::new(id, driver, c, &RunRules::default()).unwrap();

    let d = LearningData::prepare(&runs, None, &tail_config(1, 0.25, 1.0), seed).unwrap();
    assert!(d.split.val_tail.contains(&victim));
    let fitted: Vec<Run> = d
        .split
        .train
        .iter()
        .map(|&i| {
            let n = runs[i].len();
            let m = if n > 100 {
                n - (0.25 * n as f64).round() as usize
            } else {
                n
            };
            head(&runs[i], m)
        })
        .collect();
    let refs: Vec<&Run> = fitted.iter().collect();
    assert_eq!(d.scaler, MinMaxScaler::fit(&refs, 500.0).unwrap());
    // Longest fitted prefix: 151 samples of the 201 one (or 150), speeds up to 15.0 m/s.
    assert!(d.scaler.max[F_V] <= 15.0 + 1e-12, "{}", d.scaler.max[F_V]);
    assert!(d.val.x.iter().any(|&v| v > 2.0));
}

/// Same seed, same windows; another seed, other test runs.
#[test]
fn tail_split_is_deterministic() {
    let runs = study_runs();
    let cfg = tail_config(3, 0.1, 1.0);
    let a = LearningData::prepare(&runs, None, &cfg, 11).unwrap();
    assert_eq!(a, LearningData::prepare(&runs, None, &cfg, 11).unwrap());
    // The study's runs (9–13 min) all give validation windows with the paper-like 10 %.
    assert_eq!(a.split.val_tail, a.split.train);
    assert!(!a.val.is_empty());
    let b = LearningData::prepare(&runs, None, &cfg, 12).unwrap();
    assert_ne!(a.split.test, b.split.test);
}

/// `val_fraction` must be finite with 0 < f < 0.5, and the error names the field; `n_test`
/// must be ≥ 1 as for the other splits.
#[test]
fn tail_val_fraction_is_checked() {
    let raw = |n_test: usize, val_fraction: f64| LearningConfigRaw {
        split: SplitSpec::RunTail {
            n_test,
            val_fraction,
        },
        ..LearningConfigRaw::default()
    };
    for bad in [0.0, -0.1, 0.5, 0.7, f64::NAN, f64::INFINITY] {
        let e = raw(5, bad).check().unwrap_err();
        assert!(
            matches!(&e, DatasetError::Config { field, .. } if field == "learning.split.val_fraction"),
            "{bad}: {e:?}"
        );
        assert!(e.to_string().contains("learning.split.val_fraction"), "{e}");
    }
    for good in [1e-3, 0.1, 0.49] {
        assert_eq!(
            raw(5, good).check().unwrap().split(),
            SplitSpec::RunTail {
                n_test: 5,
                val_fraction: good
            }
        );
    }
    assert!(matches!(
        raw(0, 0.1).check(),
        Err(DatasetError::Config { field, .. }) if field == "learning.split.n_test"
    ));
}

/// The raw config round-trips through TOML with `by = "run_tail"`; equality reads the fraction
/// bit for bit (a NaN spec equals itself, so `Eq` holds) and tells variants apart.
#[test]
fn tail_spec_round_trips_and_compares() {
    let raw = LearningConfigRaw {
        split: SplitSpec::RunTail {
            n_test: 5,
            val_fraction: 0.1,
        },
        ..LearningConfigRaw::default()
    };
    let text = toml::to_string(&raw).unwrap();
    assert!(text.contains("by = \"run_tail\""), "{text}");
    assert_eq!(toml::from_str::<LearningConfigRaw>(&text).unwrap(), raw);
    let hand: LearningConfigRaw =
        toml::from_str("[split]\nby = \"run_tail\"\nn_test = 5\nval_fraction = 0.1\n").unwrap();
    assert_eq!(hand, raw);
    assert!(
        toml::from_str::<LearningConfigRaw>("[split]\nby = \"run_tail\"\nn_test = 5\nn_val = 1\n")
            .is_err()
    );
    let nan = SplitSpec::RunTail {
        n_test: 5,
        val_fraction: f64::NAN,
    };
    assert_eq!(nan, nan);
    assert_ne!(
        raw.split,
        SplitSpec::RunTail {
            n_test: 5,
            val_fraction: 0.2
        }
    );
    assert_ne!(
        SplitSpec::Run {
            n_test: 5,
            n_val: 0
        },
        SplitSpec::Participant {
            n_test: 5,
            n_val: 0
        }
    );
}

/// Under the whole-run splits nothing changes: no tail, and the validation windows index `val`.
#[test]
fn whole_run_splits_have_no_tail() {
    let runs = study_runs();
    for split in [
        SplitSpec::Run {
            n_test: 3,
            n_val: 2,
        },
        SplitSpec::Participant {
            n_test: 2,
            n_val: 1,
        },
    ] {
        let cfg = LearningConfigRaw {
            split,
            ..LearningConfigRaw::default()
        }
        .check()
        .unwrap();
        let d = LearningData::prepare(&runs, None, &cfg, 5).unwrap();
        assert!(d.split.val_tail.is_empty());
        assert!(!d.split.val.is_empty());
        assert_eq!(d.split.val_window_runs(), &d.split.val[..]);
    }
}
