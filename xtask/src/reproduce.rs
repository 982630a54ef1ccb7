//! `cargo xtask reproduce`: the argument parsing, progress display and file output around
//! `pipeline::run`, and the regression check against `fixtures/reproduce/`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::Args;
use pipeline::{DataSource, PlanRaw, SplitSpec};

use crate::output::Staging;

/// Arguments of `reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Recorded runs to use instead of the virtual study (.parquet or .csv).
    #[arg(long, requires = "route")]
    data: Option<PathBuf>,
    /// Route file of the recorded runs.
    #[arg(long, requires = "data")]
    route: Option<PathBuf>,
    /// Output folder (replaced as a whole when the run succeeds).
    #[arg(long, default_value = "target/reproduce")]
    out: PathBuf,
    /// A reduced configuration (fewer participants, generations, epochs) for CI.
    #[arg(long)]
    quick: bool,
    /// Compare results.json with the expected values in fixtures/reproduce/ and fail on a
    /// difference beyond tolerance.
    #[arg(long, conflicts_with = "bless")]
    check: bool,
    /// Rewrite the expected values in fixtures/reproduce/ from this run.
    #[arg(long)]
    bless: bool,
    /// Seed of everything random (study, split, GA, training).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How runs are split: `paper` (test runs drawn at random, every other run fits the models,
    /// a fixed number of epochs), `paper-tail` (the same, early stopping on the last tenth of
    /// each training run), `runs` (validation runs held out whole for early stopping) or
    /// `participants` (no test participant in training at all).
    #[arg(long, value_enum, default_value_t = Split::Paper)]
    split: Split,
    /// The LSTM's acceleration input: `recorded` (the paper's) or `backward-difference` (of
    /// its speeds, exactly as its closed-loop rollout computes it).
    #[arg(long, value_enum, default_value_t = Accel::Recorded)]
    accel: Accel,
    /// Give the LSTM the SPaT input: the time until the light ahead changes phase, from the
    /// route's programs, capped at this many seconds in (0, 3600] (the flag alone: 60). Off by
    /// default, as in the paper; its measured effect is in docs/lstmed.md.
    #[arg(long, num_args = 0..=1, default_missing_value = "60", value_parser = crate::cmd_ranges::spat_cap)]
    spat: Option<f64>,
    /// Noise on the LSTM's training inputs (scaled units; 0, the paper's setting, by default);
    /// its measured effect is in docs/lstmed.md.
    #[arg(long, default_value_t = 0.0)]
    input_noise: f64,
    /// Also feed the LSTM's decoder the advisory and light phase of each horizon step (what a
    /// connected vehicle knows ahead). Off by default, as in the paper; its measured effect is
    /// in docs/lstmed.md.
    #[arg(long)]
    decoder_known: bool,
    /// The energy stage's vehicle: a road-load preset (`2012-ford-fusion`,
    /// `2016-toyota-prius-two`, `2020-chevrolet-bolt-ev-thrml`, `2022-renault-zoe-ze50-r135`).
    #[arg(long, default_value = pipeline::energy::DEFAULT_VEHICLE)]
    vehicle: String,
    /// Rounds of closed-loop training after the first (0: none, the paper's): the model drives
    /// from recorded states along the training runs and is fine-tuned on those drives' windows
    /// beside the recorded ones (docs/lstmed.md, "Closed-loop training").
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=10))]
    dad_rounds: u64,
    /// Fine-tuning epochs per closed-loop round.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    dad_epochs: u64,
    /// Steps (model samples, 1 s) each closed-loop drive lasts.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
    dad_steps: u64,
    /// A closed-loop drive starts every this many model samples along each training run.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
    dad_every: u64,
    /// Also evaluate the hybrid (the EDM with the LSTM's bounded residual on its acceleration,
    /// docs/hybrid.md) in protocols 2 and 3; the value is the bound R in m/s² (0–3; 0.5 when
    /// the flag is given without one; give none with --hybrid-select choosing R, its default
    /// target).
    // `Some(None)`: the bare flag, told apart from an explicit R for `--hybrid-select`.
    #[arg(long, num_args = 0..=1, value_name = "R")]
    hybrid: Option<Option<f64>>,
    /// The hybrid's bound on a 5-s forecast's steps after its first, m/s² (0–3; default: R).
    /// A drive takes one model step at a time, so only R bounds it (docs/hybrid.md); with
    /// `--hybrid`, and none with `--hybrid-select-target horizon`, which chooses it.
    #[arg(long, value_name = "R_H", requires = "hybrid")]
    hybrid_horizon: Option<f64>,
    /// GA population of every run's calibration, 10–100000 (at least the named calibrations
    /// that seed generation 0; default: the plan's reference budget, full 40, quick 24;
    /// `cargo xtask calibrate` defaults to 50). With --ga-generations, at most 10^7 evaluations
    /// per run.
    #[arg(long, value_parser = crate::cmd_calibrate::population)]
    ga_population: Option<usize>,
    /// Most GA generations of every run's calibration, 0–100000 (0: the initial population
    /// only; default: the plan's, full 80, quick 20; `cargo xtask calibrate` defaults to 32).
    #[arg(long, value_parser = crate::cmd_ranges::count::<0, 100_000>)]
    ga_generations: Option<usize>,
    /// Lane arithmetic of the calibration's GA costs: f64 (the reference plans', bit for bit
    /// the scalar engine's) or f32 (the laws in f32, each fit re-scored in f64; the default of
    /// `cargo xtask calibrate`). docs/calibrate.md measures both.
    #[arg(long, value_enum, default_value_t = crate::cmd_calibrate::PrecisionArg::F64)]
    ga_precision: crate::cmd_calibrate::PrecisionArg,
    /// How the hybrid's trained residual is trained (docs/hybrid.md); with `--hybrid`.
    #[arg(long, value_enum, default_value_t = HybridScheme::DaggerOnly)]
    hybrid_scheme: HybridScheme,
    /// Also the hybrid whose backbone is refitted to each test run with the LSTM's residual in
    /// the loop (docs/hybrid.md), minimising the speed RMSE in time (the EDM calibration's
    /// objective; the default) or in position; with `--hybrid`.
    #[arg(
        long,
        value_enum,
        num_args = 0..=1,
        default_missing_value = "time",
        value_name = "OBJECTIVE",
        requires = "hybrid"
    )]
    hybrid_joint: Option<JointObjective>,
    /// The advise stage's designers as hybrids: each training participant's EDM the backbone
    /// of the LSTM's residual bounded by R m/s² (0–3; 0.5 when given without one;
    /// docs/advisory.md). Default: the EDMs alone.
    #[arg(long, num_args = 0..=1, default_missing_value = "0.5", value_name = "R")]
    hybrid_designers: Option<f64>,
    /// GA population of the joint fit, 4–1000; with `--hybrid-joint`.
    #[arg(long, default_value_t = 24, value_parser = crate::cmd_ranges::count::<4, 1000>, requires = "hybrid_joint")]
    hybrid_joint_population: usize,
    /// GA generations of the joint fit, 0–1000; with `--hybrid-joint`.
    #[arg(long, default_value_t = 16, value_parser = crate::cmd_ranges::count::<0, 1000>, requires = "hybrid_joint")]
    hybrid_joint_generations: usize,
    /// Choose the hybrid's bound before the test runs are seen (docs/hybrid.md): the smallest
    /// of these comma-separated bounds (m/s², ascending, each 0–3; 0.5,1,2,3 when given without
    /// a list; given once) whose 5-s forecasts on the validation runs (training runs when the
    /// split has none) are within --hybrid-select-ratio × the EDM's. With `--hybrid` (no
    /// value).
    // The bare flag's list is `pipeline::eval::select::DEFAULT_BOUNDS` (a unit test checks).
    #[arg(
        long,
        num_args = 0..=1,
        value_delimiter = ',',
        default_missing_value = "0.5,1,2,3",
        value_name = "R1,R2,...",
        action = clap::ArgAction::Set,
        requires = "hybrid"
    )]
    hybrid_select: Option<Vec<f64>>,
    /// The selection rule's ratio to the EDM's 5-s speed RMSE, in (0, 10]; with
    /// `--hybrid-select`.
    #[arg(long, default_value_t = pipeline::eval::select::DEFAULT_FORECAST_RATIO, value_parser = select_ratio, requires = "hybrid_select")]
    hybrid_select_ratio: f64,
    /// Most runs the bound is chosen on, 1–1000, evenly spaced over the validation runs (over
    /// the training runs when the split has none) that have at least one window; with
    /// `--hybrid-select`.
    #[arg(long, default_value_t = pipeline::eval::select::DEFAULT_RUNS, value_parser = crate::cmd_ranges::count::<1, 1000>, requires = "hybrid_select")]
    hybrid_select_runs: usize,
    /// Which bound --hybrid-select chooses: `bound`, R itself (the default), or `horizon`, the
    /// bound of a forecast's later steps, R kept (the drives then do not depend on the
    /// candidate); with `--hybrid-select`.
    #[arg(long, value_enum, default_value_t = SelectTarget::Bound, requires = "hybrid_select")]
    hybrid_select_target: SelectTarget,
}

