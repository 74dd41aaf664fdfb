//! What every railcosim binary shares: the scenario flags, the bus flags,
//! exit codes and error printing, logging, the progress bar.

use clap::Args;
pub use railcosim_msgs::node_to_launcher::{Failure, FailureKind, Status};
use railcosim_protocol::ProtocolError;
use railcosim_scenario::Scenario;
use std::time::Instant;

/// Scenario selection and the seed's options, shared by every command that runs physics.
#[derive(Args, Clone, Debug, Default)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the embedded seed case, scenarios/default.toml).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Train speed (km/h).
    // A negative value is a value (refused by validation, named), not a flag.
    #[arg(long, allow_negative_numbers = true)]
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
    // A negative value is a value (refused by validation, named), not a flag.
    #[arg(long, allow_negative_numbers = true)]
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
    // A negative value is a value (refused by validation, named), not a flag.
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Steps per coupling window (coupling.window_steps): one exchange with
    /// the vehicles per K steps; 1 is per-step coupling.
    #[arg(long, value_name = "K")]
    pub coupling_window: Option<usize>,
    /// Any scenario field, e.g. --set coupling.tolerance=1e-10 (applied last).
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    pub set: Vec<String>,
    /// Refuse a crossing of more time steps than this (default 50 000 000).
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Refuse a crossing whose estimated memory exceeds this (GB, default 4).
    #[arg(long, value_name = "GB")]
    pub max_memory_gb: Option<f64>,
}

impl ScenarioArgs {
    /// The limits of work: the defaults, raised or lowered by the flags.
    pub fn limits(&self) -> Result<railcosim_scenario::Limits, CliError> {
        let mut l = railcosim_scenario::Limits::default();
        if let Some(n) = self.max_steps {
            l.max_steps = n;
        }
        if let Some(g) = self.max_memory_gb {
            if !(g.is_finite() && g > 0.0 && g <= 1e6) {
                return Err(CliError::BadInput(anyhow::anyhow!(
                    "--max-memory-gb {g}: a number of GB in (0, 1e6]"
                )));
            }
            l.max_memory_bytes = (g * 1e9) as u64;
        }
        Ok(l)
    }

    /// The limit flags as given, for a node this process starts.
    pub fn limit_flags(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(n) = self.max_steps {
            v.extend(["--max-steps".to_string(), n.to_string()]);
        }
        if let Some(g) = self.max_memory_gb {
            v.extend(["--max-memory-gb".to_string(), g.to_string()]);
        }
        v
    }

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
        if let Some(k) = self.coupling_window {
            o.push(format!("coupling.window_steps={k}"));
        }
        o.extend(self.set.iter().cloned());
        o
    }

    pub fn load(&self) -> Result<Scenario, CliError> {
        Scenario::load_within(self.scenario.as_deref(), &self.overrides(), &self.limits()?)
            .map_err(|e| CliError::BadInput(e.into()))
    }

    /// How the scenario was given (for the scenario reply and the log): the
    /// file, its text, the overrides.
    pub fn given(&self) -> railcosim_msgs::master_to_nodes::Given {
        railcosim_msgs::master_to_nodes::Given {
            file: self.scenario.clone(),
            file_text: self
                .scenario
                .as_deref()
                .and_then(|p| std::fs::read_to_string(p).ok()),
            overrides: self.overrides(),
        }
    }
}

/// Only a scenario file and `--set`: for commands that read the train's
/// values and nothing of the run (flags that would do nothing are not offered).
#[derive(Args, Clone, Debug, Default)]
pub struct ScenarioFileArgs {
    /// Scenario TOML file (default: the embedded seed case, scenarios/default.toml).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Any scenario field, e.g. --set train.rubber_secondary.maxwell_tau_s=1e-3.
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    pub set: Vec<String>,
}

impl ScenarioFileArgs {
    pub fn load(&self) -> Result<Scenario, CliError> {
        Scenario::load(self.scenario.as_deref(), &self.set)
            .map_err(|e| CliError::BadInput(e.into()))
    }
}

/// A duration flag (`--flag S`, seconds) checked: finite and ≥ 0, or exit 2
/// naming the flag and the value.
pub fn seconds(flag: &str, s: f64) -> Result<std::time::Duration, CliError> {
    std::time::Duration::try_from_secs_f64(s).map_err(|_| {
        CliError::BadInput(anyhow::anyhow!(
            "--{flag} {s}: must be a finite number of seconds >= 0"
        ))
    })
}

/// An error with its exit code.
#[derive(Debug)]
pub enum CliError {
    /// Exit 2: arguments or scenario.
    BadInput(anyhow::Error),
    /// Exit 1: a run or check failed, of no kind a launcher acts on.
    Failed(anyhow::Error),
    /// A failure whose kind decides what happens next (a restart, the exit
    /// code, the run's last line): a lost or silent participant, an
    /// interrupted run, a model's error…
    Run(Failure),
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Failed(e)
    }
}

