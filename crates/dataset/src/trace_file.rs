//! Trace files: one row per sample, several runs per file, Parquet or CSV with the same columns
//! (`docs/trace-format.md`).
//!
//! Reading is strict: every cell is checked, and an error names the file, the run, the row
//! (from 1, header excluded) and the column. CSV is read as text and parsed here, not by type
//! inference, so a bad cell anywhere in the file is found and located. Parquet columns are
//! judged by their Arrow type from the file's schema before any is decoded, and only the known
//! columns are decoded; the accepted types and their conversions are listed in
//! `docs/trace-format.md` ("Accepted Arrow types").

use std::fs::File;
use std::path::Path;

use polars::prelude::*;
use traces::derive::{acceleration_from_speed, position_from_speed, route_channels};
use traces::{Channels, Phase, Route, Run, RunRules, columns as col};

use crate::DatasetError;
use crate::atomic::write_atomic;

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

/// A column as read, before the rows are split into runs.
enum Cells {
    Text(Vec<Option<String>>),
    Float(Vec<Option<f64>>),
    /// Any Parquet integer, signed or not, exactly.
    Int(Vec<Option<i128>>),
}

/// Named columns of one file, all of the same length.
struct Table {
    rows: usize,
    columns: Vec<(String, Cells)>,
}

impl Table {
    fn take(&mut self, name: &str) -> Option<Cells> {
        let i = self.columns.iter().position(|(n, _)| n == name)?;
        Some(self.columns.swap_remove(i).1)
    }
}

impl Cells {
    /// Rows `lo..hi`, copied.
    fn slice(&self, lo: usize, hi: usize) -> Self {
        match self {
            Self::Text(v) => Self::Text(v[lo..hi].to_vec()),
            Self::Float(v) => Self::Float(v[lo..hi].to_vec()),
            Self::Int(v) => Self::Int(v[lo..hi].to_vec()),
        }
    }

    /// Drops the first `n` rows.
    fn drain_front(&mut self, n: usize) {
        match self {
            Self::Text(v) => drop(v.drain(..n)),
            Self::Float(v) => drop(v.drain(..n)),
            Self::Int(v) => drop(v.drain(..n)),
        }
    }

    /// Appends the rows of `other`: of the same kind, since a column's kind follows from the
    /// file's schema (CSV: always text).
    fn append(&mut self, other: Self) {
        match (self, other) {
            (Self::Text(a), Self::Text(b)) => a.extend(b),
            (Self::Float(a), Self::Float(b)) => a.extend(b),
            (Self::Int(a), Self::Int(b)) => a.extend(b),
            // Not reachable from a file; kept exact rather than guessed: integers as floats
            // are what the float parser would make of them.
            (Self::Float(a), Self::Int(b)) => a.extend(b.into_iter().map(|x| x.map(|x| x as f64))),
            (this, other) => {
                let text = |c: &Self| -> Vec<Option<String>> {
                    match c {
                        Self::Text(v) => v.clone(),
                        Self::Float(v) => v.iter().map(|x| x.map(|x| x.to_string())).collect(),
                        Self::Int(v) => v.iter().map(|x| x.map(|x| x.to_string())).collect(),
                    }
                };
                let mut all = text(this);
                all.extend(text(&other));
                *this = Self::Text(all);
            }
        }
    }
}

fn polars_err(path: &Path) -> impl Fn(PolarsError) -> DatasetError + '_ {
    move |source| DatasetError::Polars {
        file: path.to_path_buf(),
        source,
    }
}

fn open(path: &Path) -> Result<File, DatasetError> {
    File::open(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })
}

/// Refuses a repeated column name (the reader would keep one copy, or rename the other).
pub(crate) fn unique_names<'n>(
    path: &Path,
    names: impl IntoIterator<Item = &'n str>,
) -> Result<(), DatasetError> {
    let mut seen: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    for n in names {
        *seen.entry(n).or_default() += 1;
    }
    match seen.into_iter().find(|&(_, k)| k > 1) {
        Some((column, count)) => Err(DatasetError::DuplicateColumn {
            file: path.to_path_buf(),
            column: column.to_owned(),
            count,
        }),
        None => Ok(()),
    }
}

