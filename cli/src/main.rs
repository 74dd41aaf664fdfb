//! railcosim: the command line. Thin glue between the libraries and the user.
//! Exit codes: 0 success; 1 a run or check failed; 2 bad input.

/// println! that ends the process quietly when stdout is closed (e.g. `| head`)
/// instead of panicking.
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if writeln!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(0);
        }
    }};
}

/// print! with the same closed-stdout handling as [`outln!`].
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if write!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(0);
        }
    }};
}

mod bench;
mod commands;
mod conclusions;
mod distributed;
mod logcmd;
mod plot;
mod study;
mod sweep;

use clap::{Parser, Subcommand};
pub use railcosim_cli::{CliError, ScenarioArgs};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "railcosim",
    version,
    about = "Co-simulation of high-speed trains crossing railway bridges, for ride comfort"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a crossing and print the ride-comfort summary.
    Run(commands::RunArgs),
    /// Natural frequencies and mode descriptions of the vehicle and the bridge.
    Modes {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Print JSON ({"vehicle": [...], "bridge": [...]}).
        #[arg(long)]
        json: bool,
    },
    /// Berg rubber element: calibrated parameters, equivalent values, force-displacement loops.
    Rubber {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Where the loops' CSV and plots go.
        #[arg(long, default_value = "logs")]
        out: String,
    },
    /// Check a scenario file: exit 0 when valid, 2 with every problem named.
    ValidateScenario {
        file: String,
        #[arg(long = "set", value_name = "FIELD=VALUE")]
        set: Vec<String>,
    },
    /// Benchmark: wall time per coupled step and real-time factor, by cars and rail length.
    Bench(bench::BenchArgs),
    /// Run every combination of --vary axes on all cores; one CSV row per run; resumable.
    Sweep(sweep::SweepArgs),
    /// The paper's figures (fig2 … fig21, dominant, all) as CSV, PNG and SVG, with the checks of its conclusions.
    Study(study::StudyArgs),
    /// What a log holds: channels, counts, time span, summary, complete or not.
    Inspect(logcmd::InspectArgs),
    /// Are two logs the same run, message for message; where do they first differ.
    Diff(logcmd::DiffArgs),
    /// Re-run one node against a log's recorded inputs and compare its outputs bit for bit.
    Replay(logcmd::ReplayArgs),
    /// Rewrite a truncated log (a killed logger) into a finished MCAP file.
    Recover(logcmd::RecoverArgs),
    /// The log's plot channels as CSV files.
    Export(logcmd::ExportArgs),
    /// The echo end of the bench's raw Zenoh round trip (internal).
    #[command(hide = true)]
    BenchEcho(bench::EchoArgs),
}

fn main() -> ExitCode {
    railcosim_cli::init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => commands::run(a),
        Command::Modes { scenario, json } => commands::modes(&scenario, json),
        Command::Rubber { scenario, out } => commands::rubber(&scenario, &out),
        Command::ValidateScenario { file, set } => commands::validate(&file, &set),
        Command::Bench(a) => bench::bench(a),
        Command::BenchEcho(a) => bench::echo(a),
        Command::Sweep(a) => sweep::sweep(a),
        Command::Study(a) => study::study(a),
        Command::Inspect(a) => logcmd::inspect(a),
        Command::Diff(a) => logcmd::diff(a),
        Command::Replay(a) => logcmd::replay(a),
        Command::Recover(a) => logcmd::recover(a),
        Command::Export(a) => logcmd::export(a),
    };
    railcosim_cli::exit_with(result)
}
