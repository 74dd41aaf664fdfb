//! `railcosim run` (distributed): start the four nodes as child processes on
//! this machine, on loopback, wait, and report. Any node that fails stops the
//! others; no process is left behind: each child runs in its own process
//! group, killed whole, and dies with this process (PDEATHSIG).
//!
//! Secure by default: the nodes get a per-run secret (a password per role in
//! private Zenoh configuration files, in a private scratch directory made
//! with a random name, mode 0700, removed at the end), so no other process
//! can join the run or publish on it. SIGINT/SIGTERM stop the run at the
//! master's next window and still print what was computed.

use crate::children::{
    describe, node_binary, own_group, stop_all, watch_master, watch_node, Heard, Node,
};
use crate::print::format_summary;
use crate::run::RunArgs;
use crate::CliError;
use anyhow::{anyhow, Context};
use railcosim_args::{Failure, FailureKind};
use railcosim_bus::security::{write_file, RunSecret};
use railcosim_bus::Role;
use railcosim_run::Summary;
use railcosim_scenario::CarRange;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the other nodes may take to end after the master has.
const END_GRACE: Duration = Duration::from_secs(30);

/// How long the master may take to stop after a forwarded SIGINT/SIGTERM.
const STOP_TIMEOUT: Duration = Duration::from_secs(15);

/// How long the master may take to report the port it listens on.
const LISTEN_TIMEOUT: Duration = Duration::from_secs(30);

/// Write a node's private Zenoh configuration (mode 0600) and return its path.
fn private_config(dir: &Path, name: &str, v: &serde_json::Value) -> anyhow::Result<String> {
    let p = dir.join(format!("{name}.json5"));
    write_file(&p, v.to_string().as_bytes(), true)
        .with_context(|| format!("writing {}", p.display()))?;
    p.to_str()
        .map(str::to_string)
        .ok_or_else(|| anyhow!("non-UTF-8 temp path"))
}

/// `railcosim run` without `--in-process`.
/// One restart of `railcosim run --restart N`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    /// What failed, as the run reported it.
    pub cause: String,
    /// The last step the lost attempt's log holds.
    pub reached_step: u64,
    /// The checkpoint the run restarted from.
    pub resumed_from_step: u64,
    /// Wall time lost (s): the lost attempt's share after that checkpoint,
    /// plus the restart until the master was back at it.
    pub time_lost_s: f64,
    /// The lost attempt's log, kept.
    pub lost_log: String,
}

/// `railcosim run` with `--restart N`: a run that loses a node is resumed
/// from the latest checkpoint of its log, up to N times; each lost attempt's
/// log is kept beside the final one, which continues them.
pub fn with_restarts(a: RunArgs) -> Result<(), CliError> {
    restarting(a).map_err(|e| match e {
        // The run's last line, rendered once from the failure.
        CliError::Run(f) if f.kind != FailureKind::Interrupted => CliError::Run(Failure {
            message: format!("the distributed run failed: {}: {}", f.node, f.message),
            ..f
        }),
        e => e,
    })
}

