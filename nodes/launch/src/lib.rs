//! A run session: [`Plan`] what runs (the scenario, the participants and
//! where each runs, the log, a resume), then [`supervise`] it — start it,
//! watch it, restart it from its latest checkpoint when a node is lost,
//! resume it from a log — to its [`Report`]. In-process, distributed,
//! resumed and restarted runs are this one API with different
//! participants; the CLI, `bench`, the studies and the tests call it.
//!
//! The distributed participants still run as real processes over Zenoh
//! (the node binaries beside the caller's); only the glue is here. Nothing
//! here prints but the progress bar and the restart notices on stderr:
//! the caller prints the summary.

mod children;
mod distributed;
mod in_process;
pub mod proxy;
mod restart;

pub use children::node_binary;
pub use restart::Restart;

use railcosim_args::{CliError, Failure, FailureKind};
use railcosim_msgs::master_to_nodes::Given;
use railcosim_run::Summary;
use railcosim_scenario::{CarRange, Scenario};
use std::path::PathBuf;
use std::time::Duration;

/// Why a session ended without its summary.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The plan, or a file it names, is refused (exit 2).
    #[error("{0}")]
    BadInput(String),
    /// The run could not be started, watched or read back (exit 1).
    #[error("{0}")]
    Failed(String),
    /// A node or the run failed; its kind decides what follows (a restart,
    /// the exit code).
    #[error("{0}")]
    Run(Failure),
}

impl LaunchError {
    pub fn kind(&self) -> FailureKind {
        match self {
            LaunchError::BadInput(_) => FailureKind::BadInput,
            LaunchError::Failed(_) => FailureKind::Other,
            LaunchError::Run(f) => f.kind,
        }
    }
}

impl From<LaunchError> for CliError {
    fn from(e: LaunchError) -> Self {
        match e {
            LaunchError::BadInput(m) => CliError::BadInput(anyhow_of(m)),
            LaunchError::Failed(m) => CliError::Failed(anyhow_of(m)),
            LaunchError::Run(f) => CliError::Run(f),
        }
    }
}

/// An FMU that is wrong, or does not fit the scenario, is bad input (exit
/// 2); one that fails while it is loaded is the session's failure.
impl From<railcosim_fmu::FmuError> for LaunchError {
    fn from(e: railcosim_fmu::FmuError) -> Self {
        match e.is_bad_input() {
            true => LaunchError::BadInput(e.to_string()),
            false => LaunchError::Run(Failure::new(FailureKind::Model, "railcosim", e)),
        }
    }
}

fn anyhow_of(m: String) -> anyhow::Error {
    anyhow::Error::msg(m)
}

/// `what: error`, as a failure of the session's own work (exit 1).
pub(crate) fn failed(what: impl std::fmt::Display) -> impl FnOnce(String) -> LaunchError {
    move |e| LaunchError::Failed(format!("{what}: {e}"))
}

/// Who runs the vehicles and the track-bridge, and where.
#[derive(Debug, Clone)]
pub enum Participants {
    /// Everything in this process: the vehicle model, the track-bridge and
    /// the comfort summary, with the log written here.
    InProcess,
    /// The master, the vehicles, the comfort monitor and the logger as
    /// node processes on this machine, over Zenoh on loopback.
    Nodes(Nodes),
}

/// The node processes of a distributed run.
#[derive(Debug, Clone)]
pub struct Nodes {
    pub vehicles: Vehicles,
    /// Where the node binaries are (default: beside this executable).
    pub bin_dir: Option<PathBuf>,
    /// Pin every node to this CPU core (taskset).
    pub pin_core: Option<usize>,
    /// Added round trip on every vehicle's link (a delay proxy here).
    pub link_delay: Option<Duration>,
    /// The comfort monitor's live view (Foxglove WebSocket).
    pub live: Option<Live>,
    /// Restart from the latest checkpoint when a node is lost, up to this
    /// many times (needs the log).
    pub restarts: usize,
}

impl Default for Nodes {
    fn default() -> Self {
        Nodes {
            vehicles: Vehicles::Split(1),
            bin_dir: None,
            pin_core: None,
            link_delay: None,
            live: None,
            restarts: 0,
        }
    }
}

/// Who answers for the train's cars.
#[derive(Debug, Clone)]
pub enum Vehicles {
    /// Our vehicle node, the train split into this many contiguous ranges
    /// (as even as possible), one node each.
    Split(usize),
    /// Commands (run through `sh -c`) that start outside vehicles; between
    /// them they own every car once. `{zenoh_config}`, `{run_id}`,
    /// `{connect}` and `{scenario}` are replaced in them (and given as
    /// RAILCOSIM_* environment variables).
    Commands(Vec<String>),
}

/// The comfort monitor's live view.
#[derive(Debug, Clone)]
pub struct Live {
    /// HOST:PORT (port 0: any free one).
    pub address: String,
    /// Hold the start until this many clients have subscribed.
    pub wait_clients: usize,
    /// How long to wait for them.
    pub wait_timeout: Duration,
}

/// A progress callback: (step, total).
#[derive(Clone)]
pub struct OnProgress(pub std::sync::Arc<dyn Fn(u64, u64) + Send + Sync>);

