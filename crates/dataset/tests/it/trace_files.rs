//! Trace, route and advisory files: exact round trips, and one test per kind of bad input, each
//! asserting the error variant and that the message names the file, the row and the column.

use std::path::{Path, PathBuf};

use dataset::{
    DatasetError, ReadOptions, TraceFormat, check_runs, parse_route, read_advisory, read_route,
    read_runs, write_advisory, write_route, write_runs,
};
use traces::{Advisory, AdvisoryBasis, Channels, Phase, Run, RunRules, TraceError};

/// A run at 10 Hz with awkward floats (no round decimal text) and a light that disappears
/// half way, so that nulls in `d_tl_m` are exercised.
fn run(id: &str, driver: &str, n: usize, seed: f64) -> Run {
    let mut c = Channels::with_capacity(n);
    for i in 0..n {
        let t = i as f64 * 0.1;
        let v = 10.0 + (t * 0.37 + seed).sin() * 3.0 + 1.0 / 3.0;
        let v_ref = 11.0 + (t * 0.11).cos();
        c.t_s.push(t);
        c.x_m.push(t * 10.0 + seed);
        c.v_mps.push(v);
        c.a_mps2.push((t * 0.37 + seed).cos() * 1.11);
        c.v_ref_mps.push(v_ref);
        c.v_limit_mps.push(13.4112);
        if i < n / 2 {
            c.d_tl_m.push(Some(500.0 - t * 10.0 + std::f64::consts::PI));
            c.tl_phase.push(if i % 70 < 40 {
                Phase::Green
            } else {
                Phase::Red
            });
        } else {
            c.d_tl_m.push(None);
            c.tl_phase.push(Phase::None);
        }
        c.err_mps.push(v - v_ref);
    }
    Run::new(id, driver, c, &RunRules::default()).unwrap()
}

fn runs() -> Vec<Run> {
    vec![
        run("p01-r1", "p01", 700, 0.0),
        run("p01-r2", "p01", 650, 1.3),
        run("p02-r1", "p02", 800, 2.7),
    ]
}

fn opts() -> ReadOptions<'static> {
    ReadOptions::default()
}

#[test]
fn parquet_and_csv_round_trip_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let original = runs();
    for name in ["t.parquet", "t.csv"] {
        let p = dir.path().join(name);
        write_runs(&p, &original).unwrap();
        let back = read_runs(&p, &opts()).unwrap();
        assert_eq!(back.len(), original.len(), "{name}");
        for (a, b) in original.iter().zip(&back) {
            assert_eq!(a.run_id(), b.run_id());
            assert_eq!(a.driver_id(), b.driver_id());
            let (ca, cb) = (a.channels(), b.channels());
            // Bit-exact: compare the bit patterns, not approximately.
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ca.t_s), bits(&cb.t_s), "{name} t");
            assert_eq!(bits(&ca.x_m), bits(&cb.x_m), "{name} x");
            assert_eq!(bits(&ca.v_mps), bits(&cb.v_mps), "{name} v");
            assert_eq!(bits(&ca.a_mps2), bits(&cb.a_mps2), "{name} a");
            assert_eq!(bits(&ca.v_ref_mps), bits(&cb.v_ref_mps), "{name} v_ref");
            assert_eq!(bits(&ca.v_limit_mps), bits(&cb.v_limit_mps), "{name} limit");
            assert_eq!(bits(&ca.err_mps), bits(&cb.err_mps), "{name} err");
            assert_eq!(ca.d_tl_m, cb.d_tl_m, "{name} d_tl");
            assert_eq!(ca.tl_phase, cb.tl_phase, "{name} phase");
            assert_eq!(a, b);
        }
    }
}

#[test]
fn csv_and_parquet_agree() {
    let dir = tempfile::tempdir().unwrap();
    let (pq, csv) = (dir.path().join("a.parquet"), dir.path().join("a.csv"));
    write_runs(&pq, &runs()).unwrap();
    write_runs(&csv, &read_runs(&pq, &opts()).unwrap()).unwrap();
    assert_eq!(
        read_runs(&pq, &opts()).unwrap(),
        read_runs(&csv, &opts()).unwrap()
    );
}

