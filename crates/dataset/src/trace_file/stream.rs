//! Splitting batches of rows into runs: each cell checked and located (file, run, row,
//! column), the route's channels filled in where the file leaves them out, and [`RunStream`],
//! the reader that yields one validated run at a time.

use std::path::Path;

use traces::derive::{acceleration_from_speed, position_from_speed, route_channels};
use traces::{Channels, Phase, Run, columns as col};

use super::source::{BATCH_ROWS, Cells, Source, Table, expected_type, known_name};
use super::{ReadOptions, RunCheck};
use crate::DatasetError;

/// Per-row context for error messages.
struct Ctx<'a> {
    file: &'a Path,
    /// The run the rows belong to.
    run: &'a str,
    /// File row (from 0) of the first row.
    row0: usize,
}

impl Ctx<'_> {
    fn run(&self, _i: usize) -> String {
        self.run.to_owned()
    }

    /// A row's number in the file (from 1, header excluded).
    fn row(&self, i: usize) -> usize {
        self.row0 + i + 1
    }

    /// Ids (the driver's): text, or integers written in decimal.
    fn ids(&self, cells: Cells, column: &'static str) -> Result<Vec<String>, DatasetError> {
        let v: Vec<Option<String>> = match cells {
            Cells::Text(v) => v,
            Cells::Int(v) => v.into_iter().map(|x| x.map(|x| x.to_string())).collect(),
            Cells::Float(_) => return Err(self.wrong_type(column, "f64")),
        };
        v.into_iter()
            .enumerate()
            .map(|(i, s)| s.ok_or_else(|| self.missing(i, column)))
            .collect()
    }

    fn missing(&self, i: usize, column: &'static str) -> DatasetError {
        DatasetError::MissingValue {
            file: self.file.to_path_buf(),
            run: self.run(i),
            row: self.row(i),
            column,
        }
    }

    fn bad(&self, i: usize, column: &'static str, value: String) -> DatasetError {
        self.bad_as(i, column, value, expected_type(column))
    }

    fn bad_as(
        &self,
        i: usize,
        column: &'static str,
        value: String,
        expected: &'static str,
    ) -> DatasetError {
        DatasetError::BadValue {
            file: self.file.to_path_buf(),
            run: self.run(i),
            row: self.row(i),
            column,
            value,
            expected,
        }
    }

    fn wrong_type(&self, column: &'static str, found: &str) -> DatasetError {
        wrong_type(self.file, column, found)
    }

    /// Floats with empty cells kept as `None`.
    fn floats_opt(
        &self,
        cells: Cells,
        column: &'static str,
    ) -> Result<Vec<Option<f64>>, DatasetError> {
        match cells {
            Cells::Float(v) => Ok(v),
            // Integers are exact as floats up to 2^53; a larger one would be read rounded.
            Cells::Int(v) => v
                .into_iter()
                .enumerate()
                .map(|(i, x)| match x {
                    Some(x) if x.unsigned_abs() > 1 << 53 => Err(self.bad_as(
                        i,
                        column,
                        x.to_string(),
                        "float (an integer beyond ±2^53 has no exact float)",
                    )),
                    x => Ok(x.map(|x| x as f64)),
                })
                .collect(),
            Cells::Text(v) => v
                .into_iter()
                .enumerate()
                .map(|(i, s)| match s {
                    None => Ok(None),
                    Some(s) => parse_float(&s)
                        .map(Some)
                        .ok_or_else(|| self.bad(i, column, s)),
                })
                .collect(),
        }
    }

    fn floats(&self, cells: Cells, column: &'static str) -> Result<Vec<f64>, DatasetError> {
        self.floats_opt(cells, column)?
            .into_iter()
            .enumerate()
            .map(|(i, v)| v.ok_or_else(|| self.missing(i, column)))
            .collect()
    }

    fn phases(&self, cells: Cells) -> Result<Vec<i64>, DatasetError> {
        let column = col::TL_PHASE;
        let ints: Vec<Option<i64>> = match cells {
            Cells::Int(v) => v
                .into_iter()
                .enumerate()
                .map(|(i, x)| {
                    x.map(|x| i64::try_from(x).map_err(|_| self.bad(i, column, x.to_string())))
                        .transpose()
                })
                .collect::<Result<_, _>>()?,
            Cells::Float(_) => return Err(self.wrong_type(column, "f64")),
            Cells::Text(v) => v
                .into_iter()
                .enumerate()
                .map(|(i, s)| match s {
                    None => Ok(None),
                    Some(s) => s
                        .parse::<i64>()
                        .map(Some)
                        .map_err(|_| self.bad(i, column, s)),
                })
                .collect::<Result<_, _>>()?,
        };
        ints.into_iter()
            .enumerate()
            .map(|(i, v)| v.ok_or_else(|| self.missing(i, column)))
            .collect()
    }
}

