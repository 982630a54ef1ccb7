//! Atomic file writes: write a sibling temporary file, flush it to disk, then rename it over the
//! target, so that an interrupted write never leaves a half file under the target's name.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::DatasetError;

/// Writes `path` atomically with whatever `fill` writes into the temporary file.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut fs::File) -> Result<(), DatasetError>,
) -> Result<(), DatasetError> {
    let io = |source| DatasetError::Io {
        file: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_owned());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp).map_err(io)?;
        fill(&mut f)?;
        f.flush().map_err(io)?;
        f.sync_all().map_err(io)?;
        drop(f);
        fs::rename(&tmp, path).map_err(io)
    })();
    if result.is_err() {
        // Best effort: the error that matters is the one already in hand.
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    write_atomic(path, |f| {
        f.write_all(bytes).map_err(|source| DatasetError::Io {
            file: path.to_path_buf(),
            source,
        })
    })
}

/// A file written in several steps under a temporary sibling name and renamed over the target
/// by [`AtomicFile::commit`]; dropped uncommitted, the temporary file is removed and the target
/// left as it was.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl AtomicFile {
    /// Creates the temporary file; returns it with its handle.
    pub fn create(path: &Path) -> Result<(Self, fs::File), DatasetError> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".to_owned());
        let tmp = dir.join(format!(".{name}.{}.stream.tmp", std::process::id()));
        let f = fs::File::create(&tmp).map_err(|source| DatasetError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Ok((
            Self {
                path: path.to_path_buf(),
                tmp,
                committed: false,
            },
            f,
        ))
    }

    /// Flushes the temporary file to disk and renames it over the target. Every handle on it
    /// must be closed by now.
    pub fn commit(mut self) -> Result<(), DatasetError> {
        let io = |source| DatasetError::Io {
            file: self.path.clone(),
            source,
        };
        fs::File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .map_err(io)?;
        fs::rename(&self.tmp, &self.path).map_err(io)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            // Best effort: an interrupted write leaves no temporary file behind.
            let _ = fs::remove_file(&self.tmp);
        }
    }
}
