//! The report renderer against a golden file: `fixtures/pipeline/report-small.md`, rendered
//! from `fixtures/pipeline/results-small.json` (rewrite both with `PIPELINE_BLESS=1`; see
//! `fixtures/README.md`).

use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/pipeline")
        .join(name)
}

fn small() -> pipeline::Results {
    let text = std::fs::read_to_string(fixture("results-small.json")).expect("fixture");
    pipeline::Results::from_json(&text, "results-small.json").expect("schema")
}

#[test]
fn the_report_matches_its_golden() {
    let md = pipeline::report::render(&small()).expect("render");
    let golden = fixture("report-small.md");
    if std::env::var_os("PIPELINE_BLESS").is_some() {
        std::fs::write(&golden, &md).expect("bless");
    }
    let want = std::fs::read_to_string(&golden).expect("golden");
    assert_eq!(md, want, "report differs from {}", golden.display());
}

#[test]
fn every_result_sentence_is_computed_from_the_results() {
    let mut r = small();
    let id = r.data.test_runs[0].clone();
    // Make the LSTM lose to the EDM on the one test run: both verdicts turn.
    for run in &mut r.protocol2.per_run {
        if let Some(l) = run.models.get_mut(&pipeline::ModelId::LstmEd) {
            l.v_rmse = 99.0;
        }
    }
    let md = pipeline::report::render(&r).expect("render");
    assert!(
        md.contains("LSTM speed RMSE below the EDM's on 0 of 1 test runs: **no**."),
        "{md}"
    );
    assert!(md.contains("speed 0/1 (**no**)"), "{md}");
    assert!(md.contains(&id));
    // A run without input noise never claims its effect.
    assert!(!md.contains("halves"));
    r.training.input_noise = 0.03;
    let md = pipeline::report::render(&r).expect("render");
    assert!(md.contains("trained with input noise σ = 0.03"), "{md}");
}

#[test]
fn timings_are_shown_only_when_present() {
    let mut r = small();
    assert!(r.timings_s.is_none());
    let md = pipeline::report::render(&r).expect("render");
    assert!(!md.contains("Time per stage"));
    r.timings_s = Some(pipeline::Timings {
        stages: [(pipeline::Stage::Data, 1.25)].into_iter().collect(),
        total: 2.0,
    });
    let md = pipeline::report::render(&r).expect("render");
    assert!(md.contains("| data"), "{md}");
    assert!(md.contains("| total"), "{md}");
}
