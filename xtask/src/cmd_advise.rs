//! `cargo xtask advise`: one advisory profile for a route and a vehicle (the speed limit, a
//! paper advisory, the eco profile, or the human-aware design with EDM drivers in the loop),
//! written as an advisory CSV file; `advise evaluate`: the advise stage of the reproduction
//! (data, calibration, the designs and their held-out evaluation) and its table.

use std::path::PathBuf;

use advisory::{AdvisoryParams, DesignRaw, PerfectFollower, human_aware_from, predict};
use anyhow::Context;
use clap::{Args, Subcommand};
use energy::RoadLoadModel;
use pipeline::advise::{EdmDriver, PAPER_ADVISORY};

use crate::cmd_ranges::real_in;

/// Longest travel-time budget, s (a day).
pub const MAX_BUDGET_S: f64 = 86_400.0;

fn budget(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, true, MAX_BUDGET_S)
}

fn quantile(s: &str) -> Result<f64, String> {
    real_in(s, 0.0, false, 1.0)
}

/// Arguments of `advise` (one profile).
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct AdviseArgs {
    /// `evaluate`: the reproduction's advise stage and its table.
    #[command(subcommand)]
    cmd: Option<AdviseCmd>,
    /// Route file (TOML).
    #[arg(long, required = false)]
    route: Option<PathBuf>,
    /// Vehicle: a road-load preset (`cargo xtask energy --list-vehicles`).
    #[arg(long, default_value = pipeline::advise::ELECTRIC_VEHICLE)]
    vehicle: String,
    /// `limit`, `edm:NAME` (a built-in calibration's profile), `eco` or `human-aware`.
    #[arg(long, default_value = "eco")]
    method: String,
    /// Drivers of `human-aware`: comma-separated `edm:NAME` (built-in calibrations), or
    /// `all` for every built-in calibration.
    #[arg(long, default_value = "all")]
    drivers: String,
    /// Travel-time budget, s, in (0, 86400]: of perfect following for `eco` (default: the
    /// perfect-following time of `edm:moderate`), of the drivers' time statistic for
    /// `human-aware` (default: their mean time under `edm:moderate`).
    #[arg(long, value_parser = budget)]
    time_budget: Option<f64>,
    /// `human-aware`: design for this quantile of the drivers, in [0, 1], instead of the mean.
    #[arg(long, value_parser = quantile)]
    quantile: Option<f64>,
    /// Output advisory file (CSV, the format `dataset` reads), written atomically.
    #[arg(long, default_value = "advisory.csv")]
    out: PathBuf,
}

/// Subcommands of `advise`.
#[derive(Debug, Subcommand)]
pub enum AdviseCmd {
    /// Design and evaluate every advisory on held-out virtual participants (the advise stage
    /// of `reproduce`, after its data and calibration stages; no LSTM training).
    Evaluate(EvaluateArgs),
}

/// Arguments of `advise evaluate`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("oracle_kind").args(["oracle_designers", "truth_designers"])))]
pub struct EvaluateArgs {
    /// The reduced (quick) study instead of the full one.
    #[arg(long)]
    quick: bool,
    /// Timing rounds of the human-aware design (the lights' windows planned at the
    /// designers' measured delay; docs/advisory.md; default: the design's default, 0).
    #[arg(long)]
    timing_rounds: Option<usize>,
    /// Evaluations of the design's knot refinement (CMA-ES over per-section speed scales;
    /// default: the design's default, 0 = off).
    #[arg(long)]
    refine_evaluations: Option<usize>,
    /// Bisections on the time price per shape of the human-aware design (0–30; default: the
    /// design's default, 6).
    #[arg(long)]
    bisection_steps: Option<usize>,
    /// Noise draws per designer (their EDM with its residual noise on its training run added
    /// to the advisory; 0: the deterministic EDMs, the stage's default).
    #[arg(long, default_value_t = pipeline::advise::DESIGN_NOISE_SEEDS)]
    designer_noise_seeds: u64,
    /// ORACLE, an upper bound (never a design method): design with the held-out
    /// participants' own stochastic drivers, on seeds disjoint from the evaluation's.
    #[arg(long, conflicts_with = "designer_noise_seeds")]
    oracle_designers: bool,
    /// ORACLE on the designers' side, an upper bound: design with the training participants'
    /// own stochastic drivers (what a perfect driver model of them could give).
    #[arg(long, conflicts_with = "designer_noise_seeds")]
    truth_designers: bool,
    /// Seeds per participant of `--oracle-designers` or `--truth-designers`, 1–128.
    #[arg(long, default_value_t = pipeline::advise::ORACLE_SEEDS, requires = "oracle_kind")]
    oracle_seeds: u64,
    /// Also write the diagnostic loss split under eco and human-aware (held-out drives by
    /// light stop, and with the noise or offset switched off) to `advise.md`.
    #[arg(long)]
    loss_split: bool,
    /// Output folder: `advise.md` (the table) and `advise.json` (every number).
    #[arg(long, default_value = "target/advise")]
    out: PathBuf,
}

