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
    let mut df = DataFrame::new_infer_height(cols).map_err(polars_err)?;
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
