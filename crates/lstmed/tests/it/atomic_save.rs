//! Issue 13: a model save killed between renaming the old directory aside and the new one in
//! is finished by the next load, so the model under its name is the new one, complete; a save
//! that succeeds leaves no temporary directory.

use crate::common;

use common::{random_model, saved, tiny_raw};
use lstmed::Lstmed;

fn entries(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_save_killed_between_its_renames_is_finished_by_load() {
    let parent = tempfile::tempdir().unwrap();
    let dir = parent.path().join("model");
    let old = saved(&parent.path().join("old"), tiny_raw(), 1);
    let new = saved(&parent.path().join("new"), tiny_raw(), 2);
    // The state a kill between the two renames leaves: no `model`, the old model renamed aside
    // and the new one complete under the same id.
    std::fs::rename(
        parent.path().join("old"),
        parent.path().join(".model.old-7-0"),
    )
    .unwrap();
    std::fs::rename(
        parent.path().join("new"),
        parent.path().join(".model.tmp-7-0"),
    )
    .unwrap();
    let loaded = Lstmed::load(&dir).unwrap();
    let x = common::raw_windows(&tiny_raw().check().unwrap(), 1, 3);
    let p = |m: &Lstmed| m.predict(&x.0, &x.1).unwrap();
    assert_eq!(p(&loaded), p(&new));
    assert_ne!(p(&loaded), p(&old));
    assert_eq!(entries(parent.path()), ["model"]);
}

#[test]
fn a_successful_save_over_a_model_leaves_no_temporary_directory() {
    let parent = tempfile::tempdir().unwrap();
    let dir = parent.path().join("model");
    saved(&dir, tiny_raw(), 1);
    let m = random_model(&tiny_raw().check().unwrap(), 2);
    m.save(&dir, &[]).unwrap();
    assert_eq!(entries(parent.path()), ["model"]);
    Lstmed::load(&dir).unwrap();
}