impl CliError {
    pub fn code(&self) -> u8 {
        self.kind().exit_code()
    }

    pub fn kind(&self) -> FailureKind {
        match self {
            CliError::BadInput(_) => FailureKind::BadInput,
            CliError::Failed(_) => FailureKind::Other,
            CliError::Run(f) => f.kind,
        }
    }

    /// As a typed failure reported by `node`. An untyped failure takes the
    /// kind of the protocol error in its chain of causes, if any (found by
    /// its type: a lost peer, a start-up timeout, a refusal).
    pub fn into_failure(self, node: &str) -> Failure {
        let kind = self.kind();
        match self {
            CliError::Run(f) => f,
            CliError::BadInput(m) | CliError::Failed(m) => {
                let kind = m
                    .chain()
                    .find_map(|c| c.downcast_ref::<ProtocolError>())
                    .map(ProtocolError::kind)
                    .filter(|_| kind != FailureKind::BadInput)
                    .unwrap_or(kind);
                Failure::new(kind, node, format_args!("{m:#}"))
            }
        }
    }
}

/// A failure of `kind` reported by `node`.
pub fn failure(kind: FailureKind, node: &str, message: impl std::fmt::Display) -> CliError {
    CliError::Run(Failure::new(kind, node, message))
}

/// Where a node's status lines go (docs/protocol.md "Status lines"): its
/// stdout, one JSON object a line, when its launcher asked with
/// `--status-lines`; else nowhere (a person reads stderr).
#[derive(Debug, Clone, Copy, Default)]
pub struct StatusLines {
    pub enabled: bool,
}

impl StatusLines {
    /// Write `s` as one line and flush it (a launcher acts on it at once).
    /// A closed stdout is ignored: the launcher is gone, stderr still tells.
    pub fn send(&self, s: &Status) {
        if self.enabled {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{}", s.to_line()).and_then(|_| out.flush());
        }
    }
}

/// How a node joins the bus (every node takes these).
#[derive(Args, Clone, Debug)]
pub struct BusArgs {
    /// Run id: every key of the run lives under railcosim/<run-id>/.
    #[arg(long, default_value = "default")]
    pub run_id: String,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447;
    /// port 0 takes a free port and prints it ("listening on tcp/…").
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/192.168.1.10:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh configuration file (JSON5); the flags above are applied over it.
    #[arg(long)]
    pub zenoh_config: Option<String>,
    /// Link lease (ms): a hung peer is declared gone after about this long;
    /// a link whose round trip exceeds it is dropped.
    #[arg(long, default_value_t = 1000)]
    pub lease_ms: u64,
    /// Session mode: peer (nodes connect to each other) or client (through
    /// `railcosim router`). Default: the --zenoh-config file's, else peer.
    #[arg(long, value_parser = ["peer", "client"])]
    pub mode: Option<String>,
    /// TLS with mutual authentication and access control by role: the
    /// directory `railcosim certs --out DIR` made (ca.pem, <role>.pem,
    /// <role>.key). Endpoints become tls/HOST:PORT.
    #[arg(long, value_name = "DIR")]
    pub tls: Option<std::path::PathBuf>,
    /// Write status lines (JSON, one a line: listening, progress, resumed,
    /// failed with its kind) on stdout for the program that launched this
    /// node (docs/protocol.md "Status lines").
    #[arg(long)]
    pub status_lines: bool,
}

impl BusArgs {
    /// This node's status lines (on when `--status-lines` was given).
    pub fn status(&self) -> StatusLines {
        StatusLines {
            enabled: self.status_lines,
        }
    }

    /// Open this node's session; with a port-0 listener, print the endpoint
    /// it got on stderr (`<node>: listening on tcp/HOST:PORT`), which
    /// `railcosim run` and the tests read to connect the others.
    pub fn open(&self, node: &str) -> Result<railcosim_bus::ZenohTransport, CliError> {
        let o = self.options(node)?;
        let bus = railcosim_bus::open(&o).map_err(|e| CliError::BadInput(e.into()))?;
        if o.listen.iter().any(|e| e.ends_with(":0")) {
            for e in railcosim_bus::listening(&o).map_err(failed)? {
                // For a launcher as a status line, else for people.
                if self.status_lines {
                    self.status().send(&Status::Listening {
                        node: node.to_string(),
                        endpoint: e,
                    });
                } else {
                    eprintln!("{node}: listening on {e}");
                }
            }
        }
        Ok(bus)
    }

    /// The bus options of node binary `node` (its role under --tls).
    pub fn options(&self, node: &str) -> Result<railcosim_bus::BusOptions, CliError> {
        let role = railcosim_bus::Role::of_node(node).ok_or_else(|| {
            CliError::BadInput(anyhow::anyhow!("no bus role for a node named `{node}`"))
        })?;
        Ok(railcosim_bus::BusOptions {
            run_id: self.run_id.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            config_file: self.zenoh_config.clone(),
            lease_ms: self.lease_ms,
            mode: self.mode.as_deref().map(|m| match m {
                "client" => railcosim_bus::Mode::Client,
                _ => railcosim_bus::Mode::Peer,
            }),
            tls: self.tls.clone(),
            role,
        })
    }
}

