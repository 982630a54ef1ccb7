//! `lstmed train --probabilistic`, `lstmed predict` with interval columns, and `lstmed adapt`:
//! its refusals (not one run, too short a run), which leave no output behind, and a model
//! adapted to a whole drive and saved with the population's head.

use crate::common;

use std::path::Path;
use std::process::Output;

use common::{fixture, xtask};

/// `lstmed adapt --model MODEL --data DATA --out OUT` with `extra` flags.
fn adapt(model: &Path, data: &Path, out: &Path, extra: &[&str]) -> Output {
    xtask()
        .args(["lstmed", "adapt", "--model"])
        .arg(model)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// Asserts that a command succeeded, showing its standard error otherwise.
fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn probabilistic_train_predict_and_adapt_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m");
    // Three runs (the fixture's two and a copy of the first under another id): one each for
    // training, validation (the calibration) and test.
    let mut runs = dataset::read_runs(fixture("traces-small.csv"), &Default::default()).unwrap();
    let copy = traces::Run::new(
        "demo-r3",
        "demo",
        runs[0].channels().clone(),
        &traces::RunRules::DEFAULT.without_min_duration(),
    )
    .unwrap();
    runs.push(copy);
    let three = dir.path().join("three.csv");
    dataset::write_runs(&three, &runs).unwrap();
    let out = xtask()
        .args(["lstmed", "train", "--data"])
        .arg(&three)
        .args(["--n-test", "1", "--n-val", "1", "--epochs", "1"])
        .args(["--probabilistic", "quantile", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    assert_ok(&out);
    let m = lstmed::Lstmed::load(&model).unwrap();
    let head = m.prob_head().expect("a head");
    assert_eq!(head.kind, lstmed::HeadKind::Quantile);
    let coverages: Vec<f64> = head.radii.iter().map(|r| r.coverage).collect();
    assert_eq!(coverages, [0.5, 0.9]);

    // Predict: eight interval columns, each forecast inside its 90 % interval's centre order.
    let table = dir.path().join("p.csv");
    let out = xtask()
        .args(["lstmed", "predict", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(&three)
        .arg("--out")
        .arg(&table)
        .output()
        .unwrap();
    assert_ok(&out);
    let text = std::fs::read_to_string(&table).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    for c in [
        "v_lo50_mps",
        "v_hi50_mps",
        "v_lo90_mps",
        "v_hi90_mps",
        "err_lo50_mps",
        "err_hi90_mps",
    ] {
        assert!(header.contains(&c), "{c} in {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .skip(1)
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect();
        let g = |name: &str| f[col(name) - 1];
        assert!(g("v_lo90_mps") <= g("v_lo50_mps") && g("v_lo50_mps") <= g("v_hi50_mps"));
        assert!(g("v_hi50_mps") <= g("v_hi90_mps"));
    }

    // Adapt: two runs in the file are refused, naming it; nothing is written.
    let adapted = dir.path().join("a");
    let out = xtask()
        .args(["lstmed", "adapt", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(fixture("traces-small.csv"))
        .arg("--out")
        .arg(&adapted)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("traces-small.csv") && err.contains("2 runs"),
        "{err}"
    );
    assert!(!adapted.exists());

    // One run of 61 s: 27 windows, none ending before the held-back end; refused, nothing
    // written, the population model untouched.
    let one = dir.path().join("one.csv");
    dataset::write_runs(&one, &runs[..1]).unwrap();
    let before = std::fs::read(model.join(lstmed::io::PROB_FILE)).unwrap();
    let out = adapt(&model, &one, &adapted, &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("ends before the held-back part"), "{err}");
    assert!(!adapted.exists());
    assert_eq!(
        std::fs::read(model.join(lstmed::io::PROB_FILE)).unwrap(),
        before
    );

    // A whole virtual drive (about 500 s): adapted and saved, with the population's head; the
    // population model untouched.
    let st = dir.path().join("st");
    let out = xtask()
        .args(["study", "generate", "--participants", "1", "--out"])
        .arg(&st)
        .output()
        .unwrap();
    assert_ok(&out);
    let drives = dataset::read_runs(st.join("study.parquet"), &Default::default()).unwrap();
    let long = dir.path().join("long.csv");
    dataset::write_runs(&long, &drives[..1]).unwrap();
    let out = adapt(&model, &long, &adapted, &[]);
    assert_ok(&out);
    let a = lstmed::Lstmed::load(&adapted).unwrap();
    assert_eq!(a.prob_head(), m.prob_head());
    // The architecture is the population's; the training settings recorded are the fine-tuning's.
    let arch = |c: &lstmed::LstmedConfigRaw| (c.n_e, c.n_d, c.layers, c.history, c.horizon);
    assert_eq!(arch(a.config().raw()), arch(m.config().raw()));
    assert_eq!(a.config().raw().lr_schedule, lstmed::LrSchedule::Constant);
    assert_ne!(a.weights(), m.weights());
    assert_eq!(
        std::fs::read(model.join(lstmed::io::PROB_FILE)).unwrap(),
        before
    );
    // Adapting into an existing model directory replaces it whole.
    let out = adapt(&model, &long, &adapted, &["--lr", "1e-3"]);
    assert_ok(&out);
    assert!(lstmed::Lstmed::load(&adapted).is_ok());

    // Out-of-range flags are refused before any file is read.
    let out = xtask()
        .args([
            "lstmed", "adapt", "--model", "x", "--data", "y", "--out", "z",
        ])
        .args(["--lr", "0.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("(0, 0.1]"));
}
