//! Progress bars: one style for every long stage, hidden when stderr is not a terminal so logs
//! stay clean.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar of `len` steps labelled `what`.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix:>12} [{bar:32}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_owned());
    pb
}

/// Cohort calibration progress: one bar over every run's generation budget.
pub struct CalibrationProgress {
    bar: ProgressBar,
    budget: u64,
    done: Vec<u64>,
}

impl CalibrationProgress {
    /// A bar for `runs` runs of at most `generations` generations each.
    pub fn new(runs: usize, generations: usize) -> Self {
        let budget = generations as u64 + 1;
        Self {
            bar: bar(runs as u64 * budget, "calibrate"),
            budget,
            done: vec![0; runs],
        }
    }

    /// Ends the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl calibrate::ManyObserver for CalibrationProgress {
    fn on_generation(&mut self, problem: usize, stats: &calibrate::GenerationStats) {
        if let Some(d) = self.done.get_mut(problem) {
            *d += 1;
            self.bar.inc(1);
            self.bar
                .set_message(format!("best {:.3} m/s", stats.best_cost));
        }
    }

    fn on_finish(
        &mut self,
        problem: usize,
        _result: &Result<calibrate::Solution, calibrate::CalibrateError>,
    ) {
        // A run that stopped early gives back the rest of its budget.
        if let Some(d) = self.done.get_mut(problem) {
            self.bar.inc(self.budget.saturating_sub(*d));
            *d = self.budget;
        }
    }
}
