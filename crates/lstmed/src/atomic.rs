//! Atomic directory writes: a model directory or checkpoint is built complete under a temporary
//! name beside its target and renamed into place, so neither a reader nor a crash ever sees a
//! half-written set of files (`docs/model-format.md`, "Atomic writes").

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{LstmedError, Result};

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> LstmedError {
    LstmedError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| io_err(path, e))
}

/// A name no other write of this process uses: the process id keeps processes apart, the
/// counter keeps threads (a sweep's trainings, parallel tests) apart.
fn unique_sibling(parent: &Path, name: &str, kind: &str) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    parent.join(format!(".{name}.{kind}-{}-{n}", std::process::id()))
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(bytes).map_err(|e| io_err(path, e))?;
    // On disk before the rename publishes it: otherwise a power cut could leave the new name
    // pointing at empty files.
    f.sync_all().map_err(|e| io_err(path, e))
}

/// Flushes a directory's entries (the renames into it) to disk; best effort, since not every
/// platform can open a directory as a file.
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

/// Moves the entries named in `names` from `from` to `to` (same file system: renames).
fn move_entries(from: &Path, to: &Path, names: &[std::ffi::OsString]) -> Result<()> {
    for n in names {
        fs::rename(from.join(n), to.join(n)).map_err(|e| io_err(&from.join(n), e))?;
    }
    Ok(())
}

/// Writes `files` (name, bytes) as the directory `dir`, atomically as a set.
///
/// The files are written and synced into a fresh sibling `.<name>.tmp-<pid>-<n>` in the same
/// parent (created if needed). When `dir` does not exist yet the sibling is renamed to it. When
/// it exists, every entry of it that `files` does not name (a `checkpoint/` subdirectory, notes)
/// is first moved into the new directory, which takes the old one's permissions; then the old
/// directory is renamed aside to `.<name>.old-<pid>-<n>`, the new one renamed in, and the old
/// one (now holding only the previous versions of `files`) removed. A symbolic link is followed,
/// so the link keeps pointing at the model. On an error before the swap, `dir` is left exactly
/// as it was and the sibling removed. Only a crash between the two renames leaves `dir` absent,
/// with the previous model complete in `.<name>.old-*` and the new one in `.<name>.tmp-*`.
/// Not for concurrent writers of the same `dir`.
pub(crate) fn write_dir(dir: &Path, files: &[(&str, &[u8])]) -> Result<()> {
    let existing = match fs::metadata(dir) {
        Ok(m) if m.is_dir() => Some(m),
        Ok(_) => {
            return Err(io_err(
                dir,
                std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "exists and is not a directory",
                ),
            ));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(io_err(dir, e)),
    };
    // An existing directory is addressed by its canonical path: `.`, `..` and symbolic links
    // then name the real directory and its real parent, where the renames must happen.
    let dir = match existing {
        Some(_) => fs::canonicalize(dir).map_err(|e| io_err(dir, e))?,
        None => dir.to_path_buf(),
    };
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned());
    let Some(name) = name else {
        return Err(io_err(
            &dir,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "a model directory needs a name of its own",
            ),
        ));
    };
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
    let tmp = unique_sibling(&parent, &name, "tmp");
    fs::create_dir(&tmp).map_err(|e| io_err(&tmp, e))?;

    // Entries of the old directory moved into `tmp`, to move back if the swap fails.
    let mut carried: Vec<std::ffi::OsString> = Vec::new();
    let result = (|| {
        for (file, bytes) in files {
            write_synced(&tmp.join(file), bytes)?;
        }
        if let Some(meta) = &existing {
            fs::set_permissions(&tmp, meta.permissions()).map_err(|e| io_err(&tmp, e))?;
            let mut foreign = Vec::new();
            for entry in fs::read_dir(&dir).map_err(|e| io_err(&dir, e))? {
                let n = entry.map_err(|e| io_err(&dir, e))?.file_name();
                if !files.iter().any(|(f, _)| n == std::ffi::OsStr::new(f)) {
                    foreign.push(n);
                }
            }
            for n in foreign {
                fs::rename(dir.join(&n), tmp.join(&n)).map_err(|e| io_err(&dir.join(&n), e))?;
                carried.push(n);
            }
        }
        sync_dir(&tmp);
        match &existing {
            None => fs::rename(&tmp, &dir)
                .map_err(|e| io_err(&dir, e))
                .map(|()| None),
            Some(_) => {
                let old = unique_sibling(&parent, &name, "old");
                fs::rename(&dir, &old).map_err(|e| io_err(&dir, e))?;
                if let Err(e) = fs::rename(&tmp, &dir) {
                    // Put the previous model back under its name before reporting.
                    let _ = fs::rename(&old, &dir);
                    return Err(io_err(&dir, e));
                }
                Ok(Some(old))
            }
        }
    })();
    match result {
        Ok(old) => {
            sync_dir(&parent);
            // The new model is in place; a failure here only leaves the old copy behind, but
            // it is still reported rather than left as silent garbage.
            if let Some(old) = old {
                fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
            }
            Ok(())
        }
        Err(e) => {
            // Best effort: the error that matters is the one in hand.
            let _ = move_entries(&tmp, &dir, &carried);
            let _ = fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}
