//! The crate's error type, and how a cell's text is echoed in it: cut to [`CELL_ECHO_CHARS`]
//! characters, so that a megabyte cell makes a one-line message, not a megabyte one.

use std::path::PathBuf;

use thiserror::Error;

/// Most characters of a cell's text (a run id, a driver id, an unreadable value) repeated in a
/// message; a longer text is cut there and marked with `…` and its full length.
pub(crate) const CELL_ECHO_CHARS: usize = 60;

/// A cell's text as a message shows it: whole when short, else its first [`CELL_ECHO_CHARS`]
/// characters, `…` and the length in characters.
pub(crate) fn clip(text: &str) -> String {
    let n = text.chars().count();
    if n <= CELL_ECHO_CHARS {
        text.to_owned()
    } else {
        let head: String = text.chars().take(CELL_ECHO_CHARS).collect();
        format!("{head}… ({n} characters)")
    }
}

/// [`clip`] in quotes with the escapes of `{:?}`, for values whose blanks and control
/// characters matter. Escaping follows the cut, so an escape is never split.
fn clip_quoted(text: &str) -> String {
    let n = text.chars().count();
    if n <= CELL_ECHO_CHARS {
        format!("{text:?}")
    } else {
        let head: String = text.chars().take(CELL_ECHO_CHARS).collect();
        format!("{head:?}… ({n} characters)")
    }
}