/// Writes the fixture runs as CSV, lets `edit` change the text lines (line 0 is the header,
/// line `r` is data row `r`), and reads the result.
/// The temporary directory comes back too: the file lives as long as it does.
fn read_edited(
    edit: impl FnOnce(&mut Vec<String>),
) -> (tempfile::TempDir, PathBuf, Result<Vec<Run>, DatasetError>) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.csv");
    write_runs(&p, &runs()).unwrap();
    let mut lines: Vec<String> = std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    edit(&mut lines);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let r = read_runs(&p, &opts());
    (dir, p, r)
}

fn col_index(lines: &[String], name: &str) -> usize {
    lines[0].split(',').position(|c| c == name).unwrap()
}

fn set_cell(lines: &mut [String], row: usize, column: &str, value: &str) {
    let k = col_index(lines, column);
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
    cells[k] = value.to_owned();
    lines[row] = cells.join(",");
}

fn get_cell(lines: &[String], row: usize, column: &str) -> String {
    lines[row]
        .split(',')
        .nth(col_index(lines, column))
        .unwrap()
        .to_owned()
}

/// The message names the file, the run, the row and the column.
fn assert_names(msg: &str, file: &Path, run: &str, row: usize, column: &str) {
    assert!(
        msg.contains(&file.display().to_string()),
        "no file in: {msg}"
    );
    assert!(msg.contains(&format!("run {run}")), "no run in: {msg}");
    assert!(
        msg.contains(&format!("row {row}")),
        "no row {row} in: {msg}"
    );
    assert!(
        msg.contains(&format!("column {column}")) || msg.contains(column),
        "no column {column} in: {msg}"
    );
}

fn invalid(r: Result<Vec<Run>, DatasetError>) -> (String, TraceError) {
    match r {
        Err(e @ DatasetError::Invalid { .. }) => {
            let msg = e.to_string();
            let DatasetError::Invalid { source, .. } = e else {
                unreachable!()
            };
            (msg, source)
        }
        other => panic!("expected DatasetError::Invalid, got {other:?}"),
    }
}

#[test]
fn unreadable_file() {
    let e = read_runs("/nonexistent/dir/x.parquet", &opts()).unwrap_err();
    assert!(matches!(e, DatasetError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("/nonexistent/dir/x.parquet"));
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("garbage.parquet");
    std::fs::write(&p, b"this is not parquet").unwrap();
    let e = read_runs(&p, &opts()).unwrap_err();
    assert!(matches!(e, DatasetError::Polars { .. }), "{e:?}");
    assert!(e.to_string().contains("garbage.parquet"));
    let e = read_runs(dir.path().join("x.txt"), &opts()).unwrap_err();
    assert!(matches!(e, DatasetError::UnknownFormat { .. }), "{e:?}");
}

#[test]
fn empty_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("empty.csv");
    std::fs::write(&p, b"").unwrap();
    assert!(matches!(
        read_runs(&p, &opts()),
        Err(DatasetError::Empty { .. })
    ));
    std::fs::write(&p, traces::columns::ALL.join(",") + "\n").unwrap();
    let e = read_runs(&p, &opts()).unwrap_err();
    assert!(matches!(e, DatasetError::Empty { .. }), "{e:?}");
    assert!(e.to_string().contains("empty.csv"));
}

