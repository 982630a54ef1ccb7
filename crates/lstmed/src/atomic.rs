//! Atomic directory writes: a model directory or checkpoint is built complete under a temporary
//! name beside its target and renamed into place, so neither a reader nor a crash ever sees a
//! half-written set of files (`docs/model-format.md`, "Atomic writes").
//!
//! Crash consistency. A save over an existing `dir` takes four steps, each a single rename or
//! removal except the first: (1) write and sync every file into `.<name>.tmp-<id>`; (2) rename
//! `dir` aside to `.<name>.old-<id>` (the same `<id>`); (3) rename the temporary directory to
//! `dir`; (4) remove the old one. A kill during (1) leaves `dir` untouched (and a stale
//! temporary directory); after (3) `dir` is the new model whole. The only state in which `dir`
//! is absent is between (2) and (3), and it is recognisable: an `.<name>.old-<id>` exists, and
//! since (2) only ever runs after (1) completed and was synced, the matching `.<name>.tmp-<id>`
//! is complete. [`recover`] finishes such a save — renames the temporary directory in (roll
//! forward), or, if it is gone, the old one back (roll back) — and removes what a kill left over
//! (an old directory beside a present `dir`, temporary directories without an old partner).
//! Every save runs it first, and loading a model whose directory is absent runs it before
//! reading, so a model is always either the old one or the new one, complete, under its name.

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

/// An id no other write of this process uses: the process id keeps processes apart, the
/// counter keeps threads (a sweep's trainings, parallel tests) apart.
fn unique_id() -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    format!("{}-{n}", std::process::id())
}

/// The sibling `.<name>.<kind>-<id>` of a directory named `name`.
fn sibling(parent: &Path, name: &str, kind: &str, id: &str) -> PathBuf {
    parent.join(format!(".{name}.{kind}-{id}"))
}

/// The ids of the siblings `.<name>.<kind>-<id>` in `parent`.
fn sibling_ids(parent: &Path, name: &str, kind: &str) -> Vec<String> {
    let prefix = format!(".{name}.{kind}-");
    let Ok(entries) = fs::read_dir(parent) else {
        return Vec::new();
    };
    let mut ids: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_prefix(&prefix).map(str::to_owned))
        })
        .collect();
    ids.sort();
    ids
}

// A simulated kill between the steps of `write_dir`, for the unit tests: the step named here
// panics, so nothing after it (cleanup included) runs.
#[cfg(test)]
thread_local! {
    static CRASH_AT: std::cell::Cell<Option<&'static str>> = const { std::cell::Cell::new(None) };
}

#[cfg(test)]
fn crash_point(step: &'static str) {
    if CRASH_AT.with(|c| c.get()) == Some(step) {
        panic!("simulated crash at {step}");
    }
}