/// Parses a float the way the trace format allows: Rust's syntax, which includes `NaN` and
/// `inf` so that they reach validation and are reported as not finite rather than unreadable.
fn parse_float(s: &str) -> Option<f64> {
    s.parse::<f64>().ok()
}

/// Which of the optional columns a file has, judged once from its names.
#[derive(Debug, Clone, Copy)]
struct Layout {
    driver: bool,
    x: bool,
    a: bool,
    v_limit: bool,
    err: bool,
    /// `d_tl_m` and `tl_phase` (they go together).
    light: bool,
}

impl Layout {
    /// The columns a file must have, in the order the whole-file reader always checked them.
    fn check(path: &Path, table: &Table, opts: &ReadOptions<'_>) -> Result<Self, DatasetError> {
        let has = |c: &str| table.columns.iter().any(|(n, _)| n == c);
        let missing = |column: &'static str, hint: &'static str| DatasetError::MissingColumn {
            file: path.to_path_buf(),
            column,
            hint,
        };
        for c in [col::RUN_ID, col::T, col::V, col::V_REF] {
            if !has(c) {
                return Err(missing(c, ""));
            }
        }
        const ROUTE_HINT: &str = " (give a route file to derive it)";
        if opts.route.is_none() {
            for c in [col::V_LIMIT, col::D_TL, col::TL_PHASE] {
                if !has(c) {
                    return Err(missing(c, ROUTE_HINT));
                }
            }
        }
        const PAIR_HINT: &str = " (d_tl_m and tl_phase go together)";
        match (has(col::D_TL), has(col::TL_PHASE)) {
            (true, false) => return Err(missing(col::TL_PHASE, PAIR_HINT)),
            (false, true) => return Err(missing(col::D_TL, PAIR_HINT)),
            _ => {}
        }
        Ok(Self {
            driver: has(col::DRIVER_ID),
            x: has(col::X),
            a: has(col::A),
            v_limit: has(col::V_LIMIT),
            err: has(col::ERR),
            light: has(col::D_TL),
        })
    }
}

/// The runs of a trace file, read and validated one at a time with bounded memory
/// (`docs/scale.md`): it holds the rows of the run being assembled and one batch of rows
/// ([`BATCH_ROWS`] unless [`RunStream::with_batch_rows`] says otherwise), and the id and first
/// row of every run seen, to refuse a run that comes back.
///
/// It yields exactly what [`check_runs`](super::check_runs) returns, in file order: an `Ok` [`RunCheck`] per run
/// (a run that breaks a rule of the trace model carries its error there), and a file-level
/// problem as one `Err`, after which it ends. The errors are found in row order: a bad cell is
/// reported after the runs before its own are yielded, and with the same message, row and
/// column as the whole-file reader gives, whatever the batch size.
pub struct RunStream<'a> {
    path: std::path::PathBuf,
    opts: ReadOptions<'a>,
    source: Source,
    layout: Layout,
    batch_rows: usize,
    /// Rows read and not yet yielded (the run id column apart, parsed as it arrives).
    buf: Table,
    ids: Vec<Option<String>>,
    /// File row (from 0) of `buf`'s first row.
    buf_row0: usize,
    /// Index in `buf` of the current run's first row, and how far its id was compared.
    pos: usize,
    scan: usize,
    eof: bool,
    finished: bool,
    seen: std::collections::HashMap<String, usize>,
    peak_rows: usize,
}

