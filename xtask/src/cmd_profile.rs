//! `cargo xtask edm profile`: calibrate the EDM to chosen runs, then slice the fit cost along
//! one gene (the others held at their calibrated values) to see whether the data pin it down.
//! The computation lives in `edm` (`cost_profile`, `advisory_from_speed_limit`); this is the
//! command line around it.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use dataset::{ReadOptions, TableColumn};
use edm::{EdmFit, EdmFitByPosition, ProfilePoint, RunFit};
use traces::{Advisory, AdvisoryBasis, Route, Run};

use crate::cmd_calibrate::Basis;

/// What the EDM is fitted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Reference {
    /// The advisory each run displayed, rebuilt from its `v_ref_mps` channel.
    Advisory,
    /// The route's posted speed limit over position (`edm::advisory_from_speed_limit`).
    Limit,
}

/// The cost the GA minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Objective {
    /// Speed RMSE sample by sample in time (`EdmFit`, the toolkit's objective).
    Time,
    /// Speed RMSE at the same positions (`edm::EdmFitByPosition`).
    Position,
}

/// One advisory per run: its own displayed one, or the route's limit for every run.
pub fn reference_advisories(
    route: &Route,
    runs: &[Run],
    reference: Reference,
    basis: AdvisoryBasis,
) -> anyhow::Result<Vec<Advisory>> {
    match reference {
        Reference::Limit => {
            let adv = edm::advisory_from_speed_limit(route)?;
            Ok(vec![adv; runs.len()])
        }
        Reference::Advisory => runs
            .iter()
            .map(|r| {
                edm::advisory_from_run(r, basis)
                    .with_context(|| format!("rebuilding the advisory of run {}", r.run_id()))
            })
            .collect(),
    }
}

/// Arguments of `edm profile`.
#[derive(Debug, Args)]
pub struct ProfileArgs {
    /// Trace file with the runs (.parquet or .csv).
    #[arg(long)]
    data: PathBuf,
    /// Route file the runs were driven on.
    #[arg(long)]
    route: PathBuf,
    /// Run ids to profile, comma-separated (default: every run).
    #[arg(long, value_delimiter = ',')]
    runs: Vec<String>,
    /// Genes to profile, comma-separated (names of `edm::GENES`).
    #[arg(long, value_delimiter = ',', default_value = "delta")]
    gene: Vec<String>,
    /// Evenly spaced grid points over each gene's bounds, both ends included, 2–10000.
    #[arg(long, default_value_t = 25, value_parser = crate::cmd_ranges::count::<2, 10_000>)]
    points: usize,
    /// Extra gene values to evaluate besides the grid, comma-separated (e.g. 1,3,5,10), each
    /// finite.
    #[arg(long, value_delimiter = ',', value_parser = crate::cmd_ranges::real)]
    at: Vec<f64>,
    /// What the EDM is fitted against.
    #[arg(long, value_enum, default_value_t = Reference::Advisory)]
    reference: Reference,
    /// The cost the calibration minimises (both are reported along the profile).
    #[arg(long, value_enum, default_value_t = Objective::Time)]
    objective: Objective,
    /// How the displayed advisory is rebuilt from each run (`--reference advisory`).
    #[arg(long, value_enum, default_value_t = Basis::Position)]
    basis: Basis,
    /// GA seed; run `i` of the file uses `calibrate::derive_seed(seed, i)`, as `calibrate` does.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Parameter file for the parameters that are not calibrated (default: `moderate`).
    #[arg(long)]
    base: Option<PathBuf>,
    /// Profile table (.csv or .parquet): one row per run, gene and value.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Calibrated parameters, one row per run, in the format of `calibrate --out`.
    #[arg(long)]
    fits: Option<PathBuf>,
}

/// One run's calibration and its profiles.
struct RunProfile {
    fit: RunFit,
    /// The other objective's cost at the calibrated parameters.
    other_rmse_mps: f64,
    /// Per profiled gene: the time-objective and position-objective profiles.
    profiles: Vec<(usize, Vec<ProfilePoint>, Vec<ProfilePoint>)>,
}

