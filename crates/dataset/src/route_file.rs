//! Route files: TOML (`docs/route-format.md`), read into a checked [`traces::Route`].

use std::path::Path;

use traces::{Route, RouteSpec};

use crate::DatasetError;
use crate::atomic::write_bytes_atomic;

/// Reads and checks a route file.
pub fn read_route(path: impl AsRef<Path>) -> Result<Route, DatasetError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_route(path, &text)
}

/// Parses and checks route TOML; `path` only labels errors.
pub fn parse_route(path: &Path, text: &str) -> Result<Route, DatasetError> {
    let spec: RouteSpec = toml::from_str(text).map_err(|e| DatasetError::Parse {
        file: path.to_path_buf(),
        message: e.to_string().trim_end().to_owned(),
    })?;
    spec.check().map_err(|source| DatasetError::Invalid {
        file: path.to_path_buf(),
        source,
    })
}

/// Writes a route file atomically (limits in m/s).
pub fn write_route(path: impl AsRef<Path>, route: &Route) -> Result<(), DatasetError> {
    let path = path.as_ref();
    let text = toml::to_string_pretty(&route.to_spec()).map_err(|e| DatasetError::Parse {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_bytes_atomic(path, text.as_bytes())
}