/// Everything that can go wrong reading, writing or generating driving data.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// The file could not be opened, read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A value in the data breaks a rule of the trace model.
    #[error("{file}: {source}")]
    Invalid {
        /// The file (or `<memory>`).
        file: PathBuf,
        /// What is wrong, with run, row and column.
        #[source]
        source: traces::TraceError,
    },
    /// A value with no file behind it (generated data, arguments) breaks a rule.
    #[error(transparent)]
    Trace(#[from] traces::TraceError),
    /// Polars could not parse or write the file.
    #[error("{file}: {source}")]
    Polars {
        /// The file.
        file: PathBuf,
        /// What polars reported.
        #[source]
        source: polars::error::PolarsError,
    },
    /// The extension names no supported format.
    #[error("{file}: unknown trace format (use .csv or .parquet)")]
    UnknownFormat {
        /// The file.
        file: PathBuf,
    },
    /// The file holds no data rows.
    #[error("{file}: no data rows")]
    Empty {
        /// The file.
        file: PathBuf,
    },
    /// Two columns have the same name: which one holds the data would be a guess.
    #[error("{file}: column {column} appears {count} times; a column name must be unique")]
    DuplicateColumn {
        /// The file.
        file: PathBuf,
        /// The repeated name.
        column: String,
        /// How many columns carry it.
        count: usize,
    },
    /// A required column is absent.
    #[error("{file}: missing column {column}{hint}")]
    MissingColumn {
        /// The file.
        file: PathBuf,
        /// The column.
        column: &'static str,
        /// Extra advice, e.g. that a route file would let it be derived.
        hint: &'static str,
    },
    /// A column has a type that cannot hold its values (Parquet; the accepted types are listed
    /// in `docs/trace-format.md`).
    #[error("{file}: column {column} has type {found}, expected {expected}{hint}")]
    WrongType {
        /// The file.
        file: PathBuf,
        /// The column.
        column: &'static str,
        /// The type found (its Arrow name, e.g. `int64`, `timestamp[ms]`).
        found: String,
        /// The type expected.
        expected: &'static str,
        /// What to store instead, when the type is refused for a reason worth saying (empty
        /// otherwise).
        hint: &'static str,
    },
    /// A cell cannot be read as its column's type.
    #[error(
        "{file}: run {}, row {row}, column {column}: cannot read {} as {expected}",
        clip(.run),
        clip_quoted(.value)
    )]
    BadValue {
        /// The file.
        file: PathBuf,
        /// Run id of the row (empty when unknown).
        run: String,
        /// Row (from 1, header excluded).
        row: usize,
        /// The column.
        column: &'static str,
        /// The cell's text.
        value: String,
        /// The type expected.
        expected: &'static str,
    },
    /// A required cell is empty.
    #[error("{file}: run {}, row {row}, column {column}: missing value", clip(.run))]
    MissingValue {
        /// The file.
        file: PathBuf,
        /// Run id of the row (empty when unknown).
        run: String,
        /// Row (from 1, header excluded).
        row: usize,
        /// The column.
        column: &'static str,
    },
    /// A run's rows are split by rows of another run.
    #[error(
        "{file}: run {}, row {row}, column run_id: the run's rows must be contiguous, but it appeared before row {first_row} too",
        clip(.run)
    )]
    RunNotContiguous {
        /// The file.
        file: PathBuf,
        /// The run.
        run: String,
        /// Row where it reappears.
        row: usize,
        /// Row where its earlier block started.
        first_row: usize,
    },
    /// A run has several driver ids.
    #[error(
        "{file}: run {}, row {row}, column driver_id: driver {} differs from the run's {}",
        clip(.run),
        clip_quoted(.found),
        clip_quoted(.expected)
    )]
    DriverChanges {
        /// The file.
        file: PathBuf,
        /// The run.
        run: String,
        /// Row of the change.
        row: usize,
        /// The run's first driver id.
        expected: String,
        /// The id found.
        found: String,
    },
    /// A run goes on past the end of the route it was read with: the route is shorter than the
    /// drive (or is not the route it was driven on), and the route channels derived from it, or
    /// a model fitted on it, would be wrong past its end. The sample that crosses the end is
    /// allowed; the one after it is not.
    #[error(
        "{file}: run {}, row {row}, column x_m: position {x_m} m is past the end of the route ({length_m} m), and not the run's last sample: the route is shorter than the run",
        clip(.run)
    )]
    RunBeyondRoute {
        /// The file.
        file: PathBuf,
        /// The run.
        run: String,
        /// The first row past the end that is not the run's last (from 1).
        row: usize,
        /// Its position, m.
        x_m: f64,
        /// The route's length, m.
        length_m: f64,
    },
    /// A route or advisory file is not valid TOML/CSV of the documented shape.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// What is wrong, with line and column where known.
        message: String,
    },
    // --- study variants (begin): owned by the virtual-study code.
    /// A study, population or learning configuration value is out of range.
    #[error("config {field} = {value}: {reason}")]
    Config {
        /// Dotted path of the field, e.g. `population.reaction_s.sd`.
        field: String,
        /// The rejected value.
        value: f64,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// Each participant drives with distinct advisories, so there must be at least as many
    /// advisories as runs per participant.
    #[error(
        "the study needs at least {needed} advisories (one per run of a participant), got {got}"
    )]
    TooFewAdvisories {
        /// Runs per participant.
        needed: usize,
        /// Advisories given.
        got: usize,
    },
    /// A virtual driver did not reach the end of the route in the allowed time.
    #[error(
        "run {run_id}: the virtual driver did not finish the route within {limit_s} s (at x = {x_m:.1} m)"
    )]
    DriveTimeout {
        /// Run id.
        run_id: String,
        /// The time limit, s.
        limit_s: f64,
        /// Where the driver was, m.
        x_m: f64,
    },
    /// A train/validation/test split cannot be made as asked.
    #[error("split: {reason}")]
    Split {
        /// What is impossible, with the numbers.
        reason: String,
    },
    /// A run replayed from the study's seed is not the recorded one (see
    /// [`crate::study::GroundTruth::forecast`]).
    #[error("run {run_id}, step {step}: the replay does not match the recording: {what}")]
    ReplayMismatch {
        /// Run id.
        run_id: String,
        /// Sample index where they part.
        step: usize,
        /// What differs.
        what: String,
    },
    // --- study variants (end)
}
