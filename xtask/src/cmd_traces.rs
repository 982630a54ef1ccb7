//! `cargo xtask traces check`: validate trace files (and a route) and summarise each run.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use dataset::{ReadOptions, RunStream, TableColumn, read_route};
use traces::{RunRules, RunRulesRaw};

/// Trace-file commands.
#[derive(Debug, Subcommand)]
pub enum TracesCmd {
    /// Validate trace files (Parquet or CSV) and print a summary per run, or the errors.
    Check(CheckArgs),
    /// Write a large synthetic trace file: the runs of a template file repeated under new run
    /// ids until a row count is reached, written run by run (for docs/scale.md's measurements).
    Synth(SynthArgs),
}

/// Arguments of `traces synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Template trace file whose runs are repeated (read whole: keep it small).
    #[arg(long)]
    from: PathBuf,
    /// Rows to write at least (whole runs), 1–10^10.
    #[arg(long, value_parser = crate::cmd_ranges::count::<1, 10_000_000_000>)]
    rows: usize,
    /// Output trace file (.parquet or .csv).
    #[arg(long)]
    out: PathBuf,
    /// Route file, for a template without the route channels.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Put before every run id (run ids must be unique across the files of a dataset).
    #[arg(long, default_value = "")]
    id_prefix: String,
}

/// Arguments of `traces check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Trace files to check (a directory: its .parquet, .pq and .csv files in name order).
    files: Vec<PathBuf>,
    /// Check only shard K of N of the files (contiguous blocks in order; docs/scale.md); the
    /// report, if any, goes to its part file `NAME.part-K-of-N.EXT`.
    #[arg(long, value_parser = crate::shard::parse)]
    shard: Option<crate::shard::Shard>,
    /// Also write a table with one row per run (.csv or .parquet): file, rows, figures, status.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Route file: checked itself, and used to derive absent route channels.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Allowed deviation of a step from the run's step, as a fraction of it (finite, in [0, 1)).
    #[arg(long, default_value_t = RunRules::DEFAULT.step_tolerance(), value_parser = fraction_below_one)]
    step_tolerance: f64,
    /// Shortest usable run, s (finite, ≥ 0).
    #[arg(long, default_value_t = RunRules::DEFAULT.min_duration_s(), value_parser = non_negative)]
    min_duration: f64,
    /// Allowed |err − (v − v_ref)|, m/s (finite, ≥ 0).
    #[arg(long, default_value_t = RunRules::DEFAULT.err_tolerance_mps(), value_parser = non_negative)]
    err_tolerance: f64,
}

/// A finite number ≥ 0: NaN would turn a comparison-based check off, and a negative tolerance
/// would refuse every run.
fn non_negative(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(format!("{s} is out of range: must be finite and ≥ 0"))
    }
}

/// A finite number in [0, 1): a step deviation of a whole step or more would accept a repeated
/// or a doubled time stamp.
fn fraction_below_one(s: &str) -> Result<f64, String> {
    let x = non_negative(s)?;
    if x < 1.0 {
        Ok(x)
    } else {
        Err(format!("{s} is out of range: must be < 1"))
    }
}

/// Runs a traces subcommand; the exit code is non-zero when anything is invalid.
pub fn run(cmd: TracesCmd) -> anyhow::Result<ExitCode> {
    match cmd {
        TracesCmd::Check(a) => check(&a),
        TracesCmd::Synth(a) => synth(&a).map(|()| ExitCode::SUCCESS),
    }
}

