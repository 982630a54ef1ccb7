//! Issue 13's hardening of the trace reader: a huge cell is cut where a message echoes it, and a
//! run that goes on past the end of its route is refused.

use std::path::{Path, PathBuf};

use dataset::{DatasetError, ReadOptions, check_runs, parse_route};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(name)
}

/// The fixture CSV with cell `column` of data row `row` (from 1) replaced by `value`.
fn with_cell(dir: &Path, row: usize, column: &str, value: &str) -> PathBuf {
    let text = std::fs::read_to_string(fixture("traces-small.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let c = lines[0].split(',').position(|h| h == column).unwrap();
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
    cells[c] = value.to_owned();
    lines[row] = cells.join(",");
    let path = dir.join("bad.csv");
    std::fs::write(&path, lines.join("\n")).unwrap();
    path
}

/// A straight route of `length_m` with one 30 mph zone and nothing else.
fn route(length_m: f64) -> traces::Route {
    let text = format!(
        "name = \"short\"\nlength_m = {length_m}\n\n[[zones]]\nstart_m = 0.0\nend_m = {length_m}\nlimit_mph = 30.0\n"
    );
    parse_route(Path::new("short.toml"), &text).unwrap()
}

#[test]
fn a_huge_unreadable_cell_is_cut_in_the_message() {
    let dir = tempfile::tempdir().unwrap();
    let huge = "9x".repeat(50_000);
    let path = with_cell(dir.path(), 7, "v_mps", &huge);
    let e = check_runs(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(&e, DatasetError::BadValue { value, .. } if value == &huge));
    let msg = e.to_string();
    assert!(msg.len() < 400, "{} bytes: {msg:.400}", msg.len());
    assert!(msg.contains("… (100000 characters)"), "{msg}");
    assert!(msg.contains(&format!("{:?}", &huge[..60])), "{msg}");
    assert!(msg.contains("row 7, column v_mps"), "{msg}");
}

#[test]
fn a_short_unreadable_cell_is_echoed_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = with_cell(dir.path(), 7, "v_mps", "fast");
    let msg = check_runs(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("cannot read \"fast\" as"), "{msg}");
    assert!(!msg.contains('…'), "{msg}");
}

#[test]
fn a_huge_driver_id_is_cut_in_the_message() {
    let dir = tempfile::tempdir().unwrap();
    let huge = "d".repeat(10_000);
    let path = with_cell(dir.path(), 3, "driver_id", &huge);
    let e = check_runs(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, DatasetError::DriverChanges { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.len() < 400, "{} bytes", msg.len());
    assert!(msg.contains("… (10000 characters)"), "{msg}");
}

#[test]
fn a_route_shorter_than_the_runs_is_refused_run_by_run() {
    // demo-r1 covers 0.5–609.5 m and demo-r2 620–1220 m or so: a 600-m route is shorter than
    // both, and each is refused at the first sample past 600 m.
    let short = route(600.0);
    let checks = check_runs(
        fixture("traces-small.csv"),
        &ReadOptions {
            route: Some(&short),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(checks.len(), 2);
    for c in &checks {
        match &c.result {
            Err(DatasetError::RunBeyondRoute {
                run,
                row,
                x_m,
                length_m,
                ..
            }) => {
                assert_eq!(run, &c.run_id);
                assert!(*x_m > 600.0 && *length_m == 600.0);
                assert!((c.rows.0..c.rows.1).contains(row), "{row} in {:?}", c.rows);
                let msg = c.result.as_ref().unwrap_err().to_string();
                assert!(msg.contains("column x_m"), "{msg}");
                assert!(msg.contains("shorter than the run"), "{msg}");
            }
            other => panic!("{}: {other:?}", c.run_id),
        }
    }
}

#[test]
fn a_parquet_run_past_the_route_end_is_refused_too() {
    let short = route(600.0);
    let e = dataset::read_runs(
        fixture("traces-small.parquet"),
        &ReadOptions {
            route: Some(&short),
            ..ReadOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, DatasetError::RunBeyondRoute { .. }), "{e}");
}

#[test]
fn the_sample_that_crosses_the_end_is_allowed() {
    // The last position of the file; a route ending just before it is crossed by the last
    // sample only, as every drive to the end is.
    let text = std::fs::read_to_string(fixture("traces-small.csv")).unwrap();
    let last = text.lines().last().unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let xc = header.iter().position(|h| *h == "x_m").unwrap();
    let x_last: f64 = last.split(',').nth(xc).unwrap().parse().unwrap();
    let runs = dataset::read_runs(
        fixture("traces-small.csv"),
        &ReadOptions {
            route: Some(&route(x_last - 0.5)),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(runs.len(), 2);
    // One more sample past the end is refused.
    let e = dataset::read_runs(
        fixture("traces-small.csv"),
        &ReadOptions {
            route: Some(&route(x_last - 1.5)),
            ..ReadOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, DatasetError::RunBeyondRoute { .. }), "{e}");
}