/// Runs `edm profile`.
pub fn run(a: &ProfileArgs) -> anyhow::Result<()> {
    let route = dataset::read_route(&a.route)?;
    let runs = dataset::read_runs(
        &a.data,
        &ReadOptions {
            route: Some(&route),
            ..ReadOptions::default()
        },
    )?;
    let chosen: Vec<usize> = if a.runs.is_empty() {
        (0..runs.len()).collect()
    } else {
        a.runs
            .iter()
            .map(|id| {
                runs.iter()
                    .position(|r| r.run_id() == id)
                    .with_context(|| format!("no run {id} in {}", a.data.display()))
            })
            .collect::<anyhow::Result<_>>()?
    };
    let genes: Vec<usize> = a
        .gene
        .iter()
        .map(|g| {
            edm::GENES
                .iter()
                .position(|n| n == g)
                .with_context(|| format!("no gene {g}; genes are {}", edm::GENES.join(", ")))
        })
        .collect::<anyhow::Result<_>>()?;
    let base = match &a.base {
        Some(p) => crate::cmd_edm::read_params(p)?,
        None => edm::calibration("moderate")?.params,
    };
    // The reference budget in f64 lanes (`EdmFit::new`), as docs/edm.md's profiles were
    // measured: `calibrate --precision f64 --population 40 --generations 80` gives these fits.
    let ga = edm::reference_ga().check()?;
    let advisories = reference_advisories(&route, &runs, a.reference, a.basis.into())?;
    let bounds = edm::gene_bounds();
    let values: Vec<Vec<f64>> = genes
        .iter()
        .map(|&g| {
            let mut v = edm::gene_grid(bounds[g], a.points);
            v.extend(a.at.iter().copied());
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        })
        .collect();

    let one = |i: usize| -> anyhow::Result<RunProfile> {
        let run = &runs[i];
        let fit = EdmFit::new(&route, &advisories[i], run, base);
        let seed = calibrate::derive_seed(a.seed, i);
        let mut silent = calibrate::Silent;
        let sol = match a.objective {
            Objective::Time => calibrate::minimize(&fit, &ga, seed, &mut silent),
            Objective::Position => {
                calibrate::minimize(&EdmFitByPosition(fit.clone()), &ga, seed, &mut silent)
            }
        }
        .with_context(|| format!("calibrating run {}", run.run_id()))?;
        let params = fit.params(&sol.genome)?;
        let other_rmse_mps = match a.objective {
            Objective::Time => edm::position_rmse(&fit, &params),
            Objective::Position => fit.rmse(&params),
        };
        let profiles = genes
            .iter()
            .zip(&values)
            .map(|(&g, v)| {
                Ok((
                    g,
                    edm::cost_profile(&fit, &params, g, v)?,
                    edm::position_cost_profile(&fit, &params, g, v)?,
                ))
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(RunProfile {
            fit: RunFit {
                run_id: run.run_id().to_owned(),
                driver_id: run.driver_id().to_owned(),
                params,
                rmse_mps: sol.cost,
                generations: sol.generations,
                evaluations: sol.evaluations,
                aborted: sol.aborted,
                reevaluated: sol.reevaluated,
                stop: sol.stop,
            },
            other_rmse_mps,
            profiles,
        })
    };
    let started = std::time::Instant::now();
    let results = parallel_map(&chosen, one);
    let results = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    eprintln!(
        "{} runs calibrated and profiled in {:.1} s",
        results.len(),
        started.elapsed().as_secs_f64()
    );

    println!(
        "reference {:?}, objective {:?} (cost columns: time RMSE / position RMSE, m/s)",
        a.reference, a.objective
    );
    for r in &results {
        print_run(r, &a.at);
    }
    print!(
        "{}",
        bound_counts(&results.iter().map(|r| &r.fit).collect::<Vec<_>>())
    );
    if let Some(out) = &a.out {
        dataset::write_table(out, &table(&results, a.reference, a.objective))?;
        println!("{}: profile table", out.display());
    }
    if let Some(path) = &a.fits {
        let fits: Vec<RunFit> = results.iter().map(|r| r.fit.clone()).collect();
        crate::cmd_calibrate::write_fits(path, &fits)?;
        println!("{}: calibrated parameters", path.display());
    }
    Ok(())
}

/// `f` over `items` on every available thread, results in input order. The runs are
/// independent and each GA is seeded by its run index, so the thread count changes nothing.
fn parallel_map<T: Send>(items: &[usize], f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map_or(1, usize::from)
        .min(items.len().max(1));
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&i) = items.get(k) else { break };
                    let r = f(i);
                    out.lock().expect("no worker panicked holding the lock")[k] = Some(r);
                }
            });
        }
    });
    out.into_inner()
        .expect("no worker panicked holding the lock")
        .into_iter()
        .map(|r| r.expect("every item was processed"))
        .collect()
}