/// Logging of every binary: tracing to stderr, `RAILCOSIM_LOG` as the filter
/// (default: warnings, Zenoh's own only when they are errors).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("RAILCOSIM_LOG")
                .unwrap_or_else(|_| "warn,zenoh=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// A run or check failed (exit 1).
pub fn failed(e: impl Into<anyhow::Error>) -> CliError {
    CliError::Failed(e.into())
}

/// A flag that SIGINT or SIGTERM sets: the process then ends its work at
/// the next point it can and reports it (instead of dying mid-step).
pub fn stop_flag() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>, CliError> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(|e| failed(anyhow::anyhow!("installing a signal handler: {e}")))?;
    }
    Ok(stop)
}

/// Read a node's status lines from `out` until it closes, handing each to
/// `on`; a line that is not a status, or longer than
/// [`railcosim_msgs::node_to_launcher::MAX_STATUS_LINE_BYTES`], is reported
/// on stderr (naming `node`) and skipped; an over-long one ends the reading.
pub fn read_status_lines(node: &str, out: impl std::io::Read, mut on: impl FnMut(Status)) {
    use std::io::{BufRead, Read};
    let max = railcosim_msgs::node_to_launcher::MAX_STATUS_LINE_BYTES;
    let mut r = std::io::BufReader::new(out);
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match r.by_ref().take(max as u64 + 1).read_until(b'\n', &mut buf) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        if buf.last() != Some(&b'\n') && buf.len() > max {
            eprintln!("railcosim: {node} wrote a status line over {max} bytes: its status is no longer read");
            return;
        }
        let line = String::from_utf8_lossy(&buf);
        match Status::from_line(line.trim_end()) {
            Ok(s) => on(s),
            Err(e) => eprintln!("railcosim: refused a status line of {node}: {e}"),
        }
    }
}

/// Print an error and turn it into the process exit code.
pub fn exit_with(result: Result<(), CliError>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            match &e {
                CliError::BadInput(m) | CliError::Failed(m) => eprintln!("error: {m:#}"),
                CliError::Run(f) => eprintln!("error: {f}"),
            }
            std::process::ExitCode::from(e.code())
        }
    }
}

/// How a node binary ends: its error (with a hint naming the bus's lease
/// where a lost peer, a silent one or a start-up timeout may be its doing) on stderr for people, as a `failed` status line for its
/// launcher, and as the exit code its kind gives.
pub fn node_exit(node: &str, bus: &BusArgs, r: Result<(), CliError>) -> std::process::ExitCode {
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let mut f = e.into_failure(node);
            if f.kind.lease_may_explain() {
                // A link whose round trip exceeds the lease is dropped by
                // Zenoh: the user needs the value and the flag.
                let ms = bus.lease_ms;
                f.message = format!(
                    "{} (the bus's lease is {ms} ms: a link silent for longer, a hung peer or \
                     a round trip over {ms} ms, is dropped; --lease-ms changes it)",
                    f.message
                );
            }
            eprintln!("error: {f}");
            bus.status().send(&Status::Failed { failure: f.clone() });
            std::process::ExitCode::from(f.kind.exit_code())
        }
    }
}

/// A progress bar on stderr that appears once the run has lasted a second.
pub struct Progress {
    bar: indicatif::ProgressBar,
    start: Instant,
    shown: bool,
    quiet: bool,
}

impl Progress {
    pub fn new(total: u64, quiet: bool) -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(total),
            indicatif::ProgressDrawTarget::hidden(),
        );
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} steps ({eta} left) {msg}",
            )
            .expect("valid template"),
        );
        Progress {
            bar,
            start: Instant::now(),
            shown: false,
            quiet,
        }
    }
    pub fn update(&mut self, step: u64) {
        if !step.is_multiple_of(64) {
            return;
        }
        self.update_to(step);
    }

    /// Show `step` (the caller decides how often).
    pub fn update_to(&mut self, step: u64) {
        if !self.shown && !self.quiet && self.start.elapsed().as_secs_f64() > 1.0 {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position(step);
    }
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// Lower this process's CPU priority by `niceness` (0 leaves it): a node
/// off the coupling's critical path (the logger, the monitor) then takes
/// only CPU time the master and the vehicles leave, and its queue catches up
/// (a 2-core machine runs four nodes). Best effort: a refusal is ignored.
pub fn lower_priority(niceness: i32) {
    if niceness > 0 {
        // SAFETY: setpriority(2) on this process only; it reads no memory of ours.
        unsafe {
            libc::setpriority(libc::PRIO_PROCESS, 0, niceness);
        }
    }
}