impl std::fmt::Debug for OnProgress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("OnProgress")
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The resolved scenario (a resume's: the log's).
    pub scenario: Scenario,
    /// How it was given (for the scenario reply and the log's metadata).
    pub given: Given,
    /// `--max-steps`/`--max-memory-gb` for the nodes, which load the
    /// scenario within the same limits.
    pub limit_flags: Vec<String>,
    pub run_id: String,
    pub participants: Participants,
    /// The MCAP log to write (None: no log, and no logger node).
    pub log: Option<PathBuf>,
    /// Continue the run of this log from its latest checkpoint.
    pub resume: Option<PathBuf>,
    /// Write the time histories' CSV files here.
    pub csv: Option<PathBuf>,
    /// No progress bar.
    pub quiet: bool,
    /// Told every committed step's number and the run's total (after a
    /// resume, from the checkpoint on); a distributed run tells it as the
    /// master's progress lines come (every few dozen steps).
    pub on_progress: Option<OnProgress>,
    /// "step N of M" on stderr every N committed steps (0: never).
    pub report_every: u64,
    /// The vehicles as FMUs (docs/fmi.md), in train order, each owning as
    /// many cars as it declares; empty: the scenario's built-in vehicle.
    pub fmus: Vec<railcosim_fmu::FmuSpec>,
}

impl Plan {
    /// The scenario's crossing in this process, no log, quiet.
    pub fn in_process(scenario: Scenario) -> Plan {
        Plan {
            scenario,
            given: Given::default(),
            limit_flags: Vec::new(),
            run_id: format!("run-{}", std::process::id()),
            participants: Participants::InProcess,
            log: None,
            resume: None,
            csv: None,
            quiet: true,
            on_progress: None,
            report_every: 0,
            fmus: Vec::new(),
        }
    }

    /// The scenario's crossing as these nodes, no log, quiet.
    pub fn nodes(scenario: Scenario, nodes: Nodes) -> Plan {
        Plan {
            participants: Participants::Nodes(nodes),
            ..Plan::in_process(scenario)
        }
    }

    /// Everything that can be refused before anything starts.
    fn check(&self) -> Result<(), LaunchError> {
        let bad = |m: String| Err(LaunchError::BadInput(m));
        if let (false, Participants::Nodes(n)) = (self.fmus.is_empty(), &self.participants) {
            if self.fmus.iter().any(|f| f.explicit) {
                return bad(
                    "--fmu-explicit couples the FMU in this process: give --in-process (its coupling residual is measured where it steps)"
                        .into(),
                );
            }
            if !matches!(n.vehicles, Vehicles::Split(1)) {
                return bad(
                    "--vehicle-fmu runs one vehicle node per FMU: give no --vehicle-cmd or --vehicle-nodes with it"
                        .into(),
                );
            }
        }
        if !railcosim_msgs::keys::valid_run_id(&self.run_id) {
            return bad(format!(
                "bad --run-id `{}`: use letters, digits, '-' and '_'",
                self.run_id
            ));
        }
        if let (Some(log), Some(out)) = (&self.resume, &self.log) {
            let same = match (std::fs::canonicalize(log), std::fs::canonicalize(out)) {
                (Ok(a), Ok(b)) => a == b,
                _ => false,
            };
            if same {
                return bad(format!(
                    "--out {} is the log being resumed: write the continuation elsewhere",
                    out.display()
                ));
            }
        }
        if let Participants::Nodes(n) = &self.participants {
            if let Vehicles::Split(k) = n.vehicles {
                split_train(self.scenario.train.cars, k)?;
            }
            if n.restarts > 0 && self.log.is_none() {
                return bad(
                    "--restart resumes from the run's log: it cannot be used with --no-log".into(),
                );
            }
            if let Some(d) = n.link_delay {
                if d > Duration::from_secs(60) {
                    return bad(format!(
                        "--link-delay-ms {}: an added round trip is 0 to 60000 ms",
                        d.as_secs_f64() * 1e3
                    ));
                }
            }
        }
        Ok(())
    }
}

/// What a finished session gives.
#[derive(Debug, Clone)]
pub struct Report {
    pub summary: Summary,
    /// The restarts it took (a distributed run with restarts allowed).
    pub restarts: Vec<Restart>,
    /// Stopped early by SIGINT/SIGTERM: the summary is of the steps done.
    pub interrupted: bool,
}

impl Report {
    /// The summary as JSON, with the restarts (key `restarts`) when there were any.
    pub fn summary_json(&self) -> Result<String, LaunchError> {
        let e = |e: serde_json::Error| LaunchError::Failed(format!("the summary as JSON: {e}"));
        let text = if self.restarts.is_empty() {
            // The summary's own field order.
            serde_json::to_string_pretty(&self.summary).map_err(e)?
        } else {
            let mut v = serde_json::to_value(&self.summary).map_err(e)?;
            v["restarts"] = serde_json::to_value(&self.restarts).map_err(e)?;
            serde_json::to_string_pretty(&v).map_err(e)?
        };
        Ok(text + "\n")
    }
}

/// Run the plan to its end: the one way every run is started.
pub fn supervise(plan: &Plan) -> Result<Report, LaunchError> {
    plan.check()?;
    match &plan.participants {
        Participants::InProcess => in_process::run(plan),
        Participants::Nodes(n) => restart::supervise(plan, n),
    }
}

/// The train's cars in `n` contiguous ranges, as even as possible.
pub fn split_train(cars: usize, n: usize) -> Result<Vec<CarRange>, LaunchError> {
    if n == 0 || n > cars {
        return Err(LaunchError::BadInput(format!(
            "--vehicle-nodes {n}: must be between 1 and the train's {cars} cars"
        )));
    }
    let mut out = Vec::with_capacity(n);
    let mut first = 1;
    for i in 0..n {
        let count = cars / n + usize::from(i < cars % n);
        out.push(CarRange {
            first,
            last: first + count - 1,
        });
        first += count;
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
