//! `cargo xtask`: the project's command line. Every subcommand is a thin layer over the library
//! crates; `anyhow` is used here and nowhere else.

mod cmd_advise;
mod cmd_calibrate;
mod cmd_edm;
mod cmd_energy;
mod cmd_evaluate;
mod cmd_lstmed;
mod cmd_profile;
mod cmd_ranges;
mod cmd_study;
mod cmd_traces;
mod output;
mod progress;
mod reproduce;
mod shard;

use clap::{Parser, Subcommand};

/// Modelling how a human driver responds to a speed advisory: data checks, models, the study.
#[derive(Debug, Parser)]
#[command(name = "cargo xtask", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Trace files: check them against the trace format.
    #[command(subcommand)]
    Traces(cmd_traces::TracesCmd),
    /// The Enhanced Driver Model: calibrations, advisory profiles, simulation.
    #[command(subcommand)]
    Edm(cmd_edm::EdmCmd),
    /// Fit the EDM to every run of a trace file with the genetic algorithm.
    Calibrate(cmd_calibrate::CalibrateArgs),
    /// The virtual driving-simulator study: generate it; realism statistics of any trace file.
    #[command(subcommand)]
    Study(cmd_study::StudyCmd),
    /// The LSTM encoder-decoder: train, predict, roll out, sweep.
    #[command(subcommand)]
    Lstmed(cmd_lstmed::LstmedCmd),
    /// Energy of every run of a trace file for a vehicle (FASTSim or the road-load model).
    Energy(cmd_energy::EnergyArgs),
    /// Merge the part files that commands run with `--shard K/N` wrote into one output, in K
    /// order (docs/scale.md).
    Merge(shard::MergeArgs),
    /// An advisory profile for a route and a vehicle (limit, paper, eco, human-aware), or
    /// `advise evaluate`: every advisory designed and driven by held-out participants.
    Advise(cmd_advise::AdviseArgs),
    /// Reproduce the study end to end: data, calibration, training, the three protocols,
    /// report.md, results.json and figures.
    Reproduce(reproduce::ReproduceArgs),
}

/// Exit status after a write to a closed pipe: 128 + SIGPIPE (13), what a shell reports for a
/// program that the signal ended.
const BROKEN_PIPE_EXIT: i32 = 141;

/// Rust ignores SIGPIPE, so `println!` into a closed pipe (`xtask … | head -1`) panics; end
/// quietly with the conventional status instead, as `cat` or `grep` do. Any other panic keeps
/// the default report.
fn exit_quietly_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let text = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if text.contains("Broken pipe") {
            std::process::exit(BROKEN_PIPE_EXIT);
        }
        default(info);
    }));
}

fn main() -> std::process::ExitCode {
    exit_quietly_on_broken_pipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Traces(c) => cmd_traces::run(c),
        Command::Edm(c) => cmd_edm::run(c).map(|()| std::process::ExitCode::SUCCESS),
        Command::Calibrate(a) => cmd_calibrate::run(&a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Study(c) => cmd_study::run(c).map(|()| std::process::ExitCode::SUCCESS),
        Command::Lstmed(c) => cmd_lstmed::run(c).map(|()| std::process::ExitCode::SUCCESS),
        Command::Energy(a) => cmd_energy::run(&a),
        Command::Merge(a) => shard::merge(&a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Advise(a) => cmd_advise::run(&a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Reproduce(a) => reproduce::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each cause once: the library errors already embed
/// their source in their own message, which `{:#}` would repeat.
fn message(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}