impl<'a> RunStream<'a> {
    /// Opens a trace file (format by extension) and reads its first batch: an unreadable or
    /// empty file, a repeated or missing column or a column of the wrong type is an `Err` here.
    pub fn open(path: impl AsRef<Path>, opts: &ReadOptions<'a>) -> Result<Self, DatasetError> {
        Self::open_with(path.as_ref(), opts, BATCH_ROWS)
    }

    /// As [`RunStream::open`], batches of at most `batch_rows` rows (at least 1).
    pub fn with_batch_rows(
        path: impl AsRef<Path>,
        opts: &ReadOptions<'a>,
        batch_rows: usize,
    ) -> Result<Self, DatasetError> {
        Self::open_with(path.as_ref(), opts, batch_rows.max(1))
    }

    fn open_with(
        path: &Path,
        opts: &ReadOptions<'a>,
        batch_rows: usize,
    ) -> Result<Self, DatasetError> {
        let mut source = Source::open(path)?;
        let first = source.next_batch(path, batch_rows)?;
        let Some(mut first) = first.filter(|t| t.rows > 0) else {
            return Err(DatasetError::Empty {
                file: path.to_path_buf(),
            });
        };
        let layout = Layout::check(path, &first, opts)?;
        let ids = batch_ids(path, &mut first)?;
        let mut s = Self {
            path: path.to_path_buf(),
            opts: *opts,
            source,
            layout,
            batch_rows,
            peak_rows: first.rows,
            buf: first,
            ids,
            buf_row0: 0,
            pos: 0,
            scan: 0,
            eof: false,
            finished: false,
            seen: std::collections::HashMap::new(),
        };
        s.scan = s.pos;
        Ok(s)
    }

    /// The most rows this stream has held at once so far: at most the longest run's rows plus
    /// one batch.
    pub fn peak_buffered_rows(&self) -> usize {
        self.peak_rows
    }

    /// Reads the next batch into the buffer, dropping the rows already yielded.
    fn pull(&mut self) -> Result<(), DatasetError> {
        let Some(mut batch) = self.source.next_batch(&self.path, self.batch_rows)? else {
            self.eof = true;
            return Ok(());
        };
        let ids = batch_ids(&self.path, &mut batch)?;
        let pos = self.pos;
        for (_, c) in &mut self.buf.columns {
            c.drain_front(pos);
        }
        self.ids.drain(..pos);
        self.buf.rows -= pos;
        self.buf_row0 += pos;
        self.scan -= pos;
        self.pos = 0;
        for (name, cells) in batch.columns {
            match self.buf.columns.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => c.append(cells),
                None => {
                    return Err(DatasetError::MissingColumn {
                        file: self.path.clone(),
                        column: known_name(&name).unwrap_or(col::RUN_ID),
                        hint: " (a batch of the file lacks it)",
                    });
                }
            }
        }
        self.buf.rows += batch.rows;
        self.ids.extend(ids);
        self.peak_rows = self.peak_rows.max(self.buf.rows);
        Ok(())
    }

    fn step(&mut self) -> Result<Option<RunCheck>, DatasetError> {
        loop {
            if self.pos == self.buf.rows {
                if self.eof {
                    return Ok(None);
                }
                self.pull()?;
                continue;
            }
            let missing_id = |s: &Self, i: usize| DatasetError::MissingValue {
                file: s.path.clone(),
                run: String::new(),
                row: s.buf_row0 + i + 1,
                column: col::RUN_ID,
            };
            let Some(first) = self.ids[self.pos].clone() else {
                return Err(missing_id(self, self.pos));
            };
            while self.scan < self.buf.rows {
                match &self.ids[self.scan] {
                    None => return Err(missing_id(self, self.scan)),
                    Some(id) if *id != first => break,
                    Some(_) => self.scan += 1,
                }
            }
            if self.scan == self.buf.rows && !self.eof {
                self.pull()?;
                continue;
            }
            let (lo, hi) = (self.pos, self.scan);
            let row0 = self.buf_row0 + lo;
            if let Some(&first_row) = self.seen.get(&first) {
                return Err(DatasetError::RunNotContiguous {
                    file: self.path.clone(),
                    run: first,
                    row: row0 + 1,
                    first_row: first_row + 1,
                });
            }
            self.seen.insert(first.clone(), row0);
            let block = Table {
                rows: hi - lo,
                columns: self
                    .buf
                    .columns
                    .iter()
                    .map(|(n, c)| (n.clone(), c.slice(lo, hi)))
                    .collect(),
            };
            self.pos = hi;
            return assemble_run(&self.path, block, row0, first, self.layout, &self.opts).map(Some);
        }
    }
}

