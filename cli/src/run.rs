//! `railcosim run` and `resume`: their flags as a session's plan
//! (railcosim-launch runs it), and what is printed and written of it.

use crate::print::format_summary;
use crate::{CliError, ScenarioArgs};
use anyhow::Context;
use clap::Args;
use railcosim_args::{Failure, FailureKind};
use railcosim_launch::{LaunchError, Live, Nodes, Participants, Plan, Vehicles};
use std::path::PathBuf;
use std::time::Duration;

/// `--set fmu.NAME=VALUE` sets an FMU's variable, not a scenario field.
const FMU_SET: &str = "fmu.";

#[derive(Args, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Write the summary as JSON.
    #[arg(long)]
    pub summary_json: Option<String>,
    /// Write time histories (bridge.csv, cars.csv, contacts.csv, irregularity.csv) here.
    #[arg(long)]
    pub csv: Option<String>,
    /// Write the run's figures (PNG and SVG) here, from its log: midspan
    /// deflection, deck acceleration (raw and EN 1990), the worst car's
    /// accelerations, contact forces, the Sperling-weighted spectrum.
    #[arg(long, conflicts_with = "no_log")]
    pub plots: Option<String>,
    /// Run every participant in this process instead of as four nodes over Zenoh.
    #[arg(long)]
    pub in_process: bool,
    /// Run id of the distributed run (default: run-<pid>).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Pin every node of the distributed run to this CPU core (taskset): in
    /// strict lock-step only one node computes at a time.
    #[arg(long, conflicts_with = "in_process")]
    pub pin_core: Option<usize>,
    /// Split the train over this many built-in vehicle nodes (contiguous
    /// cars each, as even as possible); the summary is the same bits.
    #[arg(
        long,
        default_value_t = 1,
        value_name = "N",
        conflicts_with = "in_process"
    )]
    pub vehicle_nodes: usize,
    /// Start this command (through `sh -c`) as the vehicle instead of the
    /// built-in vehicle node; repeat for several. In it `{zenoh_config}` (a
    /// private Zenoh configuration file with the master's endpoint and the
    /// run's credentials: open your session from it), `{run_id}`,
    /// `{connect}` (the endpoint alone) and `{scenario}` (the scenario file)
    /// are replaced (also given as RAILCOSIM_ZENOH_CONFIG, RAILCOSIM_RUN_ID,
    /// RAILCOSIM_CONNECT, RAILCOSIM_SCENARIO); together the commands'
    /// vehicles must own every car once.
    #[arg(long, value_name = "COMMAND", conflicts_with = "in_process")]
    pub vehicle_cmd: Vec<String>,
    /// Run this FMI 2.0 co-simulation FMU as the vehicle (docs/fmi.md);
    /// repeat for several, each owning the next cars (as many as it
    /// declares). Loaded into this process (with --in-process) or run by a
    /// vehicle node of its own.
    #[arg(long, value_name = "FILE.fmu")]
    pub vehicle_fmu: Vec<PathBuf>,
    /// The mapping file of the --vehicle-fmu FMUs (docs/fmi.md "Mapping
    /// files"): once for all of them, or once per --vehicle-fmu, in order.
    #[arg(long, value_name = "MAP.toml")]
    pub fmu_map: Vec<PathBuf>,
    /// Couple the FMUs explicitly: each stepped once per coupling window
    /// under the forces of the window's first advance (for FMUs without
    /// state get/set; with --in-process). The summary reports the coupling
    /// residual this leaves.
    #[arg(long, requires = "vehicle_fmu")]
    pub fmu_explicit: bool,
    /// Add this round trip (ms) to every vehicle's link, through a TCP delay
    /// proxy in this process: a remote vehicle on loopback (`bench --latency`).
    #[arg(long, value_name = "MS", conflicts_with = "in_process")]
    pub link_delay_ms: Option<f64>,
    /// Serve a live view of the run over the Foxglove WebSocket protocol on
    /// HOST:PORT (port 0: any free one; the URL is printed): the comfort
    /// monitor streams the log's plot channels as the run goes on.
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "in_process")]
    pub live: Option<String>,
    /// Hold the run's start until this many live-view clients have
    /// subscribed (up to --live-wait-timeout-s).
    #[arg(long, default_value_t = 0, value_name = "N", requires = "live")]
    pub live_wait_clients: usize,
    /// How long to wait for the live-view clients (s).
    #[arg(long, default_value_t = 120.0, value_name = "S", requires = "live")]
    pub live_wait_timeout_s: f64,
    /// When a node dies or hangs, resume the run from the latest checkpoint
    /// of its log, up to N times (each lost attempt's log is kept as
    /// OUT.lost-K.mcap; the final log continues them).
    #[arg(
        long,
        default_value_t = 0,
        value_name = "N",
        conflicts_with = "in_process"
    )]
    pub restart: usize,
    /// Continue the run of this log (`railcosim resume LOG`).
    #[arg(skip)]
    pub resume: Option<std::path::PathBuf>,
    /// Write the run's MCAP log here (default: logs/<run-id>.mcap).
    #[arg(long)]
    pub out: Option<String>,
    /// Write no log (the distributed run then has no logger node).
    #[arg(long)]
    pub no_log: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Print "step N of M" on stderr every N committed steps (0: never): a
    /// progress that scripts and tests can read.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub report_every: u64,
}