/// The names in a CSV file's header line, as written (a leading BOM dropped, surrounding
/// double quotes removed, `""` inside quotes read as `"`).
pub(crate) fn csv_header(path: &Path, file: &File) -> Result<Vec<String>, DatasetError> {
    use std::io::BufRead as _;
    let mut line = String::new();
    std::io::BufReader::new(file)
        .read_line(&mut line)
        .map_err(|source| DatasetError::Io {
            file: path.to_path_buf(),
            source,
        })?;
    let line = line
        .trim_start_matches('\u{feff}')
        .trim_end_matches(['\r', '\n']);
    let (mut names, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => names.push(std::mem::take(&mut cur).trim().to_owned()),
            _ => cur.push(c),
        }
    }
    names.push(cur.trim().to_owned());
    Ok(names)
}

/// Rows a batch holds at most by default: ≈ 5 MB of decoded Parquet columns, ≈ 40 MB of CSV
/// text cells, small beside a run of hours and large enough that polars' per-call cost vanishes.
pub const BATCH_ROWS: usize = 65_536;

/// Where batches of rows come from: a CSV file cut into runs of whole records, or a Parquet
/// file's row groups (a row group larger than a batch read in slices of it).
enum Source {
    Csv {
        reader: std::io::BufReader<File>,
        /// The header line as written (BOM and line end kept): each batch is parsed as a small
        /// CSV file of its own, so polars reads it exactly as it would read the whole file.
        header: Vec<u8>,
        done: bool,
    },
    Parquet {
        metadata: polars::io::parquet::metadata::FileMetadataRef,
        wanted: Vec<&'static str>,
        /// Rows of each row group.
        groups: Vec<usize>,
        /// Row group of the next row, and its first row.
        group: usize,
        group_start: usize,
        next_row: usize,
        total: usize,
    },
}

impl Source {
    fn open(path: &Path) -> Result<Self, DatasetError> {
        match TraceFormat::from_path(path)? {
            TraceFormat::Csv => Self::open_csv(path),
            TraceFormat::Parquet => Self::open_parquet(path),
        }
    }

    fn open_csv(path: &Path) -> Result<Self, DatasetError> {
        use std::io::BufRead as _;
        let file = open(path)?;
        if file.metadata().map(|m| m.len()).unwrap_or(0) == 0 {
            return Err(DatasetError::Empty {
                file: path.to_path_buf(),
            });
        }
        let header = csv_header(path, &file)?;
        unique_names(path, header.iter().map(String::as_str))?;
        let mut reader = std::io::BufReader::with_capacity(1 << 20, open(path)?);
        let mut header = Vec::new();
        reader
            .read_until(b'\n', &mut header)
            .map_err(|source| DatasetError::Io {
                file: path.to_path_buf(),
                source,
            })?;
        if !header.ends_with(b"\n") {
            header.push(b'\n');
        }
        Ok(Self::Csv {
            reader,
            header,
            done: false,
        })
    }

    fn open_parquet(path: &Path) -> Result<Self, DatasetError> {
        let mut reader = ParquetReader::new(open(path)?);
        // Names from the Parquet schema itself: polars' Arrow schema refuses a repeated name
        // with an error of its own.
        let metadata = reader.get_metadata().map_err(polars_err(path))?.clone();
        unique_names(path, metadata.schema().fields().iter().map(|f| f.name()))?;
        let schema = reader.schema().map_err(polars_err(path))?;
        // Every type is judged from the schema before anything is decoded, and only the known
        // columns are decoded: polars cannot hold some Arrow types (a map, a decimal of more
        // than 38 digits), and an extra column must not fail the read.
        let mut wanted = Vec::new();
        for (name, field) in schema.iter() {
            let Some(column) = known_name(name) else {
                continue;
            };
            if let Err(hint) = parquet_accepts(column, &field.dtype) {
                return Err(DatasetError::WrongType {
                    file: path.to_path_buf(),
                    column,
                    found: arrow_name(&field.dtype),
                    expected: parquet_expected(column),
                    hint,
                });
            }
            wanted.push(column);
        }
        let groups: Vec<usize> = metadata.row_groups.iter().map(|g| g.num_rows()).collect();
        Ok(Self::Parquet {
            total: metadata.num_rows,
            metadata,
            wanted,
            groups,
            group: 0,
            group_start: 0,
            next_row: 0,
        })
    }