impl std::fmt::Debug for RunStream<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunStream")
            .field("path", &self.path)
            .field("batch_rows", &self.batch_rows)
            .field("next_row", &(self.buf_row0 + self.pos))
            .field("buffered_rows", &(self.buf.rows - self.pos))
            .finish_non_exhaustive()
    }
}

impl Iterator for RunStream<'_> {
    type Item = Result<RunCheck, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        let r = self.step().transpose();
        if !matches!(r, Some(Ok(_))) {
            self.finished = true;
        }
        r
    }
}

/// Takes a batch's run ids out of it.
fn batch_ids(path: &Path, batch: &mut Table) -> Result<Vec<Option<String>>, DatasetError> {
    match batch.take(col::RUN_ID) {
        Some(Cells::Text(v)) => Ok(v),
        Some(Cells::Int(v)) => Ok(v.into_iter().map(|x| x.map(|x| x.to_string())).collect()),
        Some(Cells::Float(_)) => Err(wrong_type(path, col::RUN_ID, "f64")),
        None => Err(DatasetError::MissingColumn {
            file: path.to_path_buf(),
            column: col::RUN_ID,
            hint: "",
        }),
    }
}

fn wrong_type(path: &Path, column: &'static str, found: &str) -> DatasetError {
    DatasetError::WrongType {
        file: path.to_path_buf(),
        column,
        found: found.to_owned(),
        expected: expected_type(column),
        hint: "",
    }
}

