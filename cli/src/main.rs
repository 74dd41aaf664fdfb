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
mod plot;

use clap::{Args, Parser, Subcommand};
use railcosim_scenario::Scenario;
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

/// Scenario selection and the seed's options, shared by every command that runs physics.
#[derive(Args, Clone, Debug, Default)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the embedded seed case, scenarios/default.toml).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Train speed (km/h).
    #[arg(long)]
    pub speed_kmh: Option<f64>,
    /// Irregularity class: smooth, 4, 5 or 6.
    #[arg(long)]
    pub track_class: Option<String>,
    /// Track model: linear or nonlinear.
    #[arg(long)]
    pub track_model: Option<String>,
    /// Suspension type: 1 linear, 2 rubber secondary, 3 rubber primary.
    #[arg(long)]
    pub suspension: Option<u8>,
    /// Bridge support: simply-supported or elastic.
    #[arg(long)]
    pub bridge: Option<String>,
    /// Support flexibility γ_sup = K_ref/K_E-S (implies --bridge elastic when > 0).
    #[arg(long)]
    pub support_ratio: Option<f64>,
    /// No track: the wheels run on the bridge beam (seed Fig. 9).
    #[arg(long)]
    pub no_track: bool,
    /// Rigid bridge with the track (seed Fig. 9).
    #[arg(long)]
    pub rigid_bridge: bool,
    /// Vehicle model: sks300, moving-force or sprung-mass.
    #[arg(long)]
    pub vehicle: Option<String>,
    /// Number of carriages.
    #[arg(long)]
    pub cars: Option<usize>,
    /// Irregularity seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Time step (s).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Any scenario field, e.g. --set coupling.tolerance=1e-10 (applied last).
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    pub set: Vec<String>,
}

impl ScenarioArgs {
    /// The flags as `FIELD=VALUE` overrides, `--set` last.
    pub fn overrides(&self) -> Vec<String> {
        let mut o = Vec::new();
        if let Some(v) = self.speed_kmh {
            o.push(format!("run.speed_kmh={v}"));
        }
        if let Some(v) = &self.track_class {
            o.push(format!("track.irregularity=\"{v}\""));
        }
        if let Some(v) = &self.track_model {
            o.push(format!("track.model=\"{v}\""));
        }
        if let Some(v) = self.suspension {
            o.push(format!("train.suspension={v}"));
        }
        if let Some(g) = self.support_ratio {
            if self.bridge.is_none() {
                let kind = if g > 0.0 {
                    "elastic"
                } else {
                    "simply-supported"
                };
                o.push(format!("bridge.support=\"{kind}\""));
            }
            o.push(format!("bridge.support_ratio={g:e}"));
        }
        if let Some(v) = &self.bridge {
            o.push(format!("bridge.support=\"{v}\""));
        }
        if self.no_track {
            o.push("track.present=false".into());
        }
        if self.rigid_bridge {
            o.push("bridge.rigid=true".into());
        }
        if let Some(v) = &self.vehicle {
            o.push(format!("train.model=\"{v}\""));
        }
        if let Some(v) = self.cars {
            o.push(format!("train.cars={v}"));
        }
        if let Some(v) = self.seed {
            o.push(format!("track.seed={v}"));
        }
        if let Some(v) = self.dt {
            o.push(format!("run.dt_s={v:e}"));
        }
        o.extend(self.set.iter().cloned());
        o
    }

    pub fn load(&self) -> Result<Scenario, CliError> {
        Scenario::load(self.scenario.as_deref(), &self.overrides())
            .map_err(|e| CliError::BadInput(e.into()))
    }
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
}

/// An error with its exit code.
#[derive(Debug)]
pub enum CliError {
    /// Exit 2: arguments or scenario.
    BadInput(anyhow::Error),
    /// Exit 1: a run or check failed.
    Failed(anyhow::Error),
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Failed(e)
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("RAILCOSIM_LOG")
                .unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => commands::run(a),
        Command::Modes { scenario, json } => commands::modes(&scenario, json),
        Command::Rubber { scenario, out } => commands::rubber(&scenario, &out),
        Command::ValidateScenario { file, set } => commands::validate(&file, &set),
        Command::Bench(a) => bench::bench(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::BadInput(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(CliError::Failed(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