#[test]
fn missing_column() {
    let (_dir, p, r) = read_edited(|l| {
        let k = col_index(l, "v_mps");
        for line in l.iter_mut() {
            let mut c: Vec<&str> = line.split(',').collect();
            c.remove(k);
            *line = c.join(",");
        }
    });
    let e = r.unwrap_err();
    assert!(
        matches!(
            e,
            DatasetError::MissingColumn {
                column: "v_mps",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("v_mps") && e.to_string().contains(&p.display().to_string()));
}

#[test]
fn derivable_columns_without_route_name_the_route() {
    let (_dir, _, r) = read_edited(|l| {
        let k = col_index(l, "v_limit_mps");
        for line in l.iter_mut() {
            let mut c: Vec<&str> = line.split(',').collect();
            c.remove(k);
            *line = c.join(",");
        }
    });
    let e = r.unwrap_err();
    assert!(matches!(
        e,
        DatasetError::MissingColumn {
            column: "v_limit_mps",
            ..
        }
    ));
    assert!(e.to_string().contains("route"), "{e}");
}

#[test]
fn wrong_type_cell_in_csv() {
    let (_dir, p, r) = read_edited(|l| set_cell(l, 250, "v_mps", "fast"));
    let e = r.unwrap_err();
    assert!(
        matches!(
            &e,
            DatasetError::BadValue {
                row: 250,
                column: "v_mps",
                ..
            }
        ),
        "{e:?}"
    );
    assert_names(&e.to_string(), &p, "p01-r1", 250, "v_mps");
}

#[test]
fn wrong_type_column_in_parquet() {
    use polars::prelude::*;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("typed.parquet");
    let n = 700;
    let mut df = DataFrame::new_infer_height(vec![
        Column::new("run_id".into(), vec!["r"; n]),
        Column::new(
            "t_s".into(),
            (0..n).map(|i| i as f64 * 0.1).collect::<Vec<_>>(),
        ),
        Column::new("v_mps".into(), vec![true; n]),
        Column::new("v_ref_mps".into(), vec![1.0; n]),
    ])
    .unwrap();
    ParquetWriter::new(std::fs::File::create(&p).unwrap())
        .finish(&mut df)
        .unwrap();
    let e = read_runs(&p, &opts()).unwrap_err();
    assert!(
        matches!(
            &e,
            DatasetError::WrongType {
                column: "v_mps",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("v_mps") && e.to_string().contains("typed.parquet"));
}

#[test]
fn nan_and_infinity() {
    for bad in ["NaN", "inf", "-inf"] {
        let (_dir, p, r) = read_edited(|l| set_cell(l, 900, "a_mps2", bad));
        let (msg, src) = invalid(r);
        assert!(
            matches!(
                src,
                TraceError::NotFinite {
                    row: 900,
                    column: "a_mps2",
                    ..
                }
            ),
            "{src:?}"
        );
        // Row 900 is the 200th sample of the second run.
        assert_names(&msg, &p, "p01-r2", 900, "a_mps2");
    }
}

#[test]
fn negative_speed() {
    let (_dir, p, r) = read_edited(|l| {
        set_cell(l, 20, "v_mps", "-0.5");
        let v_ref: f64 = get_cell(l, 20, "v_ref_mps").parse().unwrap();
        set_cell(l, 20, "err_mps", &(-0.5 - v_ref).to_string());
    });
    let (msg, src) = invalid(r);
    assert!(
        matches!(
            src,
            TraceError::NegativeSpeed {
                row: 20,
                column: "v_mps",
                ..
            }
        ),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 20, "v_mps");
}

#[test]
fn time_not_increasing() {
    let (_dir, p, r) = read_edited(|l| set_cell(l, 1400, "t_s", "1.0"));
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::TimeNotIncreasing { row: 1400, .. }),
        "{src:?}"
    );
    assert_names(&msg, &p, "p02-r1", 1400, "t_s");
}

#[test]
fn uneven_step() {
    // 0.1 s steps; a sample 0.03 s late is beyond the 2 % tolerance.
    let (_dir, p, r) = read_edited(|l| {
        let t: f64 = get_cell(l, 300, "t_s").parse().unwrap();
        set_cell(l, 300, "t_s", &(t + 0.03).to_string());
    });
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::UnevenStep { row: 300, .. }),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 300, "t_s");
}

#[test]
fn duplicate_sample() {
    let (_dir, p, r) = read_edited(|l| {
        let row = l[500].clone();
        l.insert(501, row);
    });
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::DuplicateSample { row: 501, .. }),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 501, "t_s");
}

#[test]
fn run_too_short() {
    // Keep only 100 rows (10 s) of the first run.
    let (_dir, p, r) = read_edited(|l| {
        l.truncate(101);
    });
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::TooShort { samples: 100, .. }),
        "{src:?}"
    );
    assert!(
        msg.contains("p01-r1") && msg.contains(&p.display().to_string()),
        "{msg}"
    );
}