fn check(a: &CheckArgs) -> anyhow::Result<ExitCode> {
    if a.files.is_empty() && a.route.is_none() {
        anyhow::bail!("nothing to check: give trace files and/or --route FILE");
    }
    let mut failed = false;
    let route = match &a.route {
        Some(p) => match read_route(p) {
            Ok(r) => {
                println!(
                    "{}: route {:?}, {:.0} m, {} zones, {} stops ({} lights): ok",
                    p.display(),
                    r.name(),
                    r.length_m(),
                    r.zones().len(),
                    r.stops().len(),
                    r.signals().len()
                );
                Some(r)
            }
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::FAILURE);
            }
        },
        None => None,
    };
    let opts = ReadOptions {
        route: route.as_ref(),
        rules: RunRulesRaw {
            step_tolerance: a.step_tolerance,
            min_duration_s: a.min_duration,
            err_tolerance_mps: a.err_tolerance,
        }
        .check()?,
    };
    let files = crate::shard::dataset_files(&a.files)?;
    let mut report = Report::default();
    for (_, file) in crate::shard::select(a.shard, &files) {
        // Run by run: memory is one run and one batch, whatever the file's size.
        let stream = match RunStream::open(&file, &opts) {
            Ok(s) => s,
            Err(e) => {
                failed = true;
                eprintln!("error: {e}");
                continue;
            }
        };
        println!("{}:", file.display());
        println!(
            "  {:<16} {:>8} {:>10} {:>11} {:>17}",
            "run", "samples", "duration", "distance", "speed range"
        );
        let (mut runs, mut bad) = (0usize, 0usize);
        for c in stream {
            let c = match c {
                Ok(c) => c,
                Err(e) => {
                    failed = true;
                    eprintln!("error: {e}");
                    break;
                }
            };
            runs += 1;
            report.push(&file, &c);
            match &c.result {
                Ok(r) => {
                    let (lo, hi) = r.speed_range();
                    println!(
                        "  {:<16} {:>8} {:>8.1} s {:>9.1} m {:>6.2}–{:<6.2} m/s",
                        r.run_id(),
                        r.len(),
                        r.duration_s(),
                        r.distance_m(),
                        lo,
                        hi
                    );
                }
                Err(e) => {
                    failed = true;
                    bad += 1;
                    println!("  {:<16} rows {}–{}: INVALID", c.run_id, c.rows.0, c.rows.1);
                    eprintln!("error: {e}");
                }
            }
        }
        println!(
            "{}: {} runs, {} valid, {} invalid",
            file.display(),
            runs,
            runs - bad,
            bad
        );
    }
    if let Some(out) = &a.report {
        let path = crate::shard::output(a.shard, out);
        let n = report.run_id.len();
        report.write(&path)?;
        println!("{}: {n} runs reported", path.display());
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// `--report`: one row per run checked.
#[derive(Default)]
struct Report {
    file: Vec<String>,
    run_id: Vec<String>,
    first_row: Vec<i64>,
    last_row: Vec<i64>,
    samples: Vec<i64>,
    duration_s: Vec<f64>,
    distance_m: Vec<f64>,
    v_min_mps: Vec<f64>,
    v_max_mps: Vec<f64>,
    status: Vec<String>,
}

impl Report {
    fn push(&mut self, file: &std::path::Path, c: &dataset::RunCheck) {
        self.file.push(file.display().to_string());
        self.run_id.push(c.run_id.clone());
        self.first_row.push(c.rows.0 as i64);
        self.last_row.push(c.rows.1 as i64);
        match &c.result {
            Ok(r) => {
                let (lo, hi) = r.speed_range();
                self.samples.push(r.len() as i64);
                self.duration_s.push(r.duration_s());
                self.distance_m.push(r.distance_m());
                self.v_min_mps.push(lo);
                self.v_max_mps.push(hi);
                self.status.push("ok".to_owned());
            }
            Err(e) => {
                self.samples.push((c.rows.1 + 1 - c.rows.0) as i64);
                for v in [
                    &mut self.duration_s,
                    &mut self.distance_m,
                    &mut self.v_min_mps,
                    &mut self.v_max_mps,
                ] {
                    v.push(f64::NAN);
                }
                self.status.push(format!("invalid: {e}"));
            }
        }
    }

    fn write(self, path: &std::path::Path) -> anyhow::Result<()> {
        dataset::write_table(
            path,
            &[
                ("file", TableColumn::Text(self.file)),
                ("run_id", TableColumn::Text(self.run_id)),
                ("first_row", TableColumn::Int(self.first_row)),
                ("last_row", TableColumn::Int(self.last_row)),
                ("samples", TableColumn::Int(self.samples)),
                ("duration_s", TableColumn::Float(self.duration_s)),
                ("distance_m", TableColumn::Float(self.distance_m)),
                ("v_min_mps", TableColumn::Float(self.v_min_mps)),
                ("v_max_mps", TableColumn::Float(self.v_max_mps)),
                ("status", TableColumn::Text(self.status)),
            ],
        )?;
        Ok(())
    }
}

fn synth(a: &SynthArgs) -> anyhow::Result<()> {
    let route = a.route.as_ref().map(read_route).transpose()?;
    let template = dataset::read_runs(
        &a.from,
        &ReadOptions {
            route: route.as_ref(),
            ..ReadOptions::default()
        },
    )?;
    if template.is_empty() {
        anyhow::bail!("{}: no run to repeat", a.from.display());
    }
    let mut w = dataset::TraceWriter::create(&a.out)?;
    let (mut rows, mut runs) = (0usize, 0usize);
    while rows < a.rows {
        let t = &template[runs % template.len()];
        let run = traces::Run::new(
            format!("{}{}-{runs:08}", a.id_prefix, t.run_id()),
            t.driver_id(),
            t.channels().clone(),
            &RunRules::default(),
        )?;
        rows += run.len();
        runs += 1;
        w.push(run)?;
    }
    w.finish()?;
    println!("{}: {runs} runs, {rows} rows", a.out.display());
    Ok(())
}
