//! `railcosim sweep` and `railcosim study`: their flags, and what they print.
//! The work is `railcosim_studies`'.

use crate::{CliError, ScenarioArgs};
use anyhow::anyhow;
use clap::{Args, Subcommand};
use railcosim_studies::study::StudySpec;
use railcosim_studies::sweep::SweepSpec;
use railcosim_studies::StudyError;

/// A study's error with its exit code.
pub fn study_error(e: StudyError) -> CliError {
    match e {
        StudyError::Input(m) => CliError::BadInput(anyhow!(m)),
        StudyError::Failed(m) => CliError::Failed(anyhow!(m)),
    }
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub sub: Option<SweepSub>,
    #[command(flatten)]
    pub run: SweepRun,
}

#[derive(Subcommand)]
pub enum SweepSub {
    /// Join the CSV files of a sharded sweep into one.
    Merge {
        /// The shards' CSV files.
        files: Vec<String>,
        /// The joined CSV.
        #[arg(long)]
        out: String,
    },
}

#[derive(Args, Clone, Default)]
pub struct SweepRun {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// An axis: NAME=a:b:step or NAME=v1,v2,… (NAME: a scenario field, or
    /// speed_kmh, track_class, track_model, suspension, gamma_sup, beta_d,
    /// beta_s, xi_b; FIELD*=… scales the scenario's value). Repeat for more.
    #[arg(long = "vary", value_name = "NAME=LIST")]
    pub vary: Vec<String>,
    /// The CSV (one row per run). An existing file of the same sweep is resumed.
    #[arg(long)]
    pub out: Option<String>,
    /// Runs at once (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run slice I of N (1-based): for several machines or a job array.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl SweepRun {
    pub fn spec(&self) -> SweepSpec {
        SweepSpec {
            scenario_file: self.scenario.scenario.clone(),
            overrides: self.scenario.overrides(),
            vary: self.vary.clone(),
            jobs: self.jobs,
            shard: self.shard.clone(),
            quiet: self.quiet,
        }
    }
}

pub fn sweep(a: SweepArgs) -> Result<(), CliError> {
    if let Some(SweepSub::Merge { files, out }) = a.sub {
        let n = railcosim_studies::sweep::merge(&files, &out).map_err(study_error)?;
        outln!("{out}: {n} runs from {} files", files.len());
        return Ok(());
    }
    let out = a
        .run
        .out
        .clone()
        .ok_or_else(|| CliError::BadInput(anyhow!("sweep: --out FILE.csv is required")))?;
    let done = railcosim_studies::sweep::run(&a.run.spec(), &out).map_err(study_error)?;
    outln!("{out}: {} runs ({} failed)", done.runs, done.failed);
    if done.failed > 0 {
        return Err(CliError::Failed(anyhow!(
            "{} runs of the sweep failed",
            done.failed
        )));
    }
    Ok(())
}

#[derive(Args)]
pub struct StudyArgs {
    /// fig2, fig3, fig5, fig7 … fig21, dominant, or all (figures sharing runs are made together).
    pub name: String,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Where the CSV, PNG, SVG and conclusions.json go.
    #[arg(long, default_value = "logs/study")]
    pub out: String,
    /// Speed resolution of the speed studies (km/h).
    #[arg(long, default_value_t = 20.0)]
    pub speed_step_kmh: f64,
    /// Reduced grids (one car, short runs, few points): for tests and a first look.
    #[arg(long)]
    pub quick: bool,
    /// Only these curves of the study (comma-separated values of its curve
    /// axis, e.g. smooth/linear,5/linear for fig7/fig8).
    #[arg(long, value_delimiter = ',')]
    pub curves: Vec<String>,
    /// Runs at once (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn study(a: StudyArgs) -> Result<(), CliError> {
    let mut base = a.scenario.clone();
    if a.quick {
        // One car on a short run.
        base.cars = Some(1);
        base.set.insert(0, "run.approach_m=5".into());
        base.set.insert(1, "run.settling_m=5".into());
    }
    let spec = StudySpec {
        name: a.name.clone(),
        scenario_file: base.scenario.clone(),
        overrides: base.overrides(),
        out: a.out.clone(),
        speed_step_kmh: a.speed_step_kmh,
        quick: a.quick,
        curves: a.curves.clone(),
        jobs: a.jobs,
        quiet: a.quiet,
    };
    let done = railcosim_studies::study::study(&spec).map_err(study_error)?;
    outln!("{}: {}", a.out, done.made.join(", "));
    let run: Vec<_> = done
        .checks
        .iter()
        .filter(|c| c.verdict != "not run")
        .collect();
    outln!(
        "  conclusions.json: {} of the paper's {} conclusions checked against the runs in {}",
        run.len(),
        done.checks.len(),
        a.out
    );
    for c in run {
        outln!("  {}: {} — {}", c.id, c.verdict, c.evidence);
    }
    Ok(())
}
