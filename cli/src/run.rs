//! `railcosim run`: its flags, and the crossing in this process (the
//! distributed run is `launch`).

use crate::print::{format_summary, wall_clock, write_json};
use crate::{CliError, ScenarioArgs};
use anyhow::Context;
use clap::Args;
use railcosim_args::Progress;
use railcosim_log::RunLog;
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::{encode, keys, PROTOCOL_VERSION};
use railcosim_protocol::{step_message, Recorded, Sink, VehicleIdentity};
use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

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
    /// The run's scenario: the flags', or a resumed log's.
    pub fn load_scenario(&self) -> Result<railcosim_scenario::Scenario, CliError> {
        let Some(log) = &self.resume else {
            return self.scenario.load();
        };
        if self.scenario.scenario.is_some() || !self.scenario.overrides().is_empty() {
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

    /// Refuse to write the resumed log over the one it reads.
    pub fn check_out(&self, out: Option<&str>) -> Result<(), CliError> {
        if let (Some(log), Some(out)) = (&self.resume, out) {
            let same = match (std::fs::canonicalize(log), std::fs::canonicalize(out)) {
                (Ok(a), Ok(b)) => a == b,
                _ => false,
            };
            if same {
                return Err(CliError::BadInput(anyhow::anyhow!(
                    "--out {out} is the log being resumed: write the continuation elsewhere"
                )));
            }
        }
        Ok(())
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

/// Run `go(a)`, then draw its figures from its log when `--plots` asks.
pub fn with_plots(
    a: RunArgs,
    go: impl FnOnce(RunArgs) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let plots = a.plots.clone();
    let log = a.log_path(&a.run_id());
    go(a)?;
    match (plots, log) {
        (Some(dir), Some(log)) => crate::logs::plots(&log, &dir),
        _ => Ok(()),
    }
}

/// The in-process run: the same coupling, the same log, the same bits.
pub fn in_process(a: RunArgs) -> Result<(), CliError> {
    let s = a.load_scenario()?;
    let total = s.run_steps();
    let run_id = a.run_id();
    a.check_out(a.log_path(&run_id).as_deref())?;
    let point = match &a.resume {
        Some(log) => {
            let c = railcosim_log::read_run(log).map_err(|e| CliError::BadInput(e.into()))?;
            let p = railcosim_log::resume_point(&c)
                .map_err(|e| CliError::BadInput(anyhow::anyhow!("{}: {e}", log.display())))?;
            let old_id = c
                .metadata
                .get(railcosim_log::META_RUN)
                .and_then(|m| m.get("run_id"))
                .cloned()
                .unwrap_or_default();
            let abs = std::fs::canonicalize(log).unwrap_or_else(|_| log.clone());
            Some((abs.display().to_string(), old_id, p))
        }
        None => None,
    };
    let mut reply = railcosim_run::scenario_reply(&s, a.scenario.given());
    if let Some((log, run_id, p)) = &point {
        reply.resumed_from = Some(railcosim_msgs::master_to_nodes::ResumedFrom {
            log: log.clone(),
            run_id: run_id.clone(),
            step: p.step(),
        });
    }
    // The same log as the distributed run's: the wire messages the vehicle
    // would exchange with the master, every step, the end.
    let log = match a.log_path(&run_id) {
        Some(p) => Some(Rc::new(RefCell::new(
            RunLog::create(Path::new(&p), &run_id, &reply).map_err(railcosim_args::failed)?,
        ))),
        None => None,
    };
    let mut vehicle = railcosim_vehicle::build(&s)
        .map_err(|e| CliError::BadInput(anyhow::anyhow!("vehicle: {e}")))?;
    // The in-process vehicle of the whole train, named as the vehicle node names it.
    let id = VehicleIdentity::new(keys::vehicle_id(1, s.train.cars), 1, s.digest());
    let from = point.as_ref().map(|p| p.2.step()).unwrap_or(0);
    if let Some((_, _, p)) = &point {
        let Some((hello, script)) = p.vehicles.get(&id.vid) else {
            return Err(CliError::BadInput(anyhow::anyhow!(
                "resume: the log's vehicles are {}; in this process the train is one vehicle, {}: resume it without --in-process",
                p.vehicles.keys().cloned().collect::<Vec<_>>().join(", "),
                id.vid
            )));
        };
        // As the distributed master checks a vehicle that comes back.
        if *hello != railcosim_msgs::encode(&railcosim_protocol::hello_of(&id, &*vehicle)) {
            return Err(railcosim_args::failed(anyhow::anyhow!(
                "resume: vehicle {}'s hello ({}) is not the one in the log: a resumed run needs the same model",
                id.vid,
                vehicle.name()
            )));
        }
        railcosim_run::fast_forward(vehicle.as_mut(), script)
            .map_err(|e| railcosim_args::failed(anyhow::anyhow!("{e}")))?;
    }
    if let Some(l) = &log {
        let sink: Rc<RefCell<dyn Sink>> = l.clone();
        vehicle = match &point {
            Some(_) => Box::new(Recorded::resumed(vehicle, &id.vid, sink, from)),
            None => Box::new(Recorded::new(vehicle, &id, sink).map_err(railcosim_args::failed)?),
        };
    }
    let mut progress = Progress::new(total, a.quiet);
    let clock = wall_clock();
    let mut log_error = None;
    let dt = s.run.dt_s;
    let log2 = log.clone();
    let result = railcosim_run::drive_with(
        &s,
        vec![vehicle],
        railcosim_run::Drive {
            keep_history: a.csv.is_some(),
            on_checkpoint: &mut |c| {
                if let Some(l) = &log2 {
                    let _ = l
                        .borrow_mut()
                        .push(railcosim_run::resume::CHECKPOINT_TOPIC, encode(c));
                }
            },
            restore: point.as_ref().and_then(|p| p.2.restore.as_ref()),
            stop: &|| false,
            on_step: &mut |r, _| {
                if let (Some(l), None) = (&log, &log_error) {
                    if let Err(e) = l
                        .borrow_mut()
                        .push("to_monitor/step", encode(&step_message(r, dt)))
                    {
                        log_error = Some(e);
                    }
                }
                if a.report_every > 0 && r.step.is_multiple_of(a.report_every) {
                    eprintln!("railcosim: step {} of {total}", r.step);
                }
                progress.update(r.step)
            },
            clock: &clock,
        },
    );
    drop(log2);
    let end = match &result {
        Ok(o) => End {
            protocol: PROTOCOL_VERSION,
            ok: true,
            steps: o.summary.steps,
            reason: String::new(),
            summary_json: serde_json::to_string_pretty(&o.summary).context("summary")?,
        },
        Err(e) => End {
            protocol: PROTOCOL_VERSION,
            ok: false,
            steps: 0,
            reason: e.to_string(),
            summary_json: String::new(),
        },
    };
    if let Some(l) = log {
        let mut l = Rc::try_unwrap(l)
            .map_err(|_| anyhow::anyhow!("the log is still shared"))?
            .into_inner();
        l.push("control/end", encode(&end))
            .map_err(railcosim_args::failed)?;
        l.finish(end.ok).map_err(railcosim_args::failed)?;
    }
    if let Some(e) = log_error {
        return Err(railcosim_args::failed(
            anyhow::Error::new(e).context("writing the log"),
        ));
    }
    let outcome =
        result.map_err(|e| CliError::Failed(anyhow::Error::new(e).context("the run failed")))?;
    progress.finish();
    out!("{}", format_summary(&s, &outcome.summary));
    if let Some(p) = &a.summary_json {
        write_json(p, &outcome.summary)?;
    }
    if let (Some(dir), Some(h)) = (&a.csv, &outcome.history) {
        railcosim_log::tables::write_history(Path::new(dir), h)
            .with_context(|| format!("writing CSV to {dir}"))?;
    }
    Ok(())
}
