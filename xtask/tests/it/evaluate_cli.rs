//! `edm evaluate` end to end: each row is what `pipeline::fleet::edm_closed_loop` gives for the
//! run (one calibration for all, and a table of per-run fits), and each bad parameter table or
//! missing source is refused naming what is wrong.

use crate::common;

use std::path::Path;

use common::{fixture, xtask};

/// Runs `edm evaluate` on the small fixture with `extra` arguments; stdout and stderr, success.
fn evaluate(out: &Path, extra: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = xtask()
        .args(["edm", "evaluate", "--data"])
        .arg(fixture("traces-small.parquet"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// The rows of a CSV file as (header, cells).
fn rows(path: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .map(|h| (*h).to_owned())
                .zip(l.split(',').map(str::to_owned))
                .collect()
        })
        .collect()
}

/// The fixture's runs, each with its advisory rebuilt over position.
fn runs() -> (traces::Route, Vec<(traces::Run, traces::Advisory)>) {
    let route = dataset::read_route(fixture("route.toml")).unwrap();
    let runs = dataset::read_runs(
        fixture("traces-small.parquet"),
        &dataset::ReadOptions {
            route: Some(&route),
            ..dataset::ReadOptions::default()
        },
    )
    .unwrap();
    let pairs = runs
        .into_iter()
        .map(|r| {
            let a = edm::advisory_from_run(&r, traces::AdvisoryBasis::Position).unwrap();
            (r, a)
        })
        .collect();
    (route, pairs)
}

/// Each row's numbers equal the library's for the run, within the CSV's decimal rounding.
fn assert_rows_match(path: &Path, params: impl Fn(&str) -> edm::EdmParams) {
    let (route, pairs) = runs();
    let table = rows(path);
    assert_eq!(table.len(), pairs.len());
    for (row, (run, adv)) in table.iter().zip(&pairs) {
        assert_eq!(row["run_id"], run.run_id());
        let s = pipeline::fleet::edm_closed_loop(&route, run, adv, &params(run.run_id())).unwrap();
        let num = |k: &str| row[k].parse::<f64>().unwrap();
        for (k, v) in [
            ("v_rmse_mps", s.v_rmse),
            ("v_rmse_position_mps", s.v_rmse_position),
            ("err_rmse_mps", s.err_rmse),
            ("arrival_delta_s", s.arrival_delta_s),
        ] {
            assert!(
                (num(k) - v).abs() <= 1e-12 * v.abs().max(1.0),
                "{k}: {} vs {v}",
                row[k]
            );
        }
        assert_eq!(num("red_crossings") as usize, s.violations.red_crossings);
        assert_eq!(num("unfinished") as usize, s.violations.unfinished);
    }
}

#[test]
fn one_calibration_for_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ev.csv");
    let (ok, text) = evaluate(&out, &["--calibration".as_ref(), "moderate".as_ref()]);
    assert!(ok, "{text}");
    assert!(text.contains("runs driven"), "{text}");
    let moderate = edm::calibration("moderate").unwrap().params;
    assert_rows_match(&out, |_| moderate);
}

#[test]
fn each_run_with_its_own_fit() {
    let dir = tempfile::tempdir().unwrap();
    let fits = dir.path().join("fits.csv");
    let o = xtask()
        .args(["calibrate", "--data"])
        .arg(fixture("traces-small.parquet"))
        .arg("--route")
        .arg(fixture("route.toml"))
        .arg("--out")
        .arg(&fits)
        .args(["--population", "10", "--generations", "2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("ev.csv");
    let (ok, text) = evaluate(&out, &["--fits".as_ref(), fits.as_os_str()]);
    assert!(ok, "{text}");
    let base = edm::calibration("moderate").unwrap().params;
    let by_run = pipeline::fleet::read_fit_params(&fits, &base).unwrap();
    assert_rows_match(&out, |id| by_run[id]);
}

/// Writes a parameter table with `header` and `lines`.
fn table(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_parameter_tables_are_refused_naming_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    let (_, pairs) = runs();
    let ids: Vec<String> = pairs.iter().map(|(r, _)| r.run_id().to_owned()).collect();
    let row = |id: &str, a: &str| format!("{id},{a},2,6,0,1.5\n");
    let header = "run_id,a,b,delta,theta0,c1\n";
    let all: String = ids.iter().map(|id| row(id, "2")).collect();
    let cases: Vec<(String, String, Vec<String>)> = vec![
        (
            "missing-run.csv".into(),
            format!("{header}{}", row(&ids[0], "2")),
            vec![ids[1].clone(), "has no row".into()],
        ),
        (
            "missing-column.csv".into(),
            "run_id,a,b,theta0,c1\nx,1,2,0,1\n".into(),
            vec!["missing column delta".into()],
        ),
        (
            "bad-cell.csv".into(),
            format!("{header}{}{}", row(&ids[0], "2"), row(&ids[1], "fast")),
            vec![format!("run {}", ids[1]), "row 2".into(), "column a".into()],
        ),
        (
            "empty-cell.csv".into(),
            format!("{header}{}", row(&ids[0], "")),
            vec!["row 1".into(), "column a".into(), "missing value".into()],
        ),
        (
            "out-of-range.csv".into(),
            format!("{header}{}", row(&ids[0], "100")),
            vec![ids[0].clone(), "row 1".into()],
        ),
        (
            "twice.csv".into(),
            format!("{header}{all}{}", row(&ids[0], "2")),
            vec![format!("run {} has two rows", ids[0])],
        ),
        (
            "duplicate-column.csv".into(),
            format!("run_id,a,b,delta,theta0,c1,a\n{},2,2,6,0,1.5,3\n", ids[0]),
            vec!["column a appears 2 times".into()],
        ),
        (
            "nan.csv".into(),
            format!("{header}{}", row(&ids[0], "NaN")),
            vec!["column a".into(), "finite".into()],
        ),
    ];
    for (name, text, needles) in cases {
        let p = table(dir.path(), &name, &text);
        let out = dir.path().join(format!("out-{name}"));
        let (ok, msg) = evaluate(&out, &["--fits".as_ref(), p.as_os_str()]);
        assert!(!ok, "{name} was accepted: {msg}");
        for n in &needles {
            assert!(msg.contains(n.as_str()), "{name}: {n:?} not in {msg}");
        }
        assert!(!out.exists(), "{name}: an output was written");
    }
    let (ok, msg) = evaluate(&dir.path().join("none.csv"), &[]);
    assert!(!ok && msg.contains("give --fits"), "{msg}");
}
