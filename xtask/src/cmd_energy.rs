//! `cargo xtask energy`: the energy of every run of a trace file for one vehicle, by FASTSim or
//! the closed-form road-load model (or both), as a table on the terminal and a CSV file.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use dataset::{ReadOptions, TableColumn};
use energy::{EnergyModel, EnergyReport, RoadLoadModel};

/// Which backend computes the energy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// NREL's FASTSim vehicle simulator (fastsim-core).
    Fastsim,
    /// The closed-form road-load model (a preset matching a FASTSim vehicle).
    RoadLoad,
    /// Both, one row each, with the road-load model's difference from FASTSim.
    Both,
}

/// Arguments of `energy`.
#[derive(Debug, Args)]
pub struct EnergyArgs {
    /// Trace file (Parquet or CSV) whose runs are scored, or a directory of them (name order).
    #[arg(long, required_unless_present = "list_vehicles")]
    data: Option<PathBuf>,
    /// Score only shard K of N of the files (contiguous blocks; docs/scale.md), writing
    /// `energy.part-K-of-N.csv`; `merge OUT/energy.csv` joins the parts.
    #[arg(long, value_parser = crate::shard::parse)]
    shard: Option<crate::shard::Shard>,
    /// Route file, for trace files without the route channels.
    #[arg(long)]
    route: Option<PathBuf>,
    /// Vehicle: a name from `--list-vehicles`, or (FASTSim) a FASTSim vehicle file (.yaml).
    #[arg(long, required_unless_present = "list_vehicles")]
    vehicle: Option<String>,
    /// Backend.
    #[arg(long, value_enum, default_value_t = Backend::Fastsim)]
    backend: Backend,
    /// Output folder; `energy.csv` is written into it (atomically).
    #[arg(long, default_value = "target/energy")]
    out: PathBuf,
    /// Exit with a failure when the vehicle cannot follow a run (it is reported either way).
    #[arg(long)]
    strict: bool,
    /// List the vehicles each backend knows, and exit.
    #[arg(long)]
    list_vehicles: bool,
}