/// The bounds `--hybrid-select-target` names (`pipeline::eval::select::Target`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SelectTarget {
    /// R, of every step.
    Bound,
    /// The bound of a forecast's steps after its first.
    Horizon,
}

/// A selection ratio in (0, `pipeline::eval::select::MAX_FORECAST_RATIO`].
fn select_ratio(s: &str) -> Result<f64, String> {
    crate::cmd_ranges::real_in(s, 0.0, true, pipeline::eval::select::MAX_FORECAST_RATIO)
}

/// The joint fit's objectives of the command line (`hybrid::Objective`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum JointObjective {
    /// Speed RMSE in time.
    Time,
    /// Speed RMSE in position.
    Position,
}

/// The trained residual's schemes of the command line (`hybrid::Scheme`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HybridScheme {
    /// Teacher forcing on the recorded states.
    Teacher,
    /// Teacher forcing, then DAgger-style rounds on the hybrid's own states.
    Dagger,
    /// DAgger-style rounds only, from the backbone's drives.
    DaggerOnly,
}

/// The split choices of the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// The paper's: every non-test run fits the models, for a fixed number of epochs.
    Paper,
    /// Every non-test run fits; early stopping on the last tenth of each.
    PaperTail,
    /// Validation runs held out whole (full: 6, quick: 3).
    Runs,
    /// By participant (full: 2 test and 3 validation participants; quick: 1 and 1).
    Participants,
}