/// `railcosim resume LOG`: the run of LOG continued from its latest
/// checkpoint, with the flags of `run` (not its scenario: the log's).
#[derive(Args)]
pub struct ResumeArgs {
    /// The log of the run to continue (complete, truncated, or recovered).
    pub log: std::path::PathBuf,
    #[command(flatten)]
    pub run: RunArgs,
}

impl ResumeArgs {
    pub fn into_run(self) -> RunArgs {
        RunArgs {
            resume: Some(self.log),
            ..self.run
        }
    }
}

impl RunArgs {
    /// The FMUs with their mapping files and `--set fmu.NAME=VALUE` values.
    fn fmus(&self) -> Result<Vec<railcosim_fmu::FmuSpec>, CliError> {
        let bad = |m: String| CliError::BadInput(anyhow::anyhow!(m));
        let maps: Vec<Option<PathBuf>> = match (self.fmu_map.len(), self.vehicle_fmu.len()) {
            (0, n) => vec![None; n],
            (1, n) => vec![Some(self.fmu_map[0].clone()); n],
            (m, n) if m == n => self.fmu_map.iter().cloned().map(Some).collect(),
            (m, n) => {
                return Err(bad(format!(
                    "{m} --fmu-map for {n} --vehicle-fmu: give one for all, or one per FMU"
                )))
            }
        };
        if self.vehicle_fmu.is_empty() && !self.fmu_map.is_empty() {
            return Err(bad("--fmu-map without --vehicle-fmu".into()));
        }
        let set = self
            .scenario
            .set
            .iter()
            .filter_map(|s| s.strip_prefix(FMU_SET))
            .map(|s| railcosim_fmu::parse_setting(s).map_err(|e| bad(format!("--set fmu.{e}"))))
            .collect::<Result<Vec<_>, _>>()?;
        if self.vehicle_fmu.is_empty() && !set.is_empty() {
            return Err(bad("--set fmu.NAME=VALUE without --vehicle-fmu".into()));
        }
        Ok(self
            .vehicle_fmu
            .iter()
            .zip(maps)
            .map(|(path, map_file)| railcosim_fmu::FmuSpec {
                path: path.clone(),
                map_file,
                set: set.clone(),
                explicit: self.fmu_explicit,
            })
            .collect())
    }

    /// The flags without `--set fmu.…` (the FMUs', not the scenario's).
    fn scenario_args(&self) -> ScenarioArgs {
        let mut s = self.scenario.clone();
        s.set.retain(|x| !x.starts_with(FMU_SET));
        s
    }

    /// The run's scenario: the flags', or a resumed log's.
    pub fn load_scenario(&self) -> Result<railcosim_scenario::Scenario, CliError> {
        let sa = self.scenario_args();
        let Some(log) = &self.resume else {
            return sa.load();
        };
        if sa.scenario.is_some() || !sa.overrides().is_empty() {
            return Err(CliError::BadInput(anyhow::anyhow!(
                "resume runs the log's scenario: give no --scenario, --set or scenario flag"
            )));
        }
        let c = railcosim_log::read_head(log).map_err(|e| CliError::BadInput(e.into()))?;
        let s = railcosim_log::scenario_of(&c)
            .map_err(|e| CliError::BadInput(anyhow::anyhow!("{}: {e}", log.display())))?;
        s.validate_within(&self.scenario.limits()?)
            .map_err(|e| CliError::BadInput(anyhow::anyhow!("{}: {e}", log.display())))?;
        Ok(s)
    }

