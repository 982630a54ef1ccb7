//! Stage 2, learning data: every run resampled to the model rate once, the seeded split, the
//! scaler fitted on the training runs, and the windows cut once. Later stages look runs up by
//! id here instead of recomputing features.

use std::collections::BTreeMap;

use dataset::learning::LearningData;
use traces::Run;

use crate::data::StudyData;
use crate::progress::Stage;
use crate::{PipelineError, Plan, Result};

/// The output of the learning stage.
#[derive(Debug, Clone)]
pub struct Learning {
    /// Runs at the model rate, split, scaler and scaled windows (`dataset`'s own type).
    pub data: LearningData,
    /// Run id → index into `data.runs` (the data stage's order).
    index: BTreeMap<String, usize>,
}

impl Learning {
    /// The run `id` at the model rate.
    pub fn run(&self, id: &str) -> Option<&Run> {
        self.index.get(id).map(|&i| &self.data.runs[i])
    }

    /// Ids of the test runs, in split order.
    pub fn test_ids(&self) -> Vec<&str> {
        self.ids(&self.data.split.test)
    }

    /// Ids of the training runs.
    pub fn train_ids(&self) -> Vec<&str> {
        self.ids(&self.data.split.train)
    }

    /// Ids of the runs the validation windows come from: validation runs held out whole, or
    /// under `SplitSpec::RunTail` the training runs whose last part gave them.
    pub fn val_ids(&self) -> Vec<&str> {
        self.ids(self.data.split.val_window_runs())
    }

    fn ids(&self, idx: &[usize]) -> Vec<&str> {
        idx.iter().map(|&i| self.data.runs[i].run_id()).collect()
    }

    /// Indices into `data.test` of the windows cut from test run `id`, in time order.
    pub fn test_windows_of(&self, id: &str) -> Vec<usize> {
        self.windows_in(&self.data.test, &self.data.split.test, id)
    }

    /// Indices into `data.val` of the validation windows cut from run `id`, in time order.
    pub fn val_windows_of(&self, id: &str) -> Vec<usize> {
        self.windows_in(&self.data.val, self.data.split.val_window_runs(), id)
    }

    /// Indices into `data.train` of the training windows cut from run `id`, in time order.
    pub fn train_windows_of(&self, id: &str) -> Vec<usize> {
        self.windows_in(&self.data.train, &self.data.split.train, id)
    }

    /// The windows of `set` (whose `origin.run` indexes `runs`) cut from run `id`.
    fn windows_in(&self, set: &traces::learn::WindowSet, runs: &[usize], id: &str) -> Vec<usize> {
        let Some(&run) = self.index.get(id) else {
            return Vec::new();
        };
        let Some(k) = runs.iter().position(|&i| i == run) else {
            return Vec::new();
        };
        (0..set.len()).filter(|&w| set.origin[w].run == k).collect()
    }
}

/// Runs the learning stage on the data stage's runs.
pub fn prepare(plan: &Plan, data: &StudyData) -> Result<Learning> {
    let runs: Vec<Run> = data.bare_runs().cloned().collect();
    let learning = LearningData::prepare(&runs, Some(&data.route), plan.learning(), plan.seed())?;
    if learning.split.test.is_empty() {
        return Err(PipelineError::Empty {
            stage: Stage::Learning,
            what: "no test run".to_owned(),
        });
    }
    let index = learning
        .runs
        .iter()
        .enumerate()
        .map(|(i, r)| (r.run_id().to_owned(), i))
        .collect();
    Ok(Learning {
        data: learning,
        index,
    })
}
