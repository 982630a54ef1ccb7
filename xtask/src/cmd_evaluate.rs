//! `cargo xtask edm evaluate`: the EDM drives every run of a data set in closed loop, with each
//! run's calibrated parameters (or one parameter set for all), scored against the recording;
//! read run by run and sharded like `calibrate` (docs/scale.md).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use dataset::ReadOptions;
use edm::EdmParams;
use pipeline::fleet::EvaluatedRun;

use crate::cmd_calibrate::Basis;

/// Arguments of `edm evaluate`.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Trace file with the runs to drive (.parquet or .csv), or a directory of them (name order).
    #[arg(long)]
    data: PathBuf,
    /// Drive only shard K of N of the files (contiguous blocks; docs/scale.md), writing the
    /// part file `NAME.part-K-of-N.EXT` of `--out`; `merge` joins the parts.
    #[arg(long, value_parser = crate::shard::parse)]
    shard: Option<crate::shard::Shard>,
    /// Route file the runs were driven on.
    #[arg(long)]
    route: PathBuf,
    /// Table of per-run parameters, as `calibrate` writes it (`run_id` and the genes); every run
    /// must have a row.
    #[arg(long, conflicts_with_all = ["calibration", "params"])]
    fits: Option<PathBuf>,
    /// One named calibration for every run (see `edm calibrations`).
    #[arg(long, conflicts_with = "params")]
    calibration: Option<String>,
    /// One parameter file for every run (TOML, the fields of docs/edm.md).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Parameter file for the parameters a `--fits` table does not hold (default: `moderate`,
    /// as `calibrate` uses).
    #[arg(long, requires = "fits")]
    base: Option<PathBuf>,
    /// What the model drives against: each run's displayed advisory, or the route's speed limit.
    #[arg(long, value_enum, default_value_t = crate::cmd_profile::Reference::Advisory)]
    reference: crate::cmd_profile::Reference,
    /// How each run's advisory is rebuilt from its `v_ref_mps` channel.
    #[arg(long, value_enum, default_value_t = Basis::Position)]
    basis: Basis,
    /// Output table, one row per run (.csv or .parquet).
    #[arg(long)]
    out: PathBuf,
}

/// Where each run's parameters come from.
enum Source {
    /// Per run, by id.
    Fits(PathBuf, BTreeMap<String, EdmParams>),
    /// The same for every run.
    One(EdmParams),
}

/// Runs `edm evaluate`.
pub fn run(a: &EvaluateArgs) -> anyhow::Result<()> {
    let route = dataset::read_route(&a.route)?;
    let source = match (&a.fits, &a.calibration, &a.params) {
        (Some(path), _, _) => {
            let base = match &a.base {
                Some(p) => crate::cmd_edm::read_params(p)?,
                None => edm::calibration("moderate")?.params,
            };
            Source::Fits(path.clone(), pipeline::fleet::read_fit_params(path, &base)?)
        }
        (None, Some(name), _) => Source::One(edm::calibration(name)?.params),
        (None, None, Some(p)) => Source::One(crate::cmd_edm::read_params(p)?),
        (None, None, None) => {
            anyhow::bail!("give --fits TABLE, --calibration NAME or --params FILE")
        }
    };
    let limit = match a.reference {
        crate::cmd_profile::Reference::Advisory => None,
        crate::cmd_profile::Reference::Limit => Some(edm::advisory_from_speed_limit(&route)?),
    };
    let opts = ReadOptions {
        route: Some(&route),
        ..ReadOptions::default()
    };
    let files = crate::shard::dataset_files(std::slice::from_ref(&a.data))?;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    for (_, file) in crate::shard::select(a.shard, &files) {
        for check in dataset::RunStream::open(&file, &opts)? {
            let run = check?.result?;
            let id = run.run_id().to_owned();
            let params = match &source {
                Source::One(p) => p,
                Source::Fits(path, by_run) => by_run.get(&id).with_context(|| {
                    format!(
                        "run {id} of {} has no row in the parameter table {}",
                        file.display(),
                        path.display()
                    )
                })?,
            };
            let advisory = match &limit {
                Some(l) => l.clone(),
                None => edm::advisory_from_run(&run, a.basis.into())
                    .with_context(|| format!("rebuilding the advisory of run {id}"))?,
            };
            let scores = pipeline::fleet::edm_closed_loop(&route, &run, &advisory, params)
                .with_context(|| format!("driving run {id}"))?;
            rows.push(EvaluatedRun {
                run_id: id,
                driver_id: run.driver_id().to_owned(),
                scores,
            });
        }
    }
    let out = crate::shard::output(a.shard, &a.out);
    dataset::write_table(&out, &pipeline::fleet::evaluation_table(&rows))?;
    let n = rows.len().max(1) as f64;
    let mean = |g: fn(&EvaluatedRun) -> f64| rows.iter().map(g).sum::<f64>() / n;
    let count = |g: fn(&EvaluatedRun) -> usize| rows.iter().map(g).sum::<usize>();
    println!(
        "{}: {} runs driven in {:.1} s; mean speed RMSE {:.3} m/s in time, {:.3} in position, \
         mean |arrival error| {:.1} s; {} red crossings, {} signs not served, {} unfinished",
        out.display(),
        rows.len(),
        started.elapsed().as_secs_f64(),
        mean(|r| r.scores.v_rmse),
        mean(|r| r.scores.v_rmse_position),
        mean(|r| r.scores.arrival_delta_s.abs()),
        count(|r| r.scores.violations.red_crossings),
        count(|r| r.scores.violations.signs_not_served),
        count(|r| r.scores.violations.unfinished),
    );
    Ok(())
}