    /// The next batch of at most `batch_rows` rows (a Parquet batch never spans two row
    /// groups), or `None` at the end of the file.
    fn next_batch(
        &mut self,
        path: &Path,
        batch_rows: usize,
    ) -> Result<Option<Table>, DatasetError> {
        match self {
            Self::Csv {
                reader,
                header,
                done,
            } => {
                if *done {
                    return Ok(None);
                }
                let mut bytes = header.clone();
                let records = read_records(path, reader, &mut bytes, batch_rows)?;
                if records < batch_rows {
                    *done = true;
                }
                if records == 0 {
                    return Ok(None);
                }
                csv_batch(path, bytes).map(Some)
            }
            Self::Parquet {
                metadata,
                wanted,
                groups,
                group,
                group_start,
                next_row,
                total,
            } => {
                if *next_row >= *total {
                    return Ok(None);
                }
                if wanted.is_empty() {
                    // No known column: the caller reports the missing ones from the names.
                    *next_row = *total;
                    return Ok(Some(Table {
                        rows: *total,
                        columns: Vec::new(),
                    }));
                }
                while *group < groups.len() && *next_row >= *group_start + groups[*group] {
                    *group_start += groups[*group];
                    *group += 1;
                }
                let group_end = groups
                    .get(*group)
                    .map_or(*total, |n| *group_start + n)
                    .min(*total);
                let len = (group_end - *next_row).min(batch_rows).max(1);
                // A fresh reader per batch: its memory map of the file is dropped with it, so
                // the pages of rows already read do not stay counted in the process.
                let mut reader = ParquetReader::new(open(path)?);
                reader.set_metadata(metadata.clone());
                let df = reader
                    .with_columns(Some(wanted.iter().map(|c| (*c).to_owned()).collect()))
                    .with_slice(Some((*next_row, len)))
                    // Only the row groups the slice overlaps are decoded on this path.
                    .read_parallel(ParallelStrategy::RowGroups)
                    .finish()
                    .map_err(polars_err(path))?;
                *next_row += len;
                let mut columns = Vec::with_capacity(wanted.len());
                for column in wanted.iter() {
                    let c = df.column(column).map_err(polars_err(path))?;
                    columns.push(((*column).to_owned(), parquet_cells(path, column, c)?));
                }
                Ok(Some(Table {
                    rows: df.height(),
                    columns,
                }))
            }
        }
    }
}

/// Appends up to `max` whole CSV records (a quoted field may hold line breaks) to `out`;
/// returns how many.
fn read_records(
    path: &Path,
    reader: &mut std::io::BufReader<File>,
    out: &mut Vec<u8>,
    max: usize,
) -> Result<usize, DatasetError> {
    use std::io::BufRead as _;
    let mut records = 0;
    let mut quoted = false;
    while records < max {
        let start = out.len();
        let n = reader
            .read_until(b'\n', out)
            .map_err(|source| DatasetError::Io {
                file: path.to_path_buf(),
                source,
            })?;
        if n == 0 {
            if quoted {
                records += 1;
            }
            break;
        }
        let quotes = out[start..].iter().filter(|&&b| b == b'"').count();
        quoted ^= quotes % 2 == 1;
        if !quoted {
            records += 1;
        }
    }
    Ok(records)
}

/// One CSV batch (the header line and whole records) as text cells.
fn csv_batch(path: &Path, bytes: Vec<u8>) -> Result<Table, DatasetError> {
    // Every column as text: cells are parsed later, so errors can name their row.
    let df = CsvReadOptions::default()
        .with_has_header(true)
        .with_infer_schema_length(Some(0))
        .into_reader_with_file_handle(std::io::Cursor::new(bytes))
        .finish()
        .map_err(polars_err(path))?;
    let mut columns = Vec::with_capacity(df.width());
    for c in df.columns() {
        let s = c.str().map_err(polars_err(path))?;
        let cells = s
            .iter()
            .map(|v| {
                v.map(str::trim)
                    .filter(|v| !v.is_empty())
                    .map(str::to_owned)
            })
            .collect();
        columns.push((c.name().to_string(), Cells::Text(cells)));
    }
    Ok(Table {
        rows: df.height(),
        columns,
    })
}