// `--spat` alone (here and on `lstmed train`) stands for the library's default cap.
const _: () = assert!(traces::learn::DEFAULT_SPAT_CAP_S == 60.0);

/// The acceleration-input choices of the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Accel {
    /// The recorded `a_mps2` channel.
    Recorded,
    /// The 1-s backward difference of the speed.
    BackwardDifference,
}

/// The expected-values file of the quick or the full reference plan.
pub fn expected_path(quick: bool) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures/reproduce")
        .join(if quick {
            "expected-quick.json"
        } else {
            "expected-full.json"
        })
}

/// The reference plan the arguments start from: quick or full.
fn base_plan(a: &ReproduceArgs) -> PlanRaw {
    if a.quick {
        PlanRaw::quick()
    } else {
        PlanRaw::full()
    }
}

/// The plan the arguments describe.
pub fn plan_of(a: &ReproduceArgs) -> PlanRaw {
    let base = base_plan(a);
    let source = match (&a.data, &a.route) {
        (Some(runs), Some(route)) => DataSource::Files {
            runs: runs.clone(),
            route: route.clone(),
        },
        _ => base.source.clone(),
    };
    let n_test = match base.split {
        SplitSpec::RunTail { n_test, .. }
        | SplitSpec::Run { n_test, .. }
        | SplitSpec::Participant { n_test, .. } => n_test,
    };
    let split = match a.split {
        Split::Paper => base.split,
        Split::PaperTail => SplitSpec::RunTail {
            n_test,
            val_fraction: pipeline::plan::VAL_FRACTION,
        },
        Split::Runs => SplitSpec::Run {
            n_test,
            n_val: if a.quick { 3 } else { 6 },
        },
        Split::Participants => SplitSpec::Participant {
            n_test: if a.quick { 1 } else { 2 },
            n_val: if a.quick { 1 } else { 3 },
        },
    };
    PlanRaw {
        source,
        seed: a.seed,
        input_noise: a.input_noise,
        decoder_known: a.decoder_known,
        vehicle: a.vehicle.clone(),
        closed_loop_training: (a.dad_rounds > 0).then_some(pipeline::plan::DadPlan {
            rounds: a.dad_rounds as usize,
            every_steps: a.dad_every as usize,
            steps: a.dad_steps as usize,
            epochs: a.dad_epochs as usize,
        }),
        split,
        hybrid: a.hybrid.map(|r| pipeline::plan::HybridConfigRaw {
            bound_mps2: r.unwrap_or(pipeline::plan::HybridConfigRaw::default().bound_mps2),
            horizon_bound_mps2: a.hybrid_horizon,
            residual: Some(pipeline::plan::ResidualTrainingRaw {
                scheme: match a.hybrid_scheme {
                    HybridScheme::Teacher => pipeline::plan::ResidualScheme::TeacherForcing,
                    HybridScheme::Dagger => pipeline::plan::ResidualScheme::Dagger,
                    HybridScheme::DaggerOnly => pipeline::plan::ResidualScheme::DaggerOnly,
                },
                ..pipeline::plan::ResidualTrainingRaw::default()
            }),
            joint: a.hybrid_joint.map(|o| pipeline::plan::JointFitRaw {
                population: a.hybrid_joint_population,
                generations: a.hybrid_joint_generations,
                objective: match o {
                    JointObjective::Time => pipeline::plan::JointObjective::Time,
                    JointObjective::Position => pipeline::plan::JointObjective::Position,
                },
                ..pipeline::plan::JointFitRaw::default()
            }),
        }),
        hybrid_designers: a.hybrid_designers,
        hybrid_select: a
            .hybrid_select
            .as_ref()
            .map(|bounds| pipeline::eval::select::SelectRaw {
                target: match a.hybrid_select_target {
                    SelectTarget::Bound => pipeline::eval::select::Target::Bound,
                    SelectTarget::Horizon => pipeline::eval::select::Target::Horizon,
                },
                bounds: bounds.clone(),
                forecast_ratio: a.hybrid_select_ratio,
                runs: a.hybrid_select_runs,
            }),
        accel: match a.accel {
            Accel::Recorded => traces::learn::AccelInput::Recorded,
            Accel::BackwardDifference => traces::learn::AccelInput::BackwardDifference,
        },
        spat_cap_s: a.spat,
        population: a.ga_population.unwrap_or(base.population),
        generations: a.ga_generations.unwrap_or(base.generations),
        ga_precision: a.ga_precision.into(),
        ..base
    }
}

