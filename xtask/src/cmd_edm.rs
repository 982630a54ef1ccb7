//! `cargo xtask edm ...`: the named calibrations, advisory profiles, whole-route simulation,
//! closed-loop evaluation of a data set (`cmd_evaluate`) and cost profiles along a gene
//! (`cmd_profile`).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, Subcommand};
use edm::{EdmParams, EdmParamsRaw, SimOptions};

/// EDM commands.
#[derive(Debug, Subcommand)]
pub enum EdmCmd {
    /// List the 10 named calibrations, mild to aggressive, one per line, name first.
    Calibrations,
    /// Write the advisory profile a calibration produces on a route (CSV, x_m and v_ref_mps).
    Advisory(AdvisoryArgs),
    /// Simulate the EDM following an advisory over a route and write a trace file.
    Simulate(SimulateArgs),
    /// Drive every run of a data set in closed loop with its calibrated parameters (or one set
    /// for all) and score the drives against the recordings, one row per run.
    Evaluate(crate::cmd_evaluate::EvaluateArgs),
    /// Calibrate runs, then profile the fit cost along genes (the others held at their
    /// calibrated values).
    Profile(crate::cmd_profile::ProfileArgs),
}

/// Arguments of `edm advisory`.
#[derive(Debug, Args)]
pub struct AdvisoryArgs {
    /// Route file (TOML).
    #[arg(long)]
    route: PathBuf,
    /// Name of a calibration (see `edm calibrations`).
    #[arg(long)]
    calibration: String,
    /// Output advisory file (CSV).
    #[arg(long)]
    out: PathBuf,
    /// Integration step, s, in [0.001, 10].
    #[arg(long, default_value_t = 0.1, value_parser = crate::cmd_ranges::sim_step)]
    dt: f64,
}

/// Arguments of `edm simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Route file (TOML).
    #[arg(long)]
    route: PathBuf,
    /// Advisory file (CSV with t_s or x_m, and v_ref_mps).
    #[arg(long)]
    advisory: PathBuf,
    /// Name of a calibration (see `edm calibrations`).
    #[arg(long, conflicts_with = "params", required_unless_present = "params")]
    calibration: Option<String>,
    /// Parameter file (TOML with the fields of docs/edm.md).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Output trace file (.parquet or .csv).
    #[arg(long)]
    out: PathBuf,
    /// Sample step, s, in [0.001, 10] (a drive of up to 3600 s at 0.001 s is 3.6 million
    /// samples).
    #[arg(long, default_value_t = 0.1, value_parser = crate::cmd_ranges::sim_step)]
    dt: f64,
    /// Run id written into the trace.
    #[arg(long, default_value = "edm")]
    run_id: String,
}

/// Runs an edm subcommand.
pub fn run(cmd: EdmCmd) -> anyhow::Result<()> {
    match cmd {
        EdmCmd::Calibrations => {
            for c in edm::calibrations() {
                let p = c.params;
                println!(
                    "{:<12} a={:.2} b={:.2} delta={:.2} theta0={:.2} c1={:.2}  {}",
                    c.name,
                    p.a(),
                    p.b(),
                    p.delta(),
                    p.theta0(),
                    p.c1(),
                    c.description
                );
            }
            Ok(())
        }
        EdmCmd::Advisory(a) => {
            let route = dataset::read_route(&a.route)?;
            let cal = edm::calibration(&a.calibration)?;
            let adv = edm::advisory_for_route(&route, &cal.params, a.dt)?;
            dataset::write_advisory(&a.out, &adv)?;
            println!(
                "{}: {} knots, calibration {}",
                a.out.display(),
                adv.knots().len(),
                cal.name
            );
            Ok(())
        }
        EdmCmd::Profile(a) => crate::cmd_profile::run(&a),
        EdmCmd::Evaluate(a) => crate::cmd_evaluate::run(&a),
        EdmCmd::Simulate(a) => {
            let route = dataset::read_route(&a.route)?;
            let advisory = dataset::read_advisory(&a.advisory)?;
            let params = match (&a.calibration, &a.params) {
                (Some(name), _) => edm::calibration(name)?.params,
                (None, Some(p)) => read_params(p)?,
                (None, None) => anyhow::bail!("give --calibration NAME or --params FILE"),
            };
            let opts = SimOptions {
                dt_s: a.dt,
                run_id: a.run_id.clone(),
                driver_id: a.run_id.clone(),
                ..SimOptions::default()
            };
            let run = edm::simulate_run(&route, &advisory, &params, &opts)?;
            dataset::write_runs(&a.out, std::slice::from_ref(&run))?;
            let (lo, hi) = run.speed_range();
            println!(
                "{}: {} samples, {:.1} s, {:.0} m, speed {:.2}–{:.2} m/s, tracking RMSE {:.3} m/s",
                a.out.display(),
                run.len(),
                run.duration_s(),
                run.distance_m(),
                lo,
                hi,
                run.tracking_rmse()
            );
            Ok(())
        }
    }
}

/// Reads an EDM parameter file (TOML, the fields of `EdmParamsRaw`) and checks it.
pub fn read_params(path: &Path) -> anyhow::Result<EdmParams> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let raw: EdmParamsRaw =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    raw.check()
        .with_context(|| format!("checking {}", path.display()))
}