/// Runs `advise`.
pub fn run(a: &AdviseArgs) -> anyhow::Result<()> {
    if let Some(AdviseCmd::Evaluate(e)) = &a.cmd {
        return evaluate(e);
    }
    let Some(route_path) = &a.route else {
        anyhow::bail!("give --route FILE (or use `advise evaluate`)");
    };
    let route = dataset::read_route(route_path)?;
    let model = RoadLoadModel::preset(&a.vehicle)?;
    let veh = model.params();
    let params = AdvisoryParams::default();
    let perfect = PerfectFollower::default();
    let paper = || -> anyhow::Result<traces::Advisory> {
        let c = edm::calibration(PAPER_ADVISORY)?;
        Ok(edm::advisory_for_route(&route, &c.params, 0.1)?)
    };
    let advisory = match a.method.as_str() {
        "limit" => advisory::limit(&route, veh, &params)?.advisory,
        "eco" => {
            let t = match a.time_budget {
                Some(t) => t,
                None => predict(&route, veh, &paper()?, &[perfect], None)?.time_s,
            };
            advisory::eco(&route, veh, &params, t)?.advisory
        }
        "human-aware" => {
            let drivers = drivers(&a.drivers)?;
            let paper = paper()?;
            let t = match a.time_budget {
                Some(t) => t,
                None => predict(&route, veh, &paper, &drivers, a.quantile)?.time_s,
            };
            let design = DesignRaw {
                quantile: a.quantile,
                ..DesignRaw::default()
            }
            .check()?;
            // As the reproduction: the eco profile at the paper advisory's perfect-following
            // time is a candidate, so the design is never worse for the drivers than it.
            let paper_t = predict(&route, veh, &paper, &[perfect], None)?.time_s;
            let eco = advisory::eco(&route, veh, &params, paper_t)?;
            let ha = human_aware_from(&route, veh, &params, &drivers, t, &design, &[eco])?;
            let p = &ha.prediction;
            println!(
                "human-aware for {} drivers: predicted {:.4} kWh, {:.1} s (budget {t:.1} s); \
                 accel {} m/s², decel {} m/s², green margin {} s, λ = {:.0} J/s",
                drivers.len(),
                p.energy_j / energy::J_PER_KWH,
                p.time_s,
                ha.params.accel_mps2(),
                ha.params.decel_mps2(),
                ha.params.green_margin_s(),
                ha.plan.time_price_j_per_s.unwrap_or(0.0)
            );
            ha.plan.advisory
        }
        m => match m.strip_prefix("edm:") {
            Some(name) => {
                let c = edm::calibration(name)?;
                edm::advisory_for_route(&route, &c.params, 0.1)?
            }
            None => anyhow::bail!("--method {m:?}: must be limit, edm:NAME, eco or human-aware"),
        },
    };
    let s = predict(&route, veh, &advisory, &[perfect], None)?;
    println!(
        "{}: perfect following {:.1} s, {:.4} kWh ({}), red crossings {}",
        a.method,
        s.time_s,
        s.energy_j / energy::J_PER_KWH,
        a.vehicle,
        s.red_crossings
    );
    dataset::write_advisory(&a.out, &advisory)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!("{} written", a.out.display());
    Ok(())
}

/// `edm:NAME,…` or `all` as EDM drivers.
fn drivers(list: &str) -> anyhow::Result<Vec<EdmDriver>> {
    if list.trim() == "all" {
        return Ok(edm::calibrations()
            .iter()
            .map(|c| EdmDriver {
                id: c.name.to_owned(),
                params: c.params,
                noise: None,
            })
            .collect());
    }
    list.split(',')
        .map(|item| {
            let item = item.trim();
            let Some(name) = item.strip_prefix("edm:") else {
                anyhow::bail!("--drivers item {item:?}: must be edm:NAME or all");
            };
            let c = edm::calibration(name)?;
            Ok(EdmDriver {
                id: c.name.to_owned(),
                params: c.params,
                noise: None,
            })
        })
        .collect()
}

