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
    /// Where a sweep submitted with --slurm is: each task's runs, its
    /// state, a failed task's log; exit 1 if a task or the merge failed.
    Status {
        /// The sweep's CSV (its array lives in OUT.slurm/).
        out: String,
        /// Print the status as JSON.
        #[arg(long)]
        json: bool,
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
    #[command(flatten)]
    pub cluster: SlurmArgs,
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
            progress: None,
        }
    }
}

pub fn sweep(a: SweepArgs) -> Result<(), CliError> {
    if let Some(SweepSub::Merge { files, out }) = a.sub {
        let n = railcosim_studies::sweep::merge(&files, &out).map_err(study_error)?;
        outln!("{out}: {n} runs from {} files", files.len());
        return Ok(());
    }
    if let Some(SweepSub::Status { out, json }) = a.sub {
        return status(&out, json);
    }
    let out = a
        .run
        .out
        .clone()
        .ok_or_else(|| CliError::BadInput(anyhow!("sweep: --out FILE.csv is required")))?;
    if let Some(o) = a.run.cluster.options()? {
        if a.run.shard.is_some() {
            return Err(CliError::BadInput(anyhow!(
                "--shard and --slurm: the array gives each task its shard"
            )));
        }
        let p = railcosim_studies::slurm::submit(&a.run.spec(), &out, &o).map_err(study_error)?;
        let dir = railcosim_studies::slurm::dir_of(&p.out);
        match (&p.array_job, &p.merge_job) {
            (Some(arr), Some(m)) => outln!(
                "{}: submitted job array {arr} ({} tasks) and merge job {m} (after the array); \
                 follow it with `railcosim sweep status {}`",
                p.out,
                p.tasks,
                p.out
            ),
            _ => outln!(
                "{}: scripts written to {} (sweep.sh: the array, merge.sh: after it); not submitted",
                p.out,
                dir.display()
            ),
        }
        return Ok(());
    }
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
    /// Reduced grids (one car, short runs, few points, one seed): for tests and a first look.
    #[arg(long)]
    pub quick: bool,
    /// Irregularity profiles per point (seeds from the scenario's on); each
    /// figure shows their median and 5-95 % band, each conclusion the
    /// fraction of seeds in which it holds. Default: 20 (docs/validation.md
    /// "Bands over seeds"), 1 with --quick, 60 for `convergence`.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub seeds: Option<u32>,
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
    #[command(flatten)]
    pub cluster: SlurmArgs,
}

/// Where a sweep or a study runs on a Slurm cluster.
#[derive(Args, Clone, Default)]
pub struct SlurmArgs {
    /// Run on a Slurm cluster: each sweep as a job array of up to N tasks
    /// (shard I/N each, one core each) and a job that merges its shards once
    /// every task succeeded (scripts, logs and shards in CSV.slurm/); a study
    /// then runs one job that draws its figures (DIR/study.log).
    #[arg(long, value_name = "N")]
    pub slurm: Option<usize>,
    /// With --slurm: an option for sbatch (repeat; e.g. --slurm-sbatch=--partition=short).
    #[arg(
        long,
        value_name = "OPTION",
        allow_hyphen_values = true,
        requires = "slurm"
    )]
    pub slurm_sbatch: Vec<String>,
    /// With --slurm: the railcosim binary the jobs run, as the cluster's
    /// nodes see it (default: this one; it must be on a shared filesystem).
    #[arg(long, value_name = "PATH", requires = "slurm")]
    pub slurm_binary: Option<String>,
    /// With --slurm: write the job scripts, do not submit them.
    #[arg(long, requires = "slurm")]
    pub slurm_dry_run: bool,
}

impl SlurmArgs {
    fn options(&self) -> Result<Option<railcosim_studies::slurm::SlurmOptions>, CliError> {
        let Some(tasks) = self.slurm else {
            return Ok(None);
        };
        let binary = match &self.slurm_binary {
            Some(b) => std::path::PathBuf::from(b),
            None => std::env::current_exe()
                .map_err(|e| CliError::Failed(anyhow!("this binary's path: {e}")))?,
        };
        Ok(Some(railcosim_studies::slurm::SlurmOptions {
            tasks,
            binary,
            sbatch_args: self.slurm_sbatch.clone(),
            dry_run: self.slurm_dry_run,
        }))
    }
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
        seeds: seeds_of(&a),
    };
    if let Some(o) = a.cluster.options()? {
        return study_on_slurm(&a, &base, &spec, &o);
    }
    let done = railcosim_studies::study::study(&spec).map_err(study_error)?;
    outln!("{}: {}", a.out, done.made.join(", "));
    let run: Vec<_> = done
        .checks
        .iter()
        .filter(|c| c.verdict != "not run")
        .collect();
    // `study convergence` judges no conclusion and writes no conclusions.json.
    if !done.checks.is_empty() {
        outln!(
            "  conclusions.json: {} of the paper's {} conclusions checked against the runs in {}",
            run.len(),
            done.checks.len(),
            a.out
        );
    }
    for c in run {
        let odds = if c.samples > 1 && !c.profile_independent {
            format!(
                " (95 % interval of the fraction {:.2}-{:.2})",
                c.interval_95[0], c.interval_95[1]
            )
        } else {
            String::new()
        };
        outln!("  {}: {}{odds} — {}", c.id, c.verdict, c.evidence);
    }
    Ok(())
}