/// Validates one run: `table` holds exactly its rows, the first being file row `row0` (from 0).
fn assemble_run(
    path: &Path,
    mut table: Table,
    row0: usize,
    run_id: String,
    layout: Layout,
    opts: &ReadOptions<'_>,
) -> Result<RunCheck, DatasetError> {
    let n = table.rows;
    let ctx = Ctx {
        file: path,
        run: &run_id,
        row0,
    };
    let missing = |column: &'static str| DatasetError::MissingColumn {
        file: path.to_path_buf(),
        column,
        hint: "",
    };
    let driver_ids = match table.take(col::DRIVER_ID) {
        Some(c) if layout.driver => ctx.ids(c, col::DRIVER_ID)?,
        _ => vec![run_id.clone(); n],
    };
    let mut required = |column: &'static str| -> Result<Vec<f64>, DatasetError> {
        ctx.floats(table.take(column).ok_or_else(|| missing(column))?, column)
    };
    let t = required(col::T)?;
    let v = required(col::V)?;
    let v_ref = required(col::V_REF)?;
    let mut optional =
        |column: &'static str, present: bool| -> Result<Option<Vec<f64>>, DatasetError> {
            match table.take(column) {
                Some(c) if present => ctx.floats(c, column).map(Some),
                _ => Ok(None),
            }
        };
    let x = optional(col::X, layout.x)?;
    let a = optional(col::A, layout.a)?;
    let v_limit = optional(col::V_LIMIT, layout.v_limit)?;
    let err = optional(col::ERR, layout.err)?;
    let (d_tl, phase) = if layout.light {
        let d = ctx.floats_opt(
            table.take(col::D_TL).ok_or_else(|| missing(col::D_TL))?,
            col::D_TL,
        )?;
        let p = ctx.phases(
            table
                .take(col::TL_PHASE)
                .ok_or_else(|| missing(col::TL_PHASE))?,
        )?;
        (Some(d), Some(p))
    } else {
        (None, None)
    };

    let driver = driver_ids[0].clone();
    if let Some(k) = driver_ids.iter().position(|d| *d != driver) {
        return Err(DatasetError::DriverChanges {
            file: path.to_path_buf(),
            run: run_id,
            row: row0 + k + 1,
            expected: driver,
            found: driver_ids[k].clone(),
        });
    }
    let mut phases = Vec::new();
    if let Some(p) = &phase {
        for (k, &code) in p.iter().enumerate() {
            match Phase::from_code(code) {
                Some(ph) => phases.push(ph),
                None => {
                    let e = traces::TraceError::BadPhase {
                        run: run_id.clone(),
                        row: row0 + k + 1,
                        code,
                    };
                    return Err(DatasetError::Invalid {
                        file: path.to_path_buf(),
                        source: e,
                    });
                }
            }
        }
    }
    let xs = x.unwrap_or_else(|| position_from_speed(&t, &v, 0.0));
    let accel = a.unwrap_or_else(|| acceleration_from_speed(&t, &v));
    let errs = err.unwrap_or_else(|| v.iter().zip(&v_ref).map(|(v, r)| v - r).collect());
    let derived = opts.route.map(|r| route_channels(r, &t, &xs));
    let (limits, d, ph) = match derived {
        Some((lim, dd, ph)) => (
            v_limit.unwrap_or(lim),
            d_tl.unwrap_or(dd),
            if phase.is_some() { phases } else { ph },
        ),
        None => (
            v_limit.unwrap_or_default(),
            d_tl.unwrap_or_default(),
            phases,
        ),
    };
    let channels = Channels {
        t_s: t,
        x_m: xs,
        v_mps: v,
        a_mps2: accel,
        v_ref_mps: v_ref,
        v_limit_mps: limits,
        d_tl_m: d,
        tl_phase: ph,
        err_mps: errs,
    };
    let beyond = opts
        .route
        .and_then(|r| beyond_route(path, &run_id, row0, &channels.x_m, r.length_m()));
    let result = match beyond {
        Some(e) => Err(e),
        None => Run::new(run_id.clone(), driver, channels, &opts.rules).map_err(|e| {
            DatasetError::Invalid {
                file: path.to_path_buf(),
                source: e.map_row(|r| row0 + r),
            }
        }),
    };
    Ok(RunCheck {
        run_id,
        rows: (row0 + 1, row0 + n),
        result,
    })
}

/// The error for a run that goes on past the route's end: any sample beyond `length_m` but the
/// last (the step that crosses the end, which every drive to the end has). `lo` is the run's
/// first row, from 0.
fn beyond_route(
    path: &Path,
    run: &str,
    lo: usize,
    x_m: &[f64],
    length_m: f64,
) -> Option<DatasetError> {
    let last = x_m.len().checked_sub(1)?;
    let k = x_m[..last].iter().position(|&x| x > length_m)?;
    Some(DatasetError::RunBeyondRoute {
        file: path.to_path_buf(),
        run: run.to_owned(),
        row: lo + k + 1,
        x_m: x_m[k],
        length_m,
    })
}