fn print_run(r: &RunProfile, at: &[f64]) {
    let g = r.fit.params.to_genome();
    println!(
        "{}: a={:.3} b={:.3} delta={:.3} theta0={:.3} c1={:.3}  cost {:.3} (other objective {:.3})",
        r.fit.run_id, g[0], g[1], g[2], g[3], g[4], r.fit.rmse_mps, r.other_rmse_mps
    );
    for (gene, time, pos) in &r.profiles {
        let name = edm::GENES[*gene];
        let range = |p: &[ProfilePoint]| {
            let best = p
                .iter()
                .min_by(|x, y| x.rmse_mps.total_cmp(&y.rmse_mps))
                .expect("non-empty profile");
            let hi = p
                .iter()
                .map(|x| x.rmse_mps)
                .fold(f64::NEG_INFINITY, f64::max);
            format!(
                "min {:.3} at {:.3}, max {:.3}, range {:.3}",
                best.rmse_mps,
                best.value,
                hi,
                hi - best.rmse_mps
            )
        };
        println!("  {name:<6} time:     {}", range(time));
        println!("  {name:<6} position: {}", range(pos));
        if !at.is_empty() {
            let pick = |p: &[ProfilePoint]| {
                at.iter()
                    .filter_map(|v| p.iter().find(|x| x.value == *v))
                    .map(|x| format!("{}={:.3}", x.value, x.rmse_mps))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            println!("  {name:<6} at (time):     {}", pick(time));
            println!("  {name:<6} at (position): {}", pick(pos));
        }
    }
}

/// How many runs sit at each gene's lower and upper bound: within 1e-6 of the span (as the
/// reproduction's calibration summary counts them), and within 2 % of it ("near", since a GA
/// rarely lands exactly on a bound it is pushing against).
pub fn bound_counts(fits: &[&RunFit]) -> String {
    let mut s = format!(
        "{:<8} {:>9} {:>9} {:>9} {:>9} {:>9}  (of {} runs)\n",
        "gene",
        "median",
        "at lower",
        "at upper",
        "near low",
        "near up",
        fits.len()
    );
    for (g, (name, (lo, hi))) in edm::GENES.iter().zip(edm::gene_bounds()).enumerate() {
        let mut v: Vec<f64> = fits.iter().map(|f| f.params.to_genome()[g]).collect();
        v.sort_by(f64::total_cmp);
        let tol = 1e-6 * (hi - lo);
        let low = v.iter().filter(|x| (**x - lo).abs() <= tol).count();
        let up = v.iter().filter(|x| (**x - hi).abs() <= tol).count();
        let near = 0.02 * (hi - lo);
        let near_low = v.iter().filter(|x| **x - lo <= near).count();
        let near_up = v.iter().filter(|x| hi - **x <= near).count();
        let median = if v.is_empty() {
            f64::NAN
        } else {
            v[v.len() / 2]
        };
        s += &format!("{name:<8} {median:>9.3} {low:>9} {up:>9} {near_low:>9} {near_up:>9}\n");
    }
    let mean = fits.iter().map(|f| f.rmse_mps).sum::<f64>() / fits.len().max(1) as f64;
    s += &format!("mean fit cost {mean:.3} m/s\n");
    s
}

fn table(
    results: &[RunProfile],
    reference: Reference,
    objective: Objective,
) -> Vec<(&'static str, TableColumn)> {
    let mut run_id = Vec::new();
    let mut gene = Vec::new();
    let mut value = Vec::new();
    let mut time = Vec::new();
    let mut pos = Vec::new();
    let mut cal = Vec::new();
    let mut cal_cost = Vec::new();
    for r in results {
        let g = r.fit.params.to_genome();
        for (k, t, p) in &r.profiles {
            for (pt, pp) in t.iter().zip(p) {
                run_id.push(r.fit.run_id.clone());
                gene.push(edm::GENES[*k].to_owned());
                value.push(pt.value);
                time.push(pt.rmse_mps);
                pos.push(pp.rmse_mps);
                cal.push(g[*k]);
                cal_cost.push(r.fit.rmse_mps);
            }
        }
    }
    let n = run_id.len();
    let constant = |s: String| TableColumn::Text(vec![s; n]);
    vec![
        ("run_id", TableColumn::Text(run_id)),
        (
            "reference",
            constant(format!("{reference:?}").to_lowercase()),
        ),
        (
            "objective",
            constant(format!("{objective:?}").to_lowercase()),
        ),
        ("gene", TableColumn::Text(gene)),
        ("value", TableColumn::Float(value)),
        ("rmse_time_mps", TableColumn::Float(time)),
        ("rmse_position_mps", TableColumn::Float(pos)),
        ("calibrated_value", TableColumn::Float(cal)),
        ("calibrated_cost_mps", TableColumn::Float(cal_cost)),
    ]
}