#[test]
fn error_column_inconsistent() {
    let (_dir, p, r) = read_edited(|l| set_cell(l, 42, "err_mps", "0.75"));
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::ErrorInconsistent { row: 42, .. }),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 42, "err_mps");
}

#[test]
fn bad_phase_code_and_light_mismatch() {
    let (_dir, p, r) = read_edited(|l| set_cell(l, 10, "tl_phase", "7"));
    let (msg, src) = invalid(r);
    assert!(
        matches!(
            src,
            TraceError::BadPhase {
                row: 10,
                code: 7,
                ..
            }
        ),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 10, "tl_phase");
    let (_dir, p, r) = read_edited(|l| set_cell(l, 11, "d_tl_m", ""));
    let (msg, src) = invalid(r);
    assert!(
        matches!(src, TraceError::LightMismatch { row: 11, .. }),
        "{src:?}"
    );
    assert_names(&msg, &p, "p01-r1", 11, "d_tl_m");
}

#[test]
fn missing_cell_and_split_run() {
    let (_dir, p, r) = read_edited(|l| set_cell(l, 77, "v_ref_mps", ""));
    let e = r.unwrap_err();
    assert!(
        matches!(
            &e,
            DatasetError::MissingValue {
                row: 77,
                column: "v_ref_mps",
                ..
            }
        ),
        "{e:?}"
    );
    assert_names(&e.to_string(), &p, "p01-r1", 77, "v_ref_mps");
    // Move a row of the first run to the end of the file.
    let (_dir, _, r) = read_edited(|l| {
        let row = l.remove(5);
        l.push(row);
    });
    assert!(
        matches!(r, Err(DatasetError::RunNotContiguous { .. })),
        "{r:?}"
    );
}

#[test]
fn check_runs_reports_each_run() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mixed.csv");
    write_runs(&p, &runs()).unwrap();
    let mut text = std::fs::read_to_string(&p).unwrap();
    // Break only the second run (row 800 is inside it).
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    set_cell(&mut lines, 800, "err_mps", "9");
    text = lines.join("\n");
    std::fs::write(&p, text).unwrap();
    let checks = check_runs(&p, &opts()).unwrap();
    assert_eq!(checks.len(), 3);
    assert!(checks[0].result.is_ok() && checks[2].result.is_ok());
    assert_eq!(checks[1].rows, (701, 1350));
    assert!(
        checks[1]
            .result
            .as_ref()
            .unwrap_err()
            .to_string()
            .contains("row 800")
    );
}