/// The seeds a study runs: as asked, or its default.
fn seeds_of(a: &StudyArgs) -> usize {
    match (a.seeds, a.quick, a.name.as_str()) {
        (Some(n), ..) => n as usize,
        (None, _, "convergence") => railcosim_studies::seeds::CONVERGENCE_SEEDS,
        (None, true, _) => 1,
        (None, false, _) => railcosim_studies::seeds::DEFAULT_SEEDS,
    }
}

fn status(out: &str, json: bool) -> Result<(), CliError> {
    let st = railcosim_studies::slurm::status(out).map_err(study_error)?;
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&st).map_err(|e| CliError::Failed(anyhow!("{e}")))?
        );
    } else {
        outln!(
            "{}: {} — {} of {} runs done (array {}, merge {})",
            st.out,
            st.state,
            st.done,
            st.runs,
            st.array_job.as_deref().unwrap_or("-"),
            st.merge_job.as_deref().unwrap_or("-")
        );
        for t in &st.tasks {
            let failed = if t.failed_runs > 0 {
                format!(", {} runs failed", t.failed_runs)
            } else {
                String::new()
            };
            outln!(
                "  task {}: {} ({} of {} runs{failed})",
                t.task,
                t.state,
                t.done,
                t.runs
            );
            if let Some(log) = &t.log_tail {
                for l in log.lines() {
                    outln!("    | {l}");
                }
            }
        }
    }
    if st.state == "failed" || st.state == "merge failed" {
        return Err(CliError::Failed(anyhow!(
            "{}: {} (resubmit the same sweep to run the failed tasks again: their shards resume)",
            st.out,
            st.state
        )));
    }
    Ok(())
}

/// `study --slurm`: the sweeps as arrays, then a job running this study
/// again where every sweep is complete (it draws and checks only).
fn study_on_slurm(
    a: &StudyArgs,
    base: &ScenarioArgs,
    spec: &StudySpec,
    o: &railcosim_studies::slurm::SlurmOptions,
) -> Result<(), CliError> {
    let out = std::path::absolute(&a.out)
        .map_err(|e| CliError::Failed(anyhow!("{}: {e}", a.out)))?
        .to_string_lossy()
        .into_owned();
    let mut draw = vec![
        o.binary.to_string_lossy().into_owned(),
        "study".into(),
        a.name.clone(),
        "--out".into(),
        out.clone(),
        "--speed-step-kmh".into(),
        a.speed_step_kmh.to_string(),
        "--quiet".into(),
    ];
    if a.quick {
        draw.push("--quick".into());
    }
    draw.extend(["--seeds".into(), seeds_of(a).to_string()]);
    if let Some(f) = &base.scenario {
        let f = std::path::absolute(f).map_err(|e| CliError::Failed(anyhow!("{f}: {e}")))?;
        draw.extend(["--scenario".into(), f.to_string_lossy().into_owned()]);
    }
    for s in base.overrides() {
        draw.extend(["--set".into(), s]);
    }
    if !a.curves.is_empty() {
        draw.extend(["--curves".into(), a.curves.join(",")]);
    }
    let s = railcosim_studies::study::submit_slurm(spec, o, &draw).map_err(study_error)?;
    for (csv, arr, m) in &s.sweeps {
        outln!(
            "  {csv}: array {}, merge {}",
            arr.as_deref().unwrap_or("-"),
            m.as_deref().unwrap_or("-")
        );
    }
    match &s.draw_job {
        Some(j) => outln!(
            "{out}: {} sweeps submitted; job {j} draws the figures after them ({out}/study.log). \
             Follow a sweep with `railcosim sweep status CSV`.",
            s.sweeps.len()
        ),
        None => outln!(
            "{out}: scripts of {} sweeps written, and {} (not submitted)",
            s.sweeps.len(),
            s.draw_script.display()
        ),
    }
    Ok(())
}
