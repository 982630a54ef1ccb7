//! `cargo xtask traces check`: validate trace files (and a route) and summarise each run.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use dataset::{ReadOptions, check_runs, read_route};
use traces::{RunRules, RunRulesRaw};

/// Trace-file commands.
#[derive(Debug, Subcommand)]
pub enum TracesCmd {
    /// Validate trace files (Parquet or CSV) and print a summary per run, or the errors.
    Check(CheckArgs),
}

/// Arguments of `traces check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Trace files to check.
    files: Vec<PathBuf>,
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
    for file in &a.files {
        match check_runs(file, &opts) {
            Err(e) => {
                failed = true;
                eprintln!("error: {e}");
            }
            Ok(checks) => {
                let bad = checks.iter().filter(|c| c.result.is_err()).count();
                println!(
                    "{}: {} runs, {} valid, {} invalid",
                    file.display(),
                    checks.len(),
                    checks.len() - bad,
                    bad
                );
                println!(
                    "  {:<16} {:>8} {:>10} {:>11} {:>17}",
                    "run", "samples", "duration", "distance", "speed range"
                );
                for c in &checks {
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
                            println!("  {:<16} rows {}–{}: INVALID", c.run_id, c.rows.0, c.rows.1);
                            eprintln!("error: {e}");
                        }
                    }
                }
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
