//! Files written batch by batch, so an output that grows with the input (a trace file of many
//! runs, a table of forecasts) is never held whole: [`TraceWriter`] for runs, [`TableWriter`]
//! for result tables. Both are atomic as a whole: the target appears at `finish`, complete.

use std::fs::File;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use traces::Run;

use crate::DatasetError;
use crate::atomic::AtomicFile;
use crate::table::{TableColumn, table_frame};
use crate::trace_file::{TraceFormat, runs_to_frame};

/// The polars writer of a file being written in batches, made at the first batch (its schema).
enum Inner {
    Csv(polars::io::csv::write::BatchedWriter<File>),
    Parquet(Box<polars::io::parquet::write::BatchedWriter<File>>),
}

/// A CSV or Parquet file written a frame at a time, atomically.
struct FrameWriter {
    path: PathBuf,
    format: TraceFormat,
    atomic: AtomicFile,
    file: Option<File>,
    inner: Option<Inner>,
    schema: Option<Schema>,
}

impl FrameWriter {
    fn create(path: &Path) -> Result<Self, DatasetError> {
        let format = TraceFormat::from_path(path)?;
        let (atomic, file) = AtomicFile::create(path)?;
        Ok(Self {
            path: path.to_path_buf(),
            format,
            atomic,
            file: Some(file),
            inner: None,
            schema: None,
        })
    }

    fn polars(&self) -> impl Fn(PolarsError) -> DatasetError + '_ {
        move |source| DatasetError::Polars {
            file: self.path.clone(),
            source,
        }
    }

    fn write(&mut self, df: &mut DataFrame) -> Result<(), DatasetError> {
        if df.height() == 0 {
            return Ok(());
        }
        df.rechunk_mut();
        if self.inner.is_none() {
            let schema = df.schema().as_ref().clone();
            let file = self.file.take().ok_or_else(|| DatasetError::Parse {
                file: self.path.clone(),
                message: "writer already finished".to_owned(),
            })?;
            let inner = match self.format {
                TraceFormat::Csv => Inner::Csv(
                    CsvWriter::new(file)
                        .include_header(true)
                        .batched(&schema)
                        .map_err(self.polars())?,
                ),
                TraceFormat::Parquet => Inner::Parquet(Box::new(
                    ParquetWriter::new(file)
                        .with_compression(ParquetCompression::Zstd(None))
                        .batched(&schema)
                        .map_err(self.polars())?,
                )),
            };
            self.inner = Some(inner);
            self.schema = Some(schema);
        } else if self.schema.as_ref() != Some(df.schema().as_ref()) {
            return Err(DatasetError::Parse {
                file: self.path.clone(),
                message: "a batch's columns differ from the first batch's".to_owned(),
            });
        }
        let r = match self.inner.as_mut() {
            Some(Inner::Csv(w)) => w.write_batch(df),
            Some(Inner::Parquet(w)) => w.write_batch(df),
            None => Ok(()),
        };
        r.map_err(self.polars())
    }

    /// Ends the file (a file with no batch gets `empty`'s columns) and renames it into place.
    fn finish(
        mut self,
        empty: impl FnOnce() -> PolarsResult<DataFrame>,
    ) -> Result<(), DatasetError> {
        if self.inner.is_none() {
            let mut df = empty().map_err(self.polars())?;
            let file = self.file.take();
            let r = match (self.format, file) {
                (TraceFormat::Csv, Some(f)) => {
                    CsvWriter::new(f).include_header(true).finish(&mut df)
                }
                (TraceFormat::Parquet, Some(f)) => ParquetWriter::new(f)
                    .with_compression(ParquetCompression::Zstd(None))
                    .finish(&mut df)
                    .map(|_| ()),
                (_, None) => Ok(()),
            };
            r.map_err(self.polars())?;
        } else {
            let r = match self.inner.as_mut() {
                Some(Inner::Csv(w)) => w.finish(),
                Some(Inner::Parquet(w)) => w.finish().map(|_| ()),
                None => Ok(()),
            };
            r.map_err(self.polars())?;
        }
        // Closes the file before the rename.
        self.inner = None;
        self.file = None;
        self.atomic.commit()
    }
}

/// A trace file written run by run (format by extension), atomically; runs are buffered until
/// a row group's worth ([`TraceWriter::with_group_rows`]) and written as one batch.
pub struct TraceWriter {
    out: FrameWriter,
    pending: Vec<Run>,
    pending_rows: usize,
    group_rows: usize,
}

impl std::fmt::Debug for TraceWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TraceWriter")
            .field("path", &self.out.path)
            .field("pending_rows", &self.pending_rows)
            .finish_non_exhaustive()
    }
}

impl TraceWriter {
    /// Starts a trace file; nothing appears under `path` until [`TraceWriter::finish`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        Ok(Self {
            out: FrameWriter::create(path.as_ref())?,
            pending: Vec::new(),
            pending_rows: 0,
            group_rows: crate::trace_file::BATCH_ROWS,
        })
    }

    /// Writes a batch once this many rows are buffered (at least 1): in Parquet, a row group
    /// each (a run may span two).
    pub fn with_group_rows(mut self, rows: usize) -> Self {
        self.group_rows = rows.max(1);
        self
    }

    /// Appends a run.
    pub fn push(&mut self, run: Run) -> Result<(), DatasetError> {
        self.pending_rows += run.len();
        self.pending.push(run);
        if self.pending_rows >= self.group_rows {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), DatasetError> {
        let runs = std::mem::take(&mut self.pending);
        self.pending_rows = 0;
        let df = runs_to_frame(&runs).map_err(self.out.polars())?;
        // Row groups of exactly `group_rows` rows, whatever the runs' lengths.
        let mut offset = 0;
        while offset < df.height() {
            let len = self.group_rows.min(df.height() - offset);
            let mut part = df.slice(offset as i64, len);
            self.out.write(&mut part)?;
            offset += len;
        }
        Ok(())
    }

    /// Writes what is buffered and renames the file into place.
    pub fn finish(mut self) -> Result<(), DatasetError> {
        self.flush()?;
        self.out.finish(|| runs_to_frame(&[]))
    }
}

/// A result table written in batches of rows with the same columns (format by extension),
/// atomically.
pub struct TableWriter {
    out: FrameWriter,
    names: Vec<String>,
}

impl std::fmt::Debug for TableWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableWriter")
            .field("path", &self.out.path)
            .field("names", &self.names)
            .finish_non_exhaustive()
    }
}

impl TableWriter {
    /// Starts a table; nothing appears under `path` until [`TableWriter::finish`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        Ok(Self {
            out: FrameWriter::create(path.as_ref())?,
            names: Vec::new(),
        })
    }

    /// Appends rows: the same names and types in every batch.
    pub fn push(&mut self, columns: &[(&str, TableColumn)]) -> Result<(), DatasetError> {
        if self.names.is_empty() {
            self.names = columns.iter().map(|(n, _)| (*n).to_owned()).collect();
        }
        let mut df = table_frame(&self.out.path, columns)?;
        self.out.write(&mut df)
    }

    /// Renames the table into place (a table with no rows has no columns either).
    pub fn finish(self) -> Result<(), DatasetError> {
        self.out.finish(|| Ok(DataFrame::empty()))
    }
}
