//! The streaming reader: runs read batch by batch are the runs read whole, whatever the batch
//! size and wherever the Parquet row groups cut a run; a bad file gives the same error either
//! way; the reader holds at most one run and one batch; and the batch writers and the table
//! merge write the bytes the whole-file writers do; a written table reads back by column.

use std::path::Path;

use dataset::{
    DatasetError, ReadOptions, RunStream, TableColumn, TraceWriter, check_runs, merge_tables,
    read_runs, write_runs, write_table,
};
use proptest::prelude::*;
use traces::{Channels, Phase, Run, RunRules};

/// Short runs are allowed so that many runs and many batches fit in a small file.
fn opts() -> ReadOptions<'static> {
    ReadOptions {
        route: None,
        rules: RunRules::DEFAULT.without_min_duration(),
    }
}

/// A run at 10 Hz with a light that disappears half way (nulls in `d_tl_m`).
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
            c.d_tl_m.push(Some(500.0 - t * 10.0));
            c.tl_phase
                .push(if i % 7 < 4 { Phase::Green } else { Phase::Red });
        } else {
            c.d_tl_m.push(None);
            c.tl_phase.push(Phase::None);
        }
        c.err_mps.push(v - v_ref);
    }
    Run::new(id, driver, c, &opts().rules).unwrap()
}

fn runs_of(lengths: &[usize]) -> Vec<Run> {
    lengths
        .iter()
        .enumerate()
        .map(|(i, &n)| run(&format!("r{i}"), &format!("d{}", i / 2), n, i as f64))
        .collect()
}

/// The runs written through the batch writer with row groups of `group` rows.
fn write_grouped(path: &Path, runs: &[Run], group: usize) {
    let mut w = TraceWriter::create(path).unwrap().with_group_rows(group);
    for r in runs {
        w.push(r.clone()).unwrap();
    }
    w.finish().unwrap();
}

/// Everything a stream yields, as text (runs and errors alike), and its peak buffer.
fn streamed(path: &Path, batch: usize) -> (Vec<String>, usize) {
    let mut s = RunStream::with_batch_rows(path, &opts(), batch).unwrap();
    let mut out = Vec::new();
    for c in s.by_ref() {
        out.push(match c {
            Ok(c) => format!("{:?} {:?} {:?}", c.run_id, c.rows, c.result),
            Err(e) => format!("error: {e}"),
        });
    }
    (out, s.peak_buffered_rows())
}

fn whole(path: &Path) -> Vec<String> {
    match check_runs(path, &opts()) {
        Ok(checks) => checks
            .into_iter()
            .map(|c| format!("{:?} {:?} {:?}", c.run_id, c.rows, c.result))
            .collect(),
        Err(e) => vec![format!("error: {e}")],
    }
}

/// Sets one cell of a CSV file's data row `row` (from 1).
fn set_cell(path: &Path, row: usize, column: &str, value: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let k = lines[0].split(',').position(|c| c == column).unwrap();
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
    cells[k] = value.to_owned();
    lines[row] = cells.join(",");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Streamed in batches of any size, from row groups of any size (so that row groups and
    /// batches end inside runs), the runs are those read whole, bit for bit, and the reader
    /// never held more than the longest run and one batch.
    #[test]
    fn streamed_runs_are_the_runs_read_whole(
        lengths in prop::collection::vec(2usize..60, 1..6),
        group in 1usize..80,
        batch in 1usize..90,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let runs = runs_of(&lengths);
        let longest = lengths.iter().copied().max().unwrap_or(0);
        for name in ["t.parquet", "t.csv"] {
            let p = dir.path().join(name);
            write_grouped(&p, &runs, group);
            let read = read_runs(&p, &opts()).unwrap();
            prop_assert_eq!(format!("{read:?}"), format!("{runs:?}"));
            let (got, peak) = streamed(&p, batch);
            prop_assert_eq!(&got, &whole(&p));
            prop_assert!(peak <= longest + batch, "peak {} > {} + {}", peak, longest, batch);
        }
    }

    /// One bad cell anywhere (unreadable, empty, a phase code that does not exist, a driver
    /// that changes inside a run, a run split in two): the same runs before it and the same
    /// error, whatever the batch size.
    #[test]
    fn a_bad_file_gives_the_same_error_streamed(
        lengths in prop::collection::vec(2usize..40, 2..5),
        row_pick in 0usize..1000,
        kind in 0usize..5,
        batch in 1usize..50,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.csv");
        write_runs(&p, &runs_of(&lengths)).unwrap();
        let rows: usize = lengths.iter().sum();
        let row = 1 + row_pick % rows;
        match kind {
            0 => set_cell(&p, row, "v_mps", "fast"),
            1 => set_cell(&p, row, "t_s", ""),
            2 => set_cell(&p, row, "tl_phase", "7"),
            3 => set_cell(&p, row, "driver_id", "someone-else"),
            _ => set_cell(&p, row, "run_id", "r0"),
        }
        // The whole file as one batch, and the whole-file reader's error.
        let (expected, _) = streamed(&p, usize::MAX);
        let (got, _) = streamed(&p, batch);
        prop_assert_eq!(&got, &expected);
        let whole = whole(&p);
        prop_assert_eq!(got.last(), whole.last());
    }
}

/// A Parquet file written in row groups of 7 rows has them, and runs that span them.
#[test]
fn the_batch_writer_cuts_row_groups_inside_runs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.parquet");
    let runs = runs_of(&[20, 9, 30]);
    write_grouped(&p, &runs, 7);
    let f = std::fs::File::open(&p).unwrap();
    use polars::prelude::SerReader as _;
    let mut r = polars::prelude::ParquetReader::new(f);
    let groups: Vec<usize> = r
        .get_metadata()
        .unwrap()
        .row_groups
        .iter()
        .map(|g| g.num_rows())
        .collect();
    assert_eq!(groups, vec![7, 7, 6, 7, 2, 7, 7, 7, 7, 2]);
    assert_eq!(
        format!("{:?}", read_runs(&p, &opts()).unwrap()),
        format!("{runs:?}")
    );
}

