//! Trace files: one row per sample, several runs per file, Parquet or CSV with the same columns
//! (`docs/trace-format.md`).
//!
//! Reading is strict: every cell is checked, and an error names the file, the run, the row
//! (from 1, header excluded) and the column. CSV is read as text and parsed here, not by type
//! inference, so a bad cell anywhere in the file is found and located. Parquet columns are
//! judged by their Arrow type from the file's schema before any is decoded, and only the known
//! columns are decoded; the accepted types and their conversions are listed in
//! `docs/trace-format.md` ("Accepted Arrow types").

use std::path::Path;

use polars::prelude::*;
use traces::{Channels, Route, Run, RunRules, columns as col};

use crate::DatasetError;
use crate::atomic::write_atomic;

mod source;
mod stream;

pub use source::BATCH_ROWS;
pub(crate) use source::{csv_header, unique_names};
pub use stream::RunStream;

/// File formats for traces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceFormat {
    /// Comma-separated text with a header row.
    Csv,
    /// Apache Parquet (zstd).
    Parquet,
}

impl TraceFormat {
    /// The format named by the file's extension (`.csv`, `.parquet` or `.pq`).
    pub fn from_path(path: &Path) -> Result<Self, DatasetError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => Ok(Self::Csv),
            Some("parquet" | "pq") => Ok(Self::Parquet),
            _ => Err(DatasetError::UnknownFormat {
                file: path.to_path_buf(),
            }),
        }
    }
}

/// How to read a trace file.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions<'a> {
    /// Route the runs were driven on: lets `v_limit_mps`, `d_tl_m` and `tl_phase` be derived
    /// when the file leaves them out.
    pub route: Option<&'a Route>,
    /// Validation rules for every run.
    pub rules: RunRules,
}

/// One run's outcome when a file is checked run by run.
#[derive(Debug)]
pub struct RunCheck {
    /// Run id.
    pub run_id: String,
    /// First and last row of the run in the file (from 1).
    pub rows: (usize, usize),
    /// The validated run, or why it is not valid.
    pub result: Result<Run, DatasetError>,
}

/// Reads every run of a trace file. A file-level problem anywhere (see [`check_runs`]) is the
/// error, before any run that breaks a rule of the trace model; of those, the first. Runs are
/// read one at a time ([`RunStream`]); only the result is held whole.
pub fn read_runs(path: impl AsRef<Path>, opts: &ReadOptions<'_>) -> Result<Vec<Run>, DatasetError> {
    let mut runs = Vec::new();
    let mut invalid = None;
    for check in RunStream::open(path, opts)? {
        match check?.result {
            Ok(run) => runs.push(run),
            Err(e) => {
                invalid.get_or_insert(e);
            }
        }
    }
    match invalid {
        Some(e) => Err(e),
        None => Ok(runs),
    }
}

/// Reads a trace file and validates each run separately. File-level problems (unreadable, no
/// rows, missing column, wrong type, bad cell) are an `Err`; a run that breaks a rule of the trace
/// model is reported in its own [`RunCheck`] so the other runs still load. This collects a
/// [`RunStream`]; iterate one to hold a run at a time.
pub fn check_runs(
    path: impl AsRef<Path>,
    opts: &ReadOptions<'_>,
) -> Result<Vec<RunCheck>, DatasetError> {
    RunStream::open(path, opts)?.collect()
}

/// Writes runs to a trace file, format by extension, atomically. Every column is written.
pub fn write_runs(path: impl AsRef<Path>, runs: &[Run]) -> Result<(), DatasetError> {
    let path = path.as_ref();
    let format = TraceFormat::from_path(path)?;
    let mut df = runs_to_frame(runs).map_err(|source| DatasetError::Polars {
        file: path.to_path_buf(),
        source,
    })?;
    write_atomic(path, |f| {
        let r = match format {
            TraceFormat::Csv => CsvWriter::new(f).include_header(true).finish(&mut df),
            TraceFormat::Parquet => ParquetWriter::new(f)
                .with_compression(ParquetCompression::Zstd(None))
                .finish(&mut df)
                .map(|_| ()),
        };
        r.map_err(|source| DatasetError::Polars {
            file: path.to_path_buf(),
            source,
        })
    })
}

/// The runs as a polars frame with the trace format's columns.
pub(crate) fn runs_to_frame(runs: &[Run]) -> PolarsResult<DataFrame> {
    let n: usize = runs.iter().map(Run::len).sum();
    let mut run_id = Vec::with_capacity(n);
    let mut driver_id = Vec::with_capacity(n);
    let mut ch = Channels::with_capacity(n);
    for r in runs {
        let c = r.channels();
        run_id.extend(std::iter::repeat_n(r.run_id(), r.len()));
        driver_id.extend(std::iter::repeat_n(r.driver_id(), r.len()));
        ch.t_s.extend_from_slice(&c.t_s);
        ch.x_m.extend_from_slice(&c.x_m);
        ch.v_mps.extend_from_slice(&c.v_mps);
        ch.a_mps2.extend_from_slice(&c.a_mps2);
        ch.v_ref_mps.extend_from_slice(&c.v_ref_mps);
        ch.v_limit_mps.extend_from_slice(&c.v_limit_mps);
        ch.d_tl_m.extend_from_slice(&c.d_tl_m);
        ch.tl_phase.extend_from_slice(&c.tl_phase);
        ch.err_mps.extend_from_slice(&c.err_mps);
    }
    let phase: Vec<i32> = ch.tl_phase.iter().map(|p| i32::from(p.code())).collect();
    DataFrame::new_infer_height(vec![
        Column::new(col::RUN_ID.into(), run_id),
        Column::new(col::DRIVER_ID.into(), driver_id),
        Column::new(col::T.into(), ch.t_s),
        Column::new(col::X.into(), ch.x_m),
        Column::new(col::V.into(), ch.v_mps),
        Column::new(col::A.into(), ch.a_mps2),
        Column::new(col::V_REF.into(), ch.v_ref_mps),
        Column::new(col::V_LIMIT.into(), ch.v_limit_mps),
        Column::new(col::D_TL.into(), ch.d_tl_m),
        Column::new(col::TL_PHASE.into(), phase),
        Column::new(col::ERR.into(), ch.err_mps),
    ])
}