/// Runs `reproduce`.
pub fn run(a: &ReproduceArgs) -> anyhow::Result<std::process::ExitCode> {
    let chosen = a.hybrid_select.as_ref().map(|_| a.hybrid_select_target);
    if let (Some(Some(r)), Some(SelectTarget::Bound)) = (a.hybrid, chosen) {
        anyhow::bail!(
            "--hybrid {r} with --hybrid-select: the selection chooses the bound; give --hybrid \
             without a value"
        );
    }
    if let (Some(h), Some(SelectTarget::Horizon)) = (a.hybrid_horizon, chosen) {
        anyhow::bail!(
            "--hybrid-horizon {h} with --hybrid-select-target horizon: the selection chooses \
             the horizon bound; leave --hybrid-horizon out"
        );
    }
    let plan = plan_of(a).check()?;
    if (a.check || a.bless) && !plan.is_reference() {
        let mut drop = Vec::new();
        if a.data.is_some() {
            drop.push("--data/--route".to_owned());
        }
        if a.seed != 1 {
            drop.push(format!("--seed {}", a.seed));
        }
        if a.input_noise != 0.0 {
            drop.push(format!("--input-noise {}", a.input_noise));
        }
        if a.decoder_known {
            drop.push("--decoder-known".to_owned());
        }
        if a.split != Split::Paper {
            drop.push("--split".to_owned());
        }
        if a.accel != Accel::Recorded {
            drop.push("--accel".to_owned());
        }
        if a.spat.is_some() {
            drop.push("--spat".to_owned());
        }
        let base = base_plan(a);
        if let Some(p) = a.ga_population.filter(|&p| p != base.population) {
            drop.push(format!("--ga-population {p}"));
        }
        if let Some(g) = a.ga_generations.filter(|&g| g != base.generations) {
            drop.push(format!("--ga-generations {g}"));
        }
        if a.ga_precision != crate::cmd_calibrate::PrecisionArg::F64 {
            drop.push("--ga-precision".to_owned());
        }
        if a.dad_rounds > 0 {
            drop.push("--dad-rounds".to_owned());
        }
        if a.hybrid.is_some() {
            drop.push("--hybrid".to_owned());
        }
        if a.hybrid_designers.is_some() {
            drop.push("--hybrid-designers".to_owned());
        }
        if a.vehicle != pipeline::energy::DEFAULT_VEHICLE {
            drop.push(format!("--vehicle {}", a.vehicle));
        }
        anyhow::bail!(
            "--check and --bless concern the reference plans only (the virtual study, seed 1, \
             no input noise, the reference GA budget): drop {}",
            drop.join(", ")
        );
    }
    let mut progress = crate::progress::Reporter::new();
    let outcome = pipeline::run(&plan, &mut progress)?;

    let staging = Staging::new(&a.out)?;
    write_outcome(staging.dir(), &outcome)?;
    let out = staging.commit()?;
    println!(
        "{}: report.md, results.json and figures written",
        out.display()
    );

    let expected = expected_path(a.quick);
    if a.bless {
        dataset::atomic::write_bytes_atomic(
            &expected,
            outcome.results.expected_json()?.as_bytes(),
        )?;
        println!("blessed {}", expected.display());
    }
    if a.check {
        let want = std::fs::read_to_string(&expected)
            .with_context(|| format!("reading {}", expected.display()))?;
        let diffs = pipeline::check::against_expected(
            &outcome.results,
            &want,
            &expected.display().to_string(),
        )?;
        if diffs.is_empty() {
            println!(
                "check: results match {} within tolerance",
                expected.display()
            );
        } else {
            eprintln!(
                "check: {} values differ from {}:",
                diffs.len(),
                expected.display()
            );
            for d in &diffs {
                eprintln!("  {d}");
            }
            return Ok(std::process::ExitCode::FAILURE);
        }
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// Writes every file of a reproduction into `dir`.
fn write_outcome(dir: &Path, o: &pipeline::Outcome) -> anyhow::Result<()> {
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        dataset::atomic::write_bytes_atomic(&dir.join(name), bytes)
            .with_context(|| format!("writing {name}"))
    };
    write("results.json", o.results.to_json()?.as_bytes())?;
    write("report.md", o.report.as_bytes())?;
    dataset::write_table(dir.join("calibration.csv"), &o.calibration.table())?;
    o.training.trained.save(&dir.join("model"))?;
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures)?;
    for f in &o.figures {
        write(&format!("figures/{}.png", f.name), &f.figure.png)?;
        write(&format!("figures/{}.svg", f.name), f.figure.svg.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        a: ReproduceArgs,
    }

    fn plan(args: &[&str]) -> PlanRaw {
        let cli = Cli::try_parse_from(std::iter::once("reproduce").chain(args.iter().copied()))
            .expect("arguments");
        plan_of(&cli.a)
    }

    #[test]
    fn the_bound_selection_reaches_the_plan() {
        assert_eq!(plan(&["--hybrid"]).hybrid_select, None);
        // The bare flag is the default bound, a value is that bound.
        let bound = |args: &[&str]| plan(args).hybrid.map(|h| h.bound_mps2);
        assert_eq!(bound(&["--hybrid"]), Some(0.5));
        assert_eq!(bound(&["--hybrid", "2"]), Some(2.0));
        assert_eq!(bound(&[]), None);
        let bare = plan(&["--hybrid", "--hybrid-select"]);
        assert_eq!(
            bare.hybrid_select,
            Some(pipeline::eval::select::SelectRaw::default())
        );
        let listed = plan(&[
            "--hybrid",
            "--hybrid-select",
            "1,2",
            "--hybrid-select-ratio",
            "0.8",
            "--hybrid-select-runs",
            "3",
        ]);
        assert_eq!(
            listed.hybrid_select,
            Some(pipeline::eval::select::SelectRaw {
                target: pipeline::eval::select::Target::Bound,
                bounds: vec![1.0, 2.0],
                forecast_ratio: 0.8,
                runs: 3,
            })
        );
        // A repeated flag is refused, not appended to the list.
        for again in [&["--hybrid-select"][..], &["--hybrid-select", "1,2"][..]] {
            let mut args = vec!["reproduce", "--hybrid"];
            args.extend_from_slice(again);
            args.extend(["--hybrid-select", "3"]);
            let err = Cli::try_parse_from(&args).expect_err("repeated");
            assert_eq!(
                err.kind(),
                clap::error::ErrorKind::ArgumentConflict,
                "{args:?}"
            );
        }
        // The horizon bound, and the selection of it with R given.
        let h = plan(&["--hybrid", "0.5", "--hybrid-horizon", "2"]).hybrid;
        assert_eq!(
            h.map(|h| (h.bound_mps2, h.horizon_bound_mps2)),
            Some((0.5, Some(2.0)))
        );
        assert_eq!(
            plan(&["--hybrid"]).hybrid.map(|h| h.horizon_bound_mps2),
            Some(None)
        );
        let target = plan(&[
            "--hybrid",
            "1",
            "--hybrid-select",
            "--hybrid-select-target",
            "horizon",
        ]);
        assert_eq!(
            target.hybrid_select.map(|s| s.target),
            Some(pipeline::eval::select::Target::Horizon)
        );
        assert_eq!(target.hybrid.map(|h| h.bound_mps2), Some(1.0));
        // A bare flag before another flag takes no value.
        let before = plan(&["--hybrid-select", "--hybrid"]);
        assert_eq!(
            before.hybrid_select.map(|s| s.bounds),
            Some(pipeline::eval::select::DEFAULT_BOUNDS.to_vec())
        );
    }
}
