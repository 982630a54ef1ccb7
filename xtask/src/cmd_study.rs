//! `cargo xtask study ...`: generate the virtual driving-simulator study; realism statistics of
//! any trace file.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use dataset::ReadOptions;
use dataset::study::{Study, StudyConfigRaw};
use traces::{Advisory, Route};

/// Study commands.
#[derive(Debug, Subcommand)]
pub enum StudyCmd {
    /// Generate the virtual study: DIR/study.parquet (or .csv), DIR/route.toml, DIR/advisories/.
    Generate(GenerateArgs),
    /// Realism statistics of a trace file (cruise acceleration spread, sign changes, tracking).
    Stats(StatsArgs),
}

/// Arguments of `study generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Seed: same seed, same bytes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of participants (each drives twice), 1–1000000 and as many as fit in 4 GiB by
    /// the estimate of docs/cli.md (about 900 on the built-in route).
    #[arg(long, default_value_t = 36, value_parser = crate::cmd_ranges::count::<1, 1_000_000>)]
    participants: usize,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Write CSV instead of Parquet.
    #[arg(long)]
    csv: bool,
}

/// Arguments of `study stats`.
#[derive(Debug, Args)]
pub struct StatsArgs {
    /// Trace file.
    file: PathBuf,
    /// Route file, when the trace leaves route channels out.
    #[arg(long)]
    route: Option<PathBuf>,
}

/// Generates the study on `route` with the EDM advisories.
fn generate_study(route: &Route, participants: usize, seed: u64) -> anyhow::Result<Study> {
    let advisories: Vec<Advisory> = pipeline::data::study_advisories(route)?
        .into_iter()
        .map(|(_, a)| a)
        .collect();
    let config = StudyConfigRaw {
        participants,
        ..StudyConfigRaw::default()
    }
    .check()?;
    Ok(dataset::study::generate(route, &advisories, &config, seed)?)
}

/// Average speed, m/s, that the memory estimate assumes for a drive of the route: below the
/// default study's slowest kept drives, so that the estimate errs high.
const ESTIMATE_SPEED_MPS: f64 = 8.0;

/// Bytes a study of `participants` holds at its peak, estimated: every run's samples (route
/// length / [`ESTIMATE_SPEED_MPS`] / step) three times over — the raw runs, the kept ones and
/// the table they are written as. Refused when above the budget, before anything is simulated.
fn check_study_size(route: &Route, participants: usize) -> anyhow::Result<()> {
    let raw = StudyConfigRaw::default();
    let samples = route.length_m() / ESTIMATE_SPEED_MPS / raw.dt_s;
    let per_participant =
        raw.runs_per_participant as f64 * samples * crate::cmd_ranges::RUN_SAMPLE_BYTES * 3.0;
    let most = (crate::cmd_ranges::MEMORY_BUDGET as f64 / per_participant) as u64;
    crate::cmd_ranges::within_budget(
        "--participants",
        participants,
        participants as f64 * per_participant,
        "runs",
        most,
    )
}

/// Runs a study subcommand.
pub fn run(cmd: StudyCmd) -> anyhow::Result<()> {
    match cmd {
        StudyCmd::Generate(a) => {
            let started = std::time::Instant::now();
            let route = pipeline::data::study_route()?;
            check_study_size(&route, a.participants)?;
            let study = generate_study(&route, a.participants, a.seed)?;
            let secs = started.elapsed().as_secs_f64();
            std::fs::create_dir_all(&a.out)
                .with_context(|| format!("creating {}", a.out.display()))?;
            let traces = a
                .out
                .join(if a.csv { "study.csv" } else { "study.parquet" });
            dataset::write_runs(&traces, &study.runs)?;
            dataset::write_route(a.out.join("route.toml"), &route)?;
            let adv_dir = a.out.join("advisories");
            std::fs::create_dir_all(&adv_dir)?;
            for (name, adv) in pipeline::data::study_advisories(&route)? {
                dataset::write_advisory(adv_dir.join(format!("{name}.csv")), &adv)?;
            }
            let raw = study.assignments.len();
            println!(
                "{}: {} runs kept of {} raw ({} participants), generated in {:.2} s",
                traces.display(),
                study.runs.len(),
                raw,
                study.participants.len(),
                secs
            );
            for r in &study.removed {
                println!("removed {}: {}", r.run_id, r.reason);
            }
            Ok(())
        }
        StudyCmd::Stats(a) => {
            let route = a.route.as_ref().map(dataset::read_route).transpose()?;
            let opts = ReadOptions {
                route: route.as_ref(),
                ..ReadOptions::default()
            };
            // Run by run: each run is reduced to its figures and cruise accelerations as read.
            let mut stats = dataset::study::stats::RealismBuilder::new(
                &dataset::study::stats::CruiseRules::default(),
            );
            for check in dataset::RunStream::open(&a.file, &opts)? {
                stats.push(&check?.result?);
            }
            print!("{}", stats.finish());
            Ok(())
        }
    }
}