#[test]
fn derived_columns_from_route() {
    let route = read_route(fixture("route.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("min.csv");
    // Only the required columns, a vehicle at constant 10 m/s from x = 0.
    let mut s = String::from("run_id,t_s,v_mps,v_ref_mps\n");
    for i in 0..700 {
        s += &format!("solo,{},10,9.5\n", f64::from(i) * 0.1);
    }
    std::fs::write(&p, s).unwrap();
    let o = ReadOptions {
        route: Some(&route),
        ..ReadOptions::default()
    };
    let r = &read_runs(&p, &o).unwrap()[0];
    let c = r.channels();
    assert_eq!(r.driver_id(), "solo");
    assert!((c.x_m[699] - 699.0).abs() < 1e-9, "{}", c.x_m[699]);
    assert!(c.a_mps2.iter().all(|a| a.abs() < 1e-12));
    assert!(c.err_mps.iter().all(|e| (e - 0.5).abs() < 1e-12));
    // 25 mph zone, the first light at 1800 m.
    assert!((c.v_limit_mps[0] - 25.0 * 0.44704).abs() < 1e-9);
    assert!((c.d_tl_m[100].unwrap() - 1700.0).abs() < 1e-9);
    assert_eq!(c.tl_phase[0], Phase::Green);
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(name)
}

/// The two small runs of `fixtures/traces-small.*`: rewritten when `BLESS_FIXTURES=1`.
fn small_runs() -> Vec<Run> {
    vec![
        run("demo-r1", "demo", 610, 0.5),
        run("demo-r2", "demo", 620, 2.0),
    ]
}

#[test]
fn fixtures_load() {
    if std::env::var_os("BLESS_FIXTURES").is_some() {
        write_runs(fixture("traces-small.csv"), &small_runs()).unwrap();
        write_runs(fixture("traces-small.parquet"), &small_runs()).unwrap();
    }
    let route = read_route(fixture("route.toml")).unwrap();
    assert_eq!(route.stops().len(), 5);
    assert!((route.length_m() - 8046.72).abs() < 1e-9);
    for f in ["traces-small.csv", "traces-small.parquet"] {
        let runs = read_runs(fixture(f), &opts()).unwrap();
        assert_eq!(runs, small_runs(), "{f}");
    }
    assert_eq!(
        read_runs(fixture("traces-small.csv"), &opts()).unwrap(),
        read_runs(fixture("traces-small.parquet"), &opts()).unwrap()
    );
}

#[test]
fn route_errors_name_the_field() {
    let base = std::fs::read_to_string(fixture("route.toml")).unwrap();
    let overlap = base.replacen("end_m = 800.0", "end_m = 900.0", 1);
    let e = parse_route(Path::new("r.toml"), &overlap).unwrap_err();
    assert!(
        matches!(
            &e,
            DatasetError::Invalid {
                source: TraceError::ZonesOverlap {
                    first: 0,
                    second: 1,
                    ..
                },
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("r.toml") && e.to_string().contains("overlap"));
    let off = base.replacen("x_m = 7200.0", "x_m = 9000.0", 1);
    let e = parse_route(Path::new("r.toml"), &off).unwrap_err();
    assert!(
        matches!(
            &e,
            DatasetError::Invalid {
                source: TraceError::OffRoad { .. },
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("signals[2]"), "{e}");
    let typo = base.replacen("green_s = 30.0", "gren_s = 30.0", 1);
    let e = parse_route(Path::new("r.toml"), &typo).unwrap_err();
    assert!(matches!(&e, DatasetError::Parse { .. }), "{e:?}");
    assert!(e.to_string().contains("gren_s"), "{e}");
}

#[test]
fn route_and_advisory_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let route = read_route(fixture("route.toml")).unwrap();
    let p = dir.path().join("r.toml");
    write_route(&p, &route).unwrap();
    assert_eq!(read_route(&p).unwrap(), route);
    let adv = Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, 10.0 / 3.0, 100.0],
        vec![0.0, 2.0_f64.sqrt(), 13.4],
    )
    .unwrap();
    let pa = dir.path().join("a.csv");
    write_advisory(&pa, &adv).unwrap();
    assert_eq!(read_advisory(&pa).unwrap(), adv);
}

#[test]
fn failed_write_leaves_old_file_and_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("keep.csv");
    std::fs::write(&p, "old").unwrap();
    let r = dataset::atomic::write_atomic(&p, |f| {
        use std::io::Write;
        f.write_all(b"half a fi").unwrap();
        Err(DatasetError::Empty { file: p.clone() })
    });
    assert!(r.is_err());
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // A write into a missing folder fails cleanly and creates nothing.
    let missing = dir.path().join("no/such/dir/t.parquet");
    assert!(matches!(
        write_runs(&missing, &runs()),
        Err(DatasetError::Io { .. })
    ));
    assert!(!missing.exists());
    assert_eq!(
        TraceFormat::from_path(Path::new("a.PQ")).unwrap(),
        TraceFormat::Parquet
    );
}

#[test]
fn duplicated_column_is_refused_in_csv() {
    let (_dir, p, r) = read_edited(|l| {
        l[0].push_str(",v_mps");
        for line in l.iter_mut().skip(1) {
            line.push_str(",99");
        }
    });
    let e = r.unwrap_err();
    assert!(
        matches!(&e, DatasetError::DuplicateColumn { column, count: 2, .. } if column == "v_mps"),
        "{e:?}"
    );
    assert!(e.to_string().contains(&p.display().to_string()));
}

#[test]
fn quoted_header_names_and_a_bom_read_as_plain_names() {
    let (_dir, _, plain) = read_edited(|_| {});
    let (_dir2, _, quoted) = read_edited(|l| {
        let names: Vec<String> = l[0].split(',').map(|n| format!("\"{n}\"")).collect();
        l[0] = format!("\u{feff}{}", names.join(","));
    });
    assert_eq!(quoted.unwrap(), plain.unwrap());
}
