//! Advisory files: CSV with a header, `t_s` or `x_m` (the basis) and `v_ref_mps`
//! (`docs/trace-format.md`, section "Advisory files").

use std::fmt::Write as _;
use std::path::Path;

use traces::{Advisory, AdvisoryBasis};

use crate::DatasetError;
use crate::atomic::write_bytes_atomic;

/// Reads an advisory profile; the basis is whichever of `t_s` and `x_m` the header names.
pub fn read_advisory(path: impl AsRef<Path>) -> Result<Advisory, DatasetError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_advisory(path, &text)
}

/// Parses advisory CSV text; `path` only labels errors.
pub fn parse_advisory(path: &Path, text: &str) -> Result<Advisory, DatasetError> {
    let parse_err = |message: String| DatasetError::Parse {
        file: path.to_path_buf(),
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| DatasetError::Empty {
        file: path.to_path_buf(),
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |n: &str| names.iter().position(|h| *h == n);
    let (basis, k_col) = match (find("t_s"), find("x_m")) {
        (Some(i), None) => (AdvisoryBasis::Time, i),
        (None, Some(i)) => (AdvisoryBasis::Position, i),
        (Some(_), Some(_)) => {
            return Err(parse_err(
                "header names both t_s and x_m; give exactly one basis".into(),
            ));
        }
        (None, None) => return Err(parse_err("header needs a t_s or an x_m column".into())),
    };
    let v_col =
        find("v_ref_mps").ok_or_else(|| parse_err("header needs a v_ref_mps column".into()))?;
    let mut knots = Vec::new();
    let mut speeds = Vec::new();
    for (line, row) in lines {
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        let cell = |c: usize, name: &str| -> Result<f64, DatasetError> {
            let s = cells.get(c).copied().unwrap_or("");
            s.parse::<f64>().map_err(|_| {
                parse_err(format!(
                    "line {}, column {name}: cannot read {s:?} as float",
                    line + 1
                ))
            })
        };
        knots.push(cell(k_col, names[k_col])?);
        speeds.push(cell(v_col, "v_ref_mps")?);
    }
    if knots.is_empty() {
        return Err(DatasetError::Empty {
            file: path.to_path_buf(),
        });
    }
    Advisory::new(basis, knots, speeds).map_err(|source| DatasetError::Invalid {
        file: path.to_path_buf(),
        source,
    })
}

/// Writes an advisory profile atomically, full precision.
pub fn write_advisory(path: impl AsRef<Path>, advisory: &Advisory) -> Result<(), DatasetError> {
    let basis = match advisory.basis() {
        AdvisoryBasis::Time => "t_s",
        AdvisoryBasis::Position => "x_m",
    };
    let mut s = format!("{basis},v_ref_mps\n");
    for (k, v) in advisory.knots().iter().zip(advisory.speeds()) {
        // `{}` on f64 prints the shortest text that reads back to the same bits.
        let _ = writeln!(s, "{k},{v}");
    }
    write_bytes_atomic(path.as_ref(), s.as_bytes())
}