/// [`with_restarts`] before its failure is rendered: a restart is decided
/// by the failure's kind ([`FailureKind::restartable`]: a node that died or
/// hung; a model's error would recur, an interrupt was asked for).
fn restarting(a: RunArgs) -> Result<(), CliError> {
    if a.restart == 0 {
        return distributed(a, Default::default()).map(|_| ());
    }
    let run_id = a.run_id();
    let Some(out) = a.log_path(&run_id) else {
        return Err(CliError::BadInput(anyhow!(
            "--restart resumes from the run's log: it cannot be used with --no-log"
        )));
    };
    let mut restarts: Vec<Restart> = Vec::new();
    let mut current = RunArgs {
        run_id: Some(run_id),
        ..a
    };
    let mut from_step = 0u64;
    loop {
        let t0 = Instant::now();
        let heard = Arc::new(Mutex::new(Heard::default()));
        let result = distributed(current.clone(), heard.clone());
        // The restart's share of the time lost: until the master was back.
        let resumed_at = heard.lock().ok().and_then(|h| h.resumed_at);
        if let (Some(r), Some(at)) = (restarts.last_mut(), resumed_at) {
            r.time_lost_s += at.duration_since(t0).as_secs_f64();
        }
        let f = match result {
            Ok(summary_path) => {
                report_restarts(&restarts, summary_path.as_deref())?;
                return Ok(());
            }
            Err(CliError::Run(f)) if f.kind.restartable() && restarts.len() < current.restart => f,
            Err(e) => {
                if !restarts.is_empty() {
                    let _ = report_restarts(&restarts, None);
                }
                return Err(e);
            }
        };
        let cause = format!("{}: {}", f.node, f.message);
        let wall = t0.elapsed().as_secs_f64();
        // Keep the lost attempt's log; the next one writes the run's.
        let lost = format!("{out}.lost-{}.mcap", restarts.len() + 1);
        std::fs::rename(&out, &lost)
            .with_context(|| format!("keeping the lost run's log {out} as {lost}"))?;
        let c =
            railcosim_log::read_run(Path::new(&lost)).map_err(|e| CliError::Failed(e.into()))?;
        let point = railcosim_log::resume_point(&c).map_err(|e| CliError::Failed(e.into()))?;
        let (reached, checkpoint) = (point.last_step, point.step());
        let redo = if reached > from_step {
            wall * (reached - checkpoint.max(from_step)) as f64 / (reached - from_step) as f64
        } else {
            wall
        };
        eprintln!(
            "railcosim: restart {} of {}: {cause}; resuming from the checkpoint at step {checkpoint} (the lost run reached step {reached})",
            restarts.len() + 1,
            current.restart
        );
        restarts.push(Restart {
            cause,
            reached_step: reached,
            resumed_from_step: checkpoint,
            time_lost_s: redo,
            lost_log: lost.clone(),
        });
        from_step = checkpoint;
        // The log's scenario from now on (the same one), within the same limits.
        current.scenario = railcosim_args::ScenarioArgs {
            max_steps: current.scenario.max_steps,
            max_memory_gb: current.scenario.max_memory_gb,
            ..Default::default()
        };
        current.resume = Some(PathBuf::from(lost));
        current.out = Some(out.clone());
    }
}

/// Print the restarts and add them to the summary JSON (key `restarts`).
fn report_restarts(restarts: &[Restart], summary_json: Option<&str>) -> Result<(), CliError> {
    for (i, r) in restarts.iter().enumerate() {
        outln!(
            "restart {}: {} — resumed from step {} (the lost run reached {}), {:.2} s lost; its log: {}",
            i + 1,
            r.cause,
            r.resumed_from_step,
            r.reached_step,
            r.time_lost_s,
            r.lost_log
        );
    }
    if let Some(p) = summary_json {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {p}"))?;
        let mut v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("reading {p}"))?;
        v["restarts"] = serde_json::to_value(restarts).context("restarts")?;
        std::fs::write(
            p,
            serde_json::to_string_pretty(&v).context("summary")? + "\n",
        )
        .with_context(|| format!("writing {p}"))?;
    }
    Ok(())
}

