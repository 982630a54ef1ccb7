//! `cargo xtask`: the project's command line. Every subcommand is a thin layer over the library
//! crates; `anyhow` is used here and nowhere else.

mod cmd_traces;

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
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Traces(c) => cmd_traces::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