/// The stage's options from the flags: the EDM designers unless `--oracle-designers` or
/// `--truth-designers`.
fn stage_options(e: &EvaluateArgs) -> pipeline::advise::StageOptions {
    use pipeline::advise::Designers;
    pipeline::advise::StageOptions {
        designers: if e.oracle_designers {
            Designers::Oracle {
                seeds: e.oracle_seeds,
            }
        } else if e.truth_designers {
            Designers::TrainingTruth {
                seeds: e.oracle_seeds,
            }
        } else {
            Designers::Edm {
                noise_seeds: e.designer_noise_seeds,
            }
        },
        loss_split: e.loss_split,
    }
}

fn evaluate(e: &EvaluateArgs) -> anyhow::Result<()> {
    // The design's settings are checked before any work.
    let d = DesignRaw::default();
    let design = DesignRaw {
        timing_rounds: e.timing_rounds.unwrap_or(d.timing_rounds),
        refine_evaluations: e.refine_evaluations.unwrap_or(d.refine_evaluations),
        bisection_steps: e.bisection_steps.unwrap_or(d.bisection_steps),
        ..d
    }
    .check()?;
    let raw = if e.quick {
        pipeline::PlanRaw::quick()
    } else {
        pipeline::PlanRaw::full()
    };
    let plan = raw.check()?;
    let started = std::time::Instant::now();
    let data = pipeline::data::load(&plan)?;
    let learning = pipeline::learning::prepare(&plan, &data)?;
    let calibration = pipeline::calibration::run(&plan, &data, &mut pipeline::Silent)?;
    let t_cal = started.elapsed().as_secs_f64();
    let advise = pipeline::advise::run_opts(
        &plan,
        &data,
        &learning,
        &calibration,
        None,
        &design,
        &stage_options(e),
    )?;
    let t_adv = started.elapsed().as_secs_f64() - t_cal;
    let mut md = String::new();
    pipeline::report::advise_section(&mut md, &advise.results);
    pipeline::report::loss_split_section(&mut md, &advise.loss_split);
    print!("{md}");
    println!("data and calibration {t_cal:.1} s, advise {t_adv:.1} s");
    std::fs::create_dir_all(&e.out)?;
    dataset::atomic::write_bytes_atomic(&e.out.join("advise.md"), md.as_bytes())?;
    let json = serde_json::to_string_pretty(&advise.results)? + "\n";
    dataset::atomic::write_bytes_atomic(&e.out.join("advise.json"), json.as_bytes())?;
    println!("{}: advise.md, advise.json written", e.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use pipeline::advise::{Designers, StageOptions};

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        e: EvaluateArgs,
    }

    fn parse(args: &[&str]) -> Result<EvaluateArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("evaluate").chain(args.iter().copied())).map(|c| c.e)
    }

    #[test]
    fn the_oracle_is_off_unless_asked_for() {
        let e = parse(&["--quick"]).expect("parse");
        assert!(!e.oracle_designers);
        assert_eq!(stage_options(&e), StageOptions::default());
        assert_eq!(
            stage_options(&e).designers,
            Designers::Edm { noise_seeds: 0 }
        );
        let e = parse(&["--oracle-designers"]).expect("parse");
        assert_eq!(
            stage_options(&e).designers,
            Designers::Oracle {
                seeds: pipeline::advise::SEEDS
            }
        );
        let e = parse(&["--oracle-designers", "--oracle-seeds", "5"]).expect("parse");
        assert_eq!(stage_options(&e).designers, Designers::Oracle { seeds: 5 });
        // The seed count alone does not turn the oracle on, and the oracle is not noisy EDMs.
        assert!(parse(&["--oracle-seeds", "5"]).is_err());
        assert!(parse(&["--oracle-designers", "--designer-noise-seeds", "2"]).is_err());
        // The training participants' own drivers: the same seed count, never with the oracle
        // of the held-out side or with noisy EDMs.
        let e = parse(&["--truth-designers", "--oracle-seeds", "7"]).expect("parse");
        assert_eq!(
            stage_options(&e).designers,
            Designers::TrainingTruth { seeds: 7 }
        );
        assert!(parse(&["--truth-designers", "--oracle-designers"]).is_err());
        assert!(parse(&["--truth-designers", "--designer-noise-seeds", "2"]).is_err());
    }
}
