//! Progress display: a bar per stage on a terminal, plain progress lines otherwise (a log or
//! CI), so a long stage is never silent.

use std::io::IsTerminal as _;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Without a terminal, a line at least this often while a stage runs…
const LINE_EVERY: Duration = Duration::from_secs(15);
/// …and at every tenth of its work.
const LINE_FRACTION: u64 = 10;

struct Active {
    what: String,
    total: u64,
    done: u64,
    started: Instant,
    last_line: Instant,
    last_tenth: u64,
    bar: Option<ProgressBar>,
}

/// Shows the progress of one stage at a time, on stderr.
pub struct Reporter {
    tty: bool,
    active: Option<Active>,
}

impl Reporter {
    /// Bars when stderr is a terminal, lines otherwise.
    pub fn new() -> Self {
        Self {
            tty: std::io::stderr().is_terminal(),
            active: None,
        }
    }

    /// A stage `what` of `total` units begins (0: unknown).
    pub fn begin(&mut self, what: &str, total: u64) {
        self.end("");
        let bar = (self.tty && total > 0).then(|| bar(total, what));
        if !self.tty {
            eprintln!(
                "{what}: started{}",
                if total > 0 {
                    format!(", {total} units")
                } else {
                    String::new()
                }
            );
        }
        let now = Instant::now();
        self.active = Some(Active {
            what: what.to_owned(),
            total,
            done: 0,
            started: now,
            last_line: now,
            last_tenth: 0,
            bar,
        });
    }

    /// `units` more are done.
    pub fn step(&mut self, units: u64, message: &str) {
        let Some(a) = &mut self.active else { return };
        a.done += units;
        if let Some(b) = &a.bar {
            b.inc(units);
            if !message.is_empty() {
                b.set_message(message.to_owned());
            }
            return;
        }
        let tenth = (a.done * LINE_FRACTION).checked_div(a.total).unwrap_or(0);
        if tenth > a.last_tenth || a.last_line.elapsed() >= LINE_EVERY {
            a.last_tenth = tenth;
            a.last_line = Instant::now();
            let pct = if a.total > 0 {
                format!(" ({:.0} %)", 100.0 * a.done as f64 / a.total as f64)
            } else {
                String::new()
            };
            let total = if a.total > 0 {
                format!("/{}", a.total)
            } else {
                String::new()
            };
            let msg = if message.is_empty() {
                String::new()
            } else {
                format!(", {message}")
            };
            eprintln!(
                "{}: {}{total}{pct}{msg}, {:.0} s",
                a.what,
                a.done,
                a.started.elapsed().as_secs_f64()
            );
        }
    }

    /// The stage ends.
    pub fn end(&mut self, summary: &str) {
        let Some(a) = self.active.take() else { return };
        if let Some(b) = &a.bar {
            b.finish_and_clear();
        }
        let tail = if summary.is_empty() {
            String::new()
        } else {
            format!(": {summary}")
        };
        eprintln!(
            "{}: done in {:.1} s{tail}",
            a.what,
            a.started.elapsed().as_secs_f64()
        );
    }
}

impl pipeline::Progress for Reporter {
    fn start(&mut self, stage: pipeline::Stage, total: u64) {
        self.begin(stage.name(), total);
    }

    fn advance(&mut self, _stage: pipeline::Stage, units: u64, message: &str) {
        self.step(units, message);
    }

    fn finish(&mut self, _stage: pipeline::Stage, _seconds: f64, summary: &str) {
        self.end(summary);
    }
}

/// A bar of `len` steps labelled `what`.
fn bar(len: u64, what: &str) -> ProgressBar {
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

/// Cohort calibration progress: `pipeline::calibration::GaProgress` shown by a [`Reporter`].
pub struct CalibrationProgress(pipeline::calibration::GaProgress<Reporter>);

impl CalibrationProgress {
    /// Progress of `runs` runs of at most `generations` generations each.
    pub fn new(runs: usize, generations: usize) -> Self {
        let mut reporter = Reporter::new();
        reporter.begin("calibrate", runs as u64 * (generations as u64 + 1));
        Self(pipeline::calibration::GaProgress::new(
            reporter,
            runs,
            generations,
        ))
    }

    /// Ends the display.
    pub fn finish(&mut self) {
        self.0.progress_mut().end("");
    }
}

impl calibrate::ManyObserver for CalibrationProgress {
    fn on_generation(&mut self, problem: usize, stats: &calibrate::GenerationStats) {
        self.0.on_generation(problem, stats);
    }

    fn on_finish(
        &mut self,
        problem: usize,
        result: &Result<calibrate::Solution, calibrate::CalibrateError>,
    ) {
        self.0.on_finish(problem, result);
    }
}