/// Whether a known column may have this Arrow type; the refusal is a hint for the message
/// (`docs/trace-format.md`, "Accepted Arrow types").
fn parquet_accepts(column: &'static str, dtype: &ArrowDataType) -> Result<(), &'static str> {
    use ArrowDataType as A;
    let integer = matches!(
        dtype,
        A::Int8 | A::Int16 | A::Int32 | A::Int64 | A::UInt8 | A::UInt16 | A::UInt32 | A::UInt64
    );
    let text = |d: &A| matches!(d, A::Utf8 | A::LargeUtf8 | A::Utf8View);
    let string = text(dtype) || matches!(dtype, A::Dictionary(_, v, _) if text(v));
    // polars holds decimals in 128 bits: 38 digits.
    let decimal = match dtype {
        A::Decimal32(p, _) | A::Decimal64(p, _) | A::Decimal(p, _) | A::Decimal256(p, _) => {
            Some(*p <= 38)
        }
        _ => None,
    };
    let float = matches!(dtype, A::Float32 | A::Float64);
    let accepted = match column {
        // An all-null column reads as empty cells, reported where a value is required.
        _ if matches!(dtype, A::Null) => true,
        _ if decimal == Some(false) => {
            return Err("; a decimal of more than 38 digits is not supported: store float64");
        }
        // polars is built without float16 (its feature rebuilds all of polars for a type no
        // logger writes); float32 holds every float16 exactly.
        col::V | col::X | col::A | col::V_REF | col::V_LIMIT | col::D_TL | col::ERR
            if matches!(dtype, A::Float16) =>
        {
            return Err("; float16 is not supported: store float32, which holds it exactly");
        }
        col::RUN_ID | col::DRIVER_ID => string || integer,
        col::TL_PHASE => integer,
        col::T => match dtype {
            A::Timestamp(..) | A::Duration(_) => true,
            _ if integer => {
                return Err(
                    "; an integer has no unit, and milliseconds read as seconds would be wrong: \
                     store seconds as a float, or the time as a duration or a timestamp, which \
                     carry their unit",
                );
            }
            A::Float16 => {
                return Err(
                    "; float16 keeps 11 significant bits, too few for time stamps: store float32 \
                     or float64 seconds",
                );
            }
            A::Date32 | A::Date64 => {
                return Err("; a date has no time of day: store a timestamp or float seconds");
            }
            A::Time32(_) | A::Time64(_) => {
                return Err(
                    "; a time of day wraps at midnight: store a timestamp, a duration or float \
                     seconds",
                );
            }
            _ => float || decimal.is_some(),
        },
        _ => float || integer || decimal.is_some(),
    };
    if accepted { Ok(()) } else { Err("") }
}

/// The types a known column accepts in Parquet, for the message of a refusal.
fn parquet_expected(column: &'static str) -> &'static str {
    match column {
        col::RUN_ID | col::DRIVER_ID => "a string or an integer",
        col::TL_PHASE => "an integer",
        col::T => "float or decimal seconds, a duration or a timestamp",
        _ => "a float, a decimal or an integer",
    }
}

/// A decoded Parquet column as cells; its type was accepted by [`parquet_accepts`].
fn parquet_cells(path: &Path, column: &'static str, c: &Column) -> Result<Cells, DatasetError> {
    let pe = polars_err(path);
    // Strict casts only widen here; a lossy one would be a polars error, never a null.
    Ok(match c.dtype() {
        DataType::Null => Cells::Text(vec![None; c.len()]),
        DataType::String => Cells::Text(
            c.str()
                .map_err(pe)?
                .iter()
                .map(|v| v.map(str::to_owned))
                .collect(),
        ),
        DataType::Categorical(..) | DataType::Enum(..) => {
            parquet_cells(path, column, &c.cast(&DataType::String).map_err(pe)?)?
        }
        d if d.is_unsigned_integer() => Cells::Int(
            c.strict_cast(&DataType::UInt64)
                .map_err(&pe)?
                .u64()
                .map_err(&pe)?
                .iter()
                .map(|v| v.map(i128::from))
                .collect(),
        ),
        d if d.is_signed_integer() => Cells::Int(
            c.strict_cast(&DataType::Int64)
                .map_err(&pe)?
                .i64()
                .map_err(&pe)?
                .iter()
                .map(|v| v.map(i128::from))
                .collect(),
        ),
        d if d.is_float() || d.is_decimal() => Cells::Float(
            c.cast(&DataType::Float64)
                .map_err(&pe)?
                .f64()
                .map_err(&pe)?
                .iter()
                .collect(),
        ),
        DataType::Datetime(unit, _) | DataType::Duration(unit) => {
            let per_s: i64 = match unit {
                TimeUnit::Milliseconds => 1_000,
                TimeUnit::Microseconds => 1_000_000,
                TimeUnit::Nanoseconds => 1_000_000_000,
            };
            Cells::Float(
                c.to_physical_repr()
                    .i64()
                    .map_err(&pe)?
                    .iter()
                    .map(|v| v.map(|v| ticks_to_seconds(v, per_s)))
                    .collect(),
            )
        }
        other => {
            return Err(DatasetError::WrongType {
                file: path.to_path_buf(),
                column,
                found: other.to_string(),
                expected: parquet_expected(column),
                hint: "",
            });
        }
    })
}

/// Seconds of a tick count: whole seconds and the remainder apart, since nanoseconds since 1970
/// (≈ 1.7·10¹⁸) are beyond the 2⁵³ a float holds exactly.
fn ticks_to_seconds(ticks: i64, per_s: i64) -> f64 {
    ticks.div_euclid(per_s) as f64 + ticks.rem_euclid(per_s) as f64 / per_s as f64
}

/// An Arrow type as pyarrow names it, for messages.
fn arrow_name(dtype: &ArrowDataType) -> String {
    use ArrowDataType as A;
    let unit = |u: &ArrowTimeUnit| match u {
        ArrowTimeUnit::Second => "s",
        ArrowTimeUnit::Millisecond => "ms",
        ArrowTimeUnit::Microsecond => "us",
        ArrowTimeUnit::Nanosecond => "ns",
    };
    let simple = match dtype {
        A::Null => "null",
        A::Boolean => "bool",
        A::Int8 => "int8",
        A::Int16 => "int16",
        A::Int32 => "int32",
        A::Int64 => "int64",
        A::Int128 => "int128",
        A::UInt8 => "uint8",
        A::UInt16 => "uint16",
        A::UInt32 => "uint32",
        A::UInt64 => "uint64",
        A::UInt128 => "uint128",
        A::Float16 => "float16",
        A::Float32 => "float32",
        A::Float64 => "float64",
        A::Date32 => "date32",
        A::Date64 => "date64",
        // polars reads every width of these as one type; the family is what the user wrote.
        A::Utf8 | A::Utf8View | A::LargeUtf8 => "string",
        A::Binary | A::BinaryView | A::LargeBinary => "binary",
        A::Map(..) => "map",
        A::Interval(_) => "interval",
        A::Union(_) => "union",
        _ => "",
    };
    if !simple.is_empty() {
        return simple.to_owned();
    }
    match dtype {
        A::Timestamp(u, None) => format!("timestamp[{}]", unit(u)),
        A::Timestamp(u, Some(tz)) => format!("timestamp[{}, tz={tz}]", unit(u)),
        A::Time32(u) => format!("time32[{}]", unit(u)),
        A::Time64(u) => format!("time64[{}]", unit(u)),
        A::Duration(u) => format!("duration[{}]", unit(u)),
        A::FixedSizeBinary(n) => format!("fixed_size_binary[{n}]"),
        A::List(f) | A::LargeList(f) => format!("list<{}>", arrow_name(&f.dtype)),
        A::FixedSizeList(f, n) => format!("fixed_size_list<{}>[{n}]", arrow_name(&f.dtype)),
        A::Struct(fields) => {
            let inner: Vec<String> = fields
                .iter()
                .map(|f| format!("{}: {}", f.name, arrow_name(&f.dtype)))
                .collect();
            format!("struct<{}>", inner.join(", "))
        }
        A::Dictionary(_, v, _) => format!("dictionary<{}>", arrow_name(v)),
        A::Decimal32(p, s) => format!("decimal32({p}, {s})"),
        A::Decimal64(p, s) => format!("decimal64({p}, {s})"),
        A::Decimal(p, s) => format!("decimal128({p}, {s})"),
        A::Decimal256(p, s) => format!("decimal256({p}, {s})"),
        A::Extension(e) => format!("extension<{}>", e.name),
        other => format!("{other:?}"),
    }
}

fn known_name(name: &str) -> Option<&'static str> {
    col::ALL.iter().copied().find(|c| *c == name)
}

fn expected_type(column: &'static str) -> &'static str {
    match column {
        col::RUN_ID | col::DRIVER_ID => "string",
        col::TL_PHASE => "integer",
        _ => "float",
    }
}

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
/// It yields exactly what [`check_runs`] returns, in file order: an `Ok` [`RunCheck`] per run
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