    /// The run id: given, or run-<pid>.
    pub fn run_id(&self) -> String {
        self.run_id
            .clone()
            .unwrap_or_else(|| format!("run-{}", std::process::id()))
    }

    /// Where the log goes, unless --no-log.
    pub fn log_path(&self, run_id: &str) -> Option<String> {
        (!self.no_log).then(|| {
            self.out
                .clone()
                .unwrap_or_else(|| format!("logs/{run_id}.mcap"))
        })
    }
}

impl RunArgs {
    /// The session these flags ask for.
    pub fn plan(&self) -> Result<Plan, CliError> {
        let scenario = self.load_scenario()?;
        let run_id = self.run_id();
        let participants = if self.in_process {
            Participants::InProcess
        } else {
            let link_delay = match self.link_delay_ms {
                Some(ms) if !(ms.is_finite() && (0.0..=60_000.0).contains(&ms)) => {
                    return Err(CliError::BadInput(anyhow::anyhow!(
                        "--link-delay-ms {ms}: an added round trip is 0 to 60000 ms"
                    )))
                }
                Some(ms) => Some(Duration::from_secs_f64(ms / 1e3)),
                None => None,
            };
            let live = match &self.live {
                Some(address) => Some(Live {
                    address: address.clone(),
                    wait_clients: self.live_wait_clients,
                    wait_timeout: railcosim_args::seconds(
                        "live-wait-timeout-s",
                        self.live_wait_timeout_s,
                    )?,
                }),
                None => None,
            };
            Participants::Nodes(Nodes {
                vehicles: match self.vehicle_cmd.is_empty() {
                    true => Vehicles::Split(self.vehicle_nodes),
                    false => Vehicles::Commands(self.vehicle_cmd.clone()),
                },
                bin_dir: None,
                pin_core: self.pin_core,
                link_delay,
                live,
                restarts: self.restart,
            })
        };
        Ok(Plan {
            given: self.scenario_args().given(),
            limit_flags: self.scenario.limit_flags(),
            log: self.log_path(&run_id).map(PathBuf::from),
            run_id,
            participants,
            resume: self.resume.clone(),
            csv: self.csv.as_ref().map(PathBuf::from),
            quiet: self.quiet,
            on_progress: None,
            report_every: self.report_every,
            fmus: self.fmus()?,
            scenario,
        })
    }
}

/// `railcosim run` and `resume`: the session, its summary printed and
/// written, then its figures from its log when `--plots` asks.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let plan = a.plan()?;
    let report = railcosim_launch::supervise(&plan).map_err(|e| match e {
        // The run's last line, rendered once from the failure.
        LaunchError::Run(f) if f.kind != FailureKind::Interrupted => {
            let message = match a.in_process {
                true => format!("the run failed: {}", f.message),
                false => format!("the distributed run failed: {}: {}", f.node, f.message),
            };
            CliError::Run(Failure { message, ..f })
        }
        e => e.into(),
    })?;
    let s = &plan.scenario;
    out!("{}", format_summary(s, &report.summary));
    for (i, r) in report.restarts.iter().enumerate() {
        outln!("restart {}: {r}", i + 1);
    }
    if let Some(p) = &a.summary_json {
        std::fs::write(p, report.summary_json()?).with_context(|| format!("writing {p}"))?;
    }
    if report.interrupted {
        let steps = report.summary.steps;
        return Err(CliError::Run(Failure {
            step: Some(steps),
            ..Failure::new(
                FailureKind::Interrupted,
                "railcosim",
                format_args!(
                    "interrupted: the run stopped at step {steps} of {} (the summary above is of those steps)",
                    s.run_steps()
                ),
            )
        }));
    }
    match (&a.plots, &plan.log) {
        (Some(dir), Some(log)) => crate::logs::plots(&log.display().to_string(), dir),
        _ => Ok(()),
    }
}