/// The batch writer's CSV is the whole-file writer's, byte for byte.
#[test]
fn the_batch_writer_writes_the_csv_of_the_whole_file_writer() {
    let dir = tempfile::tempdir().unwrap();
    let runs = runs_of(&[20, 9, 30]);
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    write_runs(&a, &runs).unwrap();
    write_grouped(&b, &runs, 11);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

/// A table cut by rows into parts merges into the bytes of the uncut table, in CSV and in
/// Parquet; parts of different columns are refused.
#[test]
fn merged_parts_are_the_uncut_table() {
    let dir = tempfile::tempdir().unwrap();
    let rows = |lo: usize, hi: usize| {
        vec![
            (
                "run_id",
                TableColumn::Text((lo..hi).map(|i| format!("r{i}")).collect()),
            ),
            (
                "x",
                TableColumn::Float((lo..hi).map(|i| i as f64 / 3.0).collect()),
            ),
            (
                "n",
                TableColumn::Int((lo..hi).map(|i| i as i64 * 7).collect()),
            ),
        ]
    };
    for ext in ["csv", "parquet"] {
        let whole = dir.path().join(format!("whole.{ext}"));
        write_table(&whole, &rows(0, 10)).unwrap();
        let cuts = [(0, 4), (4, 4), (4, 9), (9, 10)];
        let parts: Vec<_> = cuts
            .iter()
            .enumerate()
            .map(|(k, &(lo, hi))| {
                let p = dir.path().join(format!("part{k}.{ext}"));
                write_table(&p, &rows(lo, hi)).unwrap();
                p
            })
            .collect();
        let merged = dir.path().join(format!("merged.{ext}"));
        merge_tables(&parts, &merged).unwrap();
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&merged).unwrap(),
            "{ext}"
        );
        let other = dir.path().join(format!("other.{ext}"));
        write_table(&other, &rows(0, 2)[..2]).unwrap();
        let e = merge_tables(&[parts[0].clone(), other], &merged).unwrap_err();
        assert!(e.to_string().contains("differ"), "{e}");
    }
}

/// `study stats` run by run: the builder fed from a stream gives the figures of the runs
/// read whole.
#[test]
fn realism_built_run_by_run_is_realism_of_the_runs() {
    use dataset::study::stats::{CruiseRules, RealismBuilder, realism};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.parquet");
    write_grouped(&p, &runs_of(&[700, 90, 650, 800]), 128);
    let mut b = RealismBuilder::new(&CruiseRules::default());
    for c in RunStream::with_batch_rows(&p, &opts(), 100).unwrap() {
        b.push(&c.unwrap().result.unwrap());
    }
    let whole = realism(&read_runs(&p, &opts()).unwrap());
    assert_eq!(whole.runs.len(), 4);
    assert_eq!(b.finish(), whole);
}

#[test]
fn a_written_table_reads_back_by_column_in_both_formats() {
    let dir = tempfile::tempdir().unwrap();
    let columns = [
        (
            "run_id",
            TableColumn::Text(vec!["r1".into(), "r2".into(), "r3".into()]),
        ),
        ("x", TableColumn::Float(vec![0.5, -1.25, 1e-300])),
        ("n", TableColumn::Int(vec![3, -4, 5])),
        (
            "unused",
            TableColumn::Text(vec!["".into(), "b".into(), "c".into()]),
        ),
    ];
    for ext in ["csv", "parquet"] {
        let p = dir.path().join(format!("t.{ext}"));
        dataset::write_table(&p, &columns).unwrap();
        let got = dataset::read_table_columns(
            &p,
            &[
                ("n", dataset::ColumnKind::Float),
                ("run_id", dataset::ColumnKind::Text),
                ("x", dataset::ColumnKind::Float),
            ],
        )
        .unwrap();
        assert_eq!(
            got,
            vec![
                TableColumn::Float(vec![3.0, -4.0, 5.0]),
                TableColumn::Text(vec!["r1".into(), "r2".into(), "r3".into()]),
                TableColumn::Float(vec![0.5, -1.25, 1e-300]),
            ],
            "{ext}"
        );
        // The ignored column's empty cell is never looked at; a wanted one is refused.
        let e = dataset::read_table_columns(
            &p,
            &[
                ("run_id", dataset::ColumnKind::Text),
                ("unused", dataset::ColumnKind::Text),
            ],
        )
        .unwrap_err();
        assert!(
            matches!(e, DatasetError::MissingValue { row: 1, column: "unused", ref run, .. } if run == "r1"),
            "{ext}: {e}"
        );
        let e = dataset::read_table_columns(&p, &[("y", dataset::ColumnKind::Float)]).unwrap_err();
        assert!(
            matches!(e, DatasetError::MissingColumn { column: "y", .. }),
            "{ext}: {e}"
        );
    }
}
