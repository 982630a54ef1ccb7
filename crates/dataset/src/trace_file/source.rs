//! Reading a trace file's raw columns: CSV records or Parquet row groups in batches, each
//! column judged by its type and decoded into cells, before the rows are split into runs.

use std::fs::File;
use std::path::Path;

use polars::prelude::*;
use traces::columns as col;

use super::TraceFormat;
use crate::DatasetError;

/// A column as read, before the rows are split into runs.
pub(super) enum Cells {
    Text(Vec<Option<String>>),
    Float(Vec<Option<f64>>),
    /// Any Parquet integer, signed or not, exactly.
    Int(Vec<Option<i128>>),
}

/// Named columns of one file, all of the same length.
pub(super) struct Table {
    pub(super) rows: usize,
    pub(super) columns: Vec<(String, Cells)>,
}

impl Table {
    pub(super) fn take(&mut self, name: &str) -> Option<Cells> {
        let i = self.columns.iter().position(|(n, _)| n == name)?;
        Some(self.columns.swap_remove(i).1)
    }
}

impl Cells {
    /// Rows `lo..hi`, copied.
    pub(super) fn slice(&self, lo: usize, hi: usize) -> Self {
        match self {
            Self::Text(v) => Self::Text(v[lo..hi].to_vec()),
            Self::Float(v) => Self::Float(v[lo..hi].to_vec()),
            Self::Int(v) => Self::Int(v[lo..hi].to_vec()),
        }
    }

    /// Drops the first `n` rows.
    pub(super) fn drain_front(&mut self, n: usize) {
        match self {
            Self::Text(v) => drop(v.drain(..n)),
            Self::Float(v) => drop(v.drain(..n)),
            Self::Int(v) => drop(v.drain(..n)),
        }
    }

    /// Appends the rows of `other`: of the same kind, since a column's kind follows from the
    /// file's schema (CSV: always text).
    pub(super) fn append(&mut self, other: Self) {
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
pub(super) enum Source {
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
    pub(super) fn open(path: &Path) -> Result<Self, DatasetError> {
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
    pub(super) fn next_batch(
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

pub(super) fn known_name(name: &str) -> Option<&'static str> {
    col::ALL.iter().copied().find(|c| *c == name)
}

pub(super) fn expected_type(column: &'static str) -> &'static str {
    match column {
        col::RUN_ID | col::DRIVER_ID => "string",
        col::TL_PHASE => "integer",
        _ => "float",
    }
}