/// Runs `energy`; the exit code is non-zero when a run could not be scored (or, with
/// `--strict`, was not followed).
pub fn run(a: &EnergyArgs) -> anyhow::Result<ExitCode> {
    if a.list_vehicles {
        list_vehicles()?;
        return Ok(ExitCode::SUCCESS);
    }
    let (Some(data), Some(vehicle)) = (&a.data, &a.vehicle) else {
        anyhow::bail!("give --data FILE and --vehicle NAME (or --list-vehicles)");
    };
    let models = models(vehicle, a.backend)?;
    let route = a.route.as_ref().map(dataset::read_route).transpose()?;
    let opts = ReadOptions {
        route: route.as_ref(),
        ..ReadOptions::default()
    };
    let mut rows: Vec<Row> = Vec::new();
    let mut runs = 0usize;
    let files = crate::shard::dataset_files(std::slice::from_ref(data))?;
    for (_, file) in crate::shard::select(a.shard, &files) {
        // Run by run: memory is one run and one batch (and a row per run scored).
        for check in dataset::RunStream::open(&file, &opts)? {
            let run = check?.result?;
            runs += 1;
            for m in &models {
                let result = match &route {
                    Some(r) => m.run_energy(&run, r),
                    None => energy::SpeedTrace::from_run(&run).and_then(|t| m.trace_energy(&t)),
                };
                rows.push(Row {
                    run_id: run.run_id().to_owned(),
                    driver_id: run.driver_id().to_owned(),
                    backend: m.backend(),
                    vehicle: m.vehicle().to_owned(),
                    result: result.map_err(|e| e.to_string()),
                });
            }
        }
    }
    print!("{}", table(&rows, a.backend == Backend::Both));
    std::fs::create_dir_all(&a.out)?;
    let path = crate::shard::output(a.shard, &a.out.join("energy.csv"));
    write_csv(&path, &rows)?;
    let failed = rows.iter().filter(|r| r.result.is_err()).count();
    let missed = rows
        .iter()
        .filter(|r| r.result.as_ref().is_ok_and(|e| !e.followed()))
        .count();
    println!(
        "{}: {} runs, {} rows; {} not followed, {} failed",
        path.display(),
        runs,
        rows.len(),
        missed,
        failed
    );
    for r in &rows {
        if let Err(e) = &r.result {
            eprintln!("error: run {} ({}): {e}", r.run_id, r.backend);
        } else if let Ok(rep) = &r.result
            && let Some(miss) = &rep.trace_miss
        {
            eprintln!(
                "warning: run {}: {} cannot follow the trace ({}): {miss}",
                r.run_id, rep.vehicle, r.backend
            );
        }
    }
    Ok(if failed > 0 || (a.strict && missed > 0) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

struct Row {
    run_id: String,
    driver_id: String,
    backend: &'static str,
    vehicle: String,
    result: Result<EnergyReport, String>,
}

fn models(vehicle: &str, backend: Backend) -> anyhow::Result<Vec<Box<dyn EnergyModel>>> {
    let fastsim = || -> anyhow::Result<Box<dyn EnergyModel>> {
        let path = Path::new(vehicle);
        Ok(if vehicle.ends_with(".yaml") && path.is_file() {
            Box::new(energy::FastSim::from_file(path)?)
        } else {
            Box::new(energy::FastSim::named(vehicle)?)
        })
    };
    let road_load = || -> anyhow::Result<Box<dyn EnergyModel>> {
        Ok(Box::new(RoadLoadModel::preset(vehicle)?))
    };
    Ok(match backend {
        Backend::Fastsim => vec![fastsim()?],
        Backend::RoadLoad => vec![road_load()?],
        Backend::Both => vec![fastsim()?, road_load()?],
    })
}

fn list_vehicles() -> anyhow::Result<()> {
    let presets: Vec<&str> = energy::presets::all().iter().map(|(k, _)| *k).collect();
    println!(
        "FASTSim vehicles shipped in fastsim-core (--backend fastsim; also any FASTSim .yaml file):"
    );
    println!(
        "  {:<40} {:<15} {:>8} {:>9}  road-load preset",
        "name", "powertrain", "mass kg", "power kW"
    );
    for s in energy::shipped_vehicles() {
        let v = energy::FastSim::named(&s.key)?;
        println!(
            "  {:<40} {:<15} {:>8.0} {:>9.0}  {}",
            s.key,
            v.powertrain().name(),
            v.mass_kg(),
            v.propulsion_power_w() / 1e3,
            if presets.contains(&s.key.as_str()) {
                "yes"
            } else {
                "-"
            }
        );
    }
    println!(
        "road-load presets (--backend road-load): {}",
        presets.join(", ")
    );
    Ok(())
}

fn table(rows: &[Row], both: bool) -> String {
    let mut s = format!(
        "{:<16} {:<9} {:>8} {:>9} {:>8} {:>9} {:>9} {:>10} {:>9}{}\n",
        "run",
        "backend",
        "dist m",
        "fuel L",
        "L/100km",
        "batt kWh",
        "kWh/100km",
        "wheel kWh",
        "followed",
        if both { "   vs FASTSim" } else { "" }
    );
    let mut last_fastsim: Option<(&str, f64)> = None;
    for r in rows {
        match &r.result {
            Ok(e) => {
                let vs = match (both, r.backend, last_fastsim) {
                    (true, "road-load", Some((id, total))) if id == r.run_id && total != 0.0 => {
                        format!("   {:+6.1} %", 100.0 * (e.total_kwh() / total - 1.0))
                    }
                    _ => String::new(),
                };
                if r.backend == "fastsim" {
                    last_fastsim = Some((&r.run_id, e.total_kwh()));
                }
                s += &format!(
                    "{:<16} {:<9} {:>8.1} {:>9.4} {:>8.2} {:>9.4} {:>9.2} {:>10.4} {:>9}{}\n",
                    r.run_id,
                    r.backend,
                    e.distance_m,
                    e.fuel_l,
                    e.fuel_l_per_100km,
                    e.battery_kwh,
                    e.battery_kwh_per_100km,
                    e.wheel_positive_kwh,
                    if e.followed() { "yes" } else { "NO" },
                    vs
                );
            }
            Err(_) => s += &format!("{:<16} {:<9} failed (see below)\n", r.run_id, r.backend),
        }
    }
    s
}

fn write_csv(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    let text = |f: &dyn Fn(&Row) -> String| TableColumn::Text(rows.iter().map(f).collect());
    let num = |f: &dyn Fn(&EnergyReport) -> f64| {
        TableColumn::Float(
            rows.iter()
                .map(|r| r.result.as_ref().map_or(f64::NAN, f))
                .collect(),
        )
    };
    let miss = |f: &dyn Fn(&energy::TraceMiss) -> f64| {
        num(&|e: &EnergyReport| e.trace_miss.as_ref().map_or(0.0, f))
    };
    let columns = [
        ("run_id", text(&|r| r.run_id.clone())),
        ("driver_id", text(&|r| r.driver_id.clone())),
        ("backend", text(&|r| r.backend.to_owned())),
        ("vehicle", text(&|r| r.vehicle.clone())),
        (
            "status",
            text(&|r| match &r.result {
                Ok(e) if e.followed() => "ok".to_owned(),
                Ok(_) => "trace-miss".to_owned(),
                Err(e) => format!("error: {e}"),
            }),
        ),
        ("duration_s", num(&|e| e.duration_s)),
        ("distance_m", num(&|e| e.distance_m)),
        ("fuel_l", num(&|e| e.fuel_l)),
        ("fuel_l_per_100km", num(&|e| e.fuel_l_per_100km)),
        ("fuel_kwh", num(&|e| e.fuel_kwh)),
        ("battery_kwh", num(&|e| e.battery_kwh)),
        ("battery_kwh_per_100km", num(&|e| e.battery_kwh_per_100km)),
        ("wheel_positive_kwh", num(&|e| e.wheel_positive_kwh)),
        ("wheel_negative_kwh", num(&|e| e.wheel_negative_kwh)),
        ("aux_kwh", num(&|e| e.aux_kwh)),
        ("miss_steps", miss(&|m| m.steps as f64)),
        (
            "miss_max_speed_deficit_mps",
            miss(&|m| m.max_speed_deficit_mps),
        ),
        (
            "miss_max_power_deficit_kw",
            miss(&|m| m.max_power_deficit_kw),
        ),
        (
            "miss_distance_shortfall_m",
            miss(&|m| m.distance_shortfall_m),
        ),
    ];
    dataset::write_table(path, &columns)?;
    Ok(())
}
