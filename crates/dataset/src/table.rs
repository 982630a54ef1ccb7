//! Plain result tables (calibrated parameters, forecasts) written as CSV or Parquet by
//! extension, atomically, with the same column names and types in both.

use std::path::Path;

use polars::prelude::*;

use crate::DatasetError;
use crate::atomic::write_atomic;
use crate::trace_file::TraceFormat;

/// One column of a result table.
#[derive(Debug, Clone, PartialEq)]
pub enum TableColumn {
    /// Text.
    Text(Vec<String>),
    /// Floating point.
    Float(Vec<f64>),
    /// Integers.
    Int(Vec<i64>),
}

impl TableColumn {
    fn len(&self) -> usize {
        match self {
            Self::Text(v) => v.len(),
            Self::Float(v) => v.len(),
            Self::Int(v) => v.len(),
        }
    }
}

/// Writes named columns of equal length to `path` (`.csv` or `.parquet`), atomically.
pub fn write_table(
    path: impl AsRef<Path>,
    columns: &[(&str, TableColumn)],
) -> Result<(), DatasetError> {
    let path = path.as_ref();
    let format = TraceFormat::from_path(path)?;
    let polars_err = |source| DatasetError::Polars {
        file: path.to_path_buf(),
        source,
    };
    let mut df = table_frame(path, columns)?;
    write_atomic(path, |f| {
        match format {
            TraceFormat::Csv => CsvWriter::new(f).include_header(true).finish(&mut df),
            TraceFormat::Parquet => ParquetWriter::new(f)
                .with_compression(ParquetCompression::Zstd(None))
                .finish(&mut df)
                .map(|_| ()),
        }
        .map_err(polars_err)
    })
}

/// The columns as a polars frame; columns of different lengths are an error naming them.
pub(crate) fn table_frame(
    path: &Path,
    columns: &[(&str, TableColumn)],
) -> Result<DataFrame, DatasetError> {
    let polars_err = |source| DatasetError::Polars {
        file: path.to_path_buf(),
        source,
    };
    if let Some((name, c)) = columns.iter().find(|(_, c)| c.len() != columns[0].1.len()) {
        return Err(DatasetError::Parse {
            file: path.to_path_buf(),
            message: format!(
                "column {name} has {} rows, column {} has {}",
                c.len(),
                columns[0].0,
                columns[0].1.len()
            ),
        });
    }
    let cols = columns
        .iter()
        .map(|(name, c)| match c {
            TableColumn::Text(v) => Column::new((*name).into(), v),
            TableColumn::Float(v) => Column::new((*name).into(), v),
            TableColumn::Int(v) => Column::new((*name).into(), v),
        })
        .collect();
    DataFrame::new_infer_height(cols).map_err(polars_err)
}

/// Writes the rows of the tables `parts` in that order to `out`, atomically: all of one format
/// (by extension, `out`'s too) and with the same header. A CSV part is copied byte for byte
/// after its header line; Parquet parts are read, stacked and written as [`write_table`] writes
/// a table, so parts of a table cut by rows merge into the bytes of the uncut table.
pub fn merge_tables(parts: &[impl AsRef<Path>], out: impl AsRef<Path>) -> Result<(), DatasetError> {
    let out = out.as_ref();
    let format = TraceFormat::from_path(out)?;
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| DatasetError::Io { file: p, source }
    };
    let mismatch = |p: &Path, message: String| DatasetError::Parse {
        file: p.to_path_buf(),
        message,
    };
    for p in parts {
        if TraceFormat::from_path(p.as_ref())? != format {
            return Err(mismatch(
                p.as_ref(),
                format!("a part must have the format of {}", out.display()),
            ));
        }
    }
    match format {
        TraceFormat::Csv => {
            let mut bytes = Vec::new();
            let mut header: Option<Vec<u8>> = None;
            for p in parts {
                let p = p.as_ref();
                let text = std::fs::read(p).map_err(io(p))?;
                let cut = text
                    .iter()
                    .position(|&b| b == b'\n')
                    .map_or(text.len(), |i| i + 1);
                let (head, rows) = text.split_at(cut);
                match &header {
                    None => {
                        bytes.extend_from_slice(head);
                        header = Some(head.to_vec());
                    }
                    Some(h) if h.as_slice() != head => {
                        return Err(mismatch(
                            p,
                            "its header differs from the first part's".into(),
                        ));
                    }
                    Some(_) => {}
                }
                bytes.extend_from_slice(rows);
            }
            crate::atomic::write_bytes_atomic(out, &bytes)
        }
        TraceFormat::Parquet => {
            let mut all: Option<DataFrame> = None;
            for p in parts {
                let p = p.as_ref();
                let pe = |source| DatasetError::Polars {
                    file: p.to_path_buf(),
                    source,
                };
                let f = std::fs::File::open(p).map_err(io(p))?;
                let df = ParquetReader::new(f).finish().map_err(pe)?;
                match &mut all {
                    None => all = Some(df),
                    Some(a) => {
                        if a.schema() != df.schema() {
                            return Err(mismatch(
                                p,
                                "its columns differ from the first part's".into(),
                            ));
                        }
                        a.vstack_mut(&df).map_err(pe)?;
                    }
                }
            }
            let mut df = all.unwrap_or_default();
            df.rechunk_mut();
            write_atomic(out, |f| {
                ParquetWriter::new(f)
                    .with_compression(ParquetCompression::Zstd(None))
                    .finish(&mut df)
                    .map(|_| ())
                    .map_err(|source| DatasetError::Polars {
                        file: out.to_path_buf(),
                        source,
                    })
            })
        }
    }
}