/// One distributed run; its summary JSON's path when one was asked for.
/// `master_heard` receives what the master's status lines say.
fn distributed(a: RunArgs, master_heard: Arc<Mutex<Heard>>) -> Result<Option<String>, CliError> {
    let s = a.load_scenario()?;
    let run_id = a.run_id();
    let log = a.log_path(&run_id);
    a.check_out(log.as_deref())?;
    if !railcosim_msgs::keys::valid_run_id(&run_id) {
        return Err(CliError::BadInput(anyhow!(
            "bad --run-id `{run_id}`: use letters, digits, '-' and '_'"
        )));
    }
    // Private: a random name, created exclusively, mode 0700, removed on drop.
    let scratch = tempfile::Builder::new()
        .prefix("railcosim-")
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o700))
        .tempdir()
        .context("creating a private scratch directory")?;
    let dir = scratch.path().to_path_buf();
    let secret = RunSecret::new();
    let users = dir.join("users.txt");
    write_file(&users, secret.dictionary().as_bytes(), true).context("writing the run's users")?;
    let master_config = private_config(
        &dir,
        "track-bridge",
        &secret.zenoh_config(Role::Master, &[], Some(&users)),
    )?;
    // Every node reads the same resolved scenario, so their digests agree.
    let scenario = dir.join("scenario.toml");
    std::fs::write(&scenario, s.to_toml_string()).context("writing the resolved scenario")?;
    let summary_path = dir.join("summary.json");
    let _ = std::fs::remove_file(&summary_path);
    let sc = scenario
        .to_str()
        .ok_or_else(|| anyhow!("non-UTF-8 temp path"))?
        .to_string();

    let mut master_args = vec![
        "--run-id".to_string(),
        run_id.clone(),
        "--zenoh-config".into(),
        master_config,
        "--listen".into(),
        "tcp/127.0.0.1:0".into(),
        "--scenario".into(),
        sc.clone(),
        "--summary-json".into(),
        summary_path.to_string_lossy().into_owned(),
        "--wait-for".into(),
        if log.is_some() {
            "comfort-monitor,mcap-logger".into()
        } else {
            "comfort-monitor".into()
        },
    ];
    if let Some(c) = &a.csv {
        master_args.extend(["--csv".to_string(), c.clone()]);
    }
    if let Some(l) = &a.resume {
        master_args.extend(["--resume".to_string(), l.display().to_string()]);
    }
    master_args.extend(a.scenario.limit_flags());
    // A vehicle waits for its welcome, which comes once the monitor is there.
    let mut vehicle_extra: Vec<String> = Vec::new();
    let mut monitor_args = vec![
        "--dt".into(),
        format!("{:e}", s.run.dt_s),
        "--out".into(),
        dir.join("comfort.json").to_string_lossy().into_owned(),
    ];
    if let Some(addr) = &a.live {
        let wait = railcosim_args::seconds("live-wait-timeout-s", a.live_wait_timeout_s)?;
        monitor_args.extend([
            "--live".to_string(),
            addr.clone(),
            "--live-wait-clients".into(),
            a.live_wait_clients.to_string(),
            "--live-wait-timeout-s".into(),
            a.live_wait_timeout_s.to_string(),
        ]);
        // The master waits for the monitor, which waits for its clients.
        let t = (wait.as_secs_f64() + 30.0).to_string();
        master_args.extend(["--startup-timeout-s".to_string(), t.clone()]);
        vehicle_extra.extend(["--timeout-s".to_string(), t]);
    }
    if a.report_every > 0 {
        master_args.extend(["--report-every".to_string(), a.report_every.to_string()]);
    }
    master_args.push("--status-lines".into());
    // Everything that can be refused is checked before the first process starts.
    let ranges = split_train(s.train.cars, a.vehicle_nodes)?;
    if let Some(ms) = a.link_delay_ms {
        if !(ms.is_finite() && (0.0..=60_000.0).contains(&ms)) {
            return Err(CliError::BadInput(anyhow!(
                "--link-delay-ms {ms}: an added round trip is 0 to 60000 ms"
            )));
        }
    }
    let mut bins = std::collections::BTreeMap::new();
    for name in [
        "track-bridge-node",
        "vehicle-node",
        "comfort-monitor",
        "mcap-logger",
    ] {
        bins.insert(name, node_binary(name).map_err(CliError::Failed)?);
    }
    // Each node: its name, its command, and whether it is ours (it writes status lines).
    let mut specs: Vec<(String, Command, bool)> = Vec::new();
    let node = |name: &str, args: Vec<String>| -> (String, Command) {
        let bin = &bins[name];
        let mut c = match a.pin_core {
            Some(core) => {
                let mut c = Command::new("taskset");
                c.arg("-c").arg(core.to_string()).arg(bin);
                c
            }
            None => Command::new(bin),
        };
        c.args(args);
        (name.to_string(), c)
    };
    // The master first: the others connect to the port it got.
    let (_, mut master) = node("track-bridge-node", master_args);
    let interrupted = railcosim_args::stop_flag()?;
    let mut master = own_group(&mut master)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| CliError::Failed(anyhow!("starting track-bridge-node: {e}")))?;
    let listening = watch_master(
        master.stdout.take().expect("piped stdout"),
        railcosim_args::Progress::new(s.run_steps(), a.quiet),
        master_heard.clone(),
    );
    let mut nodes: Vec<Node> = vec![Node {
        name: "track-bridge-node".into(),
        child: master,
        status: None,
        heard: master_heard.clone(),
    }];
    let endpoint = match listening.recv_timeout(LISTEN_TIMEOUT) {
        Ok(ep) => ep,
        Err(_) => {
            let status = nodes[0].child.try_wait().ok().flatten();
            stop_all(&mut nodes);
            return Err(CliError::Failed(match status {
                Some(st) => anyhow!(
                    "track-bridge-node exited with {} before it listened (its message is above)",
                    describe(st)
                ),
                None => anyhow!(
                    "track-bridge-node did not report its listening port within {} s",
                    LISTEN_TIMEOUT.as_secs()
                ),
            }));
        }
    };
    // The vehicles' way to the master: direct, or through a delay proxy.
    let _proxy = match a.link_delay_ms {
        Some(ms) if ms > 0.0 => {
            let p = crate::proxy::start(
                crate::proxy::socket_of(&endpoint).map_err(CliError::Failed)?,
                Duration::from_secs_f64(ms / 1e3),
            )
            .map_err(CliError::Failed)?;
            Some(p)
        }
        _ => None,
    };
    let vehicle_endpoint = _proxy
        .as_ref()
        .map(|p| p.endpoint.clone())
        .unwrap_or_else(|| endpoint.clone());
    // Each role's private configuration: its password, the way to the master.
    let mut configs = std::collections::BTreeMap::new();
    for (role, to) in [
        (Role::Vehicle, &vehicle_endpoint),
        (Role::Monitor, &endpoint),
        (Role::Logger, &endpoint),
    ] {
        let c = secret.zenoh_config(role, std::slice::from_ref(to), None);
        match private_config(&dir, role.name(), &c) {
            Ok(p) => configs.insert(role, p),
            Err(e) => {
                stop_all(&mut nodes);
                return Err(CliError::Failed(e));
            }
        };
    }
    let connect_to = |role: Role, to: &str, extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--run-id".to_string(),
            run_id.clone(),
            "--zenoh-config".into(),
            configs[&role].clone(),
            "--connect".into(),
            to.to_string(),
            "--status-lines".into(),
        ];
        v.extend(extra.iter().cloned());
        v
    };
    let connect = |role: Role, extra: &[String]| connect_to(role, &endpoint, extra);
    if a.vehicle_cmd.is_empty() {
        for r in ranges {
            let (name, c) = node(
                "vehicle-node",
                connect_to(
                    Role::Vehicle,
                    &vehicle_endpoint,
                    &[
                        vec![
                            "--scenario".into(),
                            sc.clone(),
                            "--cars".into(),
                            r.to_string(),
                        ],
                        a.scenario.limit_flags(),
                        vehicle_extra.clone(),
                    ]
                    .concat(),
                ),
            );
            specs.push((format!("{name} (cars {r})"), c, true));
        }
    } else {
        for cmd in &a.vehicle_cmd {
            let zc = &configs[&Role::Vehicle];
            let line = cmd
                .replace("{run_id}", &run_id)
                .replace("{connect}", &vehicle_endpoint)
                .replace("{zenoh_config}", zc)
                .replace("{scenario}", &sc);
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(&line)
                .env("RAILCOSIM_RUN_ID", &run_id)
                .env("RAILCOSIM_CONNECT", &vehicle_endpoint)
                .env("RAILCOSIM_ZENOH_CONFIG", zc)
                .env("RAILCOSIM_SCENARIO", &sc);
            specs.push((format!("vehicle command `{cmd}`"), c, false));
        }
    }
    let (name, c) = node("comfort-monitor", connect(Role::Monitor, &monitor_args));
    specs.push((name, c, true));
    if let Some(p) = &log {
        let (name, c) = node(
            "mcap-logger",
            connect(Role::Logger, &["--out".into(), p.clone()]),
        );
        specs.push((name, c, true));
    }
    for (name, mut cmd, ours) in specs {
        // The vehicle command's output is the user's to see; our nodes'
        // stdout carries their status lines.
        if ours {
            cmd.stdout(Stdio::piped());
        }
        match own_group(&mut cmd).stdin(Stdio::null()).spawn() {
            Ok(mut child) => {
                let heard = Arc::new(Mutex::new(Heard::default()));
                if let Some(out) = child.stdout.take() {
                    watch_node(name.clone(), out, heard.clone());
                }
                nodes.push(Node {
                    name,
                    child,
                    status: None,
                    heard,
                })
            }
            Err(e) => {
                stop_all(&mut nodes);
                return Err(CliError::Failed(anyhow!("starting {name}: {e}")));
            }
        }
    }
    // Wait: the master's exit decides; any other node failing first stops
    // the run; a signal to us is forwarded to the master, which ends the run
    // at its next window and reports it.
    let mut forwarded: Option<Instant> = None;
    let outcome = loop {
        if interrupted.load(Ordering::Relaxed) && forwarded.is_none() {
            // SAFETY: kill(2) on our child; no memory is touched.
            unsafe {
                libc::kill(nodes[0].child.id() as libc::pid_t, libc::SIGTERM);
            }
            forwarded = Some(Instant::now());
        }
        if forwarded.is_some_and(|t| t.elapsed() > STOP_TIMEOUT) {
            break Err(Failure::new(
                FailureKind::NoAnswer,
                "track-bridge-node",
                format_args!(
                    "did not stop within {} s of the signal",
                    STOP_TIMEOUT.as_secs()
                ),
            ));
        }
        let mut failure: Option<Failure> = None;
        for n in nodes.iter_mut() {
            if n.status.is_none() {
                if let Ok(Some(st)) = n.child.try_wait() {
                    n.status = Some(st);
                    if forwarded.is_none() {
                        if let Some(f) = n.failure() {
                            failure.get_or_insert(f);
                        }
                    }
                }
            }
        }
        if let Some(f) = failure {
            break Err(f);
        }
        if nodes[0].status.is_some() {
            break Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // The master's own failure names the participant that failed and how;
    // a node it has not reported is blamed by its own.
    let blame = |master: &Node, first: Failure| master.reported().unwrap_or(first);
    match outcome {
        Err(f) => {
            // The master notices a failed participant too, and says which
            // one and why: give it a moment to do so before stopping it.
            let t0 = Instant::now();
            while nodes[0].status.is_none() && t0.elapsed() < Duration::from_secs(2) {
                if let Ok(Some(st)) = nodes[0].child.try_wait() {
                    nodes[0].status = Some(st);
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            stop_all(&mut nodes);
            Err(CliError::Run(blame(&nodes[0], f)))
        }
        Ok(()) => {
            // The others end on the master's end message. The monitor runs
            // niced (it only takes CPU the coupling leaves) and may still be
            // draining its queue on a loaded machine: 5 s was too short there.
            let t0 = Instant::now();
            while nodes
                .iter_mut()
                .any(|n| n.status.is_none() && n.child.try_wait().ok().flatten().is_none())
                && t0.elapsed() < END_GRACE
            {
                std::thread::sleep(Duration::from_millis(20));
            }
            for n in nodes.iter_mut() {
                if n.status.is_none() {
                    n.status = n.child.try_wait().ok().flatten();
                }
            }
            let late: Vec<String> = nodes
                .iter()
                .filter(|n| n.status.is_none())
                .map(|n| n.name.to_string())
                .collect();
            let bad: Vec<Failure> = nodes
                .iter()
                .filter(|n| forwarded.is_none() || n.name != "track-bridge-node")
                .filter_map(Node::failure)
                .collect();
            stop_all(&mut nodes);
            if let Some(first) = bad.first() {
                let mut f = blame(&nodes[0], first.clone());
                for other in bad.iter().skip(1) {
                    f.message
                        .push_str(&format!("; {}: {}", other.node, other.message));
                }
                return Err(CliError::Run(f));
            }
            if !late.is_empty() {
                return Err(CliError::Failed(anyhow!(
                    "{} did not stop within {} s of the end of the run",
                    late.join(", "),
                    END_GRACE.as_secs()
                )));
            }
            let summary = read_summary(&summary_path)?;
            out!("{}", format_summary(&s, &summary));
            if let Some(p) = &a.summary_json {
                std::fs::copy(&summary_path, p).with_context(|| format!("writing {p}"))?;
            }
            if forwarded.is_some() {
                return Err(CliError::Run(Failure {
                    step: Some(summary.steps),
                    ..Failure::new(
                        FailureKind::Interrupted,
                        "railcosim",
                        format_args!(
                            "interrupted: the run stopped at step {} of {} (the summary above is of those steps)",
                            summary.steps,
                            s.run_steps()
                        ),
                    )
                }));
            }
            Ok(a.summary_json.clone())
        }
    }
}

/// The train's cars in `n` contiguous ranges, as even as possible.
fn split_train(cars: usize, n: usize) -> Result<Vec<CarRange>, CliError> {
    if n == 0 || n > cars {
        return Err(CliError::BadInput(anyhow!(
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

fn read_summary(p: &Path) -> Result<Summary, CliError> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).context("summary JSON")?;
    Ok(serde_json::from_value(v).context("summary fields")?)
}
