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

/// The type a column of [`read_table_columns`] is read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// Text, each cell required.
    Text,
    /// A finite number, each cell required (integers are read as numbers).
    Float,
}

/// Reads the columns `wanted` of a result table (`.csv` or `.parquet`, as [`write_table`] writes
/// them), in that order; other columns are ignored.
///
/// Refuses, naming the file (and the row and column of a bad cell, with the row's value of the
/// first text column as its run): a missing column ([`DatasetError::MissingColumn`]), a wanted
/// column that appears twice ([`DatasetError::DuplicateColumn`]), an empty cell
/// ([`DatasetError::MissingValue`]), and a cell of a number column that is not a finite number
/// ([`DatasetError::BadValue`]). The table is read whole: it has a row per run, not per sample.
pub fn read_table_columns(
    path: impl AsRef<Path>,
    wanted: &[(&'static str, ColumnKind)],
) -> Result<Vec<TableColumn>, DatasetError> {
    let path = path.as_ref();
    let pe = |source| DatasetError::Polars {
        file: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let df = match TraceFormat::from_path(path)? {
        // Every cell as text, so a bad one can be named by row; the header is read first,
        // since the CSV reader renames a repeated name instead of refusing it.
        TraceFormat::Csv => {
            let header = crate::trace_file::csv_header(path, &file)?;
            crate::trace_file::unique_names(path, header.iter().map(String::as_str))?;
            let file = std::fs::File::open(path).map_err(|source| DatasetError::Io {
                file: path.to_path_buf(),
                source,
            })?;
            CsvReadOptions::default()
                .with_has_header(true)
                .with_infer_schema_length(Some(0))
                .into_reader_with_file_handle(file)
                .finish()
                .map_err(pe)?
        }
        TraceFormat::Parquet => ParquetReader::new(file).finish().map_err(pe)?,
    };
    let mut cells: Vec<Vec<Option<String>>> = Vec::with_capacity(wanted.len());
    for (name, _) in wanted {
        let count = df
            .get_column_names()
            .iter()
            .filter(|c| c.as_str().trim_start_matches('\u{feff}') == *name)
            .count();
        if count > 1 {
            return Err(DatasetError::DuplicateColumn {
                file: path.to_path_buf(),
                column: (*name).to_owned(),
                count,
            });
        }
        let Some(c) = df
            .columns()
            .iter()
            .find(|c| c.name().as_str().trim_start_matches('\u{feff}') == *name)
        else {
            return Err(DatasetError::MissingColumn {
                file: path.to_path_buf(),
                column: name,
                hint: "",
            });
        };
        let text = c.cast(&DataType::String).map_err(pe)?;
        let s = text.str().map_err(pe)?;
        cells.push(
            s.iter()
                .map(|v| {
                    v.map(str::trim)
                        .filter(|v| !v.is_empty())
                        .map(str::to_owned)
                })
                .collect(),
        );
    }
    let run_col = wanted.iter().position(|(_, k)| *k == ColumnKind::Text);
    let run_of = |row: usize| -> String {
        run_col
            .and_then(|c| cells[c][row].clone())
            .unwrap_or_default()
    };
    let mut out = Vec::with_capacity(wanted.len());
    for (c, (name, kind)) in wanted.iter().enumerate() {
        let mut text = Vec::new();
        let mut nums = Vec::new();
        for (row, cell) in cells[c].iter().enumerate() {
            let Some(v) = cell else {
                return Err(DatasetError::MissingValue {
                    file: path.to_path_buf(),
                    run: run_of(row),
                    row: row + 1,
                    column: name,
                });
            };
            match kind {
                ColumnKind::Text => text.push(v.clone()),
                ColumnKind::Float => match v.parse::<f64>() {
                    Ok(x) if x.is_finite() => nums.push(x),
                    _ => {
                        return Err(DatasetError::BadValue {
                            file: path.to_path_buf(),
                            run: run_of(row),
                            row: row + 1,
                            column: name,
                            value: v.clone(),
                            expected: "a finite number",
                        });
                    }
                },
            }
        }
        out.push(match kind {
            ColumnKind::Text => TableColumn::Text(text),
            ColumnKind::Float => TableColumn::Float(nums),
        });
    }
    Ok(out)
}