#[cfg(not(test))]
fn crash_point(_: &'static str) {}

/// Finishes or undoes a save of `dir` that a kill interrupted (see the module header), and
/// removes its leftovers. `remove_stale_tmp`: also remove temporary directories with no old
/// partner (a kill while writing them); only a writer of `dir` may, since a concurrent reader
/// cannot tell them from a save in progress.
pub(crate) fn recover(dir: &Path, remove_stale_tmp: bool) -> Result<()> {
    let Some(name) = dir.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Ok(());
    };
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    for id in sibling_ids(&parent, &name, "old") {
        let old = sibling(&parent, &name, "old", &id);
        if fs::symlink_metadata(dir).is_err() {
            let tmp = sibling(&parent, &name, "tmp", &id);
            if tmp.is_dir() {
                // Killed between steps 2 and 3: the new model is complete; roll forward.
                fs::rename(&tmp, dir).map_err(|e| io_err(dir, e))?;
            } else {
                fs::rename(&old, dir).map_err(|e| io_err(dir, e))?;
                continue;
            }
        }
        fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
    }
    if remove_stale_tmp {
        for id in sibling_ids(&parent, &name, "tmp") {
            let tmp = sibling(&parent, &name, "tmp", &id);
            fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
    }
    sync_dir(&parent);
    Ok(())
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
/// directory is renamed aside to `.<name>.old-<pid>-<n>` (the temporary directory's id), the
/// new one renamed in, and the old one (now holding only the previous versions of `files`)
/// removed. A symbolic link is followed,
/// so the link keeps pointing at the model. On an error before the swap, `dir` is left exactly
/// as it was and the sibling removed. Only a crash between the two renames leaves `dir` absent,
/// with the previous model complete in `.<name>.old-<id>` and the new one in `.<name>.tmp-<id>`:
/// [`recover`] (run first by every save, and by a load that finds `dir` absent) renames the new
/// one in. Not for concurrent writers of the same `dir`.
pub(crate) fn write_dir(dir: &Path, files: &[(&str, &[u8])]) -> Result<()> {
    write_dir_owning(dir, files, &[])
}

/// [`write_dir`], where the entries named in `owned` belong to the writer too: one of them in
/// the old directory but not among `files` is dropped rather than carried over (a model saved
/// without a probabilistic head over one with a head loses the old head's file).
pub(crate) fn write_dir_owning(dir: &Path, files: &[(&str, &[u8])], owned: &[&str]) -> Result<()> {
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
    // A save killed earlier is finished (or undone) first, so that `dir` is whole again.
    recover(&dir, true)?;
    let existing = match fs::metadata(&dir) {
        Ok(m) if m.is_dir() => Some(m),
        _ => existing,
    };
    let id = unique_id();
    let tmp = sibling(&parent, &name, "tmp", &id);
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
                let ours = files.iter().map(|(f, _)| *f).chain(owned.iter().copied());
                if !ours.into_iter().any(|f| n == std::ffi::OsStr::new(f)) {
                    foreign.push(n);
                }
            }
            for n in foreign {
                fs::rename(dir.join(&n), tmp.join(&n)).map_err(|e| io_err(&dir.join(&n), e))?;
                carried.push(n);
            }
        }
        sync_dir(&tmp);
        crash_point("before_aside");
        match &existing {
            None => fs::rename(&tmp, &dir)
                .map_err(|e| io_err(&dir, e))
                .map(|()| None),
            Some(_) => {
                let old = sibling(&parent, &name, "old", &id);
                fs::rename(&dir, &old).map_err(|e| io_err(&dir, e))?;
                crash_point("after_aside");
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
            crash_point("before_remove");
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

#[cfg(test)]
mod tests {
    //! A save over an existing directory killed between each pair of its steps leaves the old
    //! or the new set complete under its name once recovered, and a save that succeeds leaves
    //! no sibling behind.

    use super::*;

    fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    }

    fn names(parent: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(parent)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn set(tag: &[u8]) -> Vec<(String, Vec<u8>)> {
        vec![
            ("config.json".to_owned(), [b"cfg-", tag].concat()),
            ("model.safetensors".to_owned(), [b"w-", tag].concat()),
        ]
    }

    fn write(dir: &Path, tag: &[u8]) -> Result<()> {
        let s = set(tag);
        let refs: Vec<(&str, &[u8])> = s.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        write_dir(dir, &refs)
    }

    /// Saves `new` over `old`, killed at `step`; returns what is under the name after
    /// recovery, and the parent's entries.
    fn crash_then_recover(step: &'static str) -> (Vec<(String, Vec<u8>)>, Vec<String>) {
        let parent = tempfile::tempdir().unwrap();
        let dir = parent.path().join("model");
        write(&dir, b"old").unwrap();
        CRASH_AT.with(|c| c.set(Some(step)));
        let r = std::panic::catch_unwind(|| write(&dir, b"new"));
        CRASH_AT.with(|c| c.set(None));
        assert!(r.is_err(), "{step}: the simulated crash must happen");
        recover(&dir, true).unwrap();
        (files(&dir), names(parent.path()))
    }

    #[test]
    fn a_kill_before_the_old_model_is_moved_keeps_the_old_model() {
        let (got, names) = crash_then_recover("before_aside");
        assert_eq!(got, set(b"old"));
        assert_eq!(names, ["model"]);
    }

    #[test]
    fn a_kill_between_the_renames_rolls_forward_to_the_new_model() {
        let (got, names) = crash_then_recover("after_aside");
        assert_eq!(got, set(b"new"));
        assert_eq!(names, ["model"]);
    }

    #[test]
    fn a_kill_before_the_old_copy_is_removed_keeps_the_new_model() {
        let (got, names) = crash_then_recover("before_remove");
        assert_eq!(got, set(b"new"));
        assert_eq!(names, ["model"]);
    }

    #[test]
    fn the_next_save_recovers_without_an_explicit_call() {
        let parent = tempfile::tempdir().unwrap();
        let dir = parent.path().join("model");
        write(&dir, b"v1").unwrap();
        CRASH_AT.with(|c| c.set(Some("after_aside")));
        let r = std::panic::catch_unwind(|| write(&dir, b"v2"));
        CRASH_AT.with(|c| c.set(None));
        assert!(r.is_err());
        assert!(!dir.exists(), "the window a kill can hit");
        write(&dir, b"v3").unwrap();
        assert_eq!(files(&dir), set(b"v3"));
        assert_eq!(names(parent.path()), ["model"]);
    }

    #[test]
    fn a_successful_save_leaves_no_sibling() {
        let parent = tempfile::tempdir().unwrap();
        let dir = parent.path().join("model");
        write(&dir, b"a").unwrap();
        assert_eq!(names(parent.path()), ["model"]);
        write(&dir, b"b").unwrap();
        assert_eq!(names(parent.path()), ["model"]);
        assert_eq!(files(&dir), set(b"b"));
    }
}
